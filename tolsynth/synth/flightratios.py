"""Per-flight ratios of a result: the exact max over each flight's epochs of error/tolerance.

The one ratio of :mod:`tolsynth.synth.checks`, grouped by flight; the out-of-sample risk
(:mod:`tolsynth.synth.risk`) counts binding and violating flights on it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from tolsynth.synth.checks import GUARANTEE_TOL, result_ratio
from tolsynth.synth.requirements import build_rows

if TYPE_CHECKING:
    from tolsynth.core.maps import MapSet
    from tolsynth.synth.requirements import Reqs

__all__ = ["BINDING_RTOL", "FlightRatios", "flight_ratios", "group_max"]

#: A flight is *binding* when its max ratio error/tolerance is ≥ 1 − BINDING_RTOL. The
#: solvers return results feasible to ~1e-9 with binding constraints at ~1e-8 of 1; a
#: generous margin only adds flights to the compression set (safe).
BINDING_RTOL = 1e-4

@dataclass(frozen=True)
class FlightRatios:
    """Per flight: the exact max over its epochs of error/tolerance, and where it is reached.

    Attributes
    ----------
    names : tuple of str
        The F flight names.
    ratio : ndarray, shape (F,)
        Max error/tolerance of each flight (−inf for a flight without epochs). From a
        screened check of a streamed solve (:mod:`tolsynth.compute.screen`), a flight it did
        not make again has its exact maximum from the scan or an upper bound below
        1 − :data:`BINDING_RTOL`: neither binding nor violating, as the exact value.
    time_s : ndarray, shape (F,)
        Time of that maximum, in s (NaN for a flight without epochs, or one a screened
        check did not make again).
    """

    names: tuple[str, ...]
    ratio: np.ndarray
    time_s: np.ndarray

    @property
    def n(self) -> int:
        """Number of flights N."""
        return len(self.names)

    def binding(self) -> np.ndarray:
        """Indices of the binding flights (ratio ≥ 1 − :data:`BINDING_RTOL`).

        Returns
        -------
        ndarray of int, shape (b,)
            Ascending indices into ``names``.
        """
        return np.flatnonzero(self.ratio >= 1.0 - BINDING_RTOL)

    def violating(self) -> np.ndarray:
        """Indices of the flights the result violates (ratio > 1 + GUARANTEE_TOL).

        Returns
        -------
        ndarray of int, shape (v,)
            Ascending indices into ``names``.
        """
        return np.flatnonzero(self.ratio > 1.0 + GUARANTEE_TOL)


def flight_ratios(result: Any, mapset: MapSet, reqs: Reqs) -> FlightRatios:
    """Exact per-flight max of error/tolerance of a result over every epoch of ``mapset``.

    Parameters
    ----------
    result : BallResult | BoxResult | EllipsoidResult | WorstCaseResult
        The result checked (its set, point or spec).
    mapset : MapSet
        E epochs of F flights (``mapset.traj`` (E,) indexes ``mapset.names``).
    reqs : requirement or list of them
        The tolerances the ratio is taken against.

    Returns
    -------
    FlightRatios
        ratio (F,), time_s (F,) of each flight's maximum (−inf, NaN for a flight without
        epochs).
    """
    rows = build_rows(mapset, reqs)
    r = result_ratio(result, rows)
    return group_max(r, np.asarray(mapset.traj)[rows.epoch], np.asarray(mapset.t)[rows.epoch],
                     tuple(mapset.names))


def group_max(r: np.ndarray, flight: np.ndarray, t: np.ndarray, names: tuple[str, ...]
              ) -> FlightRatios:
    """Per-flight maximum of ``r`` with the time of the first maximising row.

    Parameters
    ----------
    r : ndarray, shape (K,)
        A ratio per row (K,).
    flight : ndarray of int, shape (K,)
        Each row's flight (K,) (index into ``names``).
    t : ndarray, shape (K,)
        Each row's time (K,), in s.
    names : tuple of str
        The F flight names.

    Returns
    -------
    FlightRatios
        ``ratio`` (F,) and ``time_s`` (F,): −inf and NaN for a flight without rows.
    """
    F = len(names)
    ratio, time = np.full(F, -np.inf), np.full(F, np.nan)
    if len(r):
        order = np.lexsort((-r, flight))                 # by flight, largest first
        lead = order[np.r_[True, flight[order][1:] != flight[order][:-1]]]
        ratio[flight[lead]] = r[lead]
        time[flight[lead]] = t[lead]
    return FlightRatios(names, ratio, time)

"""Random errors ([noise]) where a chunk's maps are made (pure functions, picklable parts).

A chunk of flights with a noise model keeps, besides its maps, the 1-σ radius of the random
error of every requirement kind the problem constrains at every epoch: σ_i = √λ_max(P_i)
of the position [m], the horizontal velocity [m/s] and the tilt [rad], the azimuth's σ
[rad] (8 bytes per epoch and kind, columns in the order of
:attr:`tolsynth.compute.source.FlightSource.noise_kinds`, the position first; the
covariance maps themselves, (n, 12, d, d) per flight and kind, are dropped where they are
made). With ``[tolerance] confidence = p`` every requirement row of the chunk is reduced
by the radius of its own kind, r_i = factor · σ_i (factor
:func:`tolsynth.synth.confidence.kind_factor`), exactly as
:class:`tolsynth.synth.confidence.ConfidenceTolerance` reduces it in memory (the same
:func:`~tolsynth.synth.confidence.row_radius` and
:func:`~tolsynth.synth.confidence.reduced_rows` on an :class:`EpochRadius`), so every
probe the engine evaluates is against R_i − r_i; the epochs that travel
(:class:`~tolsynth.compute.reduce.EpochMaps`) carry their σ_i of every kind.

:func:`noise_part` gives what the client needs to answer the random part exactly over
every epoch of every flight without the covariances: per flight the largest position σ and
when; per chunk and requirement kind the epochs where r_i/R_i (the random part alone), the
bound max_z ||M_i z|| + r_i of the worst-case spec, that bound against R_i, and the
constant part against R_i − r_i are largest (:func:`tolsynth.synth.confidence.random_alone`
and :func:`~tolsynth.synth.confidence.confidence_bound` on the union of these epochs over
all chunks give the in-memory answers of every kind, since each maximum — per kind, or over
all rows — is attained at one of them).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from tolsynth.synth.confidence import NoiseRadius, kind_factor, reduced_rows, row_radius
from tolsynth.synth.requirements import Rows

__all__ = ["NoisePart", "EpochRadius", "noise_sigma", "noise_part"]


@dataclass
class NoisePart:
    """The random part of one chunk.

    ``flights`` (c,) global flight indices; ``sigma_max`` (c,) the largest position
    σ_i = √λ_max(P_i) per flight [m] and ``sigma_t`` (c,) its time [s]; ``alone_ratio``
    max r_i / R_i over the chunk's rows of every kind (NaN without a confidence level);
    ``reduced`` whether the chunk's rows are against R_i − r_i; ``alone_max`` (c,) and
    ``alone_t`` (c,) per flight the largest r_i / R_i and its time [s] (NaN without a
    confidence level; a flight at ≥ 1 fails at that level whatever its constant errors);
    ``epoch_index`` the indices
    into the chunk's map set of the epochs the exact answers need (module docstring; empty
    without a confidence level; the scan sends their maps,
    :attr:`tolsynth.compute.reduce.ScanPart.noise_epochs`).
    """

    flights: np.ndarray
    sigma_max: np.ndarray
    sigma_t: np.ndarray
    alone_ratio: float = float("nan")
    reduced: bool = False
    epoch_index: np.ndarray | None = None
    alone_max: np.ndarray | None = None
    alone_t: np.ndarray | None = None


class EpochRadius(NoiseRadius):
    """The random radius of every kind at the epochs of one map set (a chunk's), from its
    per-epoch σ: r = factor(kind) · σ[epoch, column of kind] (factor
    :func:`~tolsynth.synth.confidence.kind_factor`).

    ``sigma`` (n, len(kinds)) σ of each kind at every epoch of the map set (SI: m, m/s,
    rad); ``kinds`` its columns, the position first; ``confidence`` p.
    """

    def __init__(self, sigma: np.ndarray, kinds: Sequence[str], confidence: float) -> None:
        kinds = tuple(kinds)
        super().__init__({}, confidence, kind_factor("position", confidence),
                         {k: {} for k in kinds if k != "position"})
        self.sigma = np.asarray(sigma, float).reshape(len(sigma), len(kinds))
        self.columns = {k: j for j, k in enumerate(kinds)}

    def at(self, mapset: Any, epochs: np.ndarray, kind: str = "position") -> np.ndarray:
        """r (len(epochs),) of one kind at epochs of the map set the σ belong to."""
        if kind not in self.columns:
            return super().at(mapset, epochs, kind)     # the one-line refusal
        return self.factors[kind] * self.sigma[np.asarray(epochs, np.int64),
                                               self.columns[kind]]


def noise_sigma(cut: Sequence, noise: object, alignment: str, step: str | None,
                equations: str, kinds: Sequence[str] = ("position",)) -> list[np.ndarray]:
    """σ (n_k, len(kinds)) of each flight of ``cut`` (the trajectories up to the horizon):
    per requirement kind √max(λ_max, 0) of its covariance (position [m], velocity [m/s],
    tilt [rad]; the azimuth's σ [rad]), the covariance maps made with the options of the
    constant-error maps (:func:`tolsynth.core.covariance.covariance_many`, the outputs
    ``kinds``) and dropped. ``kinds`` starts with ``position``."""
    from tolsynth.core.covariance import covariance_many

    covs = covariance_many(cut, noise, alignment, step, equations, outputs=tuple(kinds))
    return [np.stack([np.sqrt(np.maximum(c.lambda_max(kind=k), 0.0)) for k in kinds], axis=1)
            for c in covs]


def noise_part(rows: Rows, mapset: Any, sigma: np.ndarray, kinds: Sequence[str],
               flights: np.ndarray, confidence: float | None, reduce: bool,
               spec_kappa: np.ndarray | None) -> tuple[Rows, NoisePart]:
    """The chunk's rows (each reduced by its kind's r_i = factor σ_i when ``confidence`` is
    given, ``reduce`` and the random part stays below R_i everywhere in the chunk) and its
    :class:`NoisePart`.

    Parameters
    ----------
    rows : Rows
        The chunk's rows against R_i (the base requirements, every epoch).
    mapset : MapSet
        The chunk's map set (``traj`` indexes ``flights``).
    sigma : ndarray, shape (n, len(kinds))
        σ of every kind at every epoch of ``mapset`` (:func:`noise_sigma`).
    kinds : sequence of str
        The columns of ``sigma``, ``position`` first.
    flights : ndarray, shape (c,)
        The chunk's flights (global indices, sorted).
    confidence : float, optional
        The level p; None: no confidence level (rows unchanged).
    reduce : bool
        Reduce the rows (False: the client answers against R itself, the random part
        alone reaching R somewhere).
    spec_kappa : ndarray, shape (m,), optional
        Worst-case spec half-widths, κ-space (the epochs of its confidence bound).
    """
    sigma = np.asarray(sigma, float).reshape(len(mapset), len(kinds))
    part = _sigma_part(sigma[:, 0], np.asarray(mapset.traj), np.asarray(mapset.t, float),
                       flights)
    if confidence is None or rows.K == 0:
        return rows, part
    radius = EpochRadius(sigma, kinds, confidence)
    r, keys = row_radius(rows, mapset, radius)
    R = np.asarray(rows.tol, float)
    scores = [r / R]
    part.alone_ratio = float(np.max(scores[0]))
    part.alone_max, part.alone_t = _flight_peak(scores[0], np.asarray(mapset.traj)[rows.epoch],
                                                np.asarray(mapset.t, float)[rows.epoch],
                                                len(flights))
    reduced = R - r
    if spec_kappa is not None:
        ratio, _ = rows.box_ratio(np.asarray(spec_kappa, float), with_vertex=False)
        const = ratio * R
        bound = const + r
        with np.errstate(divide="ignore", invalid="ignore"):
            const_ratio = np.where(reduced > 0, const / np.where(reduced > 0, reduced, 1.0),
                                   np.inf)
        scores += [bound, bound / R, const_ratio]
    picks = []
    for kind in dict.fromkeys(keys.tolist()):        # each kind's maxima (module docstring)
        idx = np.flatnonzero(keys == kind)
        picks += [int(idx[int(np.argmax(score[idx]))]) for score in scores]
    part.epoch_index = np.unique(rows.epoch[np.array(picks)])
    if reduce and bool(np.all(reduced > 0.0)):
        part.reduced = True
        return reduced_rows(rows, r), part
    return rows, part


def _flight_peak(value: np.ndarray, traj: np.ndarray, t: np.ndarray, n: int
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Per flight (``traj`` (k,) indexes 0 … n − 1) the largest ``value`` (k,) and its time
    ``t`` (k,) [s], each (n,) (−inf, NaN for a flight without samples)."""
    order = np.lexsort((-value, traj))
    lead = order[np.r_[True, traj[order][1:] != traj[order][:-1]]] if len(order) else order
    v_max, v_t = np.full(n, -np.inf), np.full(n, np.nan)
    v_max[traj[lead]], v_t[traj[lead]] = value[lead], t[lead]
    return v_max, v_t


def _sigma_part(sigma: np.ndarray, traj: np.ndarray, t: np.ndarray, flights: np.ndarray
                ) -> NoisePart:
    """Per flight of the chunk the largest position σ (``sigma`` (n,) [m]) and its time."""
    s_max, s_t = _flight_peak(sigma, traj, t, len(flights))
    return NoisePart(flights, s_max, s_t, epoch_index=np.zeros(0, np.int64))

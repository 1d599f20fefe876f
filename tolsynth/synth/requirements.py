"""Requirements (tolerances) → normalised constraint rows in κ-space.

Every requirement turns the maps of a :class:`tolsynth.core.maps.MapSet` into *rows*: for each kept
epoch i a matrix G_i (2 × m, or 1 × m padded with a zero row) such that the requirement at
that epoch reads

    ||G_i κ||₂ ≤ 1,        κ = D z (paper eq. 3.1),  G_i = M_i D⁻¹ / R_i

with M_i the physical error map per SI unit of z (F_i position [m], V_i velocity [m/s], A_i
attitude [rad]) and R_i the tolerance at t_i. For the circular position tolerance
G_i = N_i / ρ*_i with ρ*_i = R(t_i)/R* (paper 3.2); "dimensionless" results (ball radius,
κ half-widths) are therefore exactly the paper's. A 1-row block (square tolerance per
axis, azimuth) is |g_i κ| ≤ 1: for a box it is linear, Σ_j |g_ij| h_j ≤ 1.

The exact NumPy checks (:meth:`Rows.box_ratio`, :meth:`Rows.point_ratio`) and the solvers
in :mod:`tolsynth.synth.solve` work on the concatenated :class:`Rows` of all requirements.
"""

from __future__ import annotations

import threading
import weakref
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from tolsynth.core.maps import select_epochs
from tolsynth.errors import InputError
from tolsynth.synth.rows import (
    Rows,
    column_limits,
    concat_rows,
    largest_eigenvalue_2x2,
    section_2d,
)

if TYPE_CHECKING:
    from tolsynth.core.maps import MapSet


__all__ = ["Rows", "largest_eigenvalue_2x2", "column_limits", "concat_rows", "section_2d",
           "Requirement", "interpolate_tolerance", "CircularTolerance", "SquareTolerance",
           "VelocityTolerance", "AttitudeTolerance", "as_requirements", "build_rows", "Reqs",
           "RadiusFn"]

RadiusFn = Callable[[np.ndarray], np.ndarray]


class Requirement:
    """Base class: a tolerance on some error, over epochs 0 < t ≤ horizon on a stride grid.

    Parameters
    ----------
    horizon_s : float or None
        Constrain only epochs with t ≤ horizon_s, in s from the flight's start (None: every
        epoch of the maps).
    stride_s : float or None
        Constrain only epochs on the grid 0, stride_s, 2 stride_s, … in s (None or 0: every
        epoch).

    Raises
    ------
    InputError
        A horizon that is not > 0 or a negative stride.
    """

    kind = "requirement"

    def __init__(self, horizon_s: float | None = None, stride_s: float | None = None) -> None:
        if horizon_s is not None and not horizon_s > 0:
            raise InputError(f"{self.kind}: horizon_s must be > 0, got {horizon_s}")
        if stride_s is not None and not stride_s >= 0:
            raise InputError(f"{self.kind}: stride_s must be ≥ 0, got {stride_s}")
        self.horizon_s = horizon_s
        self.stride_s = stride_s

    # ---- epoch selection -------------------------------------------------------------
    def epochs(self, mapset: MapSet) -> np.ndarray:
        """Indices of the MapSet epochs this requirement constrains.

        Parameters
        ----------
        mapset : MapSet
            The stacked maps (E epochs; their times ``mapset.t`` in s).

        Returns
        -------
        ndarray of int, shape (K,)
            Indices into the E epochs within the horizon and on the stride grid.
        """
        return np.flatnonzero(select_epochs(mapset.t, self.horizon_s, self.stride_s))

    def rows(self, mapset: MapSet) -> Rows:  # pragma: no cover - abstract
        """The requirement's constraint rows on the MapSet's epochs.

        Parameters
        ----------
        mapset : MapSet
            The stacked maps of the flights (E epochs, m parameters).

        Returns
        -------
        Rows
            G_k (K, 2, m) dimensionless, scaled so that the requirement reads
            ||G_k κ|| ≤ 1.
        """
        raise NotImplementedError

    def _block(self, M: np.ndarray, scale: np.ndarray, tol: np.ndarray, idx: np.ndarray,
               label: str, unit: str) -> Rows:
        """Rows G = M D⁻¹ / tol for the physical map M (n, p, m), p ∈ {1, 2}."""
        G = np.divide(M, scale[None, None, :])
        np.divide(G, tol[:, None, None], out=G)
        linear = np.full(len(idx), M.shape[1] == 1)
        if M.shape[1] == 1:
            G = np.concatenate([G, np.zeros_like(G)], axis=1)
        return Rows(G, linear, idx.astype(np.int64), np.zeros(len(idx), np.int64),
                    tol.astype(float), [label], [unit], [self.kind])

def _at_epochs(values: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """``values[idx]`` along the epoch axis; ``values`` itself (no copy, read only) when
    ``idx`` is every epoch in order."""
    values = np.asarray(values)
    n = values.shape[0]
    if idx.shape[0] == n and (n == 0 or (idx[0] == 0 and idx[-1] == n - 1)):
        return values
    return values[idx]


def interpolate_tolerance(table: np.ndarray, t: np.ndarray | float) -> np.ndarray:
    """R(t) from a table, linear in between and constant beyond its ends (the one R(t)).

    Parameters
    ----------
    table : array_like, shape (n, 2)
        Rows (time_s, value), in any order (sorted by time here).
    t : float or array_like, shape (k,)
        Times (k,), in s.

    Returns
    -------
    ndarray, shape (k,) (the shape of ``t``)
        Tolerance values in the table's unit (e.g. metres).
    """
    tab = np.asarray(table, float)
    order = np.argsort(tab[:, 0], kind="stable")
    return np.interp(t, tab[order, 0], tab[order, 1])


def _tolerance_values(name: str, value: float | None, fn, t: np.ndarray) -> np.ndarray:
    if fn is None:
        if value is None:
            raise InputError(f"{name}: give a tolerance value or a radius_fn")
        vals = np.full(t.shape, float(value))
    elif callable(fn):
        vals = np.asarray(fn(t), float) * np.ones(t.shape)
    else:
        tab = np.asarray(fn, float)
        if tab.ndim != 2 or tab.shape[1] != 2 or len(tab) < 1:
            raise InputError(f"{name}: radius_fn table must be rows (time_s, value)")
        vals = interpolate_tolerance(tab, t)
    if not np.all(np.isfinite(vals)) or np.any(vals <= 0):
        bad = int(np.flatnonzero(~(np.isfinite(vals) & (vals > 0)))[0])
        raise InputError(f"{name}: tolerance must be finite and > 0 (got {vals[bad]} at "
                         f"t = {t[bad]:g} s)")
    return vals


class CircularTolerance(Requirement):
    """Circular horizontal position error ||δr(t_i)|| ≤ R (or R(t_i)), metres.

    Rows: G_i = N_i / ρ*_i, ρ*_i = R_i/R*.

    Parameters
    ----------
    radius_m : float, optional
        The constant radius R, in m (required unless ``radius_fn`` is given).
    horizon_s : float or None
        Constrain only epochs with t ≤ horizon_s, in s from the flight's start (None: every
        epoch of the maps).
    stride_s : float or None
        Constrain only epochs on the grid 0, stride_s, 2 stride_s, … in s (None or 0: every
        epoch).
    radius_fn : callable or array_like, shape (n, 2), optional
        A time-dependent tolerance instead of the constant: a function of the times
        (ndarray, s) returning the radius in m, or a table of rows (time_s, radius_m), linear
        in between and constant beyond its ends (:func:`interpolate_tolerance`).

    Raises
    ------
    InputError
        A tolerance that is not finite and > 0, or a bad horizon or stride.
    """

    kind = "circular"

    def __init__(self, radius_m: float | None = None, horizon_s: float | None = None,
                 stride_s: float | None = None, radius_fn: RadiusFn | np.ndarray | None = None
                 ) -> None:
        super().__init__(horizon_s, stride_s)
        if radius_m is not None and not (np.isfinite(radius_m) and radius_m > 0):
            raise InputError(f"circular tolerance: radius_m must be > 0, got {radius_m}")
        self.radius_m, self.radius_fn = radius_m, radius_fn

    def __repr__(self) -> str:
        return (f"CircularTolerance(radius_m={self.radius_m}, horizon_s={self.horizon_s}, "
                f"stride_s={self.stride_s})")

    def rows(self, mapset: MapSet) -> Rows:
        """Rows G_k = N_i / R(t_i) of ||Δr_i|| ≤ R(t_i) on the selected epochs.

        Parameters
        ----------
        mapset
            The stacked maps of the flights (E epochs, m parameters).

        Returns
        -------
        Rows
            One 2-row block per selected epoch, ``G`` (K, 2, m), tolerance in m.
        """
        idx = self.epochs(mapset)
        tol = _tolerance_values("circular tolerance", self.radius_m, self.radius_fn,
                                np.asarray(mapset.t, float)[idx])
        return self._block(_at_epochs(mapset.F, idx), mapset.model.scale, tol, idx,
                           "position circular", "m")

class SquareTolerance(Requirement):
    """|δr₁(t_i)| ≤ a and |δr₂(t_i)| ≤ a (model-frame axes), metres: two 1-row blocks.

    Parameters
    ----------
    halfwidth_m : float, optional
        The constant half-width a of the square, in m (required unless ``radius_fn``).
    horizon_s : float or None
        Constrain only epochs with t ≤ horizon_s, in s from the flight's start (None: every
        epoch of the maps).
    stride_s : float or None
        Constrain only epochs on the grid 0, stride_s, 2 stride_s, … in s (None or 0: every
        epoch).
    radius_fn : callable or array_like, shape (n, 2), optional
        A time-dependent tolerance instead of the constant: a function of the times
        (ndarray, s) returning the half-width in m, or a table of rows (time_s, value), linear
        in between and constant beyond its ends (:func:`interpolate_tolerance`).

    Raises
    ------
    InputError
        A tolerance that is not finite and > 0, or a bad horizon or stride.
    """

    kind = "square"

    def __init__(self, halfwidth_m: float | None = None, horizon_s: float | None = None,
                 stride_s: float | None = None, radius_fn: RadiusFn | np.ndarray | None = None
                 ) -> None:
        super().__init__(horizon_s, stride_s)
        if halfwidth_m is not None and not (np.isfinite(halfwidth_m) and halfwidth_m > 0):
            raise InputError(f"square tolerance: halfwidth_m must be > 0, got {halfwidth_m}")
        self.halfwidth_m, self.radius_fn = halfwidth_m, radius_fn

    def __repr__(self) -> str:
        return (f"SquareTolerance(halfwidth_m={self.halfwidth_m}, horizon_s={self.horizon_s}, "
                f"stride_s={self.stride_s})")

    def rows(self, mapset: MapSet) -> Rows:
        """Rows of |Δr₁|, |Δr₂| ≤ a(t_i): one row per axis, ``G_k = N_i[axis] / a(t_i)``.

        Parameters
        ----------
        mapset
            The stacked maps of the flights (E epochs, m parameters).

        Returns
        -------
        Rows
            Two 1-row blocks per selected epoch (``linear`` True), tolerance in m.
        """
        idx = self.epochs(mapset)
        tol = _tolerance_values("square tolerance", self.halfwidth_m, self.radius_fn,
                                np.asarray(mapset.t, float)[idx])
        F = _at_epochs(mapset.F, idx)
        a = self._block(F[:, :1], mapset.model.scale, tol, idx, "position axis 1", "m")
        b = self._block(F[:, 1:2], mapset.model.scale, tol, idx, "position axis 2", "m")
        return concat_rows([a, b])


class VelocityTolerance(Requirement):
    """Horizontal velocity error ||δV(t_i)|| ≤ radius_mps: G_i = V_i D⁻¹ / radius.

    Parameters
    ----------
    radius_mps : float, optional
        The constant radius, in m/s (required unless ``radius_fn`` is given).
    horizon_s : float or None
        Constrain only epochs with t ≤ horizon_s, in s from the flight's start (None: every
        epoch of the maps).
    stride_s : float or None
        Constrain only epochs on the grid 0, stride_s, 2 stride_s, … in s (None or 0: every
        epoch).
    radius_fn : callable or array_like, shape (n, 2), optional
        A time-dependent tolerance instead of the constant: a function of the times
        (ndarray, s) returning the radius in m/s, or a table of rows (time_s, value), linear
        in between and constant beyond its ends (:func:`interpolate_tolerance`).

    Raises
    ------
    InputError
        A tolerance that is not finite and > 0, or a bad horizon or stride.
    """

    kind = "velocity"

    def __init__(self, radius_mps: float | None = None, horizon_s: float | None = None,
                 stride_s: float | None = None, radius_fn: RadiusFn | np.ndarray | None = None
                 ) -> None:
        super().__init__(horizon_s, stride_s)
        if radius_mps is not None and not (np.isfinite(radius_mps) and radius_mps > 0):
            raise InputError(f"velocity tolerance: radius_mps must be > 0, got {radius_mps}")
        self.radius_mps, self.radius_fn = radius_mps, radius_fn

    def __repr__(self) -> str:
        return f"VelocityTolerance(radius_mps={self.radius_mps}, horizon_s={self.horizon_s})"

    def rows(self, mapset: MapSet) -> Rows:
        """Rows G_k = V_i D⁻¹ / V_max(t_i) of ||ΔV_i|| ≤ V_max(t_i).

        Parameters
        ----------
        mapset
            The stacked maps of the flights (E epochs, m parameters).

        Returns
        -------
        Rows
            One 2-row block per selected epoch, ``G`` (K, 2, m), tolerance in m/s.
        """
        idx = self.epochs(mapset)
        tol = _tolerance_values("velocity tolerance", self.radius_mps, self.radius_fn,
                                np.asarray(mapset.t, float)[idx])
        return self._block(_at_epochs(mapset.V, idx), mapset.model.scale, tol, idx,
                           "velocity circular", "m/s")


class AttitudeTolerance(Requirement):
    """Tilt ||(α₁, α₂)|| ≤ tilt_rad and/or azimuth |β₃| ≤ azimuth_rad: G_i = A_i D⁻¹ / tol.

    Parameters
    ----------
    tilt_rad : float, optional
        Limit of the tilt error ||(α₁, α₂)||, in rad.
    azimuth_rad : float, optional
        Limit of the azimuth error |β₃|, in rad.
    horizon_s : float or None
        Constrain only epochs with t ≤ horizon_s, in s from the flight's start (None: every
        epoch of the maps).
    stride_s : float or None
        Constrain only epochs on the grid 0, stride_s, 2 stride_s, … in s (None or 0: every
        epoch).

    Raises
    ------
    InputError
        Neither limit given, a limit that is not finite and > 0, or a bad horizon or stride.
    """

    kind = "attitude"

    def __init__(self, tilt_rad: float | None = None, azimuth_rad: float | None = None,
                 horizon_s: float | None = None, stride_s: float | None = None) -> None:
        super().__init__(horizon_s, stride_s)
        if tilt_rad is None and azimuth_rad is None:
            raise InputError("attitude tolerance: give tilt_rad and/or azimuth_rad")
        for nm, v in (("tilt_rad", tilt_rad), ("azimuth_rad", azimuth_rad)):
            if v is not None and not (np.isfinite(v) and v > 0):
                raise InputError(f"attitude tolerance: {nm} must be > 0, got {v}")
        self.tilt_rad, self.azimuth_rad = tilt_rad, azimuth_rad

    def __repr__(self) -> str:
        return f"AttitudeTolerance(tilt_rad={self.tilt_rad}, azimuth_rad={self.azimuth_rad})"

    def rows(self, mapset: MapSet) -> Rows:
        """Rows of the tilt ‖(α₁, α₂)‖ ≤ tilt (one 2-row block) and of the azimuth
        |β₃| ≤ azimuth limit on the selected epochs.

        Parameters
        ----------
        mapset
            The stacked maps of the flights (E epochs, m parameters).

        Returns
        -------
        Rows
            A 2-row tilt block and a 1-row azimuth block per selected epoch (each if
            its limit is set), tolerances in rad.
        """
        idx = self.epochs(mapset)
        A = _at_epochs(mapset.A, idx)
        parts = []
        if self.tilt_rad is not None:
            parts.append(self._block(A[:, :2], mapset.model.scale,
                                     np.full(len(idx), float(self.tilt_rad)), idx,
                                     "attitude tilt", "rad"))
        if self.azimuth_rad is not None:
            parts.append(self._block(A[:, 2:3], mapset.model.scale,
                                     np.full(len(idx), float(self.azimuth_rad)), idx,
                                     "attitude azimuth", "rad"))
        return concat_rows(parts)


def as_requirements(req: Reqs) -> list[Requirement]:
    """A requirement or a sequence of them → list (all must hold simultaneously).

    Parameters
    ----------
    req : Requirement or sequence of Requirement
        One requirement or a non-empty sequence of them.

    Returns
    -------
    list of Requirement
        The requirements, in order.

    Raises
    ------
    InputError
        Anything else (the message names the accepted types).
    """
    if isinstance(req, Requirement):
        return [req]
    if isinstance(req, Sequence) and req and all(isinstance(r, Requirement) for r in req):
        return list(req)
    raise InputError(f"expected a requirement (CircularTolerance, SquareTolerance, "
                     f"VelocityTolerance, AttitudeTolerance) or a list of them, got {req!r}")


def build_rows(mapset: MapSet, req: Reqs) -> Rows:
    """Concatenated normalised rows of one or several requirements on a MapSet.

    The rows of the last few (MapSet, requirements) pairs are kept (:data:`_ROWS_CACHE`):
    a solve asks for the rows of the same all-epoch set many times (worst case,
    certification, extreme points, their checks), each a full pass over the maps. The
    cached arrays are read-only; a pair is the same when it is the same MapSet object with
    the same arrays and requirements of the same type and attribute values.

    Parameters
    ----------
    mapset : MapSet
        The stacked maps of the flights (E epochs, m parameters).
    req : Requirement or sequence of Requirement
        The requirements (all must hold).

    Returns
    -------
    Rows
        The rows of every requirement in order, ``G`` (K, 2, m) dimensionless (read-only
        when cached).

    Raises
    ------
    InputError
        No epoch within the horizon and stride, or maps with NaN or inf values.
    """
    reqs = as_requirements(req)
    key = _rows_key(mapset, reqs)
    with _ROWS_LOCK:
        hit = _ROWS_CACHE.get(key) if key is not None else None
    if hit is not None and hit[0]() is mapset and all(
            w() is r for w, r in zip(hit[1], reqs, strict=True)):
        return hit[2]
    rows = concat_rows([r.rows(mapset) for r in reqs])
    if rows.K == 0:
        raise InputError("requirement: no epoch of the maps lies within the horizon/stride")
    if not np.all(np.isfinite(rows.G)):
        raise InputError("maps contain non-finite values (NaN/inf)")
    if key is not None:
        for arr in (rows.G, rows.linear, rows.epoch, rows.block, rows.tol):
            arr.flags.writeable = False
        with _ROWS_LOCK:                  # solvers may run in threads
            while len(_ROWS_CACHE) >= _ROWS_CACHE_SIZE:
                _ROWS_CACHE.pop(next(iter(_ROWS_CACHE)), None)
            _ROWS_CACHE[key] = (weakref.ref(mapset), [weakref.ref(r) for r in reqs], rows)
        weakref.finalize(mapset, _drop_rows, key)      # no rows outlive their maps
    return rows


#: (MapSet, requirements) key → (weak references to both, their Rows); oldest first.
_ROWS_CACHE: dict[tuple, tuple] = {}
_ROWS_CACHE_SIZE = 4
_ROWS_LOCK = threading.Lock()


def _drop_rows(key: tuple) -> None:
    with _ROWS_LOCK:
        _ROWS_CACHE.pop(key, None)


def _rows_key(mapset: MapSet, reqs: list[Requirement]) -> tuple | None:
    """Identity of a (MapSet, requirements) pair for :func:`build_rows` (None: not cached)."""
    def value(v: object) -> object:
        return ("array", id(v), v.shape) if isinstance(v, np.ndarray) else v

    try:
        key = (id(mapset), id(mapset.t), id(mapset.F), id(mapset.V), id(mapset.A),
               id(mapset.model), mapset.horizon_s, mapset.stride_s,
               tuple((type(r), id(r), tuple(sorted((k, value(v)) for k, v in vars(r).items())))
                     for r in reqs))
        hash(key)
    except TypeError:           # an unhashable attribute: build the rows every time
        return None
    return key


#: One requirement or several (their cones are intersected), as the solvers accept them.
Reqs = Requirement | Sequence[Requirement]

"""Guarantees at a confidence level with random sensor errors.

With the random part w_i of the position error (covariance P_i, :mod:`tolsynth.core.covariance`)
a position requirement holds at epoch i with probability ≥ p for every constant-error
combination z of the set when

    max_z ||F_i z|| + c_p √λ_max(P_i) ≤ R_i,        c_p = √(−2 ln(1 − p)),

since w = P^{1/2} u with u ~ N(0, I₂), ||w||² ≤ λ_max ||u||² and ||u||² is χ²₂
(P(||u|| ≤ c_p) = p), and ||F z + w|| ≤ ||F z|| + ||w||. So the ball, the box, the ellipsoid
and the worst case are solved as before against the reduced per-epoch radius
R_i − r_i, r_i = c_p √λ_max(P_i) (:class:`ConfidenceTolerance`).

Every kind of requirement is reduced the same way, with the covariance of its own output
(propagated by :func:`tolsynth.core.covariance.covariance_many` with the maps' output
transform): the 2-D ones — horizontal velocity ||ΔV|| (P_V, m²/s²) and tilt ||(α₁, α₂)||
(P_α, rad²) — by r_i = c_p √λ_max(P_i) as the position; the 1-D azimuth |β₃| (variance
σ²_β, rad²) exactly by r_i = Φ⁻¹((1 + p)/2) σ_β,i (P(|σ u| ≤ r) = p for u ~ N(0, 1); 2.58 σ
at p = 0.99 against c_p = 3.03). Each requirement then holds with probability ≥ p at each
epoch (not all of them jointly).

Conservatism: the triangle inequality is exact when F z is along the noise's worst
direction and the noise is concentrated there; ||w|| ≤ √λ_max ||u|| is exact for isotropic
P_i (λ₁ = λ₂) — for a flat P_i (λ₂ ≪ λ₁) the exact p-radius of w is smaller, down to the
1-D quantile Φ⁻¹((1 + p)/2) √λ₁ (2.58 against c_p = 3.03 √λ₁ at p = 0.99). The
probability is per epoch (not for the whole trajectory at once). A square tolerance
|Δr_a| ≤ R uses the same radius (|w_a| ≤ ||w||): valid, more conservative.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from statistics import NormalDist
from typing import TYPE_CHECKING

import numpy as np

from tolsynth.errors import InfeasibleError, InputError
from tolsynth.synth.reqanswers import DISPLAY, requirement_of_block
from tolsynth.synth.requirements import (
    AttitudeTolerance,
    CircularTolerance,
    Requirement,
    Rows,
    SquareTolerance,
    VelocityTolerance,
    as_requirements,
    build_rows,
)

if TYPE_CHECKING:
    from tolsynth.core.covariance import NoiseCovariance
    from tolsynth.core.maps import MapSet

#: The requirements a confidence level reduces (every kind of :mod:`tolsynth.synth.requirements`).
REDUCIBLE = (CircularTolerance, SquareTolerance, VelocityTolerance, AttitudeTolerance)

#: SI unit of the random part of each requirement kind.
SI_UNIT = {"position": "m", "velocity": "m/s", "tilt": "rad", "azimuth": "rad"}


def confidence_factor_1d(p: float) -> float:
    """Φ⁻¹((1 + p)/2): P(|u| ≤ it) = p for u ~ N(0, 1) (the 1-D azimuth's factor)."""
    return float(NormalDist().inv_cdf(0.5 * (1.0 + float(p))))


def kind_factor(kind: str, p: float) -> float:
    """The factor of σ (or √λ_max) of a requirement kind at confidence p: c_p =
    √(−2 ln(1 − p)) for the 2-D kinds (position, velocity, tilt), Φ⁻¹((1 + p)/2) for the
    azimuth."""
    from tolsynth.core.noise import confidence_factor

    return confidence_factor_1d(p) if kind == "azimuth" else confidence_factor(p)


class NoiseRadius:
    """r_i per trajectory and epoch of every requirement kind at confidence p.

    ``table`` {trajectory name: (t (n,) s, r (n,) m)} the position's c_p √λ_max(P_i);
    ``confidence`` p; ``factor`` c_p; ``kinds`` {kind: {trajectory name: (t, r)}} the other
    kinds' radii (``velocity`` [m/s], ``tilt`` [rad], ``azimuth`` [rad]; module docstring),
    ``factors`` {kind: its factor} (default :func:`kind_factor`).
    """

    def __init__(self, table: Mapping[str, tuple[np.ndarray, np.ndarray]], confidence: float,
                 factor: float,
                 kinds: Mapping[str, Mapping[str, tuple[np.ndarray, np.ndarray]]] | None = None,
                 factors: Mapping[str, float] | None = None) -> None:
        def arrays(tab: Mapping[str, tuple[np.ndarray, np.ndarray]]) -> dict:
            return {k: (np.asarray(t, float), np.asarray(r, float)) for k, (t, r) in
                    tab.items()}

        self.table = arrays(table)
        self.confidence, self.factor = float(confidence), float(factor)
        self.tables = {"position": self.table,
                       **{k: arrays(tab) for k, tab in (kinds or {}).items()}}
        self.factors = {k: (self.factor if k == "position" else
                            float((factors or {}).get(k, kind_factor(k, self.confidence))))
                        for k in self.tables}

    def at(self, mapset: MapSet, epochs: np.ndarray, kind: str = "position") -> np.ndarray:
        """r (len(epochs),) at MapSet epochs (same trajectory names and time grid) of one
        requirement kind, in its SI unit (:data:`SI_UNIT`)."""
        if kind not in self.tables:
            raise InputError(f"confidence: the random part of the {kind} error was not "
                             "propagated (no covariance of that output)")
        table = self.tables[kind]
        epochs = np.asarray(epochs, np.int64)
        out = np.empty(epochs.shape)
        traj = np.asarray(mapset.traj)[epochs]
        t = np.asarray(mapset.t, float)[epochs]
        for k in np.unique(traj):
            name = mapset.names[int(k)]
            if name not in table and "#" in name:
                # the nonlinear INS's flown points of a trajectory (tolsynth.synth.linearity
                # names them "<trajectory>#<point>"): the same flight, the same noise
                name = name.rsplit("#", 1)[0]
            if name not in table:
                raise InputError(f"confidence: no noise covariance for trajectory '{name}'")
            tt, rr = table[name]
            sel = traj == k
            idx, on_grid = grid_index(tt, t[sel])
            if not on_grid:
                raise InputError(f"confidence: epochs of '{name}' are not on the grid of its "
                                 "noise covariance")
            out[sel] = rr[idx]
        return out


def grid_index(grid: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, bool]:
    """Indices of the times ``t`` on a sorted time ``grid``, to 1 µs.

    Parameters
    ----------
    grid : ndarray, shape (g,)
        Sorted times [s].
    t : ndarray, shape (n,)
        Times to look up [s].

    Returns
    -------
    idx : ndarray, shape (n,)
        The nearest grid point at or after each t − 1 µs (clipped to the grid).
    on_grid : bool
        Whether every t is a grid point (within 1 µs).
    """
    idx = np.clip(np.searchsorted(grid, t - 1e-6), 0, len(grid) - 1)
    return idx, bool(np.all(np.abs(grid[idx] - t) <= 1e-6))


def noise_radius(covs: Sequence[NoiseCovariance], confidence: float,
                 q: np.ndarray | None = None) -> NoiseRadius:
    """The :class:`NoiseRadius` of covariance maps at confidence p: the position and every
    other output the maps hold (:attr:`NoiseCovariance.outputs`), r_i = factor ·
    √λ_max(P_i) (module docstring; ``q`` the variance weights, default the model's)."""
    fac = {k: kind_factor(k, confidence) for k in ("position", *(covs[0].outputs if covs
                                                                  else ()))}

    def table(kind: str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        return {c.trajectory: (c.t, fac[kind] * np.sqrt(np.maximum(c.lambda_max(q, kind),
                                                                   0.0))) for c in covs}

    return NoiseRadius(table("position"), confidence, fac["position"],
                       {k: table(k) for k in fac if k != "position"}, fac)


def row_radius(rows: Rows, mapset: MapSet, noise: NoiseRadius
               ) -> tuple[np.ndarray, np.ndarray]:
    """The random part r (K,) of every row of ``rows`` (its kind's radius at its epoch, SI
    unit of the row) and the rows' requirement keys (K,) (``position``, ``velocity``,
    ``tilt``, ``azimuth``)."""
    keys = np.array([requirement_of_block(lab) for lab in rows.labels], dtype=object)
    keys = keys[np.asarray(rows.block)] if rows.K else np.zeros(0, object)
    kinds = list(dict.fromkeys(keys.tolist()))
    if len(kinds) == 1:
        return noise.at(mapset, rows.epoch, kinds[0]), keys
    r = np.empty(rows.K)
    for kind in kinds:
        sel = keys == kind
        r[sel] = noise.at(mapset, np.asarray(rows.epoch)[sel], kind)
    return r, keys


def random_formula(kind: str, factor: float) -> str:
    """How the random part of a kind is written in messages: ``3.03·√λmax(P)`` (position),
    ``3.03·√λmax(P_velocity)``, ``3.03·√λmax(P_tilt)``, ``2.58·σ_azimuth``."""
    if kind == "position":
        return f"{factor:.3g}·√λmax(P)"
    if kind == "azimuth":
        return f"{factor:.3g}·σ_azimuth"
    return f"{factor:.3g}·√λmax(P_{kind})"


def exceeds_message(kind: str, confidence: float, factor: float, random: float,
                    tolerance: float, trajectory: str, time_s: float) -> str:
    """One line: the random part alone (SI, ``random``) reaches the tolerance of a kind,
    naming flight and time (display units: m, m/s, arcsec)."""
    unit, f = DISPLAY.get(kind, (SI_UNIT.get(kind, ""), 1.0))
    what = "the tolerance" if kind == "position" else f"the {kind} tolerance"
    lim = "R = " if kind == "position" else ""
    return (f"the random errors alone exceed {what} at confidence {confidence:g}: "
            f"{random_formula(kind, factor)} = {random * f:.4g} {unit} >= {lim}"
            f"{tolerance * f:.4g} {unit} on flight '{trajectory}' at t = {time_s:g} s")


class ConfidenceTolerance(Requirement):
    """A requirement (position circular or square, velocity, tilt and/or azimuth) at
    confidence p: its rows against the reduced tolerance R_i − r_i of each row's kind
    (module docstring). Refuses (one line, naming flight and time) when the noise alone
    reaches R somewhere."""

    kind = "confidence"

    def __init__(self, base: Requirement, noise: NoiseRadius) -> None:
        if not isinstance(base, REDUCIBLE):
            raise InputError(f"confidence: only position, velocity and attitude tolerances "
                             f"can be reduced by the noise, got {base!r}")
        super().__init__(base.horizon_s, base.stride_s)
        self.base, self.noise = base, noise

    def __repr__(self) -> str:
        return f"ConfidenceTolerance({self.base!r}, p={self.noise.confidence})"

    def rows(self, mapset: MapSet) -> Rows:
        """The base requirement's rows with the per-epoch tolerance reduced by the noise,
        R_i − r_i (r_i = c_p √λmax(P_i), or Φ⁻¹((1 + p)/2) σ_i for the azimuth)."""
        rows = self.base.rows(mapset)
        r, keys = row_radius(rows, mapset, self.noise)
        reduced = rows.tol - r
        bad = np.flatnonzero(reduced <= 0.0)
        if bad.size:
            k = int(bad[np.argmax(r[bad] - rows.tol[bad])])
            e = int(rows.epoch[k])
            kind = str(keys[k])
            raise InfeasibleError(exceeds_message(
                kind, self.noise.confidence, self.noise.factors[kind], float(r[k]),
                float(rows.tol[k]), mapset.names[int(mapset.traj[e])], float(mapset.t[e])))
        return reduced_rows(rows, r)


def reduced_rows(rows: Rows, r: np.ndarray) -> Rows:
    """``rows`` against the reduced tolerance R_i − r_i (``r`` (K,) per row, the SI unit of
    the row): G_k scaled by R_k / (R_k − r_k), so ||G_k z|| ≤ 1 ⇔ ||M_k z|| ≤ R_k − r_k
    (every R_k − r_k > 0: the caller checks)."""
    reduced = rows.tol - r
    return Rows(rows.G * (rows.tol / reduced)[:, None, None], rows.linear, rows.epoch,
                rows.block, reduced, rows.labels, rows.units, rows.kinds)


def with_confidence(reqs: Requirement | Sequence[Requirement], noise: NoiseRadius
                    ) -> list[Requirement]:
    """Every requirement of ``reqs`` (position, velocity, attitude) at the confidence of
    ``noise``; a kind whose random part ``noise`` lacks is refused (one line)."""
    out: list[Requirement] = []
    for r in as_requirements(reqs):
        if not isinstance(r, REDUCIBLE):
            raise InputError(f"confidence: {r!r} cannot be reduced by the random errors")
        for kind in _kinds_of(r):
            if kind not in noise.tables:
                raise InputError(f"confidence: the random part of the {kind} error was not "
                                 "propagated (covariance_many outputs=)")
        out.append(ConfidenceTolerance(r, noise))
    return out


def _kinds_of(req: Requirement) -> tuple[str, ...]:
    """The requirement keys of the rows of a requirement."""
    if isinstance(req, VelocityTolerance):
        return ("velocity",)
    if isinstance(req, AttitudeTolerance):
        return tuple(k for k, v in (("tilt", req.tilt_rad), ("azimuth", req.azimuth_rad))
                     if v is not None)
    return ("position",)


def requirement_kinds(reqs: Requirement | Sequence[Requirement]) -> tuple[str, ...]:
    """The requirement keys (``position``, ``velocity``, ``tilt``, ``azimuth``) of every
    requirement of ``reqs`` (a :class:`ConfidenceTolerance` by its base), each once."""
    return tuple(dict.fromkeys(k for r in base_requirements(reqs) for k in _kinds_of(r)))


def base_requirements(reqs: Requirement | Sequence[Requirement]) -> list[Requirement]:
    """The requirements of ``reqs`` against their own tolerance R (a
    :class:`ConfidenceTolerance` replaced by its base requirement)."""
    return [r.base if isinstance(r, ConfidenceTolerance) else r for r in as_requirements(reqs)]


def random_alone(mapset: MapSet, reqs: Requirement | Sequence[Requirement],
                 noise: NoiseRadius) -> dict:
    """Where the random part alone comes closest to (or beyond) the tolerance: max_i r_i / R_i
    over the epochs of ``mapset`` and the rows of every requirement kind.

    Returns
    -------
    dict
        At the kind with the largest ratio: ``exceeds`` (r_i ≥ R_i somewhere: no
        constant-error combination, not even z = 0, meets the tolerance at confidence p),
        ``kind``, ``unit`` (SI: m, m/s, rad), ``random`` r_i and ``tolerance`` R_i at the
        largest ratio, ``ratio`` r_i / R_i there, ``trajectory``, ``time_s``,
        ``confidence``, ``c_p`` (the kind's factor); ``random_m``, ``tolerance_m`` the same
        when the kind is the position; ``requirements`` {kind: the same keys for that kind}.
    """
    base = [r for r in base_requirements(reqs) if isinstance(r, REDUCIBLE)]
    if not base:
        raise InputError("confidence: no requirement to compare the random part with")
    rows = build_rows(mapset, base)
    r, keys = row_radius(rows, mapset, noise)
    q = r / rows.tol
    per: dict[str, dict] = {}
    for kind in dict.fromkeys(keys.tolist()):
        idx = np.flatnonzero(keys == kind)
        k = int(idx[int(np.argmax(q[idx]))])
        e = int(rows.epoch[k])
        entry = {"exceeds": bool(q[k] >= 1.0), "kind": kind, "unit": SI_UNIT.get(kind, ""),
                 "random": float(r[k]), "tolerance": float(rows.tol[k]), "ratio": float(q[k]),
                 "trajectory": mapset.names[int(mapset.traj[e])], "time_s": float(mapset.t[e]),
                 "confidence": noise.confidence, "c_p": noise.factors[kind]}
        if kind == "position":
            entry.update(random_m=entry["random"], tolerance_m=entry["tolerance"])
        per[kind] = entry
    top = max(per, key=lambda kind: per[kind]["ratio"])
    return {**per[top], "requirements": per}


def confidence_bound(mapset: MapSet, reqs: Sequence[Requirement], spec_kappa: np.ndarray,
                     noise: NoiseRadius | None = None) -> dict:
    """The worst case of a spec box at confidence p: max_i (max_{|κ|≤h} ||M_i z|| + r_i)
    per requirement kind (M_i the position, velocity or attitude map of the row).

    Computed on the rows of the base requirements (against R_i itself), so it also answers
    where the random part alone reaches R_i (a :class:`ConfidenceTolerance` refuses to
    build its rows there).

    Parameters
    ----------
    mapset : MapSet
        Every epoch to cover.
    reqs : sequence of Requirement
        From :func:`with_confidence` (or the base requirements with ``noise``).
    spec_kappa : ndarray, shape (m,)
        Half-widths of the spec box, κ-space.
    noise : NoiseRadius, optional
        The random part (default: that of the first ConfidenceTolerance of ``reqs``).

    Returns
    -------
    dict
        Of the position rows (of all rows without a position requirement): ``max_error_m``
        the largest bound [m] (circular error, or per-axis error for a square tolerance),
        ``noise_m`` r_i, ``constant_m`` the exact constant part, ``tolerance_m`` R_i and
        ``reduced_tolerance_m`` R_i − r_i at that epoch, ``trajectory``, ``time_s``. Of all
        rows: ``ratio_to_tolerance`` = max_i (constant + r_i) / R_i (the bound against the
        tolerance itself) and ``binding`` the same numbers at the row of that ratio;
        ``constant_ratio_max`` = max_i constant / (R_i − r_i) (the constant part against
        what the random part leaves; inf where r_i ≥ R_i); ``random_alone_exceeds``;
        ``drivers`` each parameter's share (SI unit of the row) of the constant part at
        the binding row; ``confidence``, ``c_p``. ``requirements`` {kind: the same numbers
        at the kind's largest ratio (``max_error``, ``constant``, ``noise``, ...), its
        ``largest_error``, ``unit`` (SI), ``random_alone_exceeds``, ``drivers``}.
    """
    from tolsynth.synth.reqanswers import drivers_at_row

    conf = [r for r in as_requirements(reqs) if isinstance(r, ConfidenceTolerance)]
    if noise is None and not conf:
        raise InputError("confidence bound: no requirement at a confidence level")
    noise = conf[0].noise if noise is None else noise
    rows = build_rows(mapset, [r for r in base_requirements(reqs) if isinstance(r, REDUCIBLE)])
    ratio, verts = rows.box_ratio(np.asarray(spec_kappa, float))
    R = np.asarray(rows.tol, float)
    const = ratio * R                             # exact max ||M_i z|| over the box
    r, keys = row_radius(rows, mapset, noise)
    bound = const + r
    reduced = R - r
    total = bound / R
    with np.errstate(divide="ignore", invalid="ignore"):
        const_ratio = np.where(reduced > 0, const / np.where(reduced > 0, reduced, 1.0),
                               np.inf)
    names = list(mapset.model.names)

    def at(k: int) -> dict:
        e = int(rows.epoch[k])
        return {"max_error_m": float(bound[k]), "noise_m": float(r[k]),
                "constant_m": float(const[k]), "tolerance_m": float(R[k]),
                "reduced_tolerance_m": float(reduced[k]),
                "ratio_to_tolerance": float(total[k]),
                "trajectory": mapset.names[int(mapset.traj[e])], "time_s": float(mapset.t[e])}

    per = {}
    for kind in dict.fromkeys(keys.tolist()):
        idx = np.flatnonzero(keys == kind)
        kb = int(idx[int(np.argmax(total[idx]))])
        per[kind] = {**_kind_entry(at(kb)), "largest_error": float(np.max(bound[idx])),
                     "unit": SI_UNIT.get(kind, ""),
                     "random_alone_exceeds": bool(np.any(reduced[idx] <= 0.0)),
                     "drivers": drivers_at_row(rows, kb, verts[kb], names, 1.0)}
    pos = np.flatnonzero(keys == "position")
    pos = pos if pos.size else np.arange(rows.K)
    k, b = int(pos[int(np.argmax(bound[pos]))]), int(np.argmax(total))
    return {**at(k), "ratio_to_tolerance": float(total[b]), "binding": at(b),
            "constant_ratio_max": float(np.max(const_ratio)),
            "random_alone_exceeds": bool(np.any(reduced <= 0.0)),
            "drivers": drivers_at_row(rows, b, verts[b], names, 1.0),
            "confidence": noise.confidence, "c_p": noise.factor, "requirements": per}


def _kind_entry(a: dict) -> dict:
    """The numbers of :func:`confidence_bound` at one row under the per-kind names."""
    return {"max_error": a["max_error_m"], "constant": a["constant_m"], "noise": a["noise_m"],
            "tolerance": a["tolerance_m"], "reduced_tolerance": a["reduced_tolerance_m"],
            "ratio_to_tolerance": a["ratio_to_tolerance"], "trajectory": a["trajectory"],
            "time_s": a["time_s"]}

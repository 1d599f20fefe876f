"""What to tighten: the smallest tightening of a spec sheet that meets the requirement, and
which parameters drive the worst case (in metres).

:func:`tighten` is the largest weighted log-volume box inside the guaranteed set Z with
every half-width at or below its spec value — :func:`tolsynth.synth.solve.box` with
``objective='logvolume'``, caps = spec and fixed = spec for the ``keep`` parameters (and for
parameters whose spec is 0). Because Σ w_j log h_j = Σ w_j log(h_j / s_j) + const, it is the
box that gives up the least (weighted) log-volume relative to the spec s; a spec that meets
the requirement comes back unchanged (every factor 1). The factor of parameter j is
s_j / h_j ≥ 1: "tighten nu0_3 by 5.7×".

:func:`drivers` ranks the parameters by their share in the worst error of the spec, in
metres: at the spec's worst epoch the error of the worst vertex z* is Σ_j F_i,:j z*_j; its
component along the error direction splits ||F_i z*|| into per-parameter shares (they sum to
the worst error). ``alone_max_m`` is the largest error the parameter causes alone at its spec
value, max_i ||F_i e_j|| s_j.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from tolsynth.errors import InfeasibleError, InputError
from tolsynth.synth.results import BoxResult, WorstCaseResult, _f

if TYPE_CHECKING:
    from tolsynth.core.maps import MapSet
    from tolsynth.synth.requirements import Reqs

__all__ = ["TightenResult", "tighten", "drivers"]

#: A factor s_j / h_j within this of 1 means "no tightening needed" for parameter j
#: (the box solver's relative accuracy, GENERATION_TOL scale).
UNCHANGED_TOL = 1e-4
#: A required half-width within this (relative) of its spec value is snapped to the spec
#: if the exact check still passes (:func:`_snap_to_spec`).
SNAP_TOL = 1e-6


@dataclass(eq=False, repr=False)
class TightenResult(BoxResult):
    """The smallest tightening of a spec: a :class:`BoxResult` (``halfwidth_kappa`` = the
    required half-widths h ≤ spec, certified like any box) with the spec ``spec_kappa``
    (κ, (m,)) and the ``keep`` parameters held at their spec value.

    ``factor`` (m,) = spec / required (1 where nothing is tightened or the spec is 0).

    Attributes
    ----------
    halfwidth_kappa, upper_kappa, objective, objective_value, objective_upper
        As :class:`BoxResult` (``halfwidth_kappa`` (m,): the required half-widths, κ).
    uniform_closed_form, scale_t, certificate, binding, worst_trajectory, worst_time_s
        As :class:`BoxResult`.
    mapset, requirement, options
        As :class:`BoxResult`.
    spec_kappa : ndarray, shape (m,)
        The spec's half-widths in κ.
    keep : tuple of str
        The parameters held at their spec value.
    """

    spec_kappa: np.ndarray = field(default_factory=lambda: np.zeros(0))
    keep: tuple[str, ...] = ()

    @property
    def factor(self) -> np.ndarray:
        """Tightening factor per parameter (m,): spec / required (1 where the spec is 0 or kept)."""
        h, s = np.asarray(self.halfwidth_kappa, float), np.asarray(self.spec_kappa, float)
        with np.errstate(divide="ignore", invalid="ignore"):
            f = np.where(s > 0, s / np.where(h > 0, h, np.nan), 1.0)
        return np.where(np.isfinite(f), f, np.inf)

    def __repr__(self) -> str:
        from tolsynth.synth.results import _short_repr, _values_text, _where

        fac = self.factor
        names = self.mapset.model.names if self.mapset is not None else ()
        worst = sorted(((f, n) for n, f in zip(names, fac, strict=True)
                        if f > 1 + UNCHANGED_TOL), reverse=True)
        where = _where(self.worst_trajectory, self.worst_time_s)
        return _short_repr("TightenResult", [
            f"guaranteed={self.guaranteed}", f"max_factor={fac.max():.4g}" if fac.size else "",
            f"{len(worst)} parameters tightened"
            + (": " + ", ".join(f"{n} ×{f:.3g}" for f, n in worst[:4])
               + (", …" if len(worst) > 4 else "") if worst else "")],
            [f"binds at {where}" if where else "",
             _values_text(self, self.halfwidth_kappa, "required half-widths")])

    def summary(self) -> dict:
        """The summary.json ``tighten`` entry (required_si, factor, binding flight and time).

        Returns
        -------
        dict
            JSON-able, as in ``tolsynth/schema/summary.schema.json``.
        """
        model = self.mapset.model
        base = super().summary()
        fac = self.factor
        tightened = [n for n, f in zip(model.names, fac, strict=True) if f > 1 + UNCHANGED_TOL]
        base.update({
            "required_si": dict(base["halfwidth_si"]),
            "spec_si": self._named(self._si(self.spec_kappa)),
            "factor": self._named(fac),
            "max_factor": _f(fac.max()),
            "tightened": tightened,
            "keep": list(self.keep),
            "spec_meets_tolerance": not tightened,
            "trajectory": self.worst_trajectory, "time_s": _f(self.worst_time_s)})
        return base


def _spec_si(mapset: MapSet, spec: Any) -> np.ndarray:
    model = mapset.model
    if isinstance(spec, dict):
        miss = [n for n in model.names if n not in spec]
        if miss:
            raise InputError(f"tighten: the spec must give every parameter; missing "
                             f"{', '.join(miss[:4])}")
        arr = np.array([float(spec[n]) for n in model.names])
    else:
        arr = np.asarray(spec, float)
    if arr.shape != (model.m,) or not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise InputError(f"tighten: the spec must be {model.m} finite SI values ≥ 0")
    return arr


def tighten(mapset: MapSet, req: Reqs, spec: dict[str, float] | np.ndarray, *,
            keep: tuple[str, ...] | list[str] = (), weights: dict[str, float] | None = None,
            groups: list | None = None, **box_options: Any) -> TightenResult:
    """The smallest tightening of ``spec`` that meets the requirement (exact, certified).

    Parameters
    ----------
    mapset : MapSet
        Maps of E epochs, m parameters.
    req : Requirement or sequence of Requirement
        The tolerances.
    spec : dict {parameter: SI} or array_like, shape (m,)
        The spec sheet s (half-widths, SI), every parameter.
    keep : sequence of str
        Parameters or groups held at their spec value (fixed, not tightened).
    weights : dict {parameter or group: w}, optional
        Log-volume weights (default 1 for every parameter; a larger w_j tightens j less).
    groups : list, optional
        Tied half-widths, as in :func:`tolsynth.synth.solve.box`.
    **box_options
        Passed to :func:`tolsynth.synth.solve.box` (``tol``, ``max_rounds``, …).

    Returns
    -------
    TightenResult
        ``halfwidth_kappa`` = the required h ≤ s (κ); ``factor`` = s / h; the certificate
        of the box (``guaranteed`` after the exact check of every epoch covered).

    Raises
    ------
    InfeasibleError
        The kept parameters alone already violate the tolerance.
    """
    from tolsynth.synth import solve

    model = mapset.model
    s = _spec_si(mapset, spec)
    kept: set[int] = set()
    for k in keep:
        kept.update(model.group_members(k))
    kept.update(int(j) for j in np.flatnonzero(s == 0))
    fixed = {model.names[j]: float(s[j]) for j in sorted(kept)}
    caps = {n: float(v) for j, (n, v) in enumerate(zip(model.names, s, strict=True))
            if j not in kept}
    if not caps:
        raise InputError("tighten: every parameter is kept or zero: nothing to tighten")
    w = np.ones(model.m)
    for key, val in (weights or {}).items():
        w[model.group_members(key)] = float(val)
    try:
        box = solve.box(mapset, req, "logvolume", caps=caps, fixed=fixed or None, weights=w,
                        groups=groups, **box_options)
    except InfeasibleError as exc:
        raise InfeasibleError("tighten: the kept parameters (and those with spec 0) alone "
                              f"already violate the tolerance — {exc}") from None
    base = {f.name: getattr(box, f.name) for f in fields(BoxResult)}
    base.update(_snap_to_spec(mapset, req, box, s * model.scale))
    base["objective"] = "tighten"
    base["options"] = {**box.options, "tighten": {"spec": s.tolist(), "keep": list(keep),
                                                  "weights": dict(weights or {}),
                                                  "groups": groups, **box_options}}
    return TightenResult(**base, spec_kappa=s * model.scale,
                         keep=tuple(model.names[j] for j in sorted(kept)))


def _snap_to_spec(mapset: MapSet, req: Reqs, box: BoxResult, spec_kappa: np.ndarray) -> dict:
    """Half-widths at their cap (the spec) to the solver's accuracy are the spec itself
    when the exact check still passes with them (the solver's feasible point lies a few
    1e-10 inside the caps): returns the updated fields of the box (``halfwidth_kappa``,
    ``worst_trajectory``, ``worst_time_s``; the certificate's ``max_violation`` and
    ``guaranteed`` are set from the exact check of the snapped box), or {} if not better."""
    from tolsynth.synth import checks
    from tolsynth.synth.requirements import build_rows

    h = np.asarray(box.halfwidth_kappa, float)
    near = (spec_kappa > 0) & (np.abs(h / np.where(spec_kappa > 0, spec_kappa, 1.0) - 1.0)
                               <= SNAP_TOL)
    if not near.any() or np.array_equal(h[near], spec_kappa[near]):
        return {}
    snapped = np.where(near, spec_kappa, h)
    rows = build_rows(mapset, req)
    ratio, _ = rows.box_ratio(snapped)
    viol = float(ratio.max() - 1.0)
    if not checks.is_guaranteed(viol):
        return {}
    k = int(np.argmax(ratio))
    e = int(rows.epoch[k])
    cert = box.certificate
    cert.max_violation = viol
    cert.guaranteed = bool(cert.guaranteed and checks.is_guaranteed(viol))
    return {"halfwidth_kappa": snapped, "certificate": cert,
            "worst_trajectory": str(mapset.names[int(mapset.traj[e])]),
            "worst_time_s": float(mapset.t[e])}


def drivers(mapset: MapSet, req: Reqs, spec: dict[str, float] | np.ndarray,
            worst: WorstCaseResult | None = None) -> pd.DataFrame:
    """Which parameters drive the worst position error of a spec, in metres (sensitivity
    ranking), at the epoch where the position requirement binds.

    Parameters
    ----------
    mapset, req
        The maps (every epoch that counts) and the tolerances.
    spec : dict {parameter: SI} or array_like, shape (m,)
        The spec box (half-widths, SI).
    worst : WorstCaseResult, optional
        The spec's worst case on ``mapset`` (computed when not given).

    Returns
    -------
    DataFrame
        One row per parameter, largest share first: ``rank``, ``parameter``, ``group``,
        ``contribution_m`` (signed share [m] in the worst error along its direction at the
        worst epoch; the column sums to that error), ``share_percent``, ``alone_max_m``
        (max_i ||F_i e_j|| s_j [m]), ``svd_score`` (:func:`tolsynth.synth.solve.ranking`),
        ``trajectory`` and ``time_s`` of the worst epoch.
    """
    from tolsynth.synth import solve
    from tolsynth.synth.requirements import as_requirements

    model = mapset.model
    s = _spec_si(mapset, spec)
    if worst is None or not str(worst.block).startswith("position"):
        # the position maps F: the worst case of the position requirement (another
        # requirement, e.g. velocity, may bind; its drivers are in its own unit in
        # worst_case.requirements)
        pos = [r for r in as_requirements(req) if r.kind in ("circular", "square",
                                                              "confidence")]
        worst = solve.worst_case(mapset, pos or req, s)
    F = np.asarray(mapset.F)                                    # (E, 2, m) m per SI
    z = np.asarray(worst.combination_si, float)
    cols = F[int(worst.epoch)] * z[None, :]                      # (2, m)
    e = cols.sum(axis=1)
    nrm = float(np.linalg.norm(e))
    contrib = cols.T @ (e / nrm) if nrm > 0 else np.zeros(model.m)
    alone = np.linalg.norm(F, axis=1).max(axis=0) * s
    svd = solve.ranking(mapset, req).set_index("parameter")["svd_score"]
    df = pd.DataFrame({"parameter": list(model.names),
                       "group": [p.group for p in model.params],
                       "contribution_m": contrib,
                       "share_percent": 100.0 * contrib / nrm if nrm > 0 else 0.0 * contrib,
                       "alone_max_m": alone,
                       "svd_score": [float(svd[n]) for n in model.names],
                       "trajectory": worst.trajectory, "time_s": float(worst.time_s)})
    df = df.sort_values("contribution_m", ascending=False, kind="stable").reset_index(drop=True)
    df.insert(0, "rank", np.arange(1, len(df) + 1))
    return df

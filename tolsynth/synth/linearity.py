"""Validity of the linearisation: every result's extreme points flown through the nonlinear INS.

The solvers are exact for the *linear* maps; a guarantee also needs the linear maps to
describe the real (nonlinear) INS at the points that decide the result. For each result
the extreme points are

* ball — the tangent point ±r v₁ (its trajectory);
* box — the binding vertex ± (the box's worst vertex at its worst epoch, exact zonotope);
* ellipsoid — both ends of every semi-axis, each on the trajectory where it comes closest
  to the tolerance;
* worst case — the maximising combination ± of the spec.

They are flown in one batch per trajectory through :func:`tolsynth.sim.ins.fly` (with the
problem's alignment; the error-free run of the same batch is subtracted) and the INS
errors (position, velocity, attitude) are measured against the same requirements as the
linear maps, at every epoch up to the horizon (:func:`nonlinear_ratios`). A result stays
*guaranteed* only if

1. its extreme points lie inside the linear model's validity limits
   (:meth:`tolsynth.core.errormodel.ErrorModel.validity_caps`; the solvers keep boxes and
   ellipsoids inside them, so this binds only for a given spec), and
2. at every extreme point the INS's max error/tolerance ≤ 1 + :data:`LINEARISATION_TOLERANCE`
   — the linear model's measured accuracy: amplitude ratios against the INS within
   [0.99, 1.01] in every direction carrying ≥ 0.1 % of the strongest response (1-s flights;
   tests/test_ins.py, benchmarks/map_directions.py).

Otherwise the certificate says ``nonlinear_check = 'failed'`` (or ``within_validity =
False``) and the result is reported as not guaranteed — never a guarantee the INS
contradicts.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from tolsynth.core.errormodel import ErrorModel
from tolsynth.core.maps import Maps, MapSet
from tolsynth.core.trajectory import Trajectory
from tolsynth.synth.requirements import Reqs, build_rows

#: Relative accuracy of the linear maps against the nonlinear INS (see module docstring).
LINEARISATION_TOLERANCE = 0.01

#: What ``nonlinear_check`` means: the linear model's prediction at the result's extreme
#: points was (or was not) confirmed by flying them through the nonlinear INS. It says
#: nothing about whether a spec meets the tolerance.
NONLINEAR_LABEL = "linear prediction confirmed by the nonlinear INS"
#: The same when the nonlinear INS departs from the linear prediction (console).
NONLINEAR_FAILED_LABEL = "linear prediction NOT confirmed by the nonlinear INS"


def nonlinear_text(check: object) -> str:
    """A certificate's ``nonlinear_check`` in words (for tables a person reads).

    Parameters
    ----------
    check : str or None
        ``'passed'``, ``'failed'``, ``'not run'`` or None.

    Returns
    -------
    str
        ``passed`` → "yes (linear prediction confirmed by the nonlinear INS)", ``failed`` →
        "NO: …", None → "—", other values as they are.
    """
    if check == "passed":
        return f"yes ({NONLINEAR_LABEL})"
    if check == "failed":
        return "NO: the nonlinear INS departs from the linear prediction"
    return "—" if check is None else str(check)


@dataclass
class ExtremePoint:
    """A point (κ, dimensionless) that decides a result, and the trajectory it binds on."""

    label: str
    trajectory: int
    kappa: np.ndarray


def _ratio_by_traj(mapset: MapSet, rows: Any, kappa: np.ndarray) -> np.ndarray:
    """max over each trajectory's rows of ||G_k κ|| (n_traj,)."""
    r = rows.point_ratio(kappa)
    out = np.zeros(len(mapset.names))
    np.maximum.at(out, np.asarray(mapset.traj)[rows.epoch], r)
    return out


def extreme_points(result: Any, mapset: MapSet, req: Reqs) -> list[ExtremePoint]:
    """The extreme points of a ball, box, ellipsoid or worst-case result (module docstring),
    located on ``mapset`` (every epoch) under ``req``."""
    names = list(mapset.names)
    kind = getattr(result, "kind", "")
    pts: list[tuple[str, np.ndarray]] = []
    rows = build_rows(mapset, req)
    if kind == "ball":
        pts = [("tangent point", result.tangent_kappa)]
    elif kind == "worst_case":
        pts = [("worst combination", result.combination_kappa)]
    elif kind == "box":
        pts = [("binding vertex", rows.box_argmax(result.halfwidth_kappa)[2])]
    elif kind == "ellipsoid":
        for j, (a, u) in enumerate(zip(result.semi_axes, result.axes.T, strict=True)):
            pts.append((f"semi-axis {j + 1}", a * u))
    out = []
    for label, kap in pts:
        kap = np.asarray(kap, float)
        for sign, tag in ((1.0, "+"), (-1.0, "−")):
            if kind in ("ball", "worst_case"):
                k = names.index(result.trajectory) if result.trajectory in names else 0
            else:
                k = int(np.argmax(_ratio_by_traj(mapset, rows, sign * kap)))
            out.append(ExtremePoint(f"{label} {tag}", k, sign * kap))
    return out


def nonlinear_ratios(traj: Trajectory, model: ErrorModel, kappas: np.ndarray, req: Reqs,
                     alignment: str, horizon_s: float | None) -> dict[str, np.ndarray]:
    """Fly κ (P, m) on one trajectory; per point the INS's and the linear maps' max
    error/tolerance over every epoch ≤ horizon, and the INS's max circular error [m].

    The INS errors (computed − true minus the error-free run of the same batch) are put
    into :class:`~tolsynth.core.maps.Maps` of a one-parameter model so that the requirements
    measure them exactly as they measure the linear maps.
    """
    from tolsynth.sim import ins

    cut = traj.until(horizon_s) if horizon_s is not None else traj
    kappas = np.atleast_2d(np.asarray(kappas, float))
    z = kappas / model.scale
    res = ins.fly(cut, model, np.vstack([z, np.zeros(model.m)]), alignment=alignment)
    return _flown_ratios(res, cut, req, horizon_s)


def _flown_ratios(res: Any, cut: Trajectory, req: Reqs, horizon_s: float | None
                  ) -> dict[str, np.ndarray]:
    """:func:`nonlinear_ratios` of a flown batch ``res`` (:class:`tolsynth.sim.ins.
    FlightResult` of P points and the error-free run last) on the trajectory ``cut``."""
    errs = np.concatenate([res.pos_err, res.vel_err, res.att_err], axis=-1)   # (P+1, n, 7)
    errs = errs[:-1] - errs[-1:]
    unit = ErrorModel(["Gamma_11"])              # dimensionless scale 1: F = the error itself
    flown = [Maps(res.time, e[:, :, None], unit, f"{cut.name}#{p}") for p, e in enumerate(errs)]
    ms = MapSet.stack(flown, horizon_s)
    rows = build_rows(ms, req)
    r = rows.point_ratio(np.ones(1))
    ins_ratio = np.zeros(len(flown))
    np.maximum.at(ins_ratio, np.asarray(ms.traj)[rows.epoch], r)
    curves = np.linalg.norm(errs[:, :, 0:2], axis=-1)                    # (P, n)
    return {"ins_ratio": ins_ratio, "ins_max_error_m": curves.max(axis=1),
            "circular_error_m": curves,
            "zero_run_max_m": float(np.max(np.asarray(res.circular_error)[-1]))}


def fly_points(points: list[ExtremePoint], trajs: list[Trajectory], model: ErrorModel,
               req: Reqs, alignment: str, horizon_s: float | None
               ) -> tuple[np.ndarray, np.ndarray]:
    """INS max error/tolerance and max circular error [m] (each (P,)) of the points, flown
    in one batch per trajectory (points of several results may be mixed)."""
    ins_ratio, ins_err, _, _ = fly_points_curves(points, trajs, model, req, alignment,
                                                 horizon_s)
    return ins_ratio, ins_err


def fly_points_curves(points: list[ExtremePoint], trajs: list[Trajectory], model: ErrorModel,
                      req: Reqs, alignment: str, horizon_s: float | None
                      ) -> tuple[np.ndarray, np.ndarray, list[np.ndarray], list[float]]:
    """:func:`fly_points` and, per point, the INS circular error caused by it at every
    epoch ≤ horizon, ||δr(κ) − δr(0)|| [m] (n_k,), and the max circular error of the
    error-free run of its batch [m] (the INS's own drift) — what the pipeline's error-vs-time
    curves of the worst combinations need, so they are not flown a second time."""
    by_traj: dict[int, list[int]] = {}
    for i, p in enumerate(points):
        by_traj.setdefault(p.trajectory, []).append(i)
    ins_ratio = np.full(len(points), np.nan)
    ins_err = np.full(len(points), np.nan)
    curves: list[np.ndarray] = [np.zeros(0)] * len(points)
    drift = [float("nan")] * len(points)
    # every trajectory's batch (its points and the error-free run) in one INS epoch loop
    # (:func:`tolsynth.sim.ins.fly_many`: each result equals its own flight exactly)
    from tolsynth.sim import ins

    keys = list(by_traj)
    cuts = [trajs[k].until(horizon_s) if horizon_s is not None else trajs[k] for k in keys]
    zs = [np.vstack([np.stack([points[i].kappa for i in by_traj[k]]) / model.scale,
                     np.zeros(model.m)]) for k in keys]
    flown = ins.fly_many(cuts, model, zs, alignment=alignment) if keys else []
    for k, cut, res in zip(keys, cuts, flown, strict=True):
        idx = by_traj[k]
        out = _flown_ratios(res, cut, req, horizon_s)
        ins_ratio[idx], ins_err[idx] = out["ins_ratio"], out["ins_max_error_m"]
        for j, i in enumerate(idx):
            curves[i], drift[i] = out["circular_error_m"][j], out["zero_run_max_m"]
    return ins_ratio, ins_err, curves, drift


def check(result: Any, points: list[ExtremePoint], trajs: list[Trajectory], mapset: MapSet,
          req: Reqs, alignment: str, horizon_s: float | None, fly: bool = True,
          flown: tuple[np.ndarray, np.ndarray] | None = None) -> dict:
    """Fly the extreme points (when ``fly``; ``flown`` = the result of :func:`fly_points`
    for these points if they were flown already), record the verdict in
    ``result.certificate`` (``within_validity``, ``nonlinear_check``,
    ``nonlinear_ratio_max``, ``linearisation_tolerance``; ``guaranteed`` only if both pass)
    and return the table of points for summary.json ``verify``."""
    model = mapset.model
    caps = model.validity_caps() * model.scale
    rows = build_rows(mapset, req)
    table: list[dict] = []
    # a box's extent is its half-widths (its binding vertex is one corner); otherwise the points
    extent = ([result.halfwidth_kappa] if getattr(result, "kind", "") == "box"
              else [p.kappa for p in points])
    inside = all(bool(np.all(np.abs(k) <= caps * (1 + 1e-9))) for k in extent)
    ins_ratio = np.full(len(points), np.nan)
    ins_err = np.full(len(points), np.nan)
    if fly:
        ins_ratio, ins_err = (flown if flown is not None else
                              fly_points(points, trajs, model, req, alignment, horizon_s))
    for i, p in enumerate(points):
        lin = _ratio_by_traj(mapset, rows, p.kappa)[p.trajectory]
        table.append({"point": p.label, "trajectory": mapset.names[p.trajectory],
                      "linear_ratio_max": float(lin),
                      "ins_ratio_max": None if np.isnan(ins_ratio[i]) else float(ins_ratio[i]),
                      "ins_max_error_m": None if np.isnan(ins_err[i]) else float(ins_err[i]),
                      "combination_si": dict(zip(model.names, (p.kappa / model.scale).tolist(),
                                                 strict=True))})
    cert = result.certificate
    cert.within_validity = inside
    cert.linearisation_tolerance = LINEARISATION_TOLERANCE
    if fly and points:
        worst = float(np.nanmax(ins_ratio))
        cert.nonlinear_ratio_max = worst
        # a point the linear model puts inside the tolerance must stay inside for the INS
        lin_max = max(t["linear_ratio_max"] for t in table)
        limit = max(1.0, lin_max) if getattr(result, "kind", "") == "worst_case" else 1.0
        cert.nonlinear_check = ("passed" if worst <= limit * (1 + LINEARISATION_TOLERANCE)
                                else "failed")
    else:
        cert.nonlinear_check = "not run"
    if not inside or cert.nonlinear_check == "failed":
        cert.guaranteed = False
    return {"points": table, "within_validity": inside,
            "nonlinear_check": cert.nonlinear_check,
            "nonlinear_ratio_max": cert.nonlinear_ratio_max,
            "linearisation_tolerance": LINEARISATION_TOLERANCE}

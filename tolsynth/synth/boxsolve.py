"""The largest axis-aligned box |κ_j| ≤ h_j inside the guaranteed set (exact).

Box objectives are classes registered in :mod:`tolsynth.synth.objectives`; the uniform box
has a closed form, the others are solved by constraint generation
(:func:`tolsynth.synth.generation.generate`), scaled down to be exactly feasible and
certified by :mod:`tolsynth.synth.checks`. A result solved on a stride grid is extended to
every epoch by :func:`tolsynth.synth.certify.certify`.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import TYPE_CHECKING

import cvxpy as cp
import numpy as np
import pandas as pd

from tolsynth.errors import InfeasibleError, InputError
from tolsynth.synth import checks
from tolsynth.synth.generation import (
    GENERATION_TOL,
    Generation,
    SolveInfo,
    _coverage,
    _Cuts,
    _pick,
    _row_patterns,
    _where,
    generate,
    solve_clarabel,
)
from tolsynth.synth.kappaspec import Spec, _kappa_vector, _si_map
from tolsynth.synth.objectives import BoxObjective, BoxSetup, BoxVariables, get_objective
from tolsynth.synth.requirements import Rows, build_rows
from tolsynth.synth.requirements import column_limits as _column_limits
from tolsynth.synth.results import BoxResult, Certificate

if TYPE_CHECKING:
    from tolsynth.core.maps import MapSet
    from tolsynth.synth.requirements import Reqs


def _refuse_if_violated(rows: Rows, mapset: MapSet, h: np.ndarray, what: str, tol: float
                        ) -> None:
    """InfeasibleError if the box |κ| ≤ h (m,) already exceeds the tolerance somewhere."""
    ratio, _ = rows.box_ratio(h)
    if ratio.max() > 1.0 + tol:
        k = int(np.argmax(ratio))
        traj, tsec, _ = _where(rows, mapset, k)
        raise InfeasibleError(f"box: {what} already violate the tolerance ({ratio[k]:.4g} × "
                              f"tolerance on '{traj}' at t = {tsec:g} s)")


def _tied_members(model, free: np.ndarray, groups) -> list[list[int]]:
    """Variables of the box: index lists of tied groups (one SI half-width each), then one
    singleton per remaining free parameter."""
    taken = np.zeros(model.m, bool)
    members: list[list[int]] = []
    for g in groups or []:
        names = [g] if isinstance(g, str) else list(g)
        idx = sorted({i for nm in names for i in model.group_members(nm)})
        idx = [i for i in idx if free[i]]
        if taken[idx].any():
            raise InputError(f"box groups: parameter listed in two tied groups ({names})")
        if len(idx) > 1 and len({model.params[i].dimension for i in idx}) > 1:
            raise InputError(f"box groups: tied group {names} mixes physical dimensions")
        if idx:
            taken[idx] = True
            members.append(idx)
    members += [[i] for i in range(model.m) if free[i] and not taken[i]]
    return members


def _caps(mapset: MapSet, caps, t_cube: float, default_caps: bool,
          default_cap_factor: float | None, validity_caps: bool
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(caps (m,) κ in force, the user's/default caps alone, the validity caps) of a box."""
    model = mapset.model
    cap = np.full(model.m, np.inf)
    if default_caps and default_cap_factor is not None and np.isfinite(t_cube):
        cap[:] = default_cap_factor * t_cube
    for i, v in _si_map(mapset, caps, "box caps").items():
        cap[i] = v * model.scale[i]
    valid = model.validity_caps() * model.scale if validity_caps else np.full(model.m, np.inf)
    return np.minimum(cap, valid), cap, valid


def _refuse_floor_above_cap(model, floor, cap, user_cap, valid, caps) -> None:
    if not np.any(floor > cap):
        return
    i = int(np.argmax(floor > cap))
    why = ("the linear model's validity limit" if valid[i] < user_cap[i] else
           "default cap = factor × uniform cube" if caps is None or
           model.names[i] not in caps else "")
    D = model.scale
    raise InfeasibleError(f"box: floor of '{model.names[i]}' ({floor[i] / D[i]:.4g} SI) "
                          f"exceeds its cap ({cap[i] / D[i]:.4g} SI"
                          + (f"; {why}" if why else "") + ")")


def _box_setup(rows: Rows, mapset: MapSet, objective: BoxObjective, opts: dict,
               tol: float) -> BoxSetup:
    """Validate the box options (SI) and turn them into κ-space limits (:class:`BoxSetup`)."""
    model = mapset.model
    fixed = _si_map(mapset, opts["fixed"], "box fixed")
    h0 = np.array([fixed.get(i, 0.0) * model.scale[i] for i in range(model.m)])
    free = np.array([i not in fixed for i in range(model.m)])
    if not free.any():
        raise InputError("box: every parameter is fixed, nothing to optimise")
    if fixed:
        _refuse_if_violated(rows, mapset, h0, "the fixed values alone", tol)
    members = _tied_members(model, free, opts["groups"])
    shape = np.ones(model.m)
    if opts["shape"] is not None:
        shape = _kappa_vector(mapset, opts["shape"], "box shape")
        if not np.any(shape > 0):
            raise InputError("box shape: all reference half-widths are zero")
    shape = np.where(free, shape, 0.0)
    shape_ratio, _ = rows.box_ratio(shape)
    cube_ratio = shape_ratio if opts["shape"] is None else rows.box_ratio(
        np.where(free, 1.0, 0.0))[0]
    t_cube = 1.0 / cube_ratio.max() if cube_ratio.max() > 0 else np.inf
    cap, user_cap, valid = _caps(mapset, opts["caps"], t_cube, objective.default_caps,
                                 opts["default_cap_factor"], opts["validity_caps"])
    floor = _kappa_vector(mapset, opts["floors"], "box floors")
    _refuse_floor_above_cap(model, floor, cap, user_cap, valid, opts["caps"])
    if opts["floors"]:
        _refuse_if_violated(rows, mapset, np.where(free, floor, 0.0) + h0,
                            "the floors (with fixed values)", tol)
    return BoxSetup(free=free, h0=h0, members=members, shape=shape, shape_ratio=shape_ratio,
                    t_cube=float(t_cube), cap=cap, floor=floor,
                    single_limit=_column_limits(rows.G), model=model,
                    weights_spec=opts["weights"])


def box(mapset: MapSet, req: Reqs, objective: str = "uniform", shape: Spec | None = None,
        caps: Spec | None = None, floors: Spec | None = None,
        groups: Sequence[str | Sequence[str]] | None = None, fixed: Spec | None = None,
        weights: Spec | None = None, *, default_cap_factor: float | None = 10.0,
        validity_caps: bool = True,
        tol: float = GENERATION_TOL, max_rounds: int = 60, batch: int = 200,
        patterns_per_row: int = 4, initial_rows: int = 64, cross_check: bool = True
        ) -> BoxResult:
    """Largest axis-aligned box |κ_j| ≤ h_j inside the guaranteed set (exact).

    Parameters
    ----------
    mapset : MapSet
        Maps of E epochs, m parameters.
    req : Requirement or sequence of Requirement
        The tolerances (their rows are intersected).
    objective : str
        A registered objective (:func:`tolsynth.synth.objectives.objective_names`): 'uniform' —
        h = t w with w = ``shape``, closed form t = 1/max_k max_{box(w)} ||G_k κ|| (also
        solved by CVXPY as cross-check unless ``cross_check=False``); 'logvolume' —
        maximise Σ w_j log h_j (``weights``, default 1).
    shape : dict or array_like, shape (m,), optional
        Reference half-widths of 'uniform' ({parameter or group: SI value or 'value unit'}
        or SI values); default equal dimensionless half-widths (the paper's cube).
    caps, floors : dict or array_like, optional
        Upper / lower limits of the half-widths (SI, as ``shape``).
    groups : list of (str or list of str), optional
        Parameters or groups whose members share one SI half-width (e.g. ['nu0']).
    fixed : dict or array_like, optional
        Known parameters: |z_j| = value enters the constraints but is not optimised.
    weights : dict or array_like, optional
        Log-volume weights per parameter or group.
    default_cap_factor : float or None
        Objectives with default caps (logvolume): each half-width ≤ factor × the uniform
        cube (κ), so that parameters that barely matter do not get absurd tolerances; user
        caps override it per parameter; None disables.
    validity_caps : bool
        No half-width beyond the linear model's validity limit
        (:meth:`tolsynth.core.errormodel.ErrorModel.validity_caps`).
    tol, max_rounds, batch, patterns_per_row, initial_rows
        Constraint generation: stopping relative violation, rounds, violated rows added per
        round, sign patterns per row, rows of the first reduced problem.
    cross_check : bool
        Also solve an objective with a closed form (uniform) by constraint generation, as
        a cross-check of it (False: the closed form alone, certified by the exact check).

    Returns
    -------
    BoxResult
        ``halfwidth_kappa`` (m,) exactly feasible half-widths (κ; ``halfwidth_si`` SI), the
        relaxation's ``upper_kappa``, objective values and the :class:`Certificate`.
    """
    t0 = time.perf_counter()
    obj = get_objective(objective)
    rows = build_rows(mapset, req)
    opts = {"shape": shape, "caps": caps, "floors": floors, "groups": groups, "fixed": fixed,
            "weights": weights, "default_cap_factor": default_cap_factor,
            "validity_caps": validity_caps}
    setup = _box_setup(rows, mapset, obj, opts, tol)
    var = obj.variables(setup)
    closed = obj.closed_form(setup, var)
    opts.update(tol=tol, max_rounds=max_rounds, batch=batch,
                patterns_per_row=patterns_per_row, initial_rows=initial_rows,
                cross_check=cross_check, t_cube=setup.t_cube)
    if closed is not None and not cross_check:
        return _closed_form_box(rows, mapset, req, objective, setup, var, closed, opts, t0)
    cuts, last, gen = _generate_box(rows, mapset, obj, setup, var, objective, opts)
    opts["violation_history"] = gen.history
    return _box_result(rows, mapset, req, obj, setup, var, closed, cuts, last, gen, opts, t0)


def _generate_box(rows: Rows, mapset: MapSet, obj: BoxObjective, setup: BoxSetup,
                  var: BoxVariables, objective: str, opts: dict
                  ) -> tuple[_Cuts, dict, Generation]:
    """The box by constraint generation (options ``tol``, ``max_rounds``, ``batch``,
    ``patterns_per_row``, ``initial_rows`` of ``opts``): (the cuts of the last reduced
    problem, the last round's problem, y, ratio (K,) and vertices (K, m), the loop's
    outcome)."""
    batch, patterns_per_row = opts["batch"], opts["patterns_per_row"]
    cuts = _initial_cuts(rows, mapset, obj, setup, var, opts["initial_rows"], patterns_per_row)
    last: dict = {}

    def solve_round() -> tuple[SolveInfo, np.ndarray]:
        y = cp.Variable(var.n, nonneg=True)
        prob = cp.Problem(cp.Maximize(obj.expression(y, var)),
                          cuts.constraints(rows, var.T @ y + setup.h0) + _bounds(y, var))
        info = solve_clarabel(prob, f"box ({objective})")
        y_val = np.maximum(np.asarray(y.value, float), 0.0)
        y_val[~var.constrained] = var.upper[~var.constrained]   # at the cap (no influence)
        ratio, verts = rows.box_ratio(var.T @ y_val + setup.h0)
        last.update(prob=prob, y=y_val, ratio=ratio, verts=verts)
        return info, ratio

    def add_violated(bad: np.ndarray, violation: np.ndarray) -> int:
        bad = _pick(rows, mapset, violation, bad, batch)
        h = var.T @ last["y"] + setup.h0
        return cuts.add_violated(rows, bad, last["verts"], h, patterns_per_row)

    gen = generate(solve_round, add_violated, tol=opts["tol"], max_rounds=opts["max_rounds"])
    return cuts, last, gen


def _bounds(y: cp.Variable, var: BoxVariables) -> list:
    """y ≤ upper (where finite) and y ≥ floor (where positive): implied by the full problem."""
    upper = var.upper
    cons = []
    finite = np.isfinite(upper)
    if finite.any():
        cons.append(y[finite] <= upper[finite])
    if np.any(var.floor > 0):
        cons.append(y >= var.floor)
    return cons


def _initial_cuts(rows: Rows, mapset: MapSet, obj: BoxObjective, setup: BoxSetup,
                  var: BoxVariables, initial_rows: int, patterns_per_row: int) -> _Cuts:
    """Rows most binding at the objective's initial guess, with their leading patterns."""
    y_guess = obj.initial_guess(setup, var)
    h_guess = var.T @ y_guess + setup.h0
    ratio = obj.initial_ratio(setup, y_guess)
    if ratio is None:
        ratio, _ = rows.box_ratio(h_guess)
    influential = np.flatnonzero(np.any(rows.G != 0, axis=(1, 2)))
    init = _pick(rows, mapset, ratio, influential, initial_rows)
    cuts = _Cuts(rows.m)
    nonlinear = init[~rows.linear[init]]
    if len(nonlinear):
        cuts.add(*_row_patterns(rows, nonlinear, h_guess, patterns_per_row))
    cuts.linear_rows = list(init[rows.linear[init]])
    return cuts


def _box_lower_bound(rows: Rows, var: BoxVariables, setup: BoxSetup, y_up: np.ndarray,
                     ratio: np.ndarray) -> np.ndarray:
    """Scale the relaxation's y down to an exactly feasible one (κ-space homogeneous without
    fixed values; bisection on the violated rows with them)."""
    if np.all(setup.free):
        alpha = 1.0 / max(1.0, float(ratio.max()))
    else:
        alpha = 1.0
        violated = np.flatnonzero(ratio > 1.0)
        if len(violated):
            sub = rows.take(violated)
            lo, hi = 0.0, 1.0
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                if sub.box_ratio(var.T @ (mid * y_up) + setup.h0)[0].max() <= 1.0:
                    lo = mid
                else:
                    hi = mid
            alpha = lo
    return np.where(var.constrained, alpha * y_up, y_up)


def _binding_table(rows: Rows, mapset: MapSet, cuts: _Cuts, prob: cp.Problem
                   ) -> pd.DataFrame | None:
    """Cuts of the last reduced problem with their dual values, largest first."""
    if not (len(cuts.rid) and prob.constraints and isinstance(prob.constraints[0], cp.SOC)):
        return None
    dv = prob.constraints[0].dual_value
    dual = np.asarray(dv[0] if isinstance(dv, list | tuple) else dv, float).ravel()
    ep = rows.epoch[cuts.rid]
    table = pd.DataFrame({"row": cuts.rid, "epoch": ep,
                          "trajectory": [mapset.names[int(mapset.traj[e])] for e in ep],
                          "time_s": np.asarray(mapset.t)[ep], "dual": dual[:len(ep)],
                          "block": [rows.labels[b] for b in rows.block[cuts.rid]]})
    return table.sort_values("dual", ascending=False).reset_index(drop=True)


def _box_result(rows: Rows, mapset: MapSet, req: Reqs, obj: BoxObjective, setup: BoxSetup,
                var: BoxVariables, closed: float | None, cuts: _Cuts, last: dict,
                gen: Generation, opts: dict, t0: float) -> BoxResult:
    """Exact feasible box from the last round, its bounds and certificate."""
    t1 = time.perf_counter()
    y_up = last["y"].copy()
    y_low = _box_lower_bound(rows, var, setup, y_up, last["ratio"])
    h_low = var.T @ y_low + setup.h0
    ratio_low, _ = rows.box_ratio(h_low)
    maxviol = float(ratio_low.max() - 1.0)
    info = gen.info
    upper, lower = obj.value(y_up, var), obj.value(y_low, var)
    if info.dual is not None:       # Clarabel's dual bound of the relaxation
        upper = max(upper, obj.dual_bound(info.dual, var))
    gap = (upper - lower) / abs(upper) if upper != 0 else 0.0
    traj, tsec, _ = _where(rows, mapset, int(np.argmax(ratio_low)))
    lin = np.array(cuts.linear_rows, np.int64)
    cert = Certificate(
        status=info.status, primal_objective=info.primal, dual_objective=info.dual,
        duality_gap=info.duality_gap, gap=float(gap), max_violation=maxviol,
        rounds=gen.rounds,
        active_epochs=len(np.unique(rows.epoch[np.concatenate([cuts.rid, lin])])),
        active_cones=len(cuts.rid) + len(lin), n_epochs=rows.K,
        guaranteed=checks.is_guaranteed(maxviol),
        timings={"total_s": time.perf_counter() - t0, "solver_s": gen.round_s,
                 "generation_s": t1 - t0 - gen.round_s},
        **_coverage(rows, mapset, req))
    return BoxResult(
        halfwidth_kappa=h_low, upper_kappa=var.T @ y_up + setup.h0, objective=obj.name,
        objective_value=lower, objective_upper=upper, uniform_closed_form=closed,
        scale_t=lower if obj.is_scaling else None, certificate=cert,
        binding=_binding_table(rows, mapset, cuts, last["prob"]), worst_trajectory=traj,
        worst_time_s=tsec, mapset=mapset, requirement=req,
        options={**opts, "cap_kappa": setup.cap.tolist()})


def _closed_form_box(rows: Rows, mapset: MapSet, req: Reqs, objective: str, setup: BoxSetup,
                     var: BoxVariables, closed: float, opts: dict, t0: float) -> BoxResult:
    """The uniform box from its closed form alone, certified by the exact check."""
    h = closed * setup.shape + setup.h0
    ratio, _ = rows.box_ratio(h)
    traj, tsec, _ = _where(rows, mapset, int(np.argmax(ratio)))
    maxviol = float(ratio.max() - 1.0)
    cert = Certificate(status="closed form", gap=0.0, max_violation=maxviol, rounds=0,
                       n_epochs=rows.K, guaranteed=checks.is_guaranteed(maxviol),
                       timings={"total_s": time.perf_counter() - t0},
                       **_coverage(rows, mapset, req))
    return BoxResult(halfwidth_kappa=h, upper_kappa=h, objective=objective,
                     objective_value=closed, objective_upper=closed,
                     uniform_closed_form=closed, scale_t=closed, certificate=cert,
                     worst_trajectory=traj, worst_time_s=tsec, mapset=mapset,
                     requirement=req, options=opts)

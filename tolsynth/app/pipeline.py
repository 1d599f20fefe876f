"""The requirement engineer's workflow: problem → flights → maps → requirement → solvers →
summary.json, tolerances.csv/.xlsx, plots, report.html.

    problem file ─► Problem ─► flights ─► maps ─► requirements ─► solvers ─► results
                                                     └─► verify (nonlinear INS) ─► plots/report

:func:`run` is a sequence of named stages, each a function of this module:

1. :func:`_prepare_output` — the [output] flags (CLI overrides), an empty staging directory;
2. :func:`_load` — flights, maps, the stride-grid and all-epoch map sets and requirements;
3. :func:`tolsynth.app.tasks.plan_tasks` — one typed :class:`~tolsynth.app.tasks.Task` per result;
4. :func:`_solve` — every task on the stride grid (the worst case on every epoch);
5. :func:`_certify` — every result checked (and re-solved if needed) on every epoch;
6. :func:`_verify` — extreme points of every result through the nonlinear INS
   (:mod:`tolsynth.synth.linearity`) and the worst combinations' error curves;
7. :func:`_summarise` — the summary dict (the summary.json contract keys);
8. :func:`_write` — tables, plots, problem.toml, summary.json, report.html.

Everything here orchestrates; the numerics live in :mod:`tolsynth.core.maps`,
:mod:`tolsynth.synth.requirements`, :mod:`tolsynth.synth.solve`, :mod:`tolsynth.synth.geometry` and
:mod:`tolsynth.sim.ins`; the tables in :mod:`tolsynth.app.answers`, the figures in
:mod:`tolsynth.app.figures` (drawn by :mod:`tolsynth.viz.plots`), the page in
:mod:`tolsynth.viz.report`, the console text in :mod:`tolsynth.app.console`, the files read
and written, timings and versions in :mod:`tolsynth.app.runrecord`, the other commands in
:mod:`tolsynth.app.commands`.
"""

from __future__ import annotations

import json
import time
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from tolsynth.app import figures, noisestage
from tolsynth.app.answers import write_answers
from tolsynth.app.commands import generate, parse_point, verify, write_maps
from tolsynth.app.console import format_summary
from tolsynth.app.figures import make_plots, worst_combinations
from tolsynth.app.inputs import (
    build_requirements,
    check_epochs,
    fly_combination,
    load_flights,
    progress_bar,
)
from tolsynth.app.problem import Problem
from tolsynth.app.runrecord import (
    SOLVE_OUTPUTS,
    Clock,
    answer_outputs,
    jsonable,
    problem_inputs,
    versions,
)
from tolsynth.app.stagerecords import _Context, _Data, _flown_record
from tolsynth.app.tasks import Task, all_epoch_violation, certify_all_epochs, plan_tasks
from tolsynth.core import earth, units
from tolsynth.synth.geometry import linear_curve
from tolsynth.synth.reqanswers import requirements_listing
from tolsynth.synth.verdicts import verdicts

if TYPE_CHECKING:
    pass


__all__ = ["run", "run_with_results", "load_flights", "build_requirements", "format_summary", "write_maps",
           "generate", "verify", "parse_point", "versions",
           "check_epochs", "certify_all_epochs", "all_epoch_violation"]

# private names other modules and tests use from here, now in the module of their concept
_Clock, _jsonable = Clock, jsonable
_PlotInputs, _make_plots, _draw_all = figures.PlotInputs, make_plots, figures.draw_all
_error_curves, _section_active = figures.error_curves, figures.section_active
_write_answers = write_answers


# ----------------------------------------------------------------------------- run

def run(problem: Problem, out_dir: str | Path, quiet: bool = False, *, plots: bool | None = None,
        report: bool | None = None, verify: bool | None = None) -> dict:
    """Solve ``problem`` and write summary.json, tolerances.csv/.xlsx, PNG plots, report.html.

    Parameters
    ----------
    problem
        The validated problem.
    out_dir
        Output directory (created; replaced as a whole only on success, see
        :func:`run_with_results`).
    quiet
        No progress or messages on stderr.
    plots, report, verify
        Override the problem's [output] flags when not None.

    Returns
    -------
    dict
        The summary (also written to ``out_dir/summary.json``); see
        :func:`run_with_results` for the result objects too.
    """
    return run_with_results(problem, out_dir, quiet, plots=plots, report=report,
                            verify=verify)[0]


def run_with_results(problem: Problem, out_dir: str | Path, quiet: bool = False, *,
                     plots: bool | None = None, report: bool | None = None,
                     verify: bool | None = None) -> tuple[dict, dict[str, Any]]:
    """:func:`run`, returning ``(summary, results)``: the summary dict and the result
    objects of :mod:`tolsynth.synth.results` by summary.json key (``ball``,
    ``box_<objective>``, ``worst_case``, ``tighten``, ``ellipsoid``) of the final pass.

    Outputs are safe (:mod:`tolsynth.outputs`): the target is checked before anything is
    touched (never an input, never a file tolsynth did not write), the result is built in a
    temporary sibling directory and swapped in as a whole only after success. A solver
    failure (exit 3) removes the earlier result tolsynth wrote there, so nothing looks like
    the current success; an input error leaves the directory untouched.

    Parameters
    ----------
    problem
        The validated problem.
    out_dir
        Output directory.
    quiet
        No progress or messages on stderr.
    plots, report, verify
        Override the problem's [output] flags when not None.

    Returns
    -------
    summary : dict
        The summary.json dict.
    results : dict of str to Any
        The result objects by summary key.

    Raises
    ------
    SolverError
        A solver failed (message prefixed with the problem's source).
    InputError
        Bad flights, output directory or memory budget (nothing written).
    """
    from tolsynth.app.memory import memory_budget
    from tolsynth.errors import SolverError
    from tolsynth.outputs import OutputDir

    memory_budget()                   # a malformed budget is refused before anything is written

    target = OutputDir(out_dir, command="solve", inputs=problem_inputs(problem),
                       expected=SOLVE_OUTPUTS + answer_outputs(problem),
                       marker="summary.json")
    target.check()
    stage = target.stage()
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="geo_mean is being approximated")
            summary, results = _run(problem, stage, quiet, plots, report, verify)
    except SolverError as exc:
        removed = target.invalidate(str(exc))
        msg = str(exc)
        if problem.source not in msg:
            msg = f"{problem.source}: {msg}"
        if removed:
            msg += f" (the earlier result in {out_dir} was removed: {len(removed)} files)"
        try:
            new = type(exc)(msg)
        except TypeError:
            new = SolverError(msg)
        raise new from None
    except BaseException:
        target.abort()
        raise
    target.commit()
    return summary, results


def _run(problem: Problem, out_dir: str | Path, quiet: bool, plots: bool | None,
         report: bool | None, verify: bool | None) -> tuple[dict, dict[str, Any]]:
    """The stages of :func:`run` (see the module docstring) into the staging ``out_dir``;
    with ``[risk] epsilon_target`` the whole solve again on more synthetic flights (flight
    k does not depend on the count) until every ε meets the target or ``max_flights``."""
    from tolsynth.app import riskstage

    batches: list[dict] = []
    while True:
        summary, results = _run_once(problem, out_dir, quiet, plots, report, verify)
        risk = summary.get("risk")
        if risk is None or problem.risk is None or problem.risk.epsilon_target is None:
            return summary, results
        batches.append({"flights": summary["problem"]["n_trajectories"],
                        "epsilon_max": risk.get("epsilon_max")})
        count = riskstage.next_count(problem, risk)
        if count is None:
            break
        if not quiet:
            import sys

            print(f"risk: largest ε {risk.get('epsilon_max'):.3g} > target "
                  f"{problem.risk.epsilon_target:g} with {batches[-1]['flights']} flights; "
                  f"solving again with {count}", file=sys.stderr)
        problem = problem.with_flights(count=count)   # flight k does not depend on it
    risk["batches"] = batches
    risk["epsilon_target"] = problem.risk.epsilon_target
    risk["target_met"] = bool(risk.get("epsilon_max") is not None
                              and risk["epsilon_max"] <= problem.risk.epsilon_target)
    (Path(out_dir) / "summary.json").write_text(json.dumps(jsonable(summary), indent=2))
    return summary, results


def _run_once(problem: Problem, out_dir: str | Path, quiet: bool, plots: bool | None,
              report: bool | None, verify: bool | None) -> tuple[dict, dict[str, Any]]:
    """One pass of the stages of :func:`run` into the staging ``out_dir``: the summary
    and the result objects."""
    from tolsynth.app.memory import auto_compute

    problem, auto, line = auto_compute(problem)
    if line and not quiet:
        import sys

        print(line, file=sys.stderr)
    ctx = _prepare_output(problem, out_dir, quiet, plots, report, verify)
    if problem.compute is not None:
        return _run_streamed(ctx, auto)
    data = _load(ctx)
    tasks, data.reqs, data.reqs_all = noisestage.answer_random_alone(
        data.noise, data.mapset_all, data.reqs, data.reqs_all, plan_tasks(problem))
    results = _solve(ctx, data, tasks)
    noisestage.mark_not_met(data.noise, results)
    all_epochs = _certify(ctx, data, tasks, results)
    unanswered = data.noise is not None and bool(data.noise.unanswerable)
    risk = None if unanswered else _risk(ctx, data, tasks, results)
    extreme, curves, flown = _verify(ctx, data, results)
    noisestage.mark_not_met(data.noise, results)
    summary = _summarise(ctx, data, results, all_epochs, extreme, flown)
    if risk is not None:
        summary["risk"] = risk
    noisestage.summarise(problem, data.noise, data.mapset_all, data.reqs_all, results, summary)
    return _write(ctx, data, results, curves, summary), results


def _risk(ctx: _Context, data: Any, tasks: list[Task], results: dict[str, Any],
          ratios_of: Any = None) -> dict | None:
    """Stage 5b ([risk]): every result's out-of-sample certificate
    (:mod:`tolsynth.app.riskstage`); None without [risk]."""
    if ctx.problem.risk is None or not results:
        return None
    from tolsynth.app import riskstage

    bar = progress_bar(1, "risk certificates", ctx.quiet)
    out = riskstage.certify(ctx.problem, data, tasks, results, ctx.clock, ratios_of)
    bar.update()
    bar.close()
    return out


def _run_streamed(ctx: _Context, auto: dict | None = None) -> tuple[dict, dict[str, Any]]:
    """Stages 2, 4, 5 on a compute engine (``[compute]``, :mod:`tolsynth.app.fleet`): the
    maps are made and reduced per chunk of flights where the engine runs; the solvers see
    only the candidate epochs, every result is checked on every epoch by the engine. The
    engine is closed before the INS verification. ``auto``: why a problem without
    [compute] is streamed (:func:`tolsynth.app.memory.auto_compute`), recorded in
    summary.json ``compute.auto``."""
    from tolsynth.app import fleetnoise
    from tolsynth.app.fleet import FleetRun

    run = FleetRun.from_problem(ctx.problem)
    try:
        data = run.load(ctx.clock, ctx.quiet)
        tasks, data.reqs, data.reqs_all = noisestage.answer_random_alone(
            data.noise, data.mapset_all, data.reqs, data.reqs_all, plan_tasks(ctx.problem))
        results, all_epochs = run.solve(data, tasks, ctx.clock, ctx.quiet)
        noisestage.mark_not_met(data.noise, results)
        risk = None
        unanswered = data.noise is not None and bool(data.noise.unanswerable)
        if ctx.problem.risk is not None and not unanswered:
            from tolsynth.app.riskstage import fleet_ratios

            risk = _risk(ctx, data, tasks, results,
                         fleet_ratios(run.engine, tuple(run.source.names),
                                      run.maxima))
        with ctx.clock.step("maps"):
            data.maps = run.featured_maps(results)
        with ctx.clock.step("noise"):
            fleetnoise.finish(data, results, run.engine, ctx.problem, data.maps)
    finally:
        run.close()
    extreme, curves, flown = _verify(ctx, data, results)
    noisestage.mark_not_met(data.noise, results)
    summary = _summarise(ctx, data, results, all_epochs, extreme, flown)
    if risk is not None:
        summary["risk"] = risk
    noisestage.summarise(ctx.problem, data.noise, data.mapset_all, data.reqs_all, results,
                         summary)
    fleetnoise.summarise(data.noise, summary)
    summary["problem"]["n_epochs"] = run.n_epochs_grid
    summary["compute"] = run.info()
    if auto is not None:
        summary["compute"]["auto"] = auto
    return _write(ctx, data, results, curves, summary), results


def _prepare_output(problem: Problem, out_dir: str | Path, quiet: bool, plots: bool | None,
                    report: bool | None, verify: bool | None) -> _Context:
    """Stage 1: the effective flags (``None`` = the problem's [output] value) and the
    (empty, staging) output directory."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    o = problem.output
    return _Context(problem, out, quiet,
                    plots=o.plots if plots is None else plots,
                    report=o.report if report is None else report,
                    verify=o.verify if verify is None else verify,
                    model=problem.error_model())


def maps_key(problem: Problem) -> tuple:
    """What the flights and maps of a problem depend on: problems with the same key share
    them (a sweep, :mod:`tolsynth.app.sweep`)."""
    ms = problem.model
    return (problem.trajectories, ms.parameters, ms.label, ms.alignment, ms.step, ms.equations,
            problem.tolerance.horizon_s)


def _load(ctx: _Context, cache: dict | None = None) -> _Data:
    """Stage 2: flights (checked against horizon and stride), maps, map sets, requirements.
    ``cache`` {:func:`maps_key`: (trajs, cut, maps)} reuses the maps of an earlier problem."""
    from tolsynth.core import maps as mp

    problem, ms = ctx.problem, ctx.problem.model
    key = maps_key(problem)
    horizon = problem.tolerance.horizon_s
    if cache is not None and key in cache:
        trajs, cut, maps = cache[key]
        check_epochs(problem, trajs)
    else:
        with ctx.clock.step("flights"):
            trajs = load_flights(problem, ctx.quiet)
            check_epochs(problem, trajs)
        with ctx.clock.step("maps"):
            cut = [t.until(horizon) if horizon is not None else t for t in trajs]
            maps = mp.compute_maps_many(cut, ctx.model, ms.alignment, ms.step, ms.equations,
                                        progress=not ctx.quiet)
        if cache is not None:
            cache[key] = (trajs, cut, maps)
    with ctx.clock.step("maps"):
        mapset = mp.MapSet.stack(maps, horizon, problem.tolerance.stride_s)
    reqs = build_requirements(problem)
    # every epoch up to the horizon: the guarantee covers them all, not only the stride grid
    reqs_all = build_requirements(problem, stride=False) if problem.tolerance.stride_s else None
    with ctx.clock.step("noise"):
        noise, reqs, reqs_all = noisestage.load(problem, cut, maps, reqs, reqs_all)
    if problem.tolerance.stride_s:
        return _Data(trajs, cut, maps, mapset, reqs, mp.MapSet.stack(maps, horizon),
                     reqs_all, noise)
    return _Data(trajs, cut, maps, mapset, reqs, mapset, reqs, noise)


def _solve(ctx: _Context, data: _Data, tasks: list[Task]) -> dict[str, Any]:
    """Stage 4: every task; the worst case (exact, cheap) directly on every epoch, the
    others on the stride grid. Returns {task name: result}."""
    results: dict[str, Any] = {}
    bar = progress_bar(len(tasks), "solving", ctx.quiet)
    for task in tasks:
        bar.set_postfix_str(task.name)
        with ctx.clock.step(task.name):
            if task.exact_on_all_epochs:
                results[task.name] = task.solve(data.mapset_all, data.reqs_all)
            else:
                results[task.name] = task.solve(data.mapset, data.reqs)
        bar.update()
    bar.close()
    return results


def _certify(ctx: _Context, data: _Data, tasks: list[Task], results: dict[str, Any]
             ) -> dict[str, dict]:
    """Stage 5: results solved on a stride grid are checked on every epoch and re-solved
    there if an epoch between grid points violates the tolerance (:func:`certify_all_epochs`;
    time counted under the task's name). Replaces them in ``results``; returns the records
    {task name: summary.json ``all_epochs_check``}."""
    records: dict[str, dict] = {}
    if not data.strided:
        return records
    for task in tasks:
        if task.exact_on_all_epochs:
            continue
        with ctx.clock.step(task.name):
            results[task.name], records[task.name] = certify_all_epochs(
                results[task.name], task.solve, data.mapset_all, data.reqs_all)
    return records


def _verify(ctx: _Context, data: _Data, results: dict[str, Any]
            ) -> tuple[dict[str, dict], list[dict], dict[str, dict]]:
    """Stage 6: the linearisation at every result's extreme points (recorded in the
    certificates) and the worst combinations flown through the nonlinear INS. Returns
    (extreme-point records per task, error curves for the plots, summary ``verify`` rows)."""
    extreme, ins_curves = _check_linearisation(ctx, data, results)
    curves, flown = _fly_worst_combinations(ctx, data, results, ins_curves)
    return extreme, curves, flown


def _check_linearisation(ctx: _Context, data: _Data, results: dict[str, Any]
                         ) -> tuple[dict[str, dict], dict[str, tuple[np.ndarray, float]]]:
    """Extreme points of every result (:func:`tolsynth.synth.linearity.extreme_points`), flown in
    one INS batch per flight when ``verify``; :func:`tolsynth.synth.linearity.check` records the
    verdict in each certificate. The worst combinations (:func:`worst_combinations`) fly
    in the same batches. Returns ({task name: summary ``verify`` of that result},
    {combination label: (INS circular error caused by it per epoch [m], zero-run drift
    [m])})."""
    from tolsynth.synth import linearity

    ms, horizon = ctx.problem.model, ctx.problem.tolerance.horizon_s
    extreme: dict[str, dict] = {}
    with ctx.clock.step("verify_extreme_points"):
        pts = {name: linearity.extreme_points(res, data.mapset_all, data.reqs_all)
               for name, res in results.items()}
        every = [p for name in results for p in pts[name]]      # one INS batch per flight
        have = {mp_.trajectory for mp_ in data.maps}      # index into data.cut (names order)
        index = {n: k for k, n in enumerate(data.mapset_all.names) if n in have}
        # κ of each worst combination as the result holds it (z = κ / D exactly, as flown)
        kappas = [np.asarray(results[n].tangent_kappa if n == "ball" else
                             results[n].combination_kappa, float)
                  for n in ("ball", "worst_case") if n in results]
        combos = [(label, linearity.ExtremePoint(label, index[tname], kap))
                  for (label, tname, _), kap in zip(worst_combinations(results), kappas,
                                                    strict=True) if tname in index]
        flown, ins_curves = None, {}
        if ctx.verify and (every or combos):
            ratio, err, crv, drift = linearity.fly_points_curves(
                every + [p for _, p in combos], data.cut, ctx.model, data.reqs_all,
                ms.alignment, horizon)
            flown = (ratio[:len(every)], err[:len(every)])
            ins_curves = {label: (crv[len(every) + j], drift[len(every) + j])
                          for j, (label, _) in enumerate(combos)}
        start = 0
        for name, res in results.items():
            n = len(pts[name])
            mine = None if flown is None else (flown[0][start:start + n],
                                               flown[1][start:start + n])
            start += n
            extreme[name] = linearity.check(res, pts[name], data.cut, data.mapset_all,
                                            data.reqs_all, ms.alignment, horizon,
                                            fly=ctx.verify, flown=mine)
    return extreme, ins_curves


def _fly_worst_combinations(ctx: _Context, data: _Data, results: dict[str, Any],
                            ins_curves: dict[str, tuple[np.ndarray, float]] | None = None
                            ) -> tuple[list[dict], dict[str, dict]]:
    """Linear error curves of the worst combinations and, when ``verify``, the same
    combinations flown through the nonlinear INS (paper Fig. 3); ``ins_curves`` {label:
    (INS error curve, zero-run drift)} of combinations flown already (not flown again)."""
    ins_curves = ins_curves or {}
    by_name = {mp_.trajectory: (k, mp_) for k, mp_ in enumerate(data.maps)}
    combos = worst_combinations(results)
    curves: list[dict] = []
    ver: dict[str, dict] = {}
    with ctx.clock.step("verify"):
        vbar = progress_bar(len(combos), "verify (nonlinear INS)", ctx.quiet or not ctx.verify)
        for label, tname, z in combos:
            if tname not in by_name:
                continue
            _, mk = by_name[tname]
            k = list(data.mapset_all.names).index(tname)     # data.cut is in this order
            lin = linear_curve(mk, z)
            c = {"label": label, "trajectory": tname, "t": mk.t, "linear": lin, "z_si": z}
            if ctx.verify:
                traj = data.cut[k]
                ins_err, drift0 = (ins_curves[label] if label in ins_curves else
                                   fly_combination(traj, ctx.model, z,
                                                   ctx.problem.model.alignment))
                c["ins"] = ins_err
                c["t_ins"] = np.asarray(traj.time - traj.time[0])
                ver[label] = _flown_record(tname, lin, ins_err, drift0, traj)
            curves.append(c)
            vbar.update()
        vbar.close()
    return curves, ver


def _problem_summary(ctx: _Context, data: _Data) -> dict:
    """summary.json ``problem``."""
    problem, tol = ctx.problem, ctx.problem.tolerance
    return {"title": problem.title, "source": problem.source,
            "model": list(ctx.model.names), "n_trajectories": len(data.mapset_all.names),
            "trajectories": list(data.mapset_all.names),
            "tolerance": {"kind": tol.kind,
                          "radius_m": tol.radius_m,
                          "radius_table": [list(p) for p in tol.radius_table],
                          "horizon_s": tol.horizon_s,
                          "stride_s": tol.stride_s,
                          "velocity_mps": tol.velocity_mps,
                          "tilt_arcsec": (None if tol.tilt_rad is None
                                          else tol.tilt_rad / units.ARCSEC),
                          "azimuth_arcmin": (None if tol.azimuth_rad is None
                                             else tol.azimuth_rad / units.ARCSEC / 60.0),
                          "confidence": tol.confidence},
            "requirements": requirements_listing(tol),
            "rho_star": tol.radius_m / earth.R_STAR if tol.radius_m else None,
            "n_epochs": len(data.mapset), "toml": problem.to_toml()}


def _summarise(ctx: _Context, data: _Data, results: dict[str, Any],
               all_epochs: dict[str, dict], extreme: dict[str, dict],
               flown: dict[str, dict]) -> dict[str, Any]:
    """Stage 7: the summary dict (without figures, certificates, timings and versions,
    which :func:`_write` adds)."""
    summary: dict[str, Any] = {"problem": _problem_summary(ctx, data)}
    for name, res in results.items():
        summary[name] = res.summary()
        if name in all_epochs:
            summary[name]["all_epochs_check"] = jsonable(all_epochs[name])
        summary[name]["verify"] = extreme[name]
    box_names = [n for n, r in results.items() if r.kind == "box" and n != "tighten"]
    if box_names:
        summary["box"] = dict(summary[box_names[0]])
        summary["box"]["name"] = box_names[0]
    ver: dict[str, Any] = dict(flown)
    if extreme:
        ver["extreme_points"] = extreme
    if ver:
        summary["verify"] = ver
    return summary


def _write(ctx: _Context, data: _Data, results: dict[str, Any], curves: list[dict],
           summary: dict[str, Any]) -> dict:
    """Stage 8: tolerances.csv/.xlsx, plots, problem.toml, summary.json, report.html."""

    out, clock = ctx.out, ctx.clock
    summary["certificates"] = {
        **{n: v["certificate"] for n, v in summary.items()
           if isinstance(v, dict) and v.get("answered") is False},
        **{n: r.certificate.to_dict() for n, r in results.items()
           if getattr(r, "certificate", None) is not None}}

    def tables() -> None:
        with clock.step("tables"):
            if results:
                write_answers(ctx, data, results, summary)
            else:
                summary["verdicts"] = {v.name: v.to_dict() for v in verdicts(summary)}

    figures: dict[str, str] = {}
    captions: dict[str, str] = {}
    tables()
    if ctx.plots:
        with clock.step("plots"):
            figures, captions = make_plots(ctx.problem, ctx.model, data.maps, data.mapset,
                                           data.reqs, results, curves, out,
                                           mapset_all=data.mapset_all, reqs_all=data.reqs_all)
    with clock.step("noise_tables"):
        figures.update(noisestage.write(data.noise, out, ctx.plots))
    summary["figures"] = figures
    summary["figure_captions"] = captions
    summary["timings"] = dict(clock.timings)
    summary["versions"] = versions()
    (out / "problem.toml").write_text(ctx.problem.to_toml())
    summary = jsonable(summary)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    if ctx.report:
        from tolsynth.viz import report as rp

        t0 = time.perf_counter()
        tables = {n: r.to_pandas() for n, r in results.items()}
        if data.noise is not None and data.noise.budget_table is not None:
            tables["budget"] = data.noise.budget_table
        rp.write_report(summary, tables, out)
        summary["timings"]["report"] = round(time.perf_counter() - t0, 4)
        (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary



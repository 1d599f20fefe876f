"""The requirement engineer's workflow: problem → flights → maps → requirement → solvers →
summary.json, tolerances.csv/.xlsx, plots, report.html.

    problem file ─► Problem ─► flights ─► maps ─► requirements ─► solvers ─► results
                                                     └─► verify (nonlinear INS) ─► plots/report

Everything here orchestrates; the numerics live in :mod:`tolsynth.maps`,
:mod:`tolsynth.requirements`, :mod:`tolsynth.solve` and :mod:`tolsynth.ins`; figures in
:mod:`tolsynth.plots`, the page in :mod:`tolsynth.report`.
"""

from __future__ import annotations

import json
import platform
import sys
import time
import warnings
from collections.abc import Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from . import earth, units
from .errormodel import CATALOGUE, GROUPS, ErrorModel
from .errors import InputError, ProblemError, UnitError
from .problem import Problem, load_problem

if TYPE_CHECKING:
    from .maps import MapSet
    from .requirements import Reqs


__all__ = ["run", "load_flights", "build_requirements", "format_summary", "write_maps",
           "generate", "verify", "parse_point", "sample_guaranteed_set", "versions"]


# ----------------------------------------------------------------------------- helpers

class _Clock:
    """Wall-clock timings of named steps [s]."""

    def __init__(self) -> None:
        self.timings: dict[str, float] = {}

    @contextmanager
    def step(self, name: str):
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.timings[name] = round(self.timings.get(name, 0.0) + time.perf_counter() - t0, 4)


def _bar(total: int, desc: str, quiet: bool):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, disable=quiet, file=sys.stderr, leave=False,
                dynamic_ncols=True)


def versions() -> dict[str, str]:
    """Versions of tolsynth and of the numerical stack (recorded in summary.json)."""
    out = {"python": platform.python_version()}
    for mod in ("tolsynth", "numpy", "scipy", "cvxpy", "clarabel", "pandas", "matplotlib"):
        try:
            from importlib.metadata import version

            out[mod] = version(mod)
        except Exception:
            try:
                out[mod] = str(__import__(mod).__version__)
            except Exception:
                out[mod] = "0.1.0" if mod == "tolsynth" else "unknown"
    return out


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, np.bool_ | bool):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, float | np.floating):
        return float(x) if np.isfinite(x) else None
    if isinstance(x, Path):
        return str(x)
    return x


# ----------------------------------------------------------------------------- flights, reqs

def load_flights(problem: Problem, quiet: bool = True) -> list:
    """The problem's trajectories (synthetic set or files), validated against the horizon."""
    ts = problem.trajectories
    if ts.synthetic:
        from .flights import generate_set

        trajs = generate_set(int(ts.count or 1), int(ts.seed or 0),
                             duration_s=float(ts.duration_s or 0.0), dt=float(ts.dt_s))
    else:
        from .trajectory import read_trajectory

        trajs = []
        bar = _bar(len(ts.files), "reading flights", quiet)
        for f in ts.files:
            trajs.append(read_trajectory(f))
            bar.update()
        bar.close()
        names = [t.name for t in trajs]
        if len(set(names)) != len(names):  # same stem in two directories
            from dataclasses import replace

            trajs = [replace(t, name=f"{t.name}_{k}") for k, t in enumerate(trajs)]
    h = problem.tolerance.horizon_s
    if h is not None:
        for t, src in zip(trajs, ts.files or [None] * len(trajs), strict=True):
            if t.duration + 1e-6 < h:
                raise ProblemError(f"{problem.source}: [tolerance] horizon_s: {h:g} s is longer "
                                   f"than the flight {src.name if src else t.name} "
                                   f"({t.duration:g} s)")
    return trajs


def check_epochs(problem: Problem, trajs: list) -> int:
    """Refuse a [tolerance] that leaves no epoch 0 < t <= horizon on the stride grid (the
    same selection as :meth:`tolsynth.maps.MapSet.stack`), naming the key; returns the
    number of epochs kept."""
    tol = problem.tolerance
    total, any_in_horizon, steps = 0, False, []
    for tr in trajs:
        t = np.asarray(tr.time, float) - float(tr.time[0])
        steps.append(float(t[1]) if t.size > 1 else float("inf"))
        keep = t > 0
        if tol.horizon_s is not None:
            keep &= t <= tol.horizon_s + 1e-9
        any_in_horizon |= bool(keep.any())
        if tol.stride_s:
            keep &= np.mod(t + 1e-6, tol.stride_s) < 2e-6 + 1e-9 * tol.stride_s
        total += int(keep.sum())
    if total:
        return total
    if not any_in_horizon:
        raise ProblemError(f"{problem.source}: [tolerance] horizon_s: {tol.horizon_s:g} s is "
                           f"shorter than one sample of the flights (first step "
                           f"{min(steps):g} s): no epoch to constrain")
    raise ProblemError(f"{problem.source}: [tolerance] stride_s: {tol.stride_s:g} s hits no "
                       f"sample time of the flights (first step {min(steps):g} s) up to the "
                       "horizon; use a multiple of the sampling step")


def build_requirements(problem: Problem, *, stride: bool = True) -> list:
    """Requirement objects of :mod:`tolsynth.requirements` for the problem's [tolerance].

    ``stride=False`` drops the epoch stride: the requirements then cover every epoch (used
    for the all-epoch certification of :func:`certify_all_epochs`)."""
    from dataclasses import replace

    from . import requirements as rq

    tol = problem.tolerance if stride else replace(problem.tolerance, stride_s=None)
    table = np.array(tol.radius_table, float) if tol.radius_table else None
    reqs: list = []
    if tol.kind == "circular":
        reqs.append(rq.CircularTolerance(tol.radius_m, tol.horizon_s, tol.stride_s,
                                         radius_fn=table))
    else:
        reqs.append(rq.SquareTolerance(tol.radius_m, tol.horizon_s, tol.stride_s,
                                       **({"radius_fn": table} if table is not None else {})))
    if tol.velocity_mps is not None:
        reqs.append(rq.VelocityTolerance(tol.velocity_mps, tol.horizon_s, tol.stride_s))
    if tol.tilt_rad is not None or tol.azimuth_rad is not None:
        reqs.append(rq.AttitudeTolerance(tol.tilt_rad, tol.azimuth_rad, tol.horizon_s,
                                         tol.stride_s))
    return reqs


def _si_vector(model: ErrorModel, values: dict[str, float], default: float = 0.0) -> np.ndarray:
    return np.array([values.get(n, default) for n in model.names], float)


# ----------------------------------------------------------------------------- solvers

def _solve_box(solve, mapset: MapSet, reqs: Reqs, problem: Problem, objective: str):
    """solve.box with the problem's [box] options (SI dicts keyed by parameter name)."""
    b = problem.box
    assert b is not None
    model = mapset.model
    kw: dict[str, Any] = {"objective": objective}
    if b.shape:
        kw["shape"] = _si_vector(model, b.shape, 1.0)
    if b.caps:
        kw["caps"] = dict(b.caps)
    if b.floors:
        kw["floors"] = dict(b.floors)
    if b.fixed:
        kw["fixed"] = dict(b.fixed)
    if b.groups:
        kw["groups"] = [list(g) for g in b.groups]
    if b.weights:
        kw["weights"] = dict(b.weights)
    return solve.box(mapset, reqs, **kw)


def _worst_case(solve, mapset: MapSet, reqs: Reqs, spec_si: np.ndarray):
    """Exact worst error of the spec box |z_j| <= spec_j (SI half-widths)."""
    return solve.worst_case(mapset, reqs, np.asarray(spec_si, float))


def all_epoch_violation(task: str, result: Any, mapset_all: MapSet, reqs_all: list) -> float:
    """Exact max over EVERY epoch (no stride) of error/tolerance − 1 for a solved result."""
    from . import solve
    from .requirements import build_rows

    rows = build_rows(mapset_all, reqs_all)
    if task == "ball":
        s1, _ = rows.sigma()
        return float(s1.max() * result.radius - 1.0)
    if task.startswith("box_"):
        return float(rows.box_ratio(np.asarray(result.halfwidth_kappa))[0].max() - 1.0)
    if task == "ellipsoid":
        return float(np.sqrt(solve._ell_ratio(rows, result.shape_kappa).max()) - 1.0)
    return 0.0


def certify_all_epochs(task: str, result: Any, resolve, mapset_all: MapSet, reqs_all: list
                       ) -> tuple[Any, dict]:
    """Check a result solved on the stride grid against every epoch of every trajectory;
    if any epoch between the grid points violates the tolerance, solve again on all epochs
    (constraint generation keeps that cheap). Returns the (possibly new) result and a record.
    """
    from . import solve

    viol = all_epoch_violation(task, result, mapset_all, reqs_all)
    record = {"epochs": len(mapset_all), "max_violation": viol, "resolved": False}
    if viol > solve.TOL:
        result = resolve(mapset_all, reqs_all)
        record["max_violation_before"] = viol
        record["max_violation"] = viol = all_epoch_violation(task, result, mapset_all, reqs_all)
        record["resolved"] = True
    cert = result.certificate
    cert.max_violation = max(cert.max_violation, viol)
    cert.n_epochs = max(cert.n_epochs, len(mapset_all))
    cert.guaranteed = bool(cert.guaranteed and viol <= solve.TOL)
    record["guaranteed"] = cert.guaranteed
    return result, record


# ----------------------------------------------------------------------------- sampling

def sample_guaranteed_set(rows_G: np.ndarray, m: int, count: int, rng: np.random.Generator
                          ) -> np.ndarray:
    """Points of Z in κ-space: random directions u, boundary s(u) = 1/max_i ||G_i u||,
    radius s·U^(1/m) (uniform in the star-shaped set along rays). Shape (count, m)."""
    u = rng.standard_normal((count, m))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    worst = np.zeros(count)
    for start in range(0, rows_G.shape[0], 2048):
        g = rows_G[start:start + 2048]
        worst = np.maximum(worst, np.linalg.norm(np.einsum("kpm,cm->ckp", g, u), axis=2).max(1))
    s = 1.0 / np.maximum(worst, 1e-300)
    return u * (s * rng.uniform(0.0, 1.0, count) ** (1.0 / m))[:, None]


# ----------------------------------------------------------------------------- verify helpers

def _linear_curve(maps, z_si: np.ndarray) -> np.ndarray:
    return np.linalg.norm(np.einsum("nim,m->ni", maps.F, z_si), axis=1)


def _fly(traj, model: ErrorModel, z_si: np.ndarray, alignment: str) -> tuple[np.ndarray, float]:
    """Circular error [m] of the nonlinear INS caused by z, and the zero-error run's drift.

    Runs z and 0 in one batch; the error caused by z is ||δr(z) − δr(0)|| (removes the
    INS's own discretisation/IMU-sampling drift, reported as the second value = max ||δr(0)||).
    """
    from . import ins

    res = ins.fly(traj, model, np.stack([np.asarray(z_si, float), np.zeros(model.m)]),
                  alignment=alignment)
    pe = np.asarray(res.pos_err)
    return np.linalg.norm(pe[0] - pe[1], axis=-1), float(np.max(np.asarray(
        res.circular_error)[1]))


def _contributions(maps, k_epoch: int, z_si: np.ndarray) -> np.ndarray:
    """Signed share of each parameter in the error F_i z along its direction [m]."""
    cols = maps.F[k_epoch] * z_si[None, :]           # (2, m)
    e = cols.sum(axis=1)
    nrm = np.linalg.norm(e)
    return cols.T @ (e / nrm) if nrm > 0 else np.zeros(z_si.shape)


# ----------------------------------------------------------------------------- run

#: Files `tolsynth solve` writes (PNG names as in :func:`_make_plots`).
SOLVE_OUTPUTS = ("summary.json", "tolerances.csv", "tolerances.xlsx", "problem.toml",
                 "report.html", "error_vs_time.png", "cylinders.png", "projection.png",
                 "radii.png", "sources.png", "tolerances.png")


def problem_inputs(problem: Problem) -> list[Path]:
    """Every file a problem reads: the problem file itself and its trajectory files."""
    src = Path(problem.source)
    files = [src] if problem.source and not problem.source.startswith("<") else []
    return files + list(problem.trajectories.files)


def run(problem: Problem, out_dir: str | Path, quiet: bool = False, *, plots: bool | None = None,
        report: bool | None = None, verify: bool | None = None) -> dict:
    """Solve ``problem`` and write summary.json, tolerances.csv/.xlsx, PNG plots, report.html.

    ``plots``/``report``/``verify`` override the problem's [output] flags when not None.
    Returns the summary dict (also written to ``out_dir/summary.json``).

    Outputs are safe (:mod:`tolsynth.outputs`): the target is checked before anything is
    touched (never an input, never a file tolsynth did not write), the result is built in a
    temporary sibling directory and swapped in as a whole only after success. A solver
    failure (exit 3) removes the earlier result tolsynth wrote there, so nothing looks like
    the current success; an input error leaves the directory untouched.
    """
    from .errors import SolverError
    from .outputs import OutputDir

    target = OutputDir(out_dir, command="solve", inputs=problem_inputs(problem),
                       expected=SOLVE_OUTPUTS, marker="summary.json")
    target.check()
    stage = target.stage()
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="geo_mean is being approximated")
            summary = _run(problem, stage, quiet, plots, report, verify)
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
    return summary


def _run(problem: Problem, out_dir: str | Path, quiet: bool, plots: bool | None,
         report: bool | None, verify: bool | None) -> dict:
    """Solve ``problem`` and write summary.json, tolerances.csv/.xlsx, PNG plots, report.html.

    ``plots``/``report``/``verify`` override the problem's [output] flags when not None.
    Returns the summary dict (also written to ``out_dir/summary.json``).
    """
    from . import maps as mp
    from . import results as rs
    from . import solve

    do_plots = problem.output.plots if plots is None else plots
    do_report = problem.output.report if report is None else report
    do_verify = problem.output.verify if verify is None else verify
    out = Path(out_dir)          # an empty staging directory (see :func:`run`)
    out.mkdir(parents=True, exist_ok=True)
    clock = _Clock()
    model = problem.error_model()
    ms = problem.model

    with clock.step("flights"):
        trajs = load_flights(problem, quiet)
        check_epochs(problem, trajs)
    with clock.step("maps"):
        horizon = problem.tolerance.horizon_s
        cut = [t.until(horizon) if horizon is not None else t for t in trajs]
        maps = mp.compute_maps_many(cut, model, ms.alignment, ms.step, ms.equations,
                                    progress=not quiet)
        mapset = mp.MapSet.stack(maps, horizon, problem.tolerance.stride_s)
    reqs = build_requirements(problem)

    tasks: list[str] = []
    if problem.ball:
        tasks.append("ball")
    if problem.box is not None:
        tasks += [f"box_{o}" for o in problem.box.objectives]
    if problem.worst_case is not None:
        tasks.append("worst_case")
    if problem.ellipsoid:
        tasks.append("ellipsoid")
    # every epoch up to the horizon: the guarantee covers them all, not only the stride grid
    strided = bool(problem.tolerance.stride_s)
    mapset_all = mp.MapSet.stack(maps, horizon) if strided else mapset
    reqs_all = build_requirements(problem, stride=False) if strided else reqs

    def solver(task: str):
        if task == "ball":
            return lambda ms_, rq_: solve.ball(ms_, rq_, cross_check=problem.ball_cross_check)
        if task.startswith("box_"):
            return lambda ms_, rq_: _solve_box(solve, ms_, rq_, problem, task[4:])
        if task == "ellipsoid":
            return lambda ms_, rq_: solve.ellipsoid(ms_, rq_)
        assert problem.worst_case is not None
        spec = _si_vector(model, problem.worst_case.spec)
        return lambda ms_, rq_: _worst_case(solve, ms_, rq_, spec)

    results: dict[str, Any] = {}
    all_epochs: dict[str, dict] = {}
    bar = _bar(len(tasks), "solving", quiet)
    for task in tasks:
        bar.set_postfix_str(task)
        with clock.step(task):
            if task == "worst_case":       # exact and cheap: directly over every epoch
                results[task] = solver(task)(mapset_all, reqs_all)
            else:
                results[task] = solver(task)(mapset, reqs)
                if strided:
                    results[task], all_epochs[task] = certify_all_epochs(
                        task, results[task], solver(task), mapset_all, reqs_all)
        bar.update()
    bar.close()

    # ---- validity of the linearisation: the extreme points of every result, flown ----------
    from . import linearity

    extreme: dict[str, dict] = {}
    with clock.step("verify_extreme_points"):
        pts = {task: linearity.extreme_points(res, mapset_all, reqs_all)
               for task, res in results.items()}
        every = [p for task in results for p in pts[task]]      # one INS batch per flight
        flown = (linearity.fly_points(every, cut, model, reqs_all, ms.alignment, horizon)
                 if do_verify and every else None)
        start = 0
        for task, res in results.items():
            n = len(pts[task])
            mine = None if flown is None else (flown[0][start:start + n],
                                               flown[1][start:start + n])
            start += n
            extreme[task] = linearity.check(res, pts[task], cut, mapset_all, reqs_all,
                                            ms.alignment, horizon, fly=do_verify, flown=mine)

    summary: dict[str, Any] = {
        "problem": {"title": problem.title, "source": problem.source,
                    "model": list(model.names), "n_trajectories": len(trajs),
                    "trajectories": [t.name for t in trajs],
                    "tolerance": {"kind": problem.tolerance.kind,
                                  "radius_m": problem.tolerance.radius_m,
                                  "radius_table": [list(p) for p in problem.tolerance.radius_table],
                                  "horizon_s": horizon,
                                  "stride_s": problem.tolerance.stride_s},
                    "rho_star": (problem.tolerance.radius_m / earth.R_STAR
                                 if problem.tolerance.radius_m else None),
                    "n_epochs": len(mapset), "toml": problem.to_toml()},
    }
    for name, res in results.items():
        summary[name] = res.summary()
        if name in all_epochs:
            summary[name]["all_epochs_check"] = _jsonable(all_epochs[name])
        summary[name]["verify"] = extreme[name]
    box_names = [n for n in results if n.startswith("box_")]
    if box_names:
        summary["box"] = dict(summary[box_names[0]])
        summary["box"]["name"] = box_names[0]

    # ---- verification through the nonlinear INS (paper Fig. 3) -----------------------------
    curves: list[dict] = []
    by_name = {mp_.trajectory: (k, mp_) for k, mp_ in enumerate(maps)}
    combos: list[tuple[str, str, np.ndarray]] = []
    if "ball" in results:
        b = results["ball"]
        combos.append(("ball tangent point", b.trajectory, np.asarray(b.tangent_si)))
    if "worst_case" in results:
        w = results["worst_case"]
        combos.append(("worst vertex of the spec", w.trajectory, np.asarray(w.combination_si)))
    ver: dict[str, Any] = {}
    with clock.step("verify"):
        vbar = _bar(len(combos), "verify (nonlinear INS)", quiet or not do_verify)
        for label, tname, z in combos:
            if tname not in by_name:
                continue
            k, mk = by_name[tname]
            lin = _linear_curve(mk, z)
            c = {"label": label, "trajectory": tname, "t": mk.t, "linear": lin,
                 "z_si": z}
            if do_verify:
                ins_err, drift0 = _fly(cut[k], model, z, ms.alignment)
                c["ins"] = ins_err
                c["t_ins"] = np.asarray(cut[k].time - cut[k].time[0])
                ver[label] = {"trajectory": tname,
                              "linear_max_m": float(lin.max()),
                              "ins_max_m": float(np.max(ins_err)),
                              "ins_at_horizon_m": float(ins_err[-1]),
                              "ins_zero_error_drift_m": drift0,
                              "ins_imu_dt_s": float(np.median(np.diff(cut[k].time))),
                              "linear_at_horizon_m": float(lin[-1]),
                              "relative_difference_max": float(
                                  (np.max(ins_err) - lin.max()) / max(lin.max(), 1e-30))}
            curves.append(c)
            vbar.update()
        vbar.close()
    if extreme:
        ver["extreme_points"] = extreme
    if ver:
        summary["verify"] = ver

    # ---- tables, summary, plots, report ---------------------------------------------------
    with clock.step("tables"):
        if results:
            rs.write_tables(results, out)
    figures: dict[str, str] = {}
    if do_plots:
        with clock.step("plots"):
            figures = _make_plots(problem, model, maps, mapset, reqs, results, curves, out)
    summary["figures"] = figures
    summary["certificates"] = {n: r.certificate.to_dict() for n, r in results.items()
                               if getattr(r, "certificate", None) is not None}
    summary["timings"] = dict(clock.timings)
    summary["versions"] = versions()
    (out / "problem.toml").write_text(problem.to_toml())
    summary = _jsonable(summary)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    if do_report:
        from . import report as rp

        t0 = time.perf_counter()
        tables = {n: r.to_pandas() for n, r in results.items()}
        rp.write_report(summary, tables, out)
        summary["timings"]["report"] = round(time.perf_counter() - t0, 4)
        (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def _make_plots(problem: Problem, model: ErrorModel, maps: list, mapset: MapSet, reqs: Reqs,
                results: dict, curves: list[dict], out: Path) -> dict[str, str]:
    from . import plots, solve
    from .requirements import build_rows

    figs: dict[str, str] = {}
    tol = problem.tolerance
    names = list(model.names)
    disp_unit = [p.display_unit for p in model.params]
    # display value per κ unit: z_disp = κ / D · (SI → display)
    fac = np.array([units.from_si(1.0 / p.scale, p.display_unit, p.dimension)
                    for p in model.params])
    if curves:
        if tol.radius_table:
            tt = np.linspace(0.0, max(float(c["t"][-1]) for c in curves), 200)
            rr = np.array([tol.radius_at(x) for x in tt])
            radius: Any = rr
        else:
            tt, radius = None, tol.radius_m
        figs["error_vs_time"] = plots.error_vs_time(
            curves, out / "error_vs_time.png", radius_m=radius, radius_t=tt,
            horizon_s=tol.horizon_s,
            title=("Circular position error of the worst combinations" if tol.kind == "circular"
                   else "Position error norm of the worst combinations (square tolerance)")).name
    rows = build_rows(mapset, reqs)
    G = np.asarray(rows.G)
    if model.m == 3 and tol.kind == "circular":
        k_sel = np.flatnonzero(mapset.traj == 0)
        Nk = np.asarray(mapset.N)[k_sel]
        rho = np.array([tol.radius_at(float(x)) for x in mapset.t[k_sel]]) / earth.R_STAR
        figs["cylinders"] = plots.cylinders(
            Nk, mapset.t[k_sel], rho, out / "cylinders.png", scale=fac, unit=disp_unit[0],
            names=names, title=f"Cylinders ||N_i κ|| ≤ ρ*, {mapset.names[0]}").name
    # Monte-Carlo projection of Z with the box(es) and the ball (paper Fig. 2)
    rng = np.random.default_rng(12345)
    pts = sample_guaranteed_set(G, model.m, 4000 if model.m <= 6 else 3000, rng) * fac
    boxes = {n[4:]: np.asarray(r.halfwidth_kappa) * fac for n, r in results.items()
             if n.startswith("box_")}
    ball = (float(results["ball"].radius), fac) if "ball" in results else None
    pair = (0, 2) if model.m >= 3 else (0, 1)
    section = solve.section_2d(G, pair[0], pair[1]) * fac[list(pair)]
    section[~np.isfinite(section).all(axis=1)] = np.nan          # unbounded: not drawn
    figs["projection"] = plots.projection(pts, out / "projection.png", i=pair[0], j=pair[1],
                                          names=names, units=disp_unit, box=boxes or None,
                                          ball=ball, section=section).name
    if "ball" in results and len(mapset.names) > 1:
        per = results["ball"].per_trajectory
        labels = [n for n in mapset.names if n in per]
        radii = [float(per[n]["radius"]) if isinstance(per[n], dict) else float(per[n])
                 for n in labels]
        if radii:
            figs["radii"] = plots.radii_bars(np.array(radii), labels, out / "radii.png").name
    src = None
    if "worst_case" in results:
        w = results["worst_case"]
        src = ("worst vertex of the spec", w.trajectory, w.time_s, np.asarray(w.combination_si))
    elif "ball" in results:
        b = results["ball"]
        src = ("ball tangent point", b.trajectory, b.time_s, np.asarray(b.tangent_si))
    if src is not None:
        label, tname, t_s, z = src
        mk = next((m_ for m_ in maps if m_.trajectory == tname), None)
        if mk is not None:
            i = int(np.argmin(np.abs(mk.t - float(t_s))))
            contrib = _contributions(mk, i, z)
            figs["sources"] = plots.sources_bars(
                names, contrib, out / "sources.png",
                title=f"Most significant error sources: {label} ({tname}, t = {t_s:.0f} s)").name
    if boxes and problem.box is not None and problem.box.shape:
        ref = _si_vector(model, problem.box.shape, 1.0) * model.scale
        ratios = {n: np.asarray(results[f"box_{n}"].halfwidth_kappa) / ref for n in boxes}
        figs["tolerances"] = plots.tolerance_bars(names, ratios, out / "tolerances.png").name
    return figs


# ----------------------------------------------------------------------------- summary text

def format_summary(summary: dict) -> str:
    """Short human-readable digest of a summary dict (printed by ``tolsynth solve``)."""
    lines = [f"{summary['problem']['title']}"]
    p = summary["problem"]
    lines.append(f"  {p['n_trajectories']} trajectories, {p['n_epochs']} epochs, "
                 f"{len(p['model'])} parameters")
    if "ball" in summary:
        b = summary["ball"]
        lines.append(f"  ball: radius {b['radius']:.4g} (dimensionless), tangent at "
                     f"{b['trajectory']} t = {b['time_s']:.0f} s")
    for k, v in summary.items():
        if k.startswith("box_"):
            lines.append(f"  {k}: objective {v.get('objective_value', float('nan')):.4g}, "
                         f"gap {v['gap']:.2g}, max violation {v['max_violation']:.2g}, "
                         f"guaranteed {v.get('guaranteed')}")
    if "worst_case" in summary:
        w = summary["worst_case"]
        lines.append(f"  worst case of the spec: {w['max_error_m']:.1f} m at {w['trajectory']} "
                     f"t = {w['time_s']:.0f} s")
    for label, v in summary.get("verify", {}).items():
        if label == "extreme_points":
            for task, chk in v.items():
                r = chk["nonlinear_ratio_max"]
                lines.append(f"  linearisation {task}: {len(chk['points'])} extreme points, "
                             f"nonlinear INS {chk['nonlinear_check']}"
                             + (f" (max {r:.4f} × tolerance)" if r is not None else "")
                             + ("" if chk["within_validity"] else
                                ", OUTSIDE the linear model's validity limits"))
            continue
        lines.append(f"  verify {label}: nonlinear INS max {v['ins_max_m']:.1f} m vs linear "
                     f"{v['linear_max_m']:.1f} m")
    lines.append("  timings [s]: " + ", ".join(f"{k} {v:.1f}" for k, v in
                                               summary.get("timings", {}).items()))
    return "\n".join(lines)


# ----------------------------------------------------------------------------- other commands

def _model_from_arg(spec: str | None) -> ErrorModel:
    if spec is None:
        return ErrorModel.named("standard21")
    names = [s.strip() for s in spec.split(",") if s.strip()]
    if len(names) == 1:
        if names[0] in CATALOGUE:
            return ErrorModel(names)
        return ErrorModel.named(names[0])
    return ErrorModel(names)


def write_maps(traj_path: str | Path, out: str | Path, model: str = "standard21",
               alignment: str = "ground", step: str | None = None,
               equations: str = "complete", overwrite: bool = False) -> dict:
    """``tolsynth maps``: write t, F, N, params, V, A of one trajectory to ``out`` (.npz).

    ``out`` is written exactly as named (no ``.npz`` is appended), atomically, and never over
    the input or over a file tolsynth did not write unless ``overwrite``."""
    from . import maps as mp
    from .outputs import check_target, owned, write_file
    from .trajectory import read_trajectory

    outp = check_target(out, kind="file", inputs=[traj_path])
    if outp.exists() and not overwrite and not owned(outp.parent, outp.name, check_hash=True):
        raise InputError(f"--out {out}: the file exists and was not written by tolsynth (or "
                         "was changed since); refusing to overwrite it (remove it, choose "
                         "another name or add --overwrite)")
    em = _model_from_arg(model)
    traj = read_trajectory(traj_path)
    equations = mp.resolve_equations(equations)
    step = step or mp.default_step(equations)
    mk = mp.compute_maps(traj, em, alignment, step, equations)
    arrays = dict(t=np.asarray(mk.t), F=np.asarray(mk.F), N=np.asarray(mk.N),
                  params=np.array(em.names), V=np.asarray(mk.V), A=np.asarray(mk.A),
                  scale=em.scale, options=json.dumps({"alignment": alignment, "step": step,
                                                      "equations": equations,
                                                      "trajectory": str(traj_path)}))
    write_file(out, lambda fh: np.savez(fh, **arrays), command="maps", inputs=[traj_path],
               overwrite=True)
    return {"n": int(mk.t.shape[0]), "m": em.m, "model": em.label or ",".join(em.names),
            "step": step, "equations": equations}


def generate(count: int, seed: int, duration_s: float, dt_s: float, out: str | Path
             ) -> list[Path]:
    """``tolsynth generate``: synthetic flights → ``out/<name>.csv`` (the set replaces an
    earlier set this command wrote there as a whole; other files are never overwritten)."""
    from .flights import generate_set, write_set
    from .limits import check_synthetic_size
    from .outputs import OutputDir

    if dt_s > duration_s:
        raise InputError(f"--dt-s {dt_s:g} must not exceed --duration-s {duration_s:g}")
    check_synthetic_size(count, duration_s, dt_s, "--count/--duration-s/--dt-s")
    names = [f"synthetic_{k:03d}.csv" for k in range(count)]
    target = OutputDir(out, command="generate", expected=names)
    target.check()
    trajs = generate_set(count, seed, duration_s=duration_s, dt=dt_s)
    stage = target.stage()
    try:
        write_set(trajs, stage)
    except BaseException:
        target.abort()
        raise
    written = target.commit()
    return [Path(out) / n for n in written]


def parse_point(text: str, model: ErrorModel) -> np.ndarray:
    """``'nu0_1=0.01 deg/h, df0=50 ug'`` → z (m,) SI; unnamed parameters are 0; a group name
    sets all its members."""
    z = np.zeros(model.m)
    seen: set[str] = set()
    for item in [s for s in text.split(",") if s.strip()]:
        if "=" not in item:
            raise InputError(f"--point: expected NAME=VALUE UNIT, got {item.strip()!r}")
        name, val = (s.strip() for s in item.split("=", 1))
        if name in model.names:
            idx = [model.index(name)]
        elif name in GROUPS:
            idx = [i for i, n in enumerate(model.names) if n in GROUPS[name]]
            if not idx:
                raise InputError(f"--point: group '{name}' has no member in the model")
        else:
            raise InputError(f"--point: unknown parameter or group '{name}' (model: "
                             f"{', '.join(model.names)})")
        for i in idx:
            p = model.params[i]
            if p.name in seen:
                raise InputError(f"--point: parameter '{p.name}' given twice")
            seen.add(p.name)
            try:
                z[i] = units.parse_quantity(val, p.dimension, where=f"--point {name}")
            except UnitError:
                raise
    return z


def verify(problem: str | Path | Problem | None = None,
           trajectories: Sequence[str | Path] | None = None, point: str | None = None,
           spec_vertex: bool = False, ball_point: bool = False, radius_m: float | None = None,
           out_dir: str | Path | None = None, model: str | None = None,
           alignment: str | None = None, step: str | None = None, equations: str | None = None,
           quiet: bool = True) -> dict:
    """``tolsynth verify``: fly a combination through the nonlinear INS on each flight and
    compare with the linear model. Returns {'text', 'rows'}; writes verify.csv/.png to out_dir.
    """
    from . import maps as mp

    prob: Problem | None = None
    if problem is not None:
        prob = problem if isinstance(problem, Problem) else load_problem(problem)
        em = prob.error_model() if model is None else _model_from_arg(model)
        trajs = load_flights(prob, quiet)
        align = alignment or prob.model.alignment
        stp, eqs = step or prob.model.step, equations or prob.model.equations
        horizon = prob.tolerance.horizon_s
        radius = radius_m if radius_m is not None else prob.tolerance.radius_m
    else:
        from .trajectory import read_trajectory

        em = _model_from_arg(model)
        trajs = [read_trajectory(t) for t in trajectories or []]
        align, stp, eqs = alignment or "ground", step, equations or "complete"
        horizon, radius = None, radius_m
    cut = [t.until(horizon) if horizon is not None else t for t in trajs]
    maps = mp.compute_maps_many(cut, em, align, stp, eqs, progress=not quiet)
    combos: list[tuple[str, str | None, np.ndarray]] = []
    if point is not None:
        combos.append(("point", None, parse_point(point, em)))
    else:
        assert prob is not None
        from . import solve

        mapset = mp.MapSet.stack(maps, horizon, prob.tolerance.stride_s)
        reqs = build_requirements(prob)
        if spec_vertex:
            if prob.worst_case is None:
                raise ProblemError(f"{prob.source}: [worst_case] spec: missing (needed by "
                                   "--spec-vertex)")
            w = _worst_case(solve, mapset, reqs, _si_vector(em, prob.worst_case.spec))
            combos.append(("worst vertex of the spec", w.trajectory, np.asarray(w.combination_si)))
        else:
            b = solve.ball(mapset, reqs, cross_check=False)
            combos.append(("ball tangent point", b.trajectory, np.asarray(b.tangent_si)))
    rows: list[dict] = []
    curves: list[dict] = []
    lines = []
    for label, tname, z in combos:
        for k, mk in enumerate(maps):
            if tname is not None and mk.trajectory != tname:
                continue
            lin = _linear_curve(mk, z)
            ins_err, drift0 = _fly(cut[k], em, z, align)
            t = np.asarray(cut[k].time - cut[k].time[0])
            curves.append({"label": f"{label} on {mk.trajectory}", "t": mk.t, "linear": lin,
                           "ins": ins_err, "t_ins": t})
            lines.append(f"{label} on {mk.trajectory}: nonlinear INS max {ins_err.max():.1f} m "
                         f"(at {t[int(np.argmax(ins_err))]:.0f} s), linear model max "
                         f"{lin.max():.1f} m, at the end {ins_err[-1]:.1f} m / {lin[-1]:.1f} m "
                         f"(zero-error INS run drifts {drift0:.1f} m; subtracted)")
            step_s = max(1, int(round(300.0 / max(np.median(np.diff(t)), 1e-9))))
            lines.append("    time_s   INS_m   linear_m")
            for i in list(range(0, len(t), step_s)) + ([len(t) - 1] if (len(t) - 1) % step_s
                                                       else []):
                lines.append(f"  {t[i]:8.0f} {ins_err[i]:8.1f} {lin[i]:9.1f}")
                rows.append({"combination": label, "trajectory": mk.trajectory,
                             "time_s": float(t[i]), "ins_m": float(ins_err[i]),
                             "linear_m": float(lin[i])})
    if out_dir is not None:
        import pandas as pd

        from . import plots

        od = Path(out_dir)
        od.mkdir(parents=True, exist_ok=True)
        pd.DataFrame(rows).to_csv(od / "verify.csv", index=False)
        plots.error_vs_time(curves, od / "verify.png", radius_m=radius or 0.0,
                            horizon_s=horizon, title="Nonlinear INS vs linear model")
        if radius is None:
            pass
        lines.append(f"wrote {od / 'verify.csv'} and {od / 'verify.png'}")
    return {"text": "\n".join(lines), "rows": rows, "curves": curves}

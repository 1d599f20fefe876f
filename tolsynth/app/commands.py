"""Back ends of the CLI commands other than ``solve``: ``tolsynth maps`` (:func:`write_maps`),
``generate`` (:func:`generate`) and ``verify`` (:func:`verify`, with :func:`parse_point`).
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tolsynth.app.inputs import build_requirements, fly_combination, load_flights, si_vector
from tolsynth.app.problem import Problem, load_problem
from tolsynth.core import units
from tolsynth.core.errormodel import CATALOGUE, GROUPS, ErrorModel
from tolsynth.errors import InputError, ProblemError, UnitError
from tolsynth.synth.geometry import linear_curve

__all__ = ["write_maps", "generate", "verify", "parse_point"]

#: The one file ``generate --format parquet`` writes (every flight, a row group each).
PARQUET_SET = "flights.parquet"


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
               equations: str = "complete", overwrite: bool = False, quiet: bool = True
               ) -> dict:
    """``tolsynth maps``: write t, F, N, params, V, A of one trajectory to ``out`` (.npz).

    Parameters
    ----------
    traj_path
        The trajectory file.
    out
        The .npz to write, exactly as named (no ``.npz`` appended), atomically; never the
        input, nor a file tolsynth did not write unless ``overwrite``.
    model
        A model name or comma-separated parameter names.
    alignment
        ``'ground'`` or ``'none'``.
    step
        Integration of the error equations; None: the default of ``equations``.
    equations
        ``'complete'``, ``'paper'``, ``'corrected'`` or ``'printed'``.
    overwrite
        Replace a file tolsynth did not write.
    quiet
        False: the progress of the maps on stderr.

    Returns
    -------
    dict
        ``n`` (epochs), ``m`` (parameters), ``model``, ``step``, ``equations``.
    """
    from tolsynth.core import maps as mp
    from tolsynth.core.trajectory import read_trajectory
    from tolsynth.outputs import check_target, owned, write_file

    outp = check_target(out, kind="file", inputs=[traj_path])
    if outp.exists() and not overwrite and not owned(outp.parent, outp.name, check_hash=True):
        raise InputError(f"--out {out}: the file exists and was not written by tolsynth (or "
                         "was changed since); refusing to overwrite it (remove it, choose "
                         "another name or add --overwrite)")
    em = _model_from_arg(model)
    traj = read_trajectory(traj_path)
    equations = mp.resolve_equations(equations)
    step = step or mp.default_step(equations)
    mk = mp.compute_maps_many([traj], em, alignment, step, equations, progress=not quiet)[0]
    arrays = dict(t=np.asarray(mk.t), F=np.asarray(mk.F), N=np.asarray(mk.N),
                  params=np.array(em.names), V=np.asarray(mk.V), A=np.asarray(mk.A),
                  scale=em.scale, options=json.dumps({"alignment": alignment, "step": step,
                                                      "equations": equations,
                                                      "trajectory": str(traj_path)}))
    write_file(out, lambda fh: np.savez(fh, **arrays), command="maps", inputs=[traj_path],
               overwrite=True)
    return {"n": int(mk.t.shape[0]), "m": em.m, "model": em.label or ",".join(em.names),
            "step": step, "equations": equations}


def generate(count: int, seed: int, duration_s: float, dt_s: float, out: str | Path,
             profile: Any = "default", jobs: int | None = None, fmt: str = "csv"
             ) -> list[Path]:
    """``tolsynth generate``: synthetic flights → ``out/<name>.csv`` or ``flights.parquet``.

    The set replaces an earlier set this command wrote there as a whole; other files are
    never overwritten.

    Parameters
    ----------
    count, seed
        Number of flights and seed of the set (flight k depends only on seed, k, profile).
    duration_s, dt_s
        Flight length and sampling step, in s.
    out
        Output directory.
    profile
        Mission profile (:func:`tolsynth.sim.profiles.resolve_profile`: a name, a
        :class:`~tolsynth.sim.profiles.Profile` or an override table).
    jobs
        Worker processes (None: :func:`default_jobs`); the bytes do not depend on it.
    fmt
        ``'csv'`` (one file per flight) or ``'parquet'`` (one file, column ``flight``, one
        row group per flight).

    Returns
    -------
    list of Path
        The files written.
    """
    import shutil

    from tolsynth.core.trajset import write_trajectories_parquet
    from tolsynth.limits import check_generate_size
    from tolsynth.outputs import OutputDir
    from tolsynth.sim.profiles import resolve_profile

    prof = resolve_profile(profile, where="--profile")

    if fmt not in ("csv", "parquet"):
        raise InputError(f"--format {fmt!r}: must be 'csv' or 'parquet'")
    if dt_s > duration_s:
        raise InputError(f"--dt-s {dt_s:g} must not exceed --duration-s {duration_s:g}")
    # one flight at a time in memory: the total is bounded by the disk where the files go
    where = Path(os.path.abspath(out))
    while not where.exists() and where != where.parent:
        where = where.parent
    try:
        free: int | None = shutil.disk_usage(where).free
    except OSError:
        free = None
    check_generate_size(count, duration_s, dt_s, "--count/--duration-s/--dt-s", free)
    names = ([f"synthetic_{k:03d}.csv" for k in range(count)] if fmt == "csv"
             else [PARQUET_SET])
    target = OutputDir(out, command="generate", expected=names)
    target.check()
    import pandas  # noqa: F401 - the CSV writer's import, made once: forked workers inherit it

    stage = target.stage()
    try:
        member = {"seed": seed, "duration_s": duration_s, "dt": dt_s, "profile": prof}
        if fmt == "parquet":
            write_trajectories_parquet(_members_in_order(range(count), jobs, member),
                                       stage / PARQUET_SET, command="generate")
        else:
            _run_chunks(_write_members, range(count), jobs, stage=stage, member=member)
    except BaseException:
        target.abort()
        raise
    written = target.commit()
    return [Path(out) / n for n in written]


def _write_members(ks: Sequence[int], stage: Path, member: dict[str, Any]) -> None:
    """Flights k in ``ks`` (= generate_set(count, seed)[k]) written to ``stage``, each as
    soon as it is made: memory stays one flight per process whatever the count."""
    from tolsynth.sim.flights import generate_member, write_set

    for k in ks:
        write_set([generate_member(k=int(k), **member)], stage)


def _member(k: int, member: dict[str, Any]) -> Any:
    from tolsynth.sim.flights import generate_member

    return generate_member(k=int(k), **member)


def _members_in_order(ks: Sequence[int], jobs: int | None, member: dict[str, Any]) -> Any:
    """Flights k in ``ks``, in order, made by ``jobs`` worker processes (one at a time in
    this process for one job)."""
    jobs = min(int(jobs or default_jobs()), len(ks))
    if jobs <= 1:
        for k in ks:
            yield _member(k, member)
        return
    import functools
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(jobs, mp_context=_pool_context()) as pool:
        yield from pool.map(functools.partial(_member, member=member), ks, chunksize=4)


def _pool_context() -> Any:
    """The worker processes' start method: forked (they inherit the imports) on Linux when
    no thread but the main one is alive (a lock held by another thread at the fork would
    stay held in the child), else spawned."""
    import multiprocessing
    import sys
    import threading

    fork = sys.platform.startswith("linux") and threading.active_count() == 1
    return multiprocessing.get_context("fork" if fork else "spawn")


def default_jobs() -> int:
    """Usable cores (``os.process_cpu_count``, else the affinity mask, else ``cpu_count``)."""
    count = getattr(os, "process_cpu_count", None)
    if count is not None:
        return max(int(count() or 1), 1)
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except (AttributeError, OSError):
        return max(os.cpu_count() or 1, 1)


def _run_chunks(fn: Any, items: Sequence[int], jobs: int | None, **kw: Any) -> None:
    """``fn(chunk, **kw)`` over contiguous chunks of ``items`` (4 per worker, for balance):
    in this process for one job, else in a process pool of ``jobs`` workers (forked where
    that is safe, :func:`_pool_context`, else spawned). The first
    failure cancels the chunks not started and is raised here."""
    jobs = min(int(jobs or default_jobs()), len(items))
    if jobs <= 1:
        fn(items, **kw)
        return
    from concurrent.futures import FIRST_EXCEPTION, ProcessPoolExecutor, wait

    n_chunks = min(len(items), 4 * jobs)
    bounds = np.linspace(0, len(items), n_chunks + 1).round().astype(int)
    chunks = [items[a:b] for a, b in zip(bounds[:-1], bounds[1:], strict=True) if b > a]
    with ProcessPoolExecutor(max_workers=jobs, mp_context=_pool_context()) as pool:
        futures = [pool.submit(fn, c, **kw) for c in chunks]
        done, _ = wait(futures, return_when=FIRST_EXCEPTION)
        for f in futures:
            if f.done() and f.exception() is not None:
                for g in futures:
                    g.cancel()
                raise f.exception()  # type: ignore[misc]


def parse_point(text: str, model: ErrorModel) -> np.ndarray:
    """``'nu0_1=0.01 deg/h, df0=50 ug'`` → z (m,) SI.

    Parameters
    ----------
    text
        Comma-separated ``NAME=VALUE UNIT`` items; a group name sets all its members.
    model
        The model of z.

    Returns
    -------
    np.ndarray
        z, shape (m,), SI; unnamed parameters are 0.

    Raises
    ------
    InputError
        One line: empty text, an item without ``=``, an unknown name, a parameter given
        twice, or a bad unit.
    """
    z = np.zeros(model.m)
    seen: set[str] = set()
    items = [s for s in text.split(",") if s.strip()]
    if not items:
        raise InputError(f"--point {text!r}: no NAME=VALUE UNIT given (e.g. 'nu0_1=0.01 deg/h'"
                         "; the zero point is e.g. 'nu0=0')")
    for item in items:
        if "=" not in item:
            raise InputError(f"--point: expected NAME=VALUE UNIT, got {item.strip()!r}")
        name, val = (s.strip() for s in item.split("=", 1))
        try:
            idx = model.group_members(name)
        except InputError:
            if name in GROUPS:
                raise InputError(f"--point: group '{name}' has no member in the model"
                                 ) from None
            raise InputError(f"--point: unknown parameter or group '{name}' (model: "
                             f"{', '.join(model.names)})") from None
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


@dataclass
class _VerifySetup:
    """Flights (cut at the horizon), model and map options of a ``verify`` run."""

    prob: Problem | None
    em: ErrorModel
    cut: list
    align: str
    step: str | None
    equations: str
    horizon: float | None
    radius: float | None


def _verify_setup(problem, trajectories, model, alignment, step, equations, radius_m,
                  quiet) -> _VerifySetup:
    if problem is not None:
        prob = problem if isinstance(problem, Problem) else load_problem(problem)
        em = prob.error_model() if model is None else _model_from_arg(model)
        trajs = load_flights(prob, quiet)
        horizon = prob.tolerance.horizon_s
        cut = [t.until(horizon) if horizon is not None else t for t in trajs]
        return _VerifySetup(prob, em, cut, alignment or prob.model.alignment,
                            step or prob.model.step, equations or prob.model.equations,
                            horizon, radius_m if radius_m is not None else
                            prob.tolerance.radius_m)
    from tolsynth.core.trajectory import read_trajectory

    trajs = [read_trajectory(t) for t in trajectories or []]
    return _VerifySetup(None, _model_from_arg(model), trajs, alignment or "ground", step,
                        equations or "complete", None, radius_m)


def _verify_combination(vs: _VerifySetup, maps: list, point: str | None, spec_vertex: bool
                        ) -> tuple[str, str | None, np.ndarray]:
    """(label, trajectory or None for every flight, z SI) of the combination to fly: the
    ``--point``, the spec's worst vertex or the ball's tangent point."""
    from tolsynth.core import maps as mp

    if point is not None:
        return "point", None, parse_point(point, vs.em)
    prob = vs.prob
    assert prob is not None
    from tolsynth.synth import solve

    mapset = mp.MapSet.stack(maps, vs.horizon, prob.tolerance.stride_s)
    reqs = build_requirements(prob)
    if spec_vertex:
        if prob.worst_case is None:
            raise ProblemError(f"{prob.source}: [worst_case] spec: missing (needed by "
                               "--spec-vertex)")
        w = solve.worst_case(mapset, reqs, si_vector(vs.em, prob.worst_case.spec))
        return "worst vertex of the spec", w.trajectory, np.asarray(w.combination_si)
    b = solve.ball(mapset, reqs, cross_check=False)
    return "ball tangent point", b.trajectory, np.asarray(b.tangent_si)


def _fly_on(vs: _VerifySetup, k: int, mk, label: str, z: np.ndarray, rows: list[dict],
            curves: list[dict]) -> list[str]:
    """Fly z on flight k; append its curve and table rows; return the text lines."""
    lin = linear_curve(mk, z)
    ins_err, drift0 = fly_combination(vs.cut[k], vs.em, z, vs.align)
    t = np.asarray(vs.cut[k].time - vs.cut[k].time[0])
    curves.append({"label": f"{label} on {mk.trajectory}", "t": mk.t, "linear": lin,
                   "ins": ins_err, "t_ins": t})
    lines = [f"{label} on {mk.trajectory}: nonlinear INS max {ins_err.max():.1f} m "
             f"(at {t[int(np.argmax(ins_err))]:.0f} s), linear model max "
             f"{lin.max():.1f} m, at the end {ins_err[-1]:.1f} m / {lin[-1]:.1f} m "
             f"(zero-error INS run drifts {drift0:.1f} m; subtracted)",
             "    time_s   INS_m   linear_m"]
    step_s = max(1, int(round(300.0 / max(np.median(np.diff(t)), 1e-9))))
    for i in list(range(0, len(t), step_s)) + ([len(t) - 1] if (len(t) - 1) % step_s else []):
        lines.append(f"  {t[i]:8.0f} {ins_err[i]:8.1f} {lin[i]:9.1f}")
        rows.append({"combination": label, "trajectory": mk.trajectory,
                     "time_s": float(t[i]), "ins_m": float(ins_err[i]),
                     "linear_m": float(lin[i])})
    return lines


#: The files ``verify --out DIR`` writes (the first is the marker of a complete result).
VERIFY_OUTPUTS = ("verify.csv", "verify.png")


def _write_verify(od: Path, rows: list[dict], curves: list[dict], vs: _VerifySetup) -> None:
    """verify.csv and verify.png into the (staging) directory ``od``."""
    import pandas as pd

    from tolsynth.viz import plots

    pd.DataFrame(rows).to_csv(od / VERIFY_OUTPUTS[0], index=False)
    plots.error_vs_time(curves, od / VERIFY_OUTPUTS[1], radius_m=vs.radius or 0.0,
                        horizon_s=vs.horizon, title="Nonlinear INS vs linear model")


def verify(problem: str | Path | Problem | None = None,
           trajectories: Sequence[str | Path] | None = None, point: str | None = None,
           spec_vertex: bool = False, ball_point: bool = False, radius_m: float | None = None,
           out_dir: str | Path | None = None, model: str | None = None,
           alignment: str | None = None, step: str | None = None, equations: str | None = None,
           quiet: bool = True) -> dict:
    """``tolsynth verify``: fly a combination through the nonlinear INS and compare.

    Parameters
    ----------
    problem
        A problem (or its file): its flights, model and tolerance.
    trajectories
        Without a problem: trajectory files.
    point
        The combination, ``'NAME=VALUE UNIT, ...'`` (:func:`parse_point`).
    spec_vertex
        Fly the worst vertex of the problem's [worst_case] spec.
    ball_point
        Fly the ball's tangent point (the default without ``point``/``spec_vertex``).
    radius_m
        Tolerance radius drawn in the plot, in m (default the problem's).
    out_dir
        Write verify.csv/.png there (checked before any work).
    model, alignment, step, equations
        Override the problem's (or the defaults).
    quiet
        No progress on stderr.

    Returns
    -------
    dict
        ``text`` (console text), ``rows`` (table rows, m and s), ``curves`` (per flight).
    """
    from tolsynth.core import maps as mp

    vs = _verify_setup(problem, trajectories, model, alignment, step, equations, radius_m,
                       quiet)
    target = None
    if out_dir is not None:              # the same output checks as solve, before any work
        from tolsynth.outputs import OutputDir

        inputs = [Path(t) for t in trajectories or []]
        if vs.prob is not None:          # as runrecord.problem_inputs: file, flights, sheets
            if vs.prob.source and not vs.prob.source.startswith("<"):
                inputs.append(Path(vs.prob.source))
            inputs += list(vs.prob.trajectories.files) + list(vs.prob.spec_sheets)
        target = OutputDir(out_dir, command="verify", inputs=inputs,
                           expected=list(VERIFY_OUTPUTS), marker=VERIFY_OUTPUTS[0])
        target.check()
    if point is not None:
        parse_point(point, vs.em)        # refused before the maps are computed
    maps = mp.compute_maps_many(vs.cut, vs.em, vs.align, vs.step, vs.equations,
                                progress=not quiet)
    label, tname, z = _verify_combination(vs, maps, point, spec_vertex)
    rows: list[dict] = []
    curves: list[dict] = []
    lines: list[str] = []
    for k, mk in enumerate(maps):
        if tname is None or mk.trajectory == tname:
            lines += _fly_on(vs, k, mk, label, z, rows, curves)
    if target is not None:
        from tolsynth.outputs import staged

        with staged(target) as stage:
            _write_verify(stage, rows, curves, vs)
        od = Path(os.fspath(out_dir))
        lines.append(f"wrote {od / VERIFY_OUTPUTS[0]} and {od / VERIFY_OUTPUTS[1]}")
    return {"text": "\n".join(lines), "rows": rows, "curves": curves}

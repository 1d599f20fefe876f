"""One parser per table of a problem file, and :func:`parse_problem_fields` running them.

Each ``_parse_<table>`` takes the file's :class:`~tolsynth.app.problemcheck.Checker` and the
table as read and returns its frozen spec (:mod:`tolsynth.app.problemspec`); the
spec-like tables [box], [worst_case], [tighten] are parsed in :mod:`tolsynth.app.problembox`.
:func:`parse_problem_fields` runs them in order (the first error wins), checks across tables
and returns the fields of a :class:`tolsynth.app.problem.Problem`.
"""

from __future__ import annotations

import copy
import glob
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from tolsynth.app.problembox import parse_box, parse_tighten, parse_worst_case
from tolsynth.app.problemcheck import Checker, fmt_number, suggest, type_name
from tolsynth.app.problemhorizon import check_horizon
from tolsynth.app.problemspec import (
    ENGINES,
    EQUATIONS,
    KINDS,
    STEPS,
    ComputeSpec,
    ModelSpec,
    OutputSpec,
    RiskSpec,
    ToleranceSpec,
    TrajectorySpec,
)
from tolsynth.core import noise as noise_keys
from tolsynth.core import units
from tolsynth.core.errormodel import ALIGNMENTS, CATALOGUE, MODELS
from tolsynth.errors import InputError, ProblemError, UnitError

__all__ = ["parse_problem_fields"]


def parse_problem_fields(c: Checker, d: Mapping[str, Any], *, check_files: bool
                         ) -> dict[str, Any]:
    """The whole file: one parser per table, in this order (the first error wins), then the
    checks across tables (something to compute; horizon against the flights).

    Returns the keyword arguments of :class:`tolsynth.app.problem.Problem` (its ``data`` a
    normalised deep copy of ``d``); raises :class:`~tolsynth.errors.ProblemError`."""
    if not isinstance(d, Mapping):
        raise ProblemError(f"{c.source}: must be a TOML table, got {type_name(d)}")
    d = copy.deepcopy(dict(d))
    title = _parse_top(c, d)
    model = _parse_model(c, c.table(d, "model") or {})
    trajs = _parse_trajectories(c, c.table(d, "trajectories", required=True) or {})
    tol = _parse_tolerance(c, c.table(d, "tolerance", required=True) or {})
    ball_t = c.table(d, "ball")
    ball_cc = _parse_ball(c, ball_t) if ball_t is not None else False
    box_t = c.table(d, "box")
    box_t, noise_box = _split_noise_box(c, box_t)       # noise sources in [box]
    box = parse_box(c, box_t, model) if box_t is not None else None
    wc_t = c.table(d, "worst_case")
    wc = parse_worst_case(c, wc_t, model) if wc_t is not None else None
    ell = c.table(d, "ellipsoid") is not None          # [ellipsoid] takes no keys
    tg_t = c.table(d, "tighten")
    tg = parse_tighten(c, tg_t, model, wc) if tg_t is not None else None
    out = _parse_output(c, c.table(d, "output") or {})
    noise = _parse_noise(c, d, tol)
    if noise_box is not None and (noise is None or tol.confidence is None):
        raise c.fail("box", None, "noise sources in [box] (joint synthesis) need a [noise] "
                                  "table and [tolerance] confidence")
    if noise_box is not None and (tol.velocity_mps is not None or tol.tilt_rad is not None
                                  or tol.azimuth_rad is not None):
        raise c.fail("box", None, "noise sources in [box] (joint synthesis) apply to position "
                                  "tolerances only: remove velocity_mps, tilt_arcsec, "
                                  "azimuth_arcmin from [tolerance]")
    comp_t = c.table(d, "compute")
    comp = _parse_compute(c, comp_t) if comp_t is not None else None
    if ball_t is None and box is None and wc is None and not ell and tg is None:
        raise c.fail("", None, "nothing to compute: add at least one of the tables "
                               "[ball], [box], [worst_case], [ellipsoid], [tighten]")
    risk_t = c.table(d, "risk")
    risk = _parse_risk(c, risk_t, trajs) if risk_t is not None else None
    check_horizon(c, trajs, tol, check_files)
    return dict(source=c.source, title=title, trajectories=trajs, model=model,
                tolerance=tol, ball=ball_t is not None, ball_cross_check=ball_cc,
                box=box, worst_case=wc, ellipsoid=ell, output=out, data=d,
                base_dir=c.base, tighten=tg, spec_sheets=tuple(c.sheets), noise=noise,
                noise_box=noise_box, compute=comp, risk=risk)


def _parse_top(c: Checker, d: dict) -> str:
    """Top level: known tables only, ``title`` and ``description``; returns the title."""
    c.check_keys(d, "")
    title = d.get("title", Path(c.source).stem)
    if not isinstance(title, str):
        raise c.fail("", "title", f"must be a string, got {type_name(title)}")
    if "description" in d and not isinstance(d["description"], str):
        raise c.fail("", "description", "must be a string")
    return title


def _parse_ball(c: Checker, t: Mapping[str, Any]) -> bool:
    """[ball]: returns ``cross_check`` (the CVXPY free-centre check, default true)."""
    return c.boolean(t, "ball", "cross_check", True)


def _parse_model(c: Checker, t: Mapping[str, Any]) -> ModelSpec:
    params = t.get("parameters", "standard21")
    label: str | None
    if isinstance(params, str):
        if params not in MODELS:
            raise c.fail("model", "parameters", f"unknown model {params!r}"
                            f"{suggest(params, tuple(MODELS))} (known: {', '.join(MODELS)}, "
                            "or a list of parameter names)")
        names, label = MODELS[params], params
    elif isinstance(params, list):
        if not params:
            raise c.fail("model", "parameters", "empty list")
        for p in params:
            if not isinstance(p, str):
                raise c.fail("model", "parameters", f"names must be strings, got {p!r}")
            if p not in CATALOGUE:
                raise c.fail("model", "parameters", f"unknown parameter {p!r}"
                                f"{suggest(p, tuple(CATALOGUE))}")
        dup = [p for p in params if params.count(p) > 1]
        if dup:
            raise c.fail("model", "parameters", f"parameter {dup[0]!r} listed twice")
        names, label = tuple(params), None
    else:
        raise c.fail("model", "parameters", f"must be a model name or a list of "
                                               f"names, got {type_name(params)}")
    from tolsynth.core.maps import default_step, resolve_equations

    equations = resolve_equations(c.choice(t, "model", "equations", EQUATIONS, "complete"))
    step = c.choice(t, "model", "step", STEPS, default_step(equations))
    if step == "increments" and equations != "complete":
        raise c.fail("model", "step", f"'increments' integrates the complete model; "
                                         f"equations = '{equations}' use 'heun' or 'euler'")
    return ModelSpec(parameters=tuple(names), label=label,
                     alignment=c.choice(t, "model", "alignment", ALIGNMENTS, "ground"),
                     step=step, equations=equations)


def _trajectory_files(c: Checker, files: Any) -> TrajectorySpec:
    """[trajectories] files: paths or globs relative to the problem file, deduplicated."""
    if isinstance(files, str):
        files = [files]
    if not isinstance(files, list) or not files:
        raise c.fail("trajectories", "files", "must be a non-empty list of "
                                                 "paths or globs")
    out: list[Path] = []
    for f in files:
        if not isinstance(f, str):
            raise c.fail("trajectories", "files", f"entries must be strings, got {f!r}")
        pattern = Path(f) if Path(f).is_absolute() else c.base / f
        # a file of that exact name wins over a glob reading ('flight[1].csv');
        # the problem's directory is never read as a pattern ('[proj]/p.toml')
        if glob.has_magic(f) and not pattern.is_file():
            if Path(f).is_absolute():
                found = glob.glob(f)
            else:
                found = [str(c.base / h) for h in glob.glob(f, root_dir=c.base)]
            hits = sorted(Path(h) for h in found)
            hits = [h for h in hits if h.is_file()]
            if not hits:
                raise c.fail("trajectories", "files", f"glob {f!r} matches no file "
                                f"(relative to {c._base_name()})")
            out.extend(hits)
        else:
            if not pattern.is_file():
                raise c.fail("trajectories", "files", f"file {f!r} not found "
                                f"(relative to {c._base_name()})")
            out.append(pattern)
    seen: list[Path] = []
    resolved: set[Path] = set()
    for p in out:                  # the first of the names of one file (linear: a set)
        r = p.resolve()
        if r not in resolved:
            resolved.add(r)
            seen.append(p)
    return TrajectorySpec(files=tuple(seen))


def _parse_trajectories(c: Checker, t: Mapping[str, Any]) -> TrajectorySpec:
    has_f, has_s = "files" in t, "synthetic" in t
    if has_f == has_s:
        raise c.fail("trajectories", None, "give exactly one of 'files' (paths/globs) "
                                              "or 'synthetic' = {count, seed, duration_s}")
    if has_f:
        return _trajectory_files(c, t["files"])
    s = t["synthetic"]
    if not isinstance(s, dict):
        raise c.fail("trajectories", "synthetic", "must be a table {count, seed, "
                                                     "duration_s}")
    c.check_keys(s, "trajectories.synthetic")
    key = "trajectories"
    count = _synthetic_int(c, s, "count", minimum=1)
    seed = _synthetic_int(c, s, "seed", minimum=0)
    dur = _synthetic_number(c, s, "duration_s", required=True)
    assert dur is not None
    dt = _synthetic_number(c, s, "dt_s", required=False) or 1.0
    if dt > dur:
        raise c.fail(key, "synthetic.dt_s", f"must be <= duration_s ({fmt_number(dur)}), "
                                               f"got {fmt_number(dt)}")
    from tolsynth.errors import SizeError
    from tolsynth.limits import check_synthetic_size

    try:
        check_synthetic_size(count, dur, dt, "synthetic")
    except SizeError as exc:
        raise c.fail(key, "synthetic", str(exc).split(": ", 1)[1]) from None
    return TrajectorySpec(count=count, seed=seed, duration_s=dur, dt_s=dt,
                          profile=_synthetic_profile(c, s))


def _synthetic_profile(c: Checker, s: Mapping[str, Any]) -> Any:
    """[trajectories] synthetic.profile: a profile name or {base = NAME, field = value, ...}
    (:meth:`tolsynth.sim.profiles.Profile.from_dict`); None for the default profile."""
    if "profile" not in s:
        return None
    from tolsynth.sim.profiles import PROFILES, Profile

    v = s["profile"]
    where = f"{c.source}: [trajectories] synthetic.profile"
    if isinstance(v, str):
        if v not in PROFILES:
            raise c.fail("trajectories", "synthetic.profile", f"unknown profile {v!r}"
                         f"{suggest(v, tuple(PROFILES))} (known: {', '.join(PROFILES)})")
        prof = PROFILES[v]
    elif isinstance(v, dict):
        try:
            prof = Profile.from_dict(v, where=where)
        except InputError as exc:
            raise ProblemError(str(exc)) from None
    else:
        raise c.fail("trajectories", "synthetic.profile", "must be a profile name "
                     f"({', '.join(PROFILES)}) or a table {{base = NAME, field = value, ...}}, "
                     f"got {type_name(v)}")
    return None if prof == PROFILES["default"] else prof


def _synthetic_int(c: Checker, s: Mapping[str, Any], k: str, minimum: int) -> int:
    if k not in s:
        raise c.fail("trajectories", f"synthetic.{k}", "missing (required)")
    v = s[k]
    if isinstance(v, bool) or not isinstance(v, int):
        raise c.fail("trajectories", f"synthetic.{k}",
                        f"must be an integer, got {type_name(v)} {v!r}")
    if v < minimum:
        raise c.fail("trajectories", f"synthetic.{k}", f"must be >= {minimum}, got {v}")
    return v


def _synthetic_number(c: Checker, s: Mapping[str, Any], k: str, required: bool) -> float | None:
    return c.number({f"synthetic.{k}": s[k]} if k in s else {}, "trajectories",
                       f"synthetic.{k}", required=required, time=True)


def _radius_table(c: Checker, rt: Any) -> list[tuple[float, float]]:
    """[tolerance] radius_table: [[t_s, R_m], ...], times increasing strictly."""
    table: list[tuple[float, float]] = []
    if not isinstance(rt, list) or not rt:
        raise c.fail("tolerance", "radius_table", "must be a non-empty list of "
                                                     "[t_s, R_m] pairs")
    for k, row in enumerate(rt):
        ok = (isinstance(row, list) and len(row) == 2 and all(
            isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
            for x in row))
        if not ok:
            raise c.fail("tolerance", f"radius_table[{k}]",
                            f"must be a pair [t_s, R_m] of numbers, got {row!r}")
        tk, rk = float(row[0]), float(row[1])
        if tk < 0:
            raise c.fail("tolerance", f"radius_table[{k}]",
                            f"time must be >= 0, got {fmt_number(tk)}")
        if rk <= 0:
            raise c.fail("tolerance", f"radius_table[{k}]",
                            f"radius must be > 0, got {fmt_number(rk)}")
        c.radius_range(rk, f"radius_table[{k}]")
        if table and tk <= table[-1][0]:
            raise c.fail("tolerance", f"radius_table[{k}]",
                            "times must increase strictly")
        table.append((tk, rk))
    return table


def _parse_tolerance(c: Checker, t: Mapping[str, Any]) -> ToleranceSpec:
    kind = c.choice(t, "tolerance", "kind", KINDS, "circular")
    table: list[tuple[float, float]] = []
    if "radius_table" in t:
        if "radius_m" in t:
            raise c.fail("tolerance", "radius_table", "give either radius_m or "
                                                         "radius_table, not both")
        table = _radius_table(c, t["radius_table"])
        radius = None
    else:
        radius = c.number(t, "tolerance", "radius_m", required=True, length=True)
        assert radius is not None
        c.radius_range(radius, "radius_m")
    horizon = c.number(t, "tolerance", "horizon_s", time=True)
    stride = c.number(t, "tolerance", "stride_s", default=10.0, time=True)
    assert stride is not None
    if horizon is not None and stride > horizon:
        raise c.fail("tolerance", "stride_s", f"must be <= horizon_s ({fmt_number(horizon)}), "
                                                 f"got {fmt_number(stride)}")
    vel = c.number(t, "tolerance", "velocity_mps")
    tilt = c.number(t, "tolerance", "tilt_arcsec")
    az = c.number(t, "tolerance", "azimuth_arcmin")
    conf = c.number(t, "tolerance", "confidence")
    if conf is not None and not conf < 1.0:
        raise c.fail("tolerance", "confidence", f"must be a probability in (0, 1), got "
                                                   f"{fmt_number(conf)}")
    return ToleranceSpec(kind=kind, radius_m=radius, horizon_s=horizon, stride_s=stride,
                         radius_table=tuple(table), velocity_mps=vel,
                         tilt_rad=None if tilt is None else tilt * units.ARCSEC,
                         azimuth_rad=None if az is None else az * units.ARCSEC * 60.0,
                         confidence=conf)


def _split_noise_box(c: Checker, t: Mapping[str, Any] | None
                     ) -> tuple[Mapping[str, Any] | None, dict | None]:
    """[box] without its noise-source entries (``gyro_arw``, ``accel_vrw``,
    ``gyro_bias_instability``, ``accel_bias_instability`` in shape/caps/floors/fixed) and
    those entries in SI ({key: {source: value}}; None when there are none)."""
    if t is None:
        return None, None
    rest = dict(t)
    found: dict[str, dict[str, float]] = {}
    for key in ("shape", "caps", "floors", "fixed"):
        v = t.get(key)
        if not isinstance(v, dict) or not any(s in v for s in noise_keys.SOURCES):
            continue
        rest[key] = {k: x for k, x in v.items() if k not in noise_keys.SOURCES}
        if not rest[key]:
            del rest[key]
        for s in noise_keys.SOURCES:
            if s not in v:
                continue
            dim = noise_keys.DISPLAY[s][1]
            try:
                si = units.parse_quantity(v[s], dim, where=f"{c.source}: [box] {key}.{s}")
            except UnitError as exc:
                raise ProblemError(str(exc)) from None
            if si < 0 or (si == 0 and key in ("shape", "caps")):
                raise c.fail("box", f"{key}.{s}", f"must be > 0, got {v[s]!r}")
            found.setdefault(key, {})[s] = si
    return rest, (found or None)


def _parse_noise(c: Checker, d: Mapping[str, Any], tol: ToleranceSpec) -> Any:
    """[noise] (random sensor errors) → :class:`tolsynth.core.noise.NoiseModel` or None; checks it
    against [tolerance] confidence (which needs [noise])."""
    t = c.table(d, "noise")
    if t is None:
        if tol.confidence is not None:
            raise c.fail("tolerance", "confidence", "needs a [noise] table (the random "
                                                       "sensor errors)")
        return None
    return noise_keys.parse_noise(t, f"{c.source}: [noise]")


def _parse_output(c: Checker, t: Mapping[str, Any]) -> OutputSpec:
    d = t.get("dir", f"out/{Path(c.source).stem.strip('<>') or 'problem'}")
    if not isinstance(d, str) or not d:
        raise c.fail("output", "dir", f"must be a non-empty string, got {d!r}")
    p = Path(d)
    return OutputSpec(dir=p if p.is_absolute() else c.base / p,
                      plots=c.boolean(t, "output", "plots", True),
                      report=c.boolean(t, "output", "report", True),
                      verify=c.boolean(t, "output", "verify", True))


def _parse_compute(c: Checker, t: Mapping[str, Any]) -> ComputeSpec:
    """[compute]: engine, scheduler address, workers, persist, chunking (:class:`ComputeSpec`)."""
    engine = c.choice(t, "compute", "engine", ENGINES, "local")
    sched = t.get("scheduler")
    if sched is not None:
        if not isinstance(sched, str) or not sched.strip():
            raise c.fail("compute", "scheduler", f"must be an address 'tcp://host:port', got "
                                                 f"{type_name(sched)} {sched!r}")
        if "://" not in sched or not sched.rsplit(":", 1)[-1].isdigit():
            raise c.fail("compute", "scheduler", f"must be an address 'tcp://host:port' "
                                                 f"(with a port), got {sched!r}")
        if engine != "dask":
            raise c.fail("compute", "scheduler", "only with engine = \"dask\"")

    def count(key: str, default: int, minimum: int) -> int:
        v = t.get(key, default)
        if isinstance(v, bool) or not isinstance(v, int) or v < minimum:
            raise c.fail("compute", key, f"must be an integer >= {minimum}, got {v!r}")
        return int(v)

    persist = t.get("persist")
    if persist is not None and not isinstance(persist, bool) and persist not in ("disk",
                                                                                 "auto"):
        raise c.fail("compute", "persist", f'must be true, false, "disk" or "auto", got '
                                           f"{type_name(persist)} {persist!r}")
    timeout = c.number(t, "compute", "timeout_s", default=10.0)
    return ComputeSpec(engine=engine, scheduler=sched, workers=count("workers", 2, 1),
                       persist=persist, chunk_flights=count("chunk_flights", 8, 1),
                       memory_epochs=count("memory_epochs", 0, 0),
                       candidates_per_flight=count("candidates_per_flight", 4, 1),
                       timeout_s=float(timeout if timeout is not None else 10.0))


def _parse_risk(c: Checker, t: Mapping[str, Any], trajs: TrajectorySpec) -> RiskSpec:
    """[risk]: β in (0, 1), optional ε target in (0, 1), flight budget, discarding."""
    beta = c.number(t, "risk", "beta", default=1e-6)
    assert beta is not None
    if not 0.0 < beta < 1.0:
        raise c.fail("risk", "beta", f"must be in (0, 1), got {fmt_number(beta)}")
    target = t.get("epsilon_target")
    if target is not None:
        target = c.number(t, "risk", "epsilon_target", positive=False)
        assert target is not None
        if not 0.0 < target < 1.0:
            raise c.fail("risk", "epsilon_target", f"must be in (0, 1), got {fmt_number(target)}")
        if not trajs.synthetic:
            raise c.fail("risk", "epsilon_target", "needs synthetic flights ([trajectories] "
                                                   "synthetic): recorded flights cannot be "
                                                   "drawn in more batches")

    def count(key: str, minimum: int) -> int | None:
        v = t.get(key)
        if v is None:
            return None
        if isinstance(v, bool) or not isinstance(v, int) or v < minimum:
            raise c.fail("risk", key, f"must be an integer >= {minimum}, got {v!r}")
        return int(v)

    max_flights = count("max_flights", 1)
    if max_flights is not None and target is None:
        raise c.fail("risk", "max_flights", "only with epsilon_target (the most flights the "
                                            "batches may draw)")
    if max_flights is not None and trajs.count is not None and max_flights < trajs.count:
        raise c.fail("risk", "max_flights", f"must be >= the synthetic count "
                                            f"({trajs.count}), got {max_flights}")
    discard = count("discard", 0) or 0
    if trajs.count is not None and discard >= trajs.count:
        raise c.fail("risk", "discard", f"must be < the number of flights ({trajs.count}), "
                                        f"got {discard}")
    support = c.choice(t, "risk", "support", ("exact", "bound"), "exact")
    return RiskSpec(beta=float(beta), epsilon_target=target, max_flights=max_flights,
                    discard=discard, support=support)

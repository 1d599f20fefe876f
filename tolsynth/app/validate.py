"""``tolsynth validate RESULT_DIR FLIGHTS…``: every result of a solve checked exactly, at
every epoch, on flights it has not seen.

The result directory holds ``summary.json`` (the results, in κ-space) and
``problem.toml`` (model, alignment, integration step, equations, tolerance, horizon,
compute engine, random errors). Each new flight is read (any readable trajectory format),
its maps made with the result's model up to the result's horizon and every result's exact
ratio error/tolerance taken over all its epochs (:mod:`tolsynth.synth.checks`); with random
errors ([noise]) at ``[tolerance] confidence`` p the ratio is the constant part against
R_i − r_i, each epoch's random radius at p made from the new flight's own covariance, and a
flight whose random part alone reaches R fails at p whatever the constant errors (ratio
+inf, ``random_alone_exceeds``) — flight by flight
on the local engine (one flight's maps in memory at a time), on the problem's compute
engine when it had ``[compute]``.

Per result: v violating flights of M, the rate v/M with its one-sided Clopper–Pearson
bounds at 1 − β, and whether it *contradicts* the certificate ε of the solve: the
certificate says V ≤ ε; M fresh flights contradict it when even the lower bound of the
violation rate exceeds ε (P{Bin(M, ε) ≥ v} < β). Exit code :data:`EXIT_CONTRADICTED` when
any result is contradicted.
"""

from __future__ import annotations

import glob
import json
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tolsynth.errors import InputError
from tolsynth.synth import scenario
from tolsynth.synth.checks import GUARANTEE_TOL

__all__ = ["validate", "format_validation", "EXIT_CONTRADICTED", "result_probes"]

#: Exit code of ``tolsynth validate`` when fresh flights contradict a certificate (0: all
#: consistent; 2: bad input; 3: solver failure; 1: unexpected error).
EXIT_CONTRADICTED = 4
#: Worst flights listed per result on the console.
WORST_SHOWN = 5


@dataclass(frozen=True)
class _Saved:
    """What a result directory holds: its summary, its problem table, where it is."""

    summary: dict
    problem: dict
    directory: Path


def _load(result_dir: str | Path) -> _Saved:
    d = Path(result_dir)
    if d.is_file() and d.name == "summary.json":
        d = d.parent
    s_path, p_path = d / "summary.json", d / "problem.toml"
    if not d.is_dir():
        raise InputError(f"{d}: no such result directory")
    if not s_path.is_file():
        raise InputError(f"{d}: no summary.json (not a result directory of 'tolsynth solve')")
    try:
        summary = json.loads(s_path.read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"{s_path}: not a readable summary ({exc})") from None
    if not isinstance(summary, dict) or "problem" not in summary:
        raise InputError(f"{s_path}: not a summary of 'tolsynth solve' (no 'problem' key)")
    if not p_path.is_file():
        raise InputError(f"{d}: no problem.toml (the solve's model and tolerance)")
    try:
        problem = tomllib.loads(p_path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise InputError(f"{p_path}: not readable TOML ({exc})") from None
    return _Saved(summary, problem, d)


def _vector(saved: dict, names: list[str], key: str, where: str) -> np.ndarray:
    v = saved.get(key)
    if isinstance(v, dict):
        missing = [n for n in names if n not in v or v[n] is None]
        if missing:
            raise InputError(f"{where}: {key}: no value for {', '.join(missing)}")
        return np.array([float(v[n]) for n in names])
    if isinstance(v, list) and len(v) == len(names):
        return np.array([float(x) for x in v])
    raise InputError(f"{where}: {key}: missing or not one value per parameter")


def result_probes(summary: dict, where: str = "summary.json") -> dict[str, tuple]:
    """The probe of every result in a summary (κ-space, dimensionless).

    Parameters
    ----------
    summary
        A summary.json dict; vectors in the parameter order of ``problem.model`` (m).
    where
        The summary's name for error messages.

    Returns
    -------
    dict of str to tuple
        {result name: probe}: ball ``('ball', r)``, boxes and tighten ``('box', h)`` with
        h of shape (m,), the worst case of a spec ``('box', |vertex|)`` /
        ``('ball', r)`` / ``('point', κ)``, the ellipsoid ``('ellipsoid', X)`` with X of
        shape (m, m).

    Raises
    ------
    InputError
        A vector or matrix of the wrong size, or no result to validate.
    """
    names = list(summary["problem"]["model"])
    probes: dict[str, tuple] = {}
    for name, v in summary.items():
        if not isinstance(v, dict):
            continue
        here = f"{where}: {name}"
        if name == "ball" and "radius" in v:
            probes[name] = ("ball", float(v["radius"]))
        elif (name.startswith("box_") or name == "tighten") and "halfwidth_dimensionless" in v:
            probes[name] = ("box", _vector(v, names, "halfwidth_dimensionless", here))
        elif name == "worst_case" and "combination_dimensionless" in v:
            comb = _vector(v, names, "combination_dimensionless", here)
            kind = v.get("spec_kind", "box")
            probes[name] = (("box", np.abs(comb)) if kind == "box" else
                            ("ball", float(np.linalg.norm(comb))) if kind == "ball" else
                            ("point", comb))
        elif name == "ellipsoid" and "shape_dimensionless" in v:
            X = np.asarray(v["shape_dimensionless"], float)
            if X.shape != (len(names), len(names)):
                raise InputError(f"{here}: shape_dimensionless must be {len(names)} × "
                                 f"{len(names)}, got {X.shape}")
            probes[name] = ("ellipsoid", X)
    if not probes:
        raise InputError(f"{where}: no result to validate (ball, box, tighten, worst case, "
                         "ellipsoid)")
    return probes


def _flight_files(flights: list[str]) -> list[Path]:
    files: list[Path] = []
    for f in flights:
        hits = sorted(glob.glob(f)) if any(ch in f for ch in "*?[") else [f]
        if not hits:
            raise InputError(f"{f}: no file matches")
        for h in hits:
            p = Path(h)
            if not p.is_file():
                raise InputError(f"{p}: no such flight file")
            files.append(p.resolve())
    if not files:
        raise InputError("validate: no flights given")
    return files


def _problem(saved: _Saved, files: list[Path], synthetic: dict | None = None):
    """The solve's problem with the new flights (model, tolerance, horizon, engine; the
    flights' horizon checked against each file); ``synthetic`` {count, seed}: flights of
    the solve's own synthetic kind (its duration, step and profile) instead of files."""
    from tolsynth.app.problem import Problem

    d = {k: v for k, v in saved.problem.items()
         if k in ("title", "model", "tolerance", "compute", "noise")}
    if synthetic is not None:
        base = dict((saved.problem.get("trajectories") or {}).get("synthetic") or {})
        horizon = (saved.problem.get("tolerance") or {}).get("horizon_s")
        base.setdefault("duration_s", horizon)
        if base.get("duration_s") is None:
            raise InputError(f"{saved.directory}: --count needs a horizon or the solve's "
                             "synthetic flights (their duration)")
        base.update(synthetic)
        d["trajectories"] = {"synthetic": base}
    else:
        d["trajectories"] = {"files": [str(f) for f in files]}
    d["ball"] = {}
    d.setdefault("compute", {"engine": "local", "chunk_flights": 1})   # flight by flight
    if "noise" in d:
        # at a confidence level each flight's rows are reduced by its own random radius,
        # which a chunk does only when none of its flights' random part reaches R alone
        d["compute"] = dict(d["compute"], chunk_flights=1)
    return Problem.from_dict(d, source=str(saved.directory / "problem.toml"),
                             base_dir=Path.cwd())


def validate(result_dir: str | Path, flights: list[str], *, beta: float | None = None,
             synthetic: dict | None = None) -> dict[str, Any]:
    """Check every result of ``result_dir`` exactly, at every epoch, on new flights.

    Parameters
    ----------
    result_dir
        A solve's output directory (``summary.json`` and ``problem.toml``).
    flights
        Trajectory files (paths or globs); ignored with ``synthetic``.
    beta
        Confidence parameter of the Clopper–Pearson bounds, in (0, 1); None: the
        solve's ``risk.beta`` or 1e-6.
    synthetic
        ``{"count": N, "seed": S}``: N flights of the solve's own synthetic kind (its
        duration, step and profile) instead of files.

    Returns
    -------
    dict
        The report (``--json``): ``flights`` (M), ``beta``, ``result_dir``,
        ``consistent`` and ``results`` {name: {``violating_flights``, ``rate``,
        ``rate_upper``, ``rate_lower``, ``epsilon`` (None without a certificate),
        ``consistent``, ``certified``, ``max_ratio``, ``per_flight`` {stem:
        {``violates``, ``ratio``, ``time_s`` (s), ``random_alone_exceeds``}}}} (the ratio of
        a flight whose random part alone reaches R, and then ``max_ratio``, is None).

    Raises
    ------
    InputError
        Missing or inconsistent result files, no flights, bad flights, or ``beta`` outside
        (0, 1).
    """
    from tolsynth.app.fleet import flight_source
    from tolsynth.compute.engine import make_engine

    saved = _load(result_dir)
    probes = result_probes(saved.summary, str(saved.directory / "summary.json"))
    files = [] if synthetic is not None else _flight_files(list(flights))
    problem = _problem(saved, files, synthetic)
    if list(problem.error_model().names) != list(saved.summary["problem"]["model"]):
        raise InputError(f"{saved.directory}: problem.toml and summary.json name different "
                         "parameters")
    risk = saved.summary.get("risk") if isinstance(saved.summary.get("risk"), dict) else {}
    if beta is None:
        beta = float(risk.get("beta", 1e-6))
    if not 0.0 < beta < 1.0:
        raise InputError(f"validate: --beta must be in (0, 1), got {beta:g}")
    src = flight_source(problem)
    c = problem.compute
    assert c is not None
    engine = make_engine(c.engine, scheduler=c.scheduler, workers=c.workers, persist=False,
                         timeout_s=c.timeout_s)
    names = list(probes)
    try:
        engine.open(src, c.chunk_flights)
        ratio, time = engine.flight_max([probes[n] for n in names])
    finally:
        engine.close()
    stems = [f.stem for f in files] if files else list(src.names)
    if len(set(stems)) != len(stems):
        stems = [f"{s}_{k}" for k, s in enumerate(stems)]
    m = len(stems)
    out: dict[str, Any] = {"flights": m, "beta": beta, "result_dir": str(saved.directory),
                           "results": {}}
    for i, name in enumerate(names):
        cert = risk.get(name) if isinstance(risk.get(name), dict) else None
        eps = float(cert["epsilon"]) if cert and cert.get("epsilon") is not None else None
        out["results"][name] = _result_record(ratio[i], time[i], stems, eps, beta)
    out["consistent"] = all(r["consistent"] for r in out["results"].values())
    return out


def _result_record(ratio: np.ndarray, time: np.ndarray, stems: list[str], eps: float | None,
                   beta: float) -> dict[str, Any]:
    """One result's validation (:func:`validate`'s ``results`` entry) from its per-flight
    ratios (M,) and their times (M,) [s], its certificate ε (None: none) and β."""
    m = len(stems)
    viol = ratio > 1.0 + GUARANTEE_TOL
    v = int(viol.sum())
    lower = scenario.binomial_lower(m, v, beta)
    return {"violating_flights": v, "rate": v / m,
            "rate_upper": scenario.binomial_upper(m, v, beta), "rate_lower": lower,
            "epsilon": eps, "consistent": bool(eps is None or lower <= eps),
            "certified": eps is not None, "max_ratio": _finite(np.max(ratio)),
            "per_flight": {s: {"violates": bool(viol[k]), "ratio": _finite(ratio[k]),
                               "time_s": float(time[k]),
                               "random_alone_exceeds": bool(np.isposinf(ratio[k]))}
                           for k, s in enumerate(stems)}}


def _finite(x: float) -> float | None:
    """``x`` as a float, None for +inf (a flight whose random part alone reaches R)."""
    return None if np.isposinf(x) else float(x)


def format_validation(rep: dict[str, Any]) -> str:
    """The console text of a validation: one line per result, its worst flights.

    Parameters
    ----------
    rep
        The dict :func:`validate` returns.

    Returns
    -------
    str
        A heading, two lines per result and the overall verdict (no trailing newline).
    """
    m, beta = rep["flights"], rep["beta"]
    lines = [f"validate {rep['result_dir']} on {m} new flights (confidence 1 − {beta:.3g})"]
    for name, r in rep["results"].items():
        eps = r["epsilon"]
        if eps is None:
            verdict = "no risk certificate in the result (solve with [risk])"
        elif r["consistent"]:
            verdict = f"consistent with the certificate ε = {eps:.3g}"
        else:
            verdict = (f"CONTRADICTS the certificate ε = {eps:.3g} (the rate is at least "
                       f"{r['rate_lower']:.3g})")
        lines.append(f"{name}: {r['violating_flights']} of {m} flights violate (rate "
                     f"{r['rate']:.3g}, at most {r['rate_upper']:.3g}); {verdict}")
        worst = sorted(r["per_flight"].items(), key=lambda kv: -(
            np.inf if kv[1]["ratio"] is None else kv[1]["ratio"]))[:WORST_SHOWN]
        lines.append("  worst flights: " + ", ".join(
            f"{s} {_ratio_text(f)} at t = {f['time_s']:.0f} s" for s, f in worst))
    lines.append("all results consistent" if rep["consistent"] else
                 "a certificate is contradicted by the new flights")
    return "\n".join(lines)


def _ratio_text(flight: dict[str, Any]) -> str:
    """A flight's ratio on the console (the random part alone reaching R named)."""
    if flight["ratio"] is None:
        return "random part alone exceeds R"
    return f"{flight['ratio']:.3f}×"

"""The out-of-sample risk stage of a solve (``[risk]``): every result's certificate
(:mod:`tolsynth.synth.risk`) into summary.json ``risk``, the flight batches of an
``epsilon_target``, and the ε-against-N table of the report.

In memory the per-flight ratios come from the all-epoch map set and a result is re-solved
on a subset of flights by the same task (stride grid, then certified on every epoch). On a
compute engine the per-flight maxima come from the engine (exact, every epoch of every
flight) and re-solves use the candidate epochs of the kept flights: a relaxation, so a
removal that does not change the objective there does not change it at all, and one that
does is counted as a support flight (safe).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from tolsynth.app.problem import Problem
from tolsynth.app.tasks import Task
from tolsynth.synth import risk as rk

__all__ = ["certify", "next_count", "fleet_ratios"]

def _memory_resolver(task: Task, data: Any) -> rk.Resolver:
    """Solve ``task`` again on the flights of a mask, as the pipeline does (stride grid,
    then every epoch)."""
    from tolsynth.app.tasks import certify_all_epochs

    def resolve(mask: np.ndarray) -> Any:
        grid = data.mapset.flights(mask)
        if not data.strided:
            return task.solve(grid, data.reqs_all)
        res = task.solve(grid, data.reqs)
        res, _ = certify_all_epochs(res, task.solve, data.mapset_all.flights(mask),
                                    data.reqs_all)
        return res
    return resolve


def _candidate_resolver(task: Task, data: Any) -> rk.Resolver:
    """Solve ``task`` on the candidate epochs (all-epoch map set S of a streamed solve) of
    the flights of a mask."""
    def resolve(mask: np.ndarray) -> Any:
        return task.solve(data.mapset_all.flights(mask), data.reqs_all)
    return resolve


def fleet_ratios(engine: Any, names: tuple[str, ...], known: list | tuple = ()
                 ) -> Callable[[Any], rk.FlightRatios]:
    """Per-flight ratios of a result from a compute engine's exact per-flight maxima.

    ``known`` (probe, ratio (n,), time_s (n,)) maxima already made on every epoch of every
    flight (the final check's, :attr:`tolsynth.app.fleet.FleetRun.maxima`): a result whose
    probe is one of them takes those, without another pass over the maps.
    """
    from tolsynth.app.fleet import result_probe
    from tolsynth.compute.reduce import same_probe

    def lookup(probe: tuple) -> tuple[np.ndarray, np.ndarray] | None:
        for p, r, t in reversed(list(known)):
            if same_probe(p, probe):
                return r, t
        return None

    def ratios_of(result: Any) -> rk.FlightRatios:
        return many({"": result})[""]

    def many(results: dict[str, Any]) -> dict[str, rk.FlightRatios]:
        """Every result's ratios, from the known maxima and one pass for the others."""
        probes = {k: result_probe(r) for k, r in results.items()}
        found = {k: lookup(p) for k, p in probes.items()}
        todo = [k for k, f in found.items() if f is None]
        if todo:
            ratio, time = engine.flight_max([probes[k] for k in todo])
            found.update({k: (ratio[i], time[i]) for i, k in enumerate(todo)})
        return {k: rk.FlightRatios(tuple(names), *found[k]) for k in results}
    ratios_of.many = many  # type: ignore[attr-defined]
    return ratios_of


def certify(problem: Problem, data: Any, tasks: list[Task], results: dict[str, Any],
            clock: Any, ratios_of: Callable[[Any], rk.FlightRatios] | None = None
            ) -> dict[str, Any]:
    """summary.json ``risk``: {result name: certificate} for every result (module
    docstring); ``ratios_of`` the per-flight ratios of a result (default: in memory)."""
    spec = problem.risk
    assert spec is not None
    streamed = ratios_of is not None
    if ratios_of is None:
        def ratios_of(res: Any) -> rk.FlightRatios:
            return rk.flight_ratios(res, data.mapset_all, data.reqs_all)
    recorded = not problem.trajectories.synthetic
    by_name = {t.name: t for t in tasks}
    first = (getattr(ratios_of, "many", None) or (lambda rs: {}))(results)
    out: dict[str, Any] = {}
    for name, res in results.items():
        with clock.step(f"risk_{name}"):
            fr = first[name] if name in first else ratios_of(res)
            if res.kind == "worst_case":
                out[name] = rk.spec_certificate(fr, spec.beta, recorded,
                                                float(res.max_error_m))
                continue
            resolve = (_candidate_resolver if streamed else _memory_resolver)(
                by_name[name], data)
            sc = rk.count_support(res, fr, resolve, spec.support)
            cert = rk.scenario_certificate(res, fr, sc, spec.beta, recorded)
            if streamed and sc.resolves:
                cert["support_method"] += " (re-solved on the candidate epochs: a removal " \
                                          "that changes the objective there is counted)"
            if spec.discard and res.kind in ("ball", "box"):
                cert["discard"] = _discard(res, ratios_of, resolve, spec, recorded)
            out[name] = cert
    out["beta"] = spec.beta
    out["epsilon_max"] = max((v["epsilon"] for k, v in out.items() if isinstance(v, dict)),
                             default=None)
    return out


def _discard(res: Any, ratios_of: Callable[[Any], rk.FlightRatios], resolve: rk.Resolver,
             spec: Any, recorded: bool) -> dict[str, Any]:
    """The result with ``spec.discard`` flights removed, its tolerances and its ε."""
    d = rk.discard_flights(res, ratios_of, resolve, spec.discard, spec.beta, recorded)
    cert = dict(d.certificate)
    fr = d.ratios
    kept = np.ones(fr.n, bool)
    kept[[fr.names.index(n) for n in d.flights]] = False
    worst = float(np.max(fr.ratio[kept])) if kept.any() else float("nan")
    cert["max_ratio_on_kept_flights"] = worst
    cert["certified_on_kept_flights"] = bool(worst <= 1.0 + 1e-9)
    if res.kind == "ball":
        cert["radius"] = float(d.result.radius)
    else:
        cert["halfwidth_si"] = {n: float(v) for n, v in zip(
            d.result.mapset.model.names, d.result.halfwidth_si, strict=True)}
        cert["halfwidth_nav"] = {n: float(v) for n, v in zip(
            d.result.mapset.model.names, d.result.halfwidth_nav, strict=True)}
    return cert


def next_count(problem: Problem, risk: dict[str, Any]) -> int | None:
    """With ``epsilon_target``: the synthetic count of the next batch (the flights every
    result needs at its present support count, at least 1.5 × the current count, at most
    ``max_flights``), or None when every ε meets the target or the budget is spent."""
    spec, ts = problem.risk, problem.trajectories
    if spec is None or spec.epsilon_target is None or not ts.synthetic:
        return None
    n = int(ts.count or 1)
    certs = {k: v for k, v in risk.items() if isinstance(v, dict) and "epsilon" in v}
    if all(v["epsilon"] <= spec.epsilon_target for v in certs.values()):
        return None
    cap = spec.max_flights or 10 * n
    if n >= cap:
        return None
    need = n
    for v in certs.values():
        if v["epsilon"] > spec.epsilon_target:
            nn = rk.flights_for(v, spec.epsilon_target)
            need = max(need, cap if nn is None else nn)
    return int(min(cap, max(need, int(np.ceil(1.5 * n)))))

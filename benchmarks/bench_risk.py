"""Out-of-sample risk at fleet scale: N synthetic 1-h flights of a mission profile,
generated on the workers of a 2-worker Dask cluster (separate ``dask scheduler`` /
``dask worker`` processes, as ``bench_fleet.py``; no flight file is written), solved with
``[risk] support = "exact"`` (ball, uniform and log-volume box, worst case of the
navigation-grade spec, 2 km at 1 h). Records wall time and its ratio to the naive
recurrence loop for N flight-hours (timed in the same run, right before and right after
the solve, on 36 flight-hours, scaled linearly: :func:`bench_workflow.naive_recurrence`), the peak RSS of the client and of
all processes (client + scheduler + workers, :class:`bench_fleet.Sampler`), summary.json
``compute`` and ε of every result. Writes ``results/bench/risk_<N>.json`` (with
``--persist`` other than auto, ``risk_<N>_<persist>.json``; ``--worker-profiler`` adds
``_profiler``). The workers run without Dask's statistical profiler unless
``--worker-profiler`` (summary.json ``compute.worker_profilers`` counts those that ran it).

With ``--default-memory`` the same N flights are solved WITHOUT ``[compute]`` (the default a
user gets): past the memory budget (``TOLSYNTH_MEMORY_BUDGET``, default 3 GB) the solve
switches to the streamed local engine by itself; the peak RSS of that one process is
recorded (``results/bench/risk_<N>_default_memory.json``).

    python benchmarks/bench_risk.py --flights 1000 [--profile airliner] [--persist auto]
    python benchmarks/bench_risk.py --flights 1000 --default-memory
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import ROOT, write_json  # noqa: E402
from bench_fleet import solve as fleet_solve  # noqa: E402
from bench_fleet import start_cluster, stop_cluster  # noqa: E402
from bench_workflow import naive_recurrence  # noqa: E402

RESULTS = ("ball", "box_uniform", "box_logvolume", "worst_case")


def write_problem(path: Path, flights: int, profile: str, compute: dict | None) -> None:
    """The benchmark problem: the demo's tables less tighten, N synthetic flights, [risk]."""
    from tolsynth.app.problem import DEMO, to_toml

    d = {k: v for k, v in DEMO.items() if k not in ("trajectories", "output", "tighten")}
    d["title"] = f"risk benchmark, {flights} flights of profile {profile}"
    d["trajectories"] = {"synthetic": {"count": flights, "seed": 5, "duration_s": 3600.0,
                                       "dt_s": 1.0, "profile": profile}}
    d["risk"] = {"support": "exact"}
    if compute is not None:
        d["compute"] = compute
    d["output"] = {"plots": False, "report": False, "verify": True}
    path.write_text(to_toml(d))


def solve(problem: Path, out: Path, env: dict, pids: dict[str, int]) -> dict:
    """One ``tolsynth solve`` subprocess (:func:`bench_fleet.solve`: wall time, peak
    memory, the answers), with ε of every result and its support flights."""
    r = fleet_solve(problem, out, env, pids)
    s = json.loads((out / "summary.json").read_text())
    risk = s.get("risk", {})
    r.update(epsilon={k: risk.get(k, {}).get("epsilon") for k in RESULTS},
             support_flights={k: risk.get(k, {}).get("support_flights") for k in RESULTS},
             epsilon_max=risk.get("epsilon_max"), beta=risk.get("ball", {}).get("beta"),
             guaranteed={k: s[k]["certificate"]["guaranteed"] for k in RESULTS})
    return r


def _gib(x: int) -> str:
    return f"{x / 2**30:.2f} GiB"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--flights", type=int, default=1000)
    ap.add_argument("--profile", default="airliner")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--chunk", type=int, default=16)
    ap.add_argument("--persist", choices=("auto", "memory", "disk", "recompute"),
                    default="auto", help="[compute] persist (auto: the engine's default)")
    ap.add_argument("--default-memory", action="store_true",
                    help="solve without [compute] (the memory budget decides)")
    ap.add_argument("--work", type=Path, default=Path("/tmp/tolsynth_risk"))
    ap.add_argument("--worker-profiler", action="store_true",
                    help="start the workers with Dask's statistical profiler (default off)")
    args = ap.parse_args()
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    args.work.mkdir(parents=True, exist_ok=True)
    n, tag = args.flights, f"risk_{args.flights}"
    before = naive_recurrence(36, 3600)
    if args.default_memory:
        prob = args.work / f"{tag}_default.toml"
        write_problem(prob, n, args.profile, None)
        r = solve(prob, args.work / f"out_{tag}_default", env, {})
        tag += "_default_memory"
    else:
        persist = {"auto": None, "memory": True, "disk": "disk", "recompute": False}[
            args.persist]
        addr, procs = start_cluster(args.workers, env, args.work, args.worker_profiler)
        try:
            pids = {"scheduler": procs[0].pid} | {f"worker_{i}": p.pid
                                                  for i, p in enumerate(procs[1:])}
            prob = args.work / f"{tag}.toml"
            compute = {"engine": "dask", "scheduler": addr, "chunk_flights": args.chunk}
            if persist is not None:
                compute["persist"] = persist
            write_problem(prob, n, args.profile, compute)
            r = solve(prob, args.work / f"out_{tag}", env, pids)
        finally:
            stop_cluster(procs)
        if args.persist != "auto":
            tag += f"_{args.persist}"
        if args.worker_profiler:
            tag += "_profiler"
    # the naive loop right before and right after the solve (this shared VM's speed drifts:
    # the same loop took 0.33-0.72 s on one afternoon), the ratio against their mean
    after = naive_recurrence(36, 3600)
    naive36 = 0.5 * (before + after)
    r.update(naive_loop_s=naive36 * n / 36.0, ratio_to_naive=r["wall_s"] / (naive36 * n / 36.0),
             naive_loop_36_flight_hours_s={"before": before, "after": after})
    r.update(flights=n, flight_hours=n, profile=args.profile, persist=args.persist,
             default_memory=args.default_memory, workers=args.workers,
             chunk_flights=args.chunk, cpus=os.cpu_count(),
             memory_budget=os.environ.get("TOLSYNTH_MEMORY_BUDGET", "default (3 GB)"))
    pk = r["peak_rss_bytes"]
    eps = ", ".join(f"{k} {v:.3g}" for k, v in r["epsilon"].items() if v is not None)
    print(f"{n} flights ({'no [compute]' if args.default_memory else 'dask'}): wall "
          f"{r['wall_s']:.0f} s ({r['ratio_to_naive']:.1f}x naive), CPU "
          f"{r['cpu_s']['total']:.0f} s ({r['cpu_s']['total'] / n:.3f} s per flight-hour), peak RSS client {_gib(pk['client'])}, all "
          f"{_gib(pk['total'])}; ε: {eps}")
    write_json(tag, [r])


if __name__ == "__main__":
    main()

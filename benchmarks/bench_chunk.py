"""What one chunk of a streamed solve costs per flight-hour, stage by stage, in one process.

A chunk of N synthetic 1-h flights of a mission profile (the ``bench_risk.py`` problem:
circular 2 km at 1 h, 21 parameters, ``[risk]``) is made as an engine's worker makes it
(:meth:`tolsynth.compute.source.FlightSource.chunk`, no builder threads): generating the
flights, their maps, then the rows, σ₁ and block bounds. Each stage is timed in CPU seconds
(``time.process_time``: all threads of this process, less sensitive to other load than wall
time), the best of ``--repeat`` runs; the sum is what a worker spends per flight-hour
before the scan. Writes ``results/bench/chunk_cost.json``.

    python benchmarks/bench_chunk.py [--flights 16] [--profile airliner] [--repeat 5]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import write_json  # noqa: E402
from bench_risk import write_problem  # noqa: E402


def _best_cpu(fn, repeat: int) -> float:
    """Smallest CPU time [s] of ``repeat`` calls of ``fn``."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.process_time()
        fn()
        best = min(best, time.process_time() - t0)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--flights", type=int, default=16)
    ap.add_argument("--profile", default="airliner")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()

    from tolsynth.app.fleet import flight_source
    from tolsynth.app.problem import load_problem

    n = args.flights
    path = Path(tempfile.mkdtemp()) / "chunk.toml"
    write_problem(path, n, args.profile, {"engine": "local"})
    src = dataclasses.replace(flight_source(load_problem(path)), map_builders=0)
    flights = list(range(n))
    src.chunk(flights[:2])                                   # imports and first calls
    trajs = [src.cut(k) for k in flights]
    gen = _best_cpu(lambda: [src.cut(k) for k in flights], args.repeat)
    maps = _best_cpu(lambda: src._maps_of(trajs), args.repeat)
    chunk = _best_cpu(lambda: src.chunk(flights), args.repeat)
    row = {"flights": n, "profile": args.profile, "repeat": args.repeat,
           "generate_cpu_s_per_fh": gen / n, "maps_cpu_s_per_fh": maps / n,
           "rows_and_bounds_cpu_s_per_fh": max(chunk - gen - maps, 0.0) / n,
           "chunk_cpu_s_per_fh": chunk / n}
    for k, v in row.items():
        print(f"{k:32s} {v:.4f}" if isinstance(v, float) else f"{k:32s} {v}")
    write_json("chunk_cost", [row])


if __name__ == "__main__":
    main()

"""The in-memory estimate against the measured peak: N synthetic 1-h airliner flights at
1 Hz solved WITHOUT ``[compute]`` and with no memory budget (``TOLSYNTH_MEMORY_BUDGET=inf``,
so nothing switches to the streamed engine), with and without ``[risk] support =
"exact"``. Each solve is a ``tolsynth solve`` subprocess whose RSS is sampled every 0.1 s;
:func:`tolsynth.app.memory.estimate_in_memory` of the same problem is recorded beside it.
Writes ``results/bench/memory.json``.

    python benchmarks/bench_memory.py [--flights 100 200]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import psutil

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import ROOT, write_json  # noqa: E402
from bench_risk import write_problem  # noqa: E402


def peak_rss(problem: Path, out: Path) -> tuple[float, int]:
    """(wall s, peak RSS bytes) of ``tolsynth solve problem --out out``."""
    env = dict(os.environ, TOLSYNTH_MEMORY_BUDGET="inf",
               PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "tolsynth", "solve", str(problem), "--out",
                             str(out)], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    ps, peak = psutil.Process(proc.pid), 0
    while proc.poll() is None:
        try:
            peak = max(peak, ps.memory_info().rss)
        except psutil.Error:
            pass
        time.sleep(0.1)
    if proc.returncode != 0:
        raise SystemExit(f"solve of {problem} failed (exit {proc.returncode})")
    return time.perf_counter() - t0, peak


def main() -> None:
    from tolsynth.app.memory import estimate_in_memory
    from tolsynth.app.problem import load_problem

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--flights", type=int, nargs="+", default=[100, 200])
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.flights:
            for risk in (False, True):
                prob = Path(tmp) / f"m{n}_{risk}.toml"
                write_problem(prob, n, "airliner", None)
                if not risk:
                    prob.write_text(prob.read_text().replace('[risk]\nsupport = "exact"\n', ""))
                est = estimate_in_memory(load_problem(prob))
                wall, peak = peak_rss(prob, Path(tmp) / f"out{n}_{risk}")
                rows.append({"flights": n, "risk": risk, "wall_s": wall, "peak_rss_bytes": peak,
                             "estimated_bytes": est.nbytes, "epochs": est.epochs,
                             "parameters": est.parameters, "estimate_over_peak": est.nbytes / peak})
                print(f"{n} flights, risk {risk}: peak {peak / 1e9:.2f} GB, estimate "
                      f"{est.nbytes / 1e9:.2f} GB ({est.nbytes / peak:.3f}), {wall:.0f} s")
    write_json("memory", rows)


if __name__ == "__main__":
    main()

"""Benchmark of the nonlinear strapdown INS: error-free drift and speed per integration mode.

Synthetic 1-h manoeuvring flights at 1 s (ground alignment) and three ADS-B-derived
trajectories (alignment none), z = 0: maximum circular error over the flight [m] for
``interp='increments'`` (default) and ``'cubic'``; and the wall time of a K = 43 batch
(the 2m + 1 runs of central finite differences) over one 1-h flight. Writes
``results/bench/ins.json``.

    python benchmarks/bench_ins.py
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from tolsynth.core.errormodel import ErrorModel
from tolsynth.core.trajectory import read_trajectory
from tolsynth.sim import ins
from tolsynth.sim.flights import generate_member

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    model = ErrorModel.named("standard21")
    cases = [(f"synthetic seed 1 #{k}", generate_member(1, k, 3600.0, 1.0), "ground")
             for k in range(4)]
    for name in ("bornholm", "kiruna", "sydney"):
        path = ROOT / "problems" / "data" / "adsb" / f"{name}.csv"
        if path.is_file():
            cases.append((f"ADS-B {name}", read_trajectory(path), "none"))
    rows = []
    for label, traj, align in cases:
        row = {"trajectory": label, "alignment": align, "epochs": traj.n}
        for interp in ("increments", "cubic"):
            res = ins.fly(traj, model, np.zeros(model.m), alignment=align, interp=interp)
            row[f"drift_{interp}_m"] = float(res.circular_error.max())
        rows.append(row)
        print(f"{label:22s} zero-error drift: increments {row['drift_increments_m']:.3g} m, "
              f"cubic {row['drift_cubic_m']:.4g} m", flush=True)
    traj = cases[0][1]
    z = np.zeros((2 * model.m + 1, model.m))
    timing = {}
    for interp in ("increments", "cubic"):
        t0 = time.perf_counter()
        ins.fly(traj, model, z, alignment="ground", interp=interp)
        timing[interp] = time.perf_counter() - t0
        print(f"K = {z.shape[0]} runs x {traj.n} epochs ({interp}): {timing[interp]:.2f} s")
    out = ROOT / "results" / "bench" / "ins.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"drift": rows, "batch_seconds": timing,
                               "batch_runs": z.shape[0], "epochs": traj.n}, indent=2))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()

"""Benchmark: per-epoch error maps for 40 flights × 1 h at 1 Hz and 10 Hz (21 parameters).

The complete model (default: tangent-linear model of the nonlinear INS, strapdown-increment
step) against the paper's equations (Heun and Euler steps), in one run.
Prints epochs/s and peak memory and writes ``results/bench/maps.json``. Each configuration
runs in its own subprocess so that peak RSS belongs to it alone. The reference is a naive
per-epoch Python loop (one trajectory at a time, A_i and G_i built per epoch with small NumPy
operations), timed in the same run on a slice and reported as epochs/s and as a ratio.

    python benchmarks/bench_maps.py [--flights 40] [--duration 3600] [--rates 1,10] [--name maps]
        [--repeat 3] [--rounds 1] [--configs paper/euler,complete/increments]

Each configuration is timed ``--repeat`` times in its subprocess, in each of ``--rounds``
rounds in which the configurations take turns (the machine is shared and its speed drifts
within minutes: ``seconds`` and ``cpu_s`` are the medians over every run of every round,
``seconds_all``/``cpu_s_all`` every run, ``seconds_min``/``cpu_s_min`` the least); CPU
time (time.process_time, all threads) is less sensitive to other load than wall time.
``cost_ratios`` compares the complete model with the paper's equations (its Heun step, the
paper's equations' default and second order like the complete model's, and Euler's first
order step of the paper's (2.2)), wall and CPU, of the medians.
"""

from __future__ import annotations

import argparse
import json
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def naive_maps(traj, model) -> np.ndarray:
    """Reference implementation: Euler step with a Python loop over epochs (paper 2.2)."""
    from tolsynth.core import earth
    from tolsynth.core.maps import initial_state

    c_all = traj.c_body_to_model()
    v_all, u_all, w_all = traj.v_model(), traj.earth_rate_model(), traj.omega_model()
    y = initial_state(traj, model, "ground", equations="paper")
    out = np.empty((traj.n, 2, model.m))
    out[0] = y[:2]
    eps = traj.wander()
    for i in range(traj.n - 1):
        h = traj.time[i + 1] - traj.time[i]
        c, v, u, w = c_all[i], v_all[i], u_all[i], w_all[i]
        g = float(earth.gravity(traj.lat[i], traj.alt[i]))
        r_e, r_n = earth.principal_radii(traj.lat[i], traj.alt[i])
        k1 = np.cos(eps[i]) ** 2 / r_e + np.sin(eps[i]) ** 2 / r_n
        k2 = np.sin(eps[i]) ** 2 / r_e + np.cos(eps[i]) ** 2 / r_n
        a = np.zeros((7, 7))
        a[0, 2], a[0, 6], a[1, 3], a[1, 6] = 1.0, v[1], 1.0, -v[0]
        a[2, 5], a[2, 3], a[3, 4], a[3, 2] = -g, 2 * u[2], g, -2 * u[2]
        a[4, 3], a[4, 0], a[4, 5], a[4, 6] = -k2, -u[2] * k1, w[2], -u[1]
        a[5, 2], a[5, 1], a[5, 4], a[5, 6] = k1, -u[2] * k2, -w[2], u[0]
        a[6, 0], a[6, 1], a[6, 4], a[6, 5] = w[0] * k1, w[1] * k2, w[1], -w[0]
        jf, jw = model.sensor_jacobians(traj.f_body[i], traj.omega_body[i])
        gf, gw = c @ jf, -(c @ jw)
        gm = np.zeros((7, model.m))
        gm[2] = gf[0] - v[1] * gw[2]
        gm[3] = gf[1] + v[0] * gw[2]
        gm[4:7] = gw
        y = y + h * (a @ y + gm)
        out[i + 1] = y[:2]
    return out


def child(flights: int, duration: float, dt: float, equations: str, step: str, outputs: str,
          repeat: int = 1) -> dict:
    from tolsynth.core.errormodel import ErrorModel
    from tolsynth.core.maps import compute_maps_many
    from tolsynth.sim.flights import generate_set

    trajs = generate_set(flights, seed=7, duration_s=duration, dt=dt)
    model = ErrorModel.named("standard21")
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    walls, cpus = [], []
    for _ in range(max(1, repeat)):
        maps = None
        t0, c0 = time.perf_counter(), time.process_time()
        maps = compute_maps_many(trajs, model, step=step, equations=equations, outputs=outputs)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)   # all threads: less sensitive to a busy machine
    elapsed, cpu = float(np.median(walls)), float(np.median(cpus))
    epochs = sum(mp.n for mp in maps)
    res = {"flights": flights, "duration_s": duration, "dt_s": dt, "equations": equations,
           "step": step,
           "outputs": outputs, "epochs": epochs, "seconds": elapsed,
           "epochs_per_s": epochs / elapsed, "cpu_s": cpu,
           "seconds_all": walls, "cpu_s_all": cpus,
           "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
           "rss_before_mib": rss0 / 1024,
           "output_mib": sum(mp.states[:, :2].size * 8 for mp in maps) / 2**20}
    if dt == 1.0 and equations == "paper" and step == "euler" and outputs == "position":
        sub = trajs[0].until(600.0)
        t0 = time.perf_counter()
        ref = naive_maps(sub, model)
        naive_s = time.perf_counter() - t0
        fast = compute_maps_many([sub], model, step="euler", equations="paper",
                                 outputs="position")[0].F
        res["naive_epochs_per_s"] = sub.n / naive_s
        res["naive_max_rel_diff"] = float(np.abs(fast - ref).max() / np.abs(ref).max())
    return res


def _merge_rounds(results: list[dict]) -> dict:
    """One configuration's child results of every round as one row: ``seconds`` and
    ``cpu_s`` the medians of every timed run of every round (``seconds_all``/``cpu_s_all``
    all of them, ``seconds_min``/``cpu_s_min`` the least), the rest from the first round
    (peak RSS the largest)."""
    row = dict(results[0])
    walls = [w for r in results for w in r["seconds_all"]]
    cpus = [c for r in results for c in r["cpu_s_all"]]
    row.update(seconds=float(np.median(walls)), cpu_s=float(np.median(cpus)),
               seconds_all=walls, cpu_s_all=cpus, seconds_min=min(walls), cpu_s_min=min(cpus),
               rounds=len(results), epochs_per_s=row["epochs"] / float(np.median(walls)),
               peak_rss_mib=max(r["peak_rss_mib"] for r in results))
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--flights", type=int, default=40)
    ap.add_argument("--duration", type=float, default=3600.0)
    ap.add_argument("--child", nargs=4, metavar=("DT", "EQUATIONS", "STEP", "OUTPUTS"))
    ap.add_argument("--rates", default="1,10", help="sampling rates [Hz] to run, e.g. 10")
    ap.add_argument("--name", default="maps", help="results/bench/<name>.json")
    ap.add_argument("--repeat", type=int, default=3, help="timed runs per configuration "
                    "and round")
    ap.add_argument("--rounds", type=int, default=1, help="rounds in which the "
                    "configurations take turns, each in a fresh process (ratios of the "
                    "medians over rounds are less sensitive to a shared machine's drift)")
    ap.add_argument("--configs", default="paper/euler,paper/heun,complete/increments,"
                    "complete/heun", help="equations/step pairs to run")
    args = ap.parse_args()
    if args.child:
        dt, equations, step, outputs = args.child
        print(json.dumps(child(args.flights, args.duration, float(dt), equations, step,
                               outputs, args.repeat)))
        return
    rows = []
    configs = [tuple(c.split("/")) for c in args.configs.split(",")]
    dts = [1.0 / float(r) for r in args.rates.split(",")]
    for dt in dts:
        runs = [(equations, step, outputs) for equations, step in configs
                for outputs in (("position", "all") if dt == 1.0 else ("position",))]
        per_run: dict[tuple[str, str, str], list[dict]] = {run: [] for run in runs}
        for _ in range(max(1, args.rounds)):       # the configurations take turns
            for run in runs:
                cmd = [sys.executable, __file__, "--flights", str(args.flights), "--duration",
                       str(args.duration), "--repeat", str(args.repeat), "--child", str(dt),
                       *run]
                out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
                per_run[run].append(json.loads(out.strip().splitlines()[-1]))
        for (equations, step, outputs), results in per_run.items():
            row = _merge_rounds(results)
            rows.append(row)
            extra = ""
            if "naive_epochs_per_s" in row:
                extra = (f"  naive loop {row['naive_epochs_per_s']:.0f} epochs/s "
                         f"(ratio {row['epochs_per_s'] / row['naive_epochs_per_s']:.0f}x, "
                         f"max rel diff {row['naive_max_rel_diff']:.1e})")
            print(f"{row['flights']} flights x {row['duration_s']:.0f} s at {1 / dt:g} Hz, "
                  f"{equations:8s} {step:10s} {outputs:8s}: {row['seconds']:6.2f} s "
                  f"(least {row['seconds_min']:.2f}), "
                  f"{row['epochs_per_s'] / 1e6:5.2f} M epochs/s, CPU {row['cpu_s']:.2f} s, "
                  f"peak RSS "
                  f"{row['peak_rss_mib']:.0f} MiB{extra}", flush=True)
    out_dir = ROOT / "results" / "bench"
    out_dir.mkdir(parents=True, exist_ok=True)
    meta = {"machine": platform.platform(), "python": platform.python_version(),
            "numpy": np.__version__, "time": time.strftime("%Y-%m-%d %H:%M:%S")}
    ratio = {}
    for dt in (1.0, 0.1):
        for what, label in (("seconds", ""), ("cpu_s", " (CPU)")):
            sec = {(r["equations"], r["step"], r["outputs"]): r[what] for r in rows
                   if r["dt_s"] == dt}
            for outputs in ("position", "all"):
                for ref in ("heun", "euler"):
                    key = (("complete", "increments", outputs), ("paper", ref, outputs))
                    if all(k in sec for k in key):
                        ratio[f"complete/paper-{ref} {outputs} at {1 / dt:g} Hz{label}"] = (
                            sec[key[0]] / sec[key[1]])
    for k, v in ratio.items():
        print(f"cost ratio {k}: {v:.2f}")
    (out_dir / f"{args.name}.json").write_text(json.dumps({"meta": meta, "runs": rows,
                                                          "cost_ratios": ratio}, indent=2))
    print(f"wrote {out_dir / (args.name + '.json')}")


if __name__ == "__main__":
    main()

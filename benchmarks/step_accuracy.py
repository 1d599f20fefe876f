"""Accuracy of the discrete steps of the error equations (which step is the default, and why).

The same synthetic flights are generated on 1 s and 0.1 s grids (identical manoeuvres); the
reference is the Heun step at 0.1 s. At the common epochs after 300 s we report the relative
difference of FᵀF (Frobenius) and of σ₁ for Euler 1 s (the paper's 2.2), Heun 1 s and
Euler 0.1 s. Writes ``results/bench/step_accuracy.json``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from tolsynth.core.errormodel import ErrorModel
from tolsynth.core.maps import compute_maps_many
from tolsynth.sim.flights import generate_set

ROOT = Path(__file__).resolve().parents[1]


def compare(f: np.ndarray, ref: np.ndarray, t: np.ndarray) -> dict[str, float]:
    keep = t > 300.0
    ga = np.einsum("nij,nik->njk", f[keep], f[keep])
    gb = np.einsum("nij,nik->njk", ref[keep], ref[keep])
    rel = np.linalg.norm(ga - gb, axis=(1, 2)) / np.linalg.norm(gb, axis=(1, 2))
    s1 = np.linalg.svd(f[keep], compute_uv=False)[:, 0]
    s1r = np.linalg.svd(ref[keep], compute_uv=False)[:, 0]
    rs = np.abs(s1 - s1r) / s1r
    return {"ftf_median": float(np.median(rel)), "ftf_max": float(rel.max()),
            "sigma1_median": float(np.median(rs)), "sigma1_max": float(rs.max())}


def main(count: int = 3, seed: int = 11, duration: float = 3600.0) -> None:
    model = ErrorModel.named("standard21")
    coarse = generate_set(count, seed, duration_s=duration, dt=1.0)
    fine = generate_set(count, seed, duration_s=duration, dt=0.1)
    ref = compute_maps_many(fine, model, step="heun", outputs="position", equations="paper")
    runs = {
        "euler_1s": compute_maps_many(coarse, model, step="euler", outputs="position", equations="paper"),
        "heun_1s": compute_maps_many(coarse, model, step="heun", outputs="position", equations="paper"),
        "euler_0.1s": compute_maps_many(fine, model, step="euler", outputs="position", equations="paper"),
    }
    out: dict[str, list] = {}
    for name, maps in runs.items():
        out[name] = []
        for mp, rf in zip(maps, ref, strict=True):
            every = int(round((mp.t[1] - mp.t[0]) / (rf.t[1] - rf.t[0])))
            res = compare(mp.F, rf.F[::every], mp.t)
            out[name].append(res)
            print(f"{name:10s} {mp.trajectory}: FtF median {res['ftf_median']:.2e} max "
                  f"{res['ftf_max']:.2e}; sigma1 median {res['sigma1_median']:.2e} max "
                  f"{res['sigma1_max']:.2e}")
    path = ROOT / "results" / "bench" / "step_accuracy.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()

"""The guarantee covers every epoch, not only the stride grid: results solved on a coarse
grid are checked exactly against every epoch and re-solved when an epoch between grid points
violates the tolerance."""

from __future__ import annotations

import numpy as np

from tolsynth.app import pipeline
from tolsynth.app.problem import Problem
from tolsynth.core.maps import MapSet, compute_maps_many
from tolsynth.sim.flights import generate_set
from tolsynth.synth.requirements import CircularTolerance, build_rows

COARSE = {
    "title": "coarse stride",
    "trajectories": {"synthetic": {"count": 2, "seed": 3, "duration_s": 900.0}},
    "model": {"parameters": "biases"},
    # grid epochs 400 s and 800 s; the errors keep growing up to the horizon at 900 s
    "tolerance": {"kind": "circular", "radius_m": 500.0, "horizon_s": 900.0, "stride_s": 400.0},
    "ball": {},
    "box": {"objective": ["uniform", "logvolume"]},
    "output": {"plots": False, "report": False, "verify": False},
}


def test_stride_results_are_certified_on_every_epoch(tmp_path) -> None:
    prob = Problem.from_dict(COARSE, source="<coarse>")
    summary = pipeline.run(prob, tmp_path, quiet=True, plots=False, report=False, verify=False)
    # independent answer: the closed-form ball and the exact box check over every epoch
    trajs = generate_set(2, 3, duration_s=900.0)
    maps = compute_maps_many(trajs, prob.error_model())
    rows = build_rows(MapSet.stack(maps, 900.0), [CircularTolerance(500.0, 900.0)])
    s1, _ = rows.sigma()
    assert np.isclose(summary["ball"]["radius"], 1.0 / s1.max(), rtol=1e-12)
    for task in ("ball", "box_uniform", "box_logvolume"):
        check = summary[task]["all_epochs_check"]
        assert check["epochs"] == 2 * 901
        assert check["resolved"], task          # the coarse-grid answer was too large
        assert check["max_violation_before"] > 1e-3
        assert check["max_violation"] <= 1e-7 and check["guaranteed"]
        assert summary[task]["certificate"]["guaranteed"]
    for task in ("box_uniform", "box_logvolume"):
        h = np.array(list(summary[task]["halfwidth_dimensionless"].values()))
        assert rows.box_ratio(h)[0].max() <= 1.0 + 1e-7

"""ins.fly_many: several trajectories' runs in one epoch loop equal their own flights exactly.

Independent answer: :func:`tolsynth.sim.ins.fly` of each trajectory alone (the same
mechanisation, one loop per trajectory); the batched loop must reproduce it bit for bit
(every run sees only its own trajectory's increments), with ground and no alignment, with
trajectories of different lengths (grouped by their number of epochs) and with the
initial-attitude parameters.
"""

from __future__ import annotations

import numpy as np
import pytest

from tolsynth.app.inputs import build_requirements
from tolsynth.app.problem import default_problem
from tolsynth.core.errormodel import ErrorModel
from tolsynth.sim import ins
from tolsynth.sim.flights import generate_member
from tolsynth.synth import linearity

FIELDS = ("lat", "lon", "v_enu", "c_body_to_enu", "pos_err", "vel_err", "att_err",
          "phi_err", "circular_error", "time", "z")


@pytest.fixture(scope="module")
def flights():
    return [generate_member(7, 0, duration_s=400.0), generate_member(7, 1, duration_s=400.0),
            generate_member(7, 2, duration_s=300.0)]


@pytest.mark.parametrize("alignment", ["ground", "none"])
def test_fly_many_equals_each_flight(flights, alignment):
    model = ErrorModel.named("standard21+attitude0")       # initial-attitude terms as well
    rng = np.random.default_rng(11)
    zs = [rng.standard_normal((k + 1, model.m)) * 1e-5 / model.scale for k in range(3)]
    zs[1] = zs[1][0]                                   # a single run given as (m,)
    many = ins.fly_many(flights, model, zs, alignment=alignment)
    assert len(many) == len(flights)
    for traj, z, got in zip(flights, zs, many, strict=True):
        ref = ins.fly(traj, model, z, alignment=alignment)
        assert got.trajectory == traj.name and got.options == ref.options
        for f in FIELDS:
            assert np.array_equal(getattr(got, f), getattr(ref, f)), f


def test_fly_points_curves_batched_equals_per_trajectory(flights):
    prob = default_problem()
    model = prob.error_model()
    req = build_requirements(prob, stride=False)
    rng = np.random.default_rng(5)
    pts = [linearity.ExtremePoint(f"p{i}", i % 3, 1e-5 * rng.standard_normal(model.m))
           for i in range(5)]
    ratio, err, curves, drift = linearity.fly_points_curves(pts, flights, model, req,
                                                            "ground", None)
    for k in range(3):
        idx = [i for i, p in enumerate(pts) if p.trajectory == k]
        one = linearity.nonlinear_ratios(flights[k], model,
                                         np.stack([pts[i].kappa for i in idx]), req,
                                         "ground", None)
        assert np.array_equal(ratio[idx], one["ins_ratio"])
        assert np.array_equal(err[idx], one["ins_max_error_m"])
        for j, i in enumerate(idx):
            assert np.array_equal(curves[i], one["circular_error_m"][j])
            assert drift[i] == one["zero_run_max_m"]

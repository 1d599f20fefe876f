"""``tolsynth validate`` of results with random errors at a confidence level: each new
flight's ratio is the constant part against R_i − r_i with r_i = c_p √λ_max(P_i) from that
flight's own covariance, checked against those quantities made directly from the maps and
the covariance recursion; a flight whose random part alone reaches R fails whatever the
constant errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tolsynth.app.cli import main
from tolsynth.app.problem import load_problem
from tolsynth.core.covariance import covariance_many
from tolsynth.core.maps import compute_maps_many
from tolsynth.core.noise import confidence_factor
from tolsynth.sim.flights import generate_member

PROBLEM = """
title = "validate with random errors"
[trajectories]
synthetic = {count = 4, seed = 1, duration_s = 1800.0, dt_s = 1.0}
[model]
parameters = "standard21"
alignment = "ground"
[noise]
gyro_arw = "0.002 deg/sqrt(h)"
accel_vrw = "25 ug/sqrt(Hz)"
gyro_bias_instability = {sigma = "0.003 deg/h", tau_s = 3600}
accel_bias_instability = {sigma = "10 ug", tau_s = 3600}
alignment_s = 600
[tolerance]
kind = "circular"
radius_m = 800.0
horizon_s = 1800.0
stride_s = 10.0
confidence = 0.99
[ball]
[risk]
support = "bound"
[output]
plots = false
report = false
verify = false
"""
FRESH = {"count": 12, "seed": 5}


@pytest.fixture(scope="module")
def solved(tmp_path_factory):
    d = tmp_path_factory.mktemp("noise_validate")
    (d / "p.toml").write_text(PROBLEM)
    assert main(["solve", str(d / "p.toml"), "--out", str(d / "out")]) == 0
    return d


def _direct_ratios(problem_path, summary) -> tuple[np.ndarray, np.ndarray]:
    """Per fresh flight: the ball's max ρ‖F_i D⁻¹‖₂ / (R − r_i) over epochs with r_i < R,
    and the largest r_i / R — from the maps and covariance recursions themselves."""
    problem = load_problem(problem_path)
    model = problem.error_model()
    trajs = [generate_member(FRESH["seed"], k, 1800.0, 1.0) for k in range(FRESH["count"])]
    maps = compute_maps_many(trajs, model, "ground", outputs="position")
    covs = covariance_many(trajs, problem.noise, "ground")
    R, p = 800.0, 0.99
    rho = summary["ball"]["radius"]
    ratio, alone = [], []
    for mp, cov in zip(maps, covs, strict=True):
        F = mp.states[:, :2, :] / np.asarray(model.scale)          # F D⁻¹ (n, 2, m)
        s1 = np.linalg.svd(F, compute_uv=False)[:, 0]
        r = confidence_factor(p) * np.sqrt(np.maximum(cov.lambda_max(), 0.0))
        alone.append(np.max(r / R))
        ratio.append(np.max(np.where(r < R, rho * s1 / np.where(r < R, R - r, 1.0), np.inf)))
    return np.array(ratio), np.array(alone)


def test_fresh_flights_against_their_own_random_radius(solved, capsys) -> None:
    out = solved / "out"
    summary = json.loads((out / "summary.json").read_text())
    capsys.readouterr()
    code = main(["validate", str(out), "--count", str(FRESH["count"]), "--seed",
                 str(FRESH["seed"]), "--json"])
    text = capsys.readouterr().out
    assert "Infinity" not in text and "NaN" not in text            # strict JSON
    rep = json.loads(text)
    flights = rep["results"]["ball"]["per_flight"]
    direct, alone = _direct_ratios(solved / "p.toml", summary)
    assert alone.max() >= 1.0 > alone.min()        # the set has both kinds of flight
    for k, (stem, f) in enumerate(sorted(flights.items())):
        assert stem == f"synthetic_{k:03d}"
        assert f["random_alone_exceeds"] == bool(alone[k] >= 1.0)
        if alone[k] >= 1.0:
            assert f["ratio"] is None and f["violates"]
        else:                                      # the same numbers to round-off
            assert f["ratio"] == pytest.approx(direct[k], rel=1e-9)
            assert f["violates"] == bool(direct[k] > 1.0 + 1e-9)
    v = sum(f["violates"] for f in flights.values())
    assert rep["results"]["ball"]["violating_flights"] == v
    assert rep["results"]["ball"]["max_ratio"] is None
    assert code == (0 if rep["consistent"] else 4)
    main(["validate", str(out), "--count", str(FRESH["count"]), "--seed", str(FRESH["seed"])])
    console = capsys.readouterr().out
    assert "random part alone exceeds R" in console


def test_own_flights_reproduce_the_binding_ball(solved, capsys) -> None:
    """On the solve's own flights the ball touches the reduced tolerance: max ratio 1."""
    capsys.readouterr()
    assert main(["validate", str(solved / "out"), "--count", "4", "--seed", "1",
                 "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    ball = rep["results"]["ball"]
    assert ball["max_ratio"] == pytest.approx(1.0, abs=1e-9)
    assert ball["violating_flights"] == 0
    assert not any(f["random_alone_exceeds"] for f in ball["per_flight"].values())

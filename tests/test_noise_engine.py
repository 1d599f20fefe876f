"""Random errors ([noise]) on the compute engines: the same problem at a confidence level
solved in memory, streamed on the local engine and on a Dask LocalCluster gives the same
ball, box, worst case at confidence and "random part alone exceeds" answer; a big [noise]
problem is streamed by the memory budget; the chunk's reduced rows are those of
ConfidenceTolerance."""

from __future__ import annotations

import copy

import numpy as np
import pandas as pd
import pytest

from tolsynth.app import pipeline
from tolsynth.app.memory import ENV_BUDGET, auto_compute
from tolsynth.app.problem import Problem
from tolsynth.core import noise as nz
from tolsynth.synth.checks import GUARANTEE_TOL
from tolsynth.synth.solve import GENERATION_TOL

DURATION = 900.0
NAV = {"gyro_arw": "0.003 deg/sqrt(h)", "accel_vrw": "0.03 m/s/sqrt(h)",
       "gyro_bias_instability": {"sigma": "0.01 deg/h", "tau_s": 300},
       "accel_bias_instability": {"sigma": "50 ug", "tau_s": 200}}


def _dict(noise: dict | None = None, confidence: float | None = 0.95, count: int = 3,
          compute: dict | None = None) -> dict:
    d = {"title": "noise on engines",
         "trajectories": {"synthetic": {"count": count, "seed": 4, "duration_s": DURATION}},
         "model": {"parameters": "biases", "alignment": "ground"},
         "tolerance": {"kind": "circular", "radius_m": 1000.0, "horizon_s": DURATION,
                       "stride_s": 10.0},
         "noise": copy.deepcopy(NAV if noise is None else noise),
         "ball": {}, "box": {"objective": "uniform"},
         "worst_case": {"spec": {"nu0": "0.01 deg/h", "df0": "50 ug"}},
         "output": {"plots": False, "report": False, "verify": False}}
    if confidence is not None:
        d["tolerance"]["confidence"] = confidence
    if compute is not None:
        d["compute"] = compute
    return d


def _problem(**kw) -> Problem:
    return Problem.from_dict(_dict(**kw), source="<noise engine test>")


def _same_answers(s: dict, c: dict) -> None:
    """Streamed ``s`` against in-memory ``c``: the ball and the worst case at confidence to
    round-off (their deciding epochs are candidates: the same arithmetic on the same rows;
    the covariances of a chunk and of all flights are the same recursion, batched
    differently), the box to the constraint-generation tolerance, certified on every epoch."""
    rel = 1e-9
    assert s["ball"]["radius"] == pytest.approx(c["ball"]["radius"], rel=rel)
    assert s["ball"]["trajectory"] == c["ball"]["trajectory"]
    assert s["ball"]["time_s"] == c["ball"]["time_s"]
    w, wc = s["worst_case"], c["worst_case"]
    for key in ("max_error_m", "noise_m", "constant_m", "ratio_to_tolerance",
                "max_error_constant_only_m"):
        assert w[key] == pytest.approx(wc[key], rel=rel), key
    assert (w["trajectory"], w["time_s"]) == (wc["trajectory"], wc["time_s"])
    assert w["random_alone_exceeds"] == wc["random_alone_exceeds"]
    assert w["meets_tolerance"] == wc["meets_tolerance"]
    assert s["noise"]["random_alone"]["ratio"] == pytest.approx(
        c["noise"]["random_alone"]["ratio"], rel=rel)
    assert s["noise"]["random_alone"]["exceeds"] == c["noise"]["random_alone"]["exceeds"]
    assert s["noise"]["max_sigma_m"] == pytest.approx(c["noise"]["max_sigma_m"], rel=rel)
    assert s["noise"]["max_sigma_trajectory"] == c["noise"]["max_sigma_trajectory"]
    assert s["noise"]["c_p"] == c["noise"]["c_p"]
    ob, obc = s["box_uniform"]["objective_value"], c["box_uniform"]["objective_value"]
    assert abs(ob - obc) <= len(s["box_uniform"]["halfwidth_si"]) * GENERATION_TOL * max(
        1.0, abs(obc))
    for name in ("ball", "box_uniform"):
        assert s["certificates"][name]["guaranteed"]
    assert s["box_uniform"]["all_epochs_check"]["max_violation"] <= GUARANTEE_TOL


@pytest.fixture(scope="module")
def in_memory(tmp_path_factory):
    return pipeline.run(_problem(), tmp_path_factory.mktemp("mem"), quiet=True)


def test_local_engine_equals_in_memory_at_confidence(in_memory, tmp_path) -> None:
    """Chunks of one flight, candidates only: the in-memory answers; the outputs of the
    random part are written for the flights the summary names."""
    s = pipeline.run(_problem(compute={"engine": "local", "chunk_flights": 1}),
                     tmp_path / "s", quiet=True)
    assert not s["compute"]["all_epochs_in_memory"]
    assert s["compute"]["candidate_epochs"] < s["compute"]["epochs"] / 5
    _same_answers(s, in_memory)
    # the ball against R − r really is smaller than against R (the reduction was applied)
    s0 = pipeline.run(_problem(confidence=None, compute={"engine": "local",
                                                         "chunk_flights": 1}),
                      tmp_path / "s0", quiet=True)
    assert s["ball"]["radius"] < s0["ball"]["radius"]
    assert "noise_m" not in s0["worst_case"]
    flights = s["noise"]["covariance_flights"]
    assert 1 <= len(flights) <= 4 and s["budget"]["flights"] == flights
    csv = pd.read_csv(tmp_path / "s" / "noise_covariance.csv")
    assert set(csv.trajectory) == set(flights) and len(csv) == len(flights) * 901
    # the csv's λmax at the worst-case epoch gives its random part (independent of the solve)
    w = s["worst_case"]
    row = csv[(csv.trajectory == w["trajectory"]) & (np.abs(csv.time_s - w["time_s"]) < 1e-6)]
    a, b, c = row.p_ee_m2.iloc[0], row.p_en_m2.iloc[0], row.p_nn_m2.iloc[0]
    lam = 0.5 * (a + c) + np.sqrt(0.25 * (a - c) ** 2 + b * b)
    assert nz.confidence_factor(0.95) * np.sqrt(lam) == pytest.approx(w["noise_m"], rel=1e-9)
    assert (tmp_path / "s" / "budget.csv").exists()


def test_all_epochs_in_memory_on_the_engine_equals_in_memory(in_memory, tmp_path) -> None:
    """``memory_epochs`` above the epochs: the engine returns every epoch (stride grid, then
    every epoch, as in memory) with the random radius of each."""
    s = pipeline.run(_problem(compute={"engine": "local", "memory_epochs": 10**7}),
                     tmp_path / "g", quiet=True)
    assert s["compute"]["all_epochs_in_memory"]
    _same_answers(s, in_memory)


def test_client_radius_fills_a_flight_on_demand() -> None:
    """The client's radius knows the epochs that travelled and makes a flight in full when
    asked for others (verification, figures): the in-memory radius at every epoch."""
    from tolsynth.app.fleet import flight_source
    from tolsynth.app.fleetnoise import radius_of
    from tolsynth.compute.reduce import EpochMaps
    from tolsynth.compute.source import _stack
    from tolsynth.core.covariance import covariance_many

    prob = _problem(count=2)
    src = flight_source(prob)
    ch = src.chunk([0, 1])
    radius = radius_of(src)
    some = np.array([3, 500, 901 + 7])
    radius.learn(EpochMaps.take(ch, some))
    assert radius.full == set()
    c_p = nz.confidence_factor(0.95)
    covs = covariance_many([src.cut(k) for k in range(2)], prob.noise, "ground",
                           prob.model.step, prob.model.equations)
    ref = np.concatenate([c_p * np.sqrt(np.maximum(c.lambda_max(), 0.0)) for c in covs])
    np.testing.assert_allclose(radius.at(ch.mapset, some), ref[some], rtol=1e-12)
    assert radius.full == set()                     # only what travelled was needed
    ms = _stack(src.maps([1], outputs="position"), DURATION)
    np.testing.assert_allclose(radius.at(ms, np.arange(len(ms))), ref[901:], rtol=1e-12)
    assert radius.full == {src.names[1]}


def test_random_alone_exceeding_is_answered_alike(tmp_path) -> None:
    """The random part alone above R: the streamed solve answers as the in-memory one (no
    constant tolerance for the ball and the box, the worst case not met, same bound)."""
    big = {"gyro_arw": "0.3 deg/sqrt(h)"}
    c = pipeline.run(_problem(noise=big, confidence=0.99), tmp_path / "m", quiet=True)
    s = pipeline.run(_problem(noise=big, confidence=0.99,
                              compute={"engine": "local", "chunk_flights": 2}),
                     tmp_path / "s", quiet=True)
    assert c["noise"]["random_alone"]["exceeds"] and s["noise"]["random_alone"]["exceeds"]
    assert s["compute"]["noise_rescan"]
    sa, ca = s["noise"]["random_alone"], c["noise"]["random_alone"]
    assert (sa["trajectory"], sa["time_s"]) == (ca["trajectory"], ca["time_s"])
    for key in ("ratio", "random_m", "tolerance_m"):
        assert sa[key] == pytest.approx(ca[key], rel=1e-9), key
    for name in ("ball", "box_uniform"):
        assert s[name]["answered"] is False and c[name]["answered"] is False
        assert s["verdicts"][name]["text"] == c["verdicts"][name]["text"]
    w, wc = s["worst_case"], c["worst_case"]
    assert w["meets_tolerance"] is False and wc["meets_tolerance"] is False
    assert w["max_error_m"] == pytest.approx(wc["max_error_m"], rel=1e-9)
    assert w["random_alone_exceeds"] and wc["random_alone_exceeds"]


def test_big_noise_problem_is_streamed_by_the_memory_budget(in_memory, tmp_path,
                                                            monkeypatch) -> None:
    """Past the memory budget a [noise] problem is streamed on the local engine by itself,
    with the in-memory answers."""
    monkeypatch.setenv(ENV_BUDGET, "1MB")
    prob, rec, line = auto_compute(_problem())
    assert prob.compute is not None and prob.compute.engine == "local"
    assert rec is not None and "streamed on the local engine" in line
    s = pipeline.run(_problem(), tmp_path / "auto", quiet=True)
    assert s["compute"]["auto"]["reason"] == "memory budget"
    _same_answers(s, in_memory)


def test_chunk_rows_are_those_of_confidence_tolerance() -> None:
    """The rows a chunk holds at a confidence level equal ConfidenceTolerance's on the same
    maps with the radius of the in-memory covariance maps."""
    from tolsynth.app.fleet import flight_source
    from tolsynth.app.inputs import build_requirements
    from tolsynth.core.covariance import covariance_many
    from tolsynth.synth.confidence import NoiseRadius, with_confidence
    from tolsynth.synth.requirements import build_rows

    prob = _problem(count=2)
    src = flight_source(prob)
    ch = src.chunk([0, 1])
    cut = [src.cut(k) for k in range(2)]
    covs = covariance_many(cut, prob.noise, "ground", prob.model.step,
                           prob.model.equations)
    c_p = nz.confidence_factor(0.95)
    radius = NoiseRadius({c.trajectory: (c.t, c_p * np.sqrt(np.maximum(c.lambda_max(), 0)))
                          for c in covs}, 0.95, c_p)
    ref = build_rows(ch.mapset, with_confidence(build_requirements(prob, stride=False),
                                                radius))
    assert ch.noise is not None and ch.noise.reduced
    np.testing.assert_allclose(ch.rows.tol, ref.tol, rtol=1e-12)
    np.testing.assert_allclose(ch.rows.G, ref.G, rtol=1e-12, atol=0)
    assert np.array_equal(ch.rows.epoch, ref.epoch)


def test_joint_box_with_compute_is_refused_in_one_line(tmp_path) -> None:
    """[box] naming noise sources (the joint box) is solved in memory only: one line."""
    from tolsynth.errors import ProblemError

    d = _dict(confidence=0.99, compute={"engine": "local"})
    d["box"] = {"objective": "logvolume",
                "caps": {"nu0": "0.1 deg/h", "df0": "1000 ug", "gyro_arw": "0.03 deg/sqrt(h)"}}
    prob = Problem.from_dict(d, source="<joint>")
    assert prob.noise_box is not None
    with pytest.raises(ProblemError, match=r"\[compute\]: the joint box") as exc:
        pipeline.run(prob, tmp_path / "o", quiet=True)
    assert "\n" not in str(exc.value)
    assert not (tmp_path / "o" / "summary.json").exists()


@pytest.fixture(scope="module")
def cluster():
    """A real distributed LocalCluster of 2 worker processes."""
    import logging

    from distributed import Client, LocalCluster

    cl = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=":0", silence_logs=logging.ERROR)
    client = Client(cl)
    yield cl
    client.close()
    cl.close()


def test_dask_engine_equals_in_memory_at_confidence(in_memory, cluster, tmp_path) -> None:
    """The same answers on a real Dask LocalCluster of 2 worker processes (chunks made
    again every round: the random part with them)."""
    s = pipeline.run(_problem(compute={"engine": "dask", "scheduler": cluster.scheduler_address,
                                       "persist": False, "chunk_flights": 1}),
                     tmp_path / "d", quiet=True)
    assert s["compute"]["engine"] == "dask" and not s["compute"]["persist"]
    _same_answers(s, in_memory)


def test_dask_random_alone_exceeding_rescans_kept_chunks(cluster, tmp_path) -> None:
    """Kept chunks (persist) made again against R when the random part alone exceeds it:
    the in-memory answer."""
    big = {"gyro_arw": "0.3 deg/sqrt(h)"}
    c = pipeline.run(_problem(noise=big, confidence=0.99), tmp_path / "m", quiet=True)
    s = pipeline.run(_problem(noise=big, confidence=0.99,
                              compute={"engine": "dask", "persist": True, "chunk_flights": 2,
                                       "scheduler": cluster.scheduler_address}),
                     tmp_path / "d", quiet=True)
    assert s["compute"]["noise_rescan"] and s["noise"]["random_alone"]["exceeds"]
    assert s["worst_case"]["max_error_m"] == pytest.approx(c["worst_case"]["max_error_m"],
                                                           rel=1e-9)
    assert s["verdicts"]["ball"]["text"] == c["verdicts"]["ball"]["text"]


def test_memory_estimate_counts_the_covariance_maps() -> None:
    """[noise] adds NOISE_BYTES_PER_EPOCH per epoch up to the horizon to the estimate."""
    from tolsynth.app.memory import NOISE_BYTES_PER_EPOCH, estimate_in_memory

    d = _dict()
    with_noise = estimate_in_memory(Problem.from_dict(d, source="<e>"))
    d.pop("noise")
    d["tolerance"].pop("confidence")
    without = estimate_in_memory(Problem.from_dict(d, source="<e>"))
    assert with_noise.epochs == without.epochs == 3 * 901
    assert with_noise.nbytes - without.nbytes == pytest.approx(
        NOISE_BYTES_PER_EPOCH * 3 * 901, abs=1.0)

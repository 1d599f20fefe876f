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
from tolsynth.errors import InputError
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


def _box_certified_alike(s: dict, c: dict) -> None:
    """The uniform box of ``s`` equal to that of ``c`` to the constraint-generation
    tolerance, ball and box guaranteed, the box certified on every epoch."""
    ob, obc = s["box_uniform"]["objective_value"], c["box_uniform"]["objective_value"]
    assert abs(ob - obc) <= len(s["box_uniform"]["halfwidth_si"]) * GENERATION_TOL * max(
        1.0, abs(obc))
    for name in ("ball", "box_uniform"):
        assert s["certificates"][name]["guaranteed"]
    assert s["box_uniform"]["all_epochs_check"]["max_violation"] <= GUARANTEE_TOL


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
    _box_certified_alike(s, c)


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


# ------------------------------------------------- position + velocity at confidence

VELOCITY_MPS = 1.5


def _kinds_problem(velocity_mps: float = VELOCITY_MPS, **kw) -> Problem:
    d = _dict(**kw)
    d["tolerance"]["velocity_mps"] = velocity_mps
    return Problem.from_dict(d, source="<noise kinds engine test>")


def _same_answers_per_kind(s: dict, c: dict) -> None:
    """Streamed ``s`` against in-memory ``c`` with position and velocity rows: the ball and
    every kind's worst case at confidence to round-off (the deciding epochs of each kind are
    candidates), the box to the constraint-generation tolerance, certified on every epoch,
    and the random part alone of every kind."""
    rel = 1e-9
    assert s["ball"]["radius"] == pytest.approx(c["ball"]["radius"], rel=rel)
    assert (s["ball"]["trajectory"], s["ball"]["time_s"]) == (c["ball"]["trajectory"],
                                                              c["ball"]["time_s"])
    w, wc = s["worst_case"], c["worst_case"]
    assert set(w["requirements"]) == set(wc["requirements"]) == {"position", "velocity"}
    for kind, e in w["requirements"].items():
        ec = wc["requirements"][kind]
        for key in ("max_error", "constant_part", "random_part", "reduced_tolerance",
                    "ratio_to_tolerance", "largest_error"):
            assert e[key] == pytest.approx(ec[key], rel=rel), (kind, key)
        assert (e["trajectory"], e["time_s"], e["meets"]) == (ec["trajectory"], ec["time_s"],
                                                              ec["meets"]), kind
    for key in ("max_error_m", "noise_m", "constant_m", "ratio_to_tolerance"):
        assert w[key] == pytest.approx(wc[key], rel=rel), key
    assert (w["meets_tolerance"], w["binding_requirement"]) == (wc["meets_tolerance"],
                                                                wc["binding_requirement"])
    sa, ca = s["noise"]["random_alone"], c["noise"]["random_alone"]
    assert (sa["kind"], sa["exceeds"]) == (ca["kind"], ca["exceeds"])
    for kind in ("position", "velocity"):
        a, b = sa["requirements"][kind], ca["requirements"][kind]
        assert a["ratio"] == pytest.approx(b["ratio"], rel=rel), kind
        assert a["random"] == pytest.approx(b["random"], rel=rel), kind
        assert (a["trajectory"], a["time_s"]) == (b["trajectory"], b["time_s"]), kind
    assert s["noise"]["max_sigma_m"] == pytest.approx(c["noise"]["max_sigma_m"], rel=rel)
    _box_certified_alike(s, c)


@pytest.fixture(scope="module")
def kinds_in_memory(tmp_path_factory):
    return pipeline.run(_kinds_problem(), tmp_path_factory.mktemp("kinds"), quiet=True)


def test_chunk_reduces_each_row_by_its_own_kind() -> None:
    """A chunk's velocity rows are against V − c_p √λmax(P_V) and its position rows against
    R − c_p √λmax(P), σ from the eigenvalues of the propagated covariances (independent of
    the engine's arithmetic); the candidate epochs of the random part cover both kinds."""
    from tolsynth.app.fleet import flight_source
    from tolsynth.core.covariance import covariance_many
    from tolsynth.synth.reqanswers import requirement_of_block

    prob = _kinds_problem()
    src = flight_source(prob)
    assert src.noise_kinds == ("position", "velocity")
    ch = src.chunk([0, 1])
    assert ch.noise is not None and ch.noise.reduced
    assert ch.noise_sigma.shape == (len(ch.mapset), 2)
    covs = covariance_many([src.cut(k) for k in range(2)], prob.noise, "ground",
                           prob.model.step, prob.model.equations,
                           outputs=("position", "velocity"))
    c_p = nz.confidence_factor(0.95)
    sig = {k: np.concatenate([np.sqrt(np.linalg.eigvalsh(c.covariance(k))[:, -1])
                              for c in covs]) for k in ("position", "velocity")}
    rows = ch.rows
    keys = np.array([requirement_of_block(lab) for lab in rows.labels])[rows.block]
    for kind, tol in (("position", 1000.0), ("velocity", VELOCITY_MPS)):
        sel = keys == kind
        assert sel.any()
        np.testing.assert_allclose(rows.tol[sel], tol - c_p * sig[kind][rows.epoch[sel]],
                                   rtol=1e-9)


def test_client_radius_answers_per_kind() -> None:
    """FleetRadius: the radius of each kind at the epochs that travelled, and at every epoch
    of a flight filled on demand, equals the in-memory NoiseRadius of the same covariances."""
    from tolsynth.app.fleet import flight_source
    from tolsynth.app.fleetnoise import radius_of
    from tolsynth.compute.reduce import EpochMaps
    from tolsynth.compute.source import _stack
    from tolsynth.core.covariance import covariance_many
    from tolsynth.synth.confidence import noise_radius

    prob = _kinds_problem(count=2)
    src = flight_source(prob)
    ch = src.chunk([0, 1])
    radius = radius_of(src)
    some = np.array([3, 500, 901 + 7])
    radius.learn(EpochMaps.take(ch, some))
    covs = covariance_many([src.cut(k) for k in range(2)], prob.noise, "ground",
                           prob.model.step, prob.model.equations,
                           outputs=("position", "velocity"))
    ref = noise_radius(covs, 0.95)
    for kind in ("position", "velocity"):
        np.testing.assert_allclose(radius.at(ch.mapset, some, kind),
                                   ref.at(ch.mapset, some, kind), rtol=1e-12)
    assert radius.full == set()
    ms = _stack(src.maps([1], outputs="position"), DURATION)
    every = np.arange(len(ms))
    np.testing.assert_allclose(radius.at(ms, every, "velocity"), ref.at(ms, every, "velocity"),
                               rtol=1e-12)
    assert radius.full == {src.names[1]}
    with pytest.raises(InputError, match="tilt error was not propagated"):
        radius.at(ms, every, "tilt")


def test_local_engine_equals_in_memory_per_kind(in_memory, kinds_in_memory, tmp_path) -> None:
    """Position and velocity tolerances at confidence: the local engine (chunks of one
    flight, candidates only) gives the in-memory ball, box and worst case of each kind."""
    c = kinds_in_memory
    # the velocity tolerance binds: the ball is smaller than with the position alone
    assert c["ball"]["radius"] < in_memory["ball"]["radius"] * (1 - 1e-6)
    assert c["worst_case"]["requirements"]["velocity"]["random_part"] > 0
    s = pipeline.run(_kinds_problem(compute={"engine": "local", "chunk_flights": 1}),
                     tmp_path / "s", quiet=True)
    assert not s["compute"]["all_epochs_in_memory"]
    assert s["compute"]["candidate_epochs"] < s["compute"]["epochs"] / 5
    _same_answers_per_kind(s, c)


def test_random_velocity_alone_exceeding_is_answered_alike(tmp_path) -> None:
    """The random velocity error alone above its tolerance (the position's far below): the
    local engine answers as in memory — ball and box "no constant-error tolerance", the
    velocity's worst case not met, the position's judged on its own bound."""
    kw = {"velocity_mps": 0.05, "noise": {"accel_vrw": "0.3 m/s/sqrt(h)"}}
    c = pipeline.run(_kinds_problem(**kw), tmp_path / "m", quiet=True)
    s = pipeline.run(_kinds_problem(**kw, compute={"engine": "local", "chunk_flights": 2}),
                     tmp_path / "s", quiet=True)
    sa, ca = s["noise"]["random_alone"], c["noise"]["random_alone"]
    assert ca["exceeds"] and ca["kind"] == "velocity"
    assert not ca["requirements"]["position"]["exceeds"]
    assert s["compute"]["noise_rescan"]
    assert (sa["kind"], sa["exceeds"], sa["trajectory"], sa["time_s"]) == (
        ca["kind"], ca["exceeds"], ca["trajectory"], ca["time_s"])
    for key in ("ratio", "random", "tolerance"):
        assert sa[key] == pytest.approx(ca[key], rel=1e-9), key
    for name in ("ball", "box_uniform"):
        assert s[name]["answered"] is False and c[name]["answered"] is False
        assert s["verdicts"][name]["text"] == c["verdicts"][name]["text"]
    assert "velocity tolerance" in s["verdicts"]["ball"]["text"]
    w, wc = s["worst_case"], c["worst_case"]
    assert w["meets_tolerance"] is False and wc["meets_tolerance"] is False
    for kind in ("position", "velocity"):
        e, ec = w["requirements"][kind], wc["requirements"][kind]
        assert e["max_error"] == pytest.approx(ec["max_error"], rel=1e-9), kind
        assert e["meets"] == ec["meets"], kind
    assert w["requirements"]["velocity"]["meets"] is False
    assert w["requirements"]["position"]["meets"] is True


def test_dask_engine_equals_in_memory_per_kind(kinds_in_memory, cluster, tmp_path) -> None:
    """Position and velocity at confidence on a real Dask LocalCluster of 2 worker
    processes (chunks made again every round): the in-memory answers of each kind."""
    s = pipeline.run(_kinds_problem(compute={"engine": "dask",
                                             "scheduler": cluster.scheduler_address,
                                             "persist": False, "chunk_flights": 1}),
                     tmp_path / "d", quiet=True)
    assert s["compute"]["engine"] == "dask"
    _same_answers_per_kind(s, kinds_in_memory)

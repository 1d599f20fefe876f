"""Compute engines: the streamed solve against the in-memory one, local against
Dask on real ``distributed`` clusters (no mocks), a worker killed mid-run, a flight that
fails validation on a worker, an unreachable scheduler, monotonicity in the flights."""

from __future__ import annotations

import copy
import json
import os
import signal
import time

import numpy as np
import pytest

import tolsynth.compute.persistchoice as persist_mod
from tolsynth.app import pipeline
from tolsynth.app.cli import main
from tolsynth.app.problem import DEMO, Problem
from tolsynth.core.maps import MapSet
from tolsynth.errors import EngineError, ProblemError, TrajectoryError
from tolsynth.synth.checks import GUARANTEE_TOL
from tolsynth.synth.requirements import CircularTolerance, build_rows
from tolsynth.synth.solve import GENERATION_TOL

DURATION = 1200.0


def _problem(compute: dict | None = None, count: int = 3, files: list | None = None,
             base=None) -> Problem:
    d = copy.deepcopy(DEMO)
    d["trajectories"] = ({"files": [str(f) for f in files]} if files else
                         {"synthetic": {"count": count, "seed": 1, "duration_s": DURATION,
                                        "dt_s": 1.0}})
    d["tolerance"]["horizon_s"] = DURATION
    d["output"] = {"plots": False, "report": False, "verify": False}
    if compute is not None:
        d["compute"] = compute
    return Problem.from_dict(d, source="<engine test>", base_dir=base)


def _numbers(summary: dict) -> str:
    """The summary without what legitimately differs between engines (timings, versions,
    the [compute] table and the engine record)."""
    s = copy.deepcopy(summary)
    for k in ("timings", "versions", "compute", "certificates"):
        s.pop(k, None)
    s["problem"].pop("toml", None)
    for v in s.values():
        if isinstance(v, dict) and isinstance(v.get("certificate"), dict):
            v["certificate"].pop("timings", None)
    return json.dumps(s, sort_keys=True)


@pytest.fixture(scope="module")
def classic(tmp_path_factory):
    """The in-memory solve (no [compute]) and its all-epoch map set."""
    out = tmp_path_factory.mktemp("classic")
    prob = _problem()
    return pipeline.run(prob, out, quiet=True)


@pytest.fixture(scope="module")
def streamed(tmp_path_factory):
    """The streamed solve on the local engine (chunks of 2 flights, candidates only)."""
    out = tmp_path_factory.mktemp("streamed")
    return pipeline.run(_problem({"engine": "local", "chunk_flights": 2}), out, quiet=True)


@pytest.fixture(scope="module")
def cluster():
    """A real distributed LocalCluster of 2 worker processes (nannies restart killed ones)."""
    import logging

    from distributed import Client, LocalCluster

    cl = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=":0", silence_logs=logging.ERROR)
    client = Client(cl)
    yield cl, client
    client.close()
    cl.close()


def _full_rows(count: int = 3):
    from tolsynth.app.fleet import flight_source
    from tolsynth.compute.source import _stack

    src = flight_source(_problem(count=count))
    ms = _stack(src.maps(range(count), outputs="position"), DURATION)
    return ms, build_rows(ms, [CircularTolerance(2000.0, DURATION)])


def test_streamed_equals_in_memory(classic, streamed) -> None:
    """Ball and worst case bit-identical (their deciding epochs are candidates); boxes to the
    constraint-generation tolerance, each certified by an exact check of every epoch."""
    c, s = classic, streamed
    assert s["ball"]["radius"] == c["ball"]["radius"]
    assert s["ball"]["trajectory"] == c["ball"]["trajectory"]
    assert s["ball"]["time_s"] == c["ball"]["time_s"]
    ms, rows = _full_rows()
    # per-flight radii: exact over every epoch (independent: 1/max σ₁ of each flight's rows);
    # the in-memory solve reports them on its stride grid, so never smaller
    s1 = rows.sigma()[0]
    for k, name in enumerate(ms.names):
        exact = 1.0 / s1[np.asarray(ms.traj)[rows.epoch] == k].max()
        assert s["ball"]["per_trajectory"][name]["radius"] == pytest.approx(exact, rel=1e-14)
        assert exact <= c["ball"]["per_trajectory"][name]["radius"]
    assert s["worst_case"]["max_error_m"] == c["worst_case"]["max_error_m"]
    assert s["worst_case"]["combination_si"] == c["worst_case"]["combination_si"]
    assert s["problem"]["n_epochs"] == c["problem"]["n_epochs"]
    scale = ms.model.scale
    for name in ("box_uniform", "box_logvolume"):
        h = np.array(list(s[name]["halfwidth_si"].values())) * scale
        # independent exact check of every epoch of every flight (zonotope vertices)
        assert rows.box_ratio(h)[0].max() <= 1.0 + GUARANTEE_TOL
        assert s[name]["guaranteed"] and s[name]["all_epochs_check"]["epochs"] == len(ms)
        # the same optimum: objective within the generation tolerance of each other
        n_free = len(h)
        assert abs(s[name]["objective_value"] - c[name]["objective_value"]) <= (
            n_free * GENERATION_TOL * max(1.0, abs(c[name]["objective_value"])))
    assert s["compute"]["candidate_epochs"] < len(ms) / 5      # only a subset was solved on


def test_memory_epochs_gives_the_in_memory_solve(tmp_path, classic) -> None:
    """With every epoch in memory the streamed stages are the in-memory ones, bit for bit."""
    s = pipeline.run(_problem({"engine": "local", "memory_epochs": 10**6}), tmp_path,
                     quiet=True)
    assert s["compute"]["all_epochs_in_memory"]
    assert _numbers(s) == _numbers(classic)


def test_local_and_dask_identical(tmp_path, streamed, cluster) -> None:
    """On a running cluster (chunks made again every round, persist = false): the same bits."""
    cl, _ = cluster
    d = pipeline.run(_problem({"engine": "dask", "scheduler": cl.scheduler_address,
                               "persist": False, "chunk_flights": 2}), tmp_path, quiet=True)
    assert d["compute"]["engine"] == "dask" and not d["compute"]["persist"]
    assert d["compute"]["workers"] == 2
    # the fixture's workers were started with Dask's defaults: both run its profiler
    assert d["compute"]["worker_profilers"] == 2
    assert _numbers(d) == _numbers(streamed)


def test_local_cluster_workers_run_without_the_profiler() -> None:
    """The LocalCluster the Dask engine starts has no statistical profiler on its workers
    (asked of each worker process), and info() says so."""
    from tolsynth.compute.engine import DaskEngine, _runs_profiler

    eng = DaskEngine(scheduler=None, workers=1)
    try:
        eng._connect()
        ran = eng.client.run(_runs_profiler)
        assert len(ran) == 1 and not any(ran.values())
        assert eng.info()["worker_profilers"] == 0
    finally:
        eng.close()


def test_chunks_kept_on_disk_identical(tmp_path, streamed, cluster) -> None:
    """persist = "disk" (chunks in mapped files on the worker's local disk, only block bounds
    in memory), locally and on a running cluster: the same bits as the streamed solve."""
    cl, _ = cluster
    for i, compute in enumerate(({"engine": "local"},
                                 {"engine": "dask", "scheduler": cl.scheduler_address})):
        s = pipeline.run(_problem({**compute, "persist": "disk", "chunk_flights": 2}),
                         tmp_path / str(i), quiet=True)
        assert s["compute"]["persist"] == "disk"
        assert _numbers(s) == _numbers(streamed)


@pytest.mark.slow
def test_local_cluster_started_by_the_run(tmp_path, streamed) -> None:
    """No scheduler given: a LocalCluster of 2 workers started and closed by the run."""
    import psutil

    before = {p.pid for p in psutil.Process().children(recursive=True)}
    d = pipeline.run(_problem({"engine": "dask", "workers": 2, "chunk_flights": 2}),
                     tmp_path, quiet=True)
    assert d["compute"]["scheduler"] == "LocalCluster" and d["compute"]["persist"]
    assert _numbers(d) == _numbers(streamed)
    time.sleep(1.0)
    left = {" ".join(p.cmdline()) for p in psutil.Process().children(recursive=True)
            if p.pid not in before and p.is_running() and p.status() != psutil.STATUS_ZOMBIE}
    # the workers were closed with the run (multiprocessing's resource tracker lives on)
    assert not [c for c in left if "resource_tracker" not in c], left


def test_killed_worker_still_exact(tmp_path, streamed, cluster, monkeypatch) -> None:
    """A worker holding persisted chunks is killed (SIGKILL) after the scan: the scheduler
    makes its chunks again and the answer is complete and identical."""
    from tolsynth.compute import engine as eng

    cl, client = cluster
    killed = []
    real_check = eng.DaskEngine.check

    def check_after_kill(self, probes, top, tol, flights=False):
        if not killed:
            holders = client.who_has(self._futures)
            addr = next(iter(next(v for v in holders.values() if v)))
            pid = client.run(os.getpid, workers=[addr])[addr]
            os.kill(pid, signal.SIGKILL)
            killed.append(addr)
        return real_check(self, probes, top, tol, flights)

    monkeypatch.setattr(eng.DaskEngine, "check", check_after_kill)
    d = pipeline.run(_problem({"engine": "dask", "scheduler": cl.scheduler_address,
                               "chunk_flights": 2}), tmp_path, quiet=True)
    assert killed
    assert _numbers(d) == _numbers(streamed)


def test_worker_validation_error_is_the_local_one(tmp_path, cluster) -> None:
    """A flight file that fails validation on a worker gives the local one-line error."""
    from tolsynth.sim.flights import generate_member, write_set

    files = write_set([generate_member(1, k, DURATION, 1.0) for k in range(2)], tmp_path)
    text = files[1].read_text().splitlines()
    cols = text[0].split(",")
    row = text[500].split(",")
    row[cols.index("alt_m")] = "250000"                  # 250 km: implausible altitude
    text[500] = ",".join(row)
    files[1].write_text("\n".join(text) + "\n")
    with pytest.raises(TrajectoryError) as local:
        pipeline.run(_problem(files=files), tmp_path / "a", quiet=True)
    cl, _ = cluster
    with pytest.raises(TrajectoryError) as remote:
        pipeline.run(_problem({"engine": "dask", "scheduler": cl.scheduler_address},
                              files=files), tmp_path / "b", quiet=True)
    assert str(remote.value) == str(local.value)
    assert "alt" in str(local.value) and files[1].name in str(local.value)
    assert not (tmp_path / "b" / "summary.json").exists()


def test_unreachable_scheduler_one_line(tmp_path, capsys) -> None:
    """A scheduler nobody listens at: exit 2 within the timeout, one line with the address."""
    prob = tmp_path / "p.toml"
    d = copy.deepcopy(DEMO)
    d["compute"] = {"engine": "dask", "scheduler": "tcp://127.0.0.1:9", "timeout_s": 2}
    d["output"] = {"dir": str(tmp_path / "out")}
    from tolsynth.app.problem import to_toml

    prob.write_text(to_toml(d))
    t0 = time.perf_counter()
    code = main(["solve", str(prob), "--out", str(tmp_path / "out"), "--quiet"])
    elapsed = time.perf_counter() - t0
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert err[0].startswith("tolsynth: error: ") and "tcp://127.0.0.1:9" in err[0]
    assert elapsed < 30.0
    assert not (tmp_path / "out" / "summary.json").exists()


def test_engine_error_type() -> None:
    from tolsynth.compute.engine import DaskEngine

    eng = DaskEngine("tcp://127.0.0.1:9", timeout_s=1)
    with pytest.raises(EngineError, match=r"tcp://127\.0\.0\.1:9 within 1 s"):
        eng._connect()


@pytest.mark.parametrize("table, key", [
    ({"engine": "spark"}, "engine"),
    ({"engine": "dask", "scheduler": "localhost"}, "scheduler"),
    ({"engine": "local", "scheduler": "tcp://h:8786"}, "scheduler"),
    ({"workers": 0}, "workers"),
    ({"chunk_flights": 1.5}, "chunk_flights"),
    ({"persist": "yes"}, "persist"),
    ({"nodes": 3}, "nodes"),
])
def test_compute_table_errors(table, key) -> None:
    with pytest.raises(ProblemError, match=rf"\[compute\] {key}"):
        _problem(table)


def test_monotone_in_the_flights(tmp_path) -> None:
    """More flights: the ball and the boxes never grow, the worst case never shrinks."""
    small = pipeline.run(_problem({"engine": "local"}, count=2), tmp_path / "2", quiet=True)
    big = pipeline.run(_problem({"engine": "local"}, count=4), tmp_path / "4", quiet=True)
    assert big["ball"]["radius"] <= small["ball"]["radius"]
    assert big["worst_case"]["max_error_m"] >= small["worst_case"]["max_error_m"]
    # uniform: the scale t of the reference shape (closed form over every epoch)
    # (closed form; where validity caps bind, the conic solver's round-off)
    assert big["box_uniform"]["objective_value"] <= small["box_uniform"]["objective_value"] * (
        1.0 + GUARANTEE_TOL)
    # log-volume: Σ_j log h_j (the objective, up to the flight-set dependent scaling of the
    # solver variables), to the constraint-generation tolerance of the smaller set's answer
    logvol = {k: np.sum(np.log(list(s["box_logvolume"]["halfwidth_dimensionless"].values())))
              for k, s in (("small", small), ("big", big))}
    m = len(small["box_logvolume"]["halfwidth_dimensionless"])
    assert logvol["big"] <= logvol["small"] + m * GENERATION_TOL


def test_candidates_mapset_is_a_subset_of_the_full_one() -> None:
    """S holds the maps of the full map set at its epochs, bit for bit."""
    from tolsynth.app.fleet import Candidates, flight_source
    from tolsynth.compute.engine import LocalEngine

    src = flight_source(_problem(count=2))
    eng = LocalEngine()
    eng.open(src, 1)
    parts = eng.scan([], 2, False)
    cands = Candidates(src.model().m)
    for p in parts:
        cands.add(p.candidates)
    S = cands.mapset(src.names, src.model(), DURATION)
    full: MapSet
    full, _ = _full_rows(2)
    for e in range(len(S)):
        k = np.flatnonzero((full.traj == S.traj[e]) & (full.t == S.t[e]))
        assert len(k) == 1 and np.array_equal(full.F[k[0]], S.F[e])


def test_sweep_shares_maps_and_equals_single_solves(tmp_path, classic, capsys) -> None:
    """``solve a.toml b.toml --out DIR``: DIR/a, DIR/b; the maps are made once; each result
    is the one of its problem solved alone."""
    from tolsynth.app.problem import to_toml

    files = []
    for name, radius in (("r2000", 2000.0), ("r1500", 1500.0)):
        d = copy.deepcopy(DEMO)
        d["trajectories"] = {"synthetic": {"count": 3, "seed": 1, "duration_s": DURATION,
                                           "dt_s": 1.0}}
        d["tolerance"]["horizon_s"] = DURATION
        d["tolerance"]["radius_m"] = radius
        d["output"] = {"plots": False, "report": False, "verify": False}
        f = tmp_path / f"{name}.toml"
        f.write_text(to_toml(d))
        files.append(f)
    code = main(["solve", *map(str, files), "--out", str(tmp_path / "sweep"), "--quiet"])
    assert code == 0, capsys.readouterr().err
    a = json.loads((tmp_path / "sweep" / "r2000" / "summary.json").read_text())
    b = json.loads((tmp_path / "sweep" / "r1500" / "summary.json").read_text())
    assert "flights" in a["timings"] and "flights" not in b["timings"]     # maps made once
    assert _numbers(a).replace('"source": "' + str(files[0]) + '"', "") == _numbers(
        classic).replace('"source": "<engine test>"', "")
    # the tighter tolerance: the ball scales with R (same maps, ρ* ∝ R)
    assert b["ball"]["radius"] == pytest.approx(a["ball"]["radius"] * 0.75, rel=1e-12)
    assert b["box_uniform"]["objective_value"] == pytest.approx(
        a["box_uniform"]["objective_value"] * 0.75, rel=1e-9)


def test_sweep_refuses_same_stem(tmp_path, capsys) -> None:
    from tolsynth.app.problem import to_toml

    d = copy.deepcopy(DEMO)
    for sub in ("x", "y"):
        (tmp_path / sub).mkdir()
        (tmp_path / sub / "p.toml").write_text(to_toml(d))
    code = main(["solve", str(tmp_path / "x" / "p.toml"), str(tmp_path / "y" / "p.toml"),
                 "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "'p'" in err[0]
    assert not (tmp_path / "o").exists()


def test_cluster_without_workers_is_an_error_not_a_hang(tmp_path) -> None:
    """A reachable scheduler that has (or is left with) no worker: one line within the
    timeout, no result."""
    import logging

    from distributed import LocalCluster

    with LocalCluster(n_workers=0, processes=False, protocol="tcp", dashboard_address=":0",
                      silence_logs=logging.ERROR) as cl:
        t0 = time.perf_counter()
        with pytest.raises(EngineError, match="no worker at"):
            pipeline.run(_problem({"engine": "dask", "scheduler": cl.scheduler_address,
                                   "timeout_s": 1}), tmp_path / "o", quiet=True)
        assert time.perf_counter() - t0 < 30.0
    assert not (tmp_path / "o" / "summary.json").exists()


def test_streamed_verification_flies_the_right_flights(tmp_path) -> None:
    """With verification on, a streamed solve flies each combination on its own flight: the
    same INS records as the in-memory solve (the INS at the ball's tangent point ≈ R)."""
    def run(compute, out):
        p = _problem(compute)
        d = copy.deepcopy(p.data)
        d["output"] = {"plots": False, "report": False, "verify": True}
        return pipeline.run(Problem.from_dict(d, source="<engine test>"), out, quiet=True)

    mem = run(None, tmp_path / "m")
    st = run({"engine": "local", "chunk_flights": 2}, tmp_path / "s")
    for label in ("ball tangent point", "worst vertex of the spec"):
        a, b = st["verify"][label], mem["verify"][label]
        assert a["trajectory"] == b["trajectory"]
        assert a["ins_max_m"] == pytest.approx(b["ins_max_m"], rel=1e-9)
        assert a["linear_max_m"] == pytest.approx(b["linear_max_m"], rel=1e-12)
    assert st["verify"]["ball tangent point"]["ins_max_m"] == pytest.approx(2000.0, rel=0.01)
    for name in ("ball", "box_uniform", "worst_case"):
        assert st[name]["verify"]["nonlinear_check"] == "passed"


def test_streamed_tighten_equals_in_memory(classic, streamed) -> None:
    """[tighten] (a log-volume box with the spec as caps): certified by an exact check of
    every epoch, the same optimum as in memory to the constraint-generation tolerance."""
    c, s = classic["tighten"], streamed["tighten"]
    ms, rows = _full_rows()
    h = np.array(list(s["halfwidth_si"].values())) * ms.model.scale
    assert rows.box_ratio(h)[0].max() <= 1.0 + GUARANTEE_TOL
    assert s["guaranteed"] and s["all_epochs_check"]["epochs"] == len(ms)
    assert abs(s["objective_value"] - c["objective_value"]) <= (
        len(h) * GENERATION_TOL * max(1.0, abs(c["objective_value"])))


def test_dask_ellipsoid_identical_to_local(tmp_path, cluster) -> None:
    """The streamed ellipsoid (2 flights of 900 s) on a real cluster: the local engine's
    bits (the same reductions in the same order)."""
    from tests.test_scan import _ellipsoid_problem

    cl, _ = cluster
    loc = pipeline.run(_ellipsoid_problem({"engine": "local"}), tmp_path / "l", quiet=True)
    das = pipeline.run(_ellipsoid_problem({"engine": "dask", "scheduler": cl.scheduler_address,
                                           "persist": False}), tmp_path / "d", quiet=True)
    assert das["compute"]["engine"] == "dask" and loc["ellipsoid"]["guaranteed"]
    assert _numbers(das) == _numbers(loc)


def test_synthetic_on_dask_equals_generated_files(tmp_path, cluster, monkeypatch) -> None:
    """A ``[trajectories] synthetic`` set on the Dask engine is generated on the workers
    (FlightSource, no file written) and gives the maps and results of the same flights
    written by ``tolsynth generate --format parquet`` and read back. Parquet stores the
    frame columns bit for bit, but angles are in degrees there: the rad → deg → rad round
    trip moves an angle by at most 2 ulp (2 × 2.2e-16 relative), and the maps, a linear
    recurrence over the N = 1201 steps of a flight, by at most N ulp of their largest entry
    (2.7e-13). CSV (``%.12g``) is lossier: the Parquet set is the tight comparison."""
    from tolsynth.app.commands import generate
    from tolsynth.app.fleet import flight_source

    cl, _ = cluster
    compute = {"engine": "dask", "scheduler": cl.scheduler_address, "persist": False,
               "chunk_flights": 2}
    monkeypatch.chdir(tmp_path)
    syn = pipeline.run(_problem(compute), tmp_path / "syn", quiet=True)
    assert not list(tmp_path.rglob("synthetic_*"))           # nothing written but results
    files = generate(3, 1, DURATION, 1.0, tmp_path / "gen", fmt="parquet")
    fil = pipeline.run(_problem(compute, files=files), tmp_path / "fil", quiet=True)
    src_s, src_f = (flight_source(_problem(compute, files=f)) for f in (None, files))
    assert src_s.names == src_f.names and src_f.flights
    eps, n_steps = np.finfo(float).eps, DURATION + 1
    for k in range(3):
        ts, tf = src_s.trajectory(k), src_f.trajectory(k)
        for col in ("time", "alt", "v_enu", "f_body", "omega_body"):
            np.testing.assert_array_equal(getattr(ts, col), getattr(tf, col))
        for col in ("lat", "lon", "heading", "pitch", "roll"):
            np.testing.assert_allclose(getattr(tf, col), getattr(ts, col), rtol=2 * eps,
                                       atol=0)
    ch_s, ch_f = src_s.chunk(range(3)), src_f.chunk(range(3))
    for x, y in ((ch_s.rows.G, ch_f.rows.G), (ch_s.mapset.F, ch_f.mapset.F)):
        assert np.abs(x - y).max() <= n_steps * eps * np.abs(x).max()
    rel = n_steps * eps
    assert fil["ball"]["radius"] == pytest.approx(syn["ball"]["radius"], rel=rel)
    assert (fil["ball"]["trajectory"], fil["ball"]["time_s"]) == (syn["ball"]["trajectory"],
                                                                 syn["ball"]["time_s"])
    assert fil["worst_case"]["max_error_m"] == pytest.approx(syn["worst_case"]["max_error_m"],
                                                             rel=rel)
    for name in ("box_uniform", "box_logvolume"):
        a, b = syn[name]["objective_value"], fil[name]["objective_value"]
        assert abs(a - b) <= len(syn[name]["halfwidth_si"]) * GENERATION_TOL * max(1.0, abs(a))
        assert syn[name]["guaranteed"] and fil[name]["guaranteed"]


def test_dask_persist_default_from_the_workers_memory_limit(tmp_path, streamed,
                                                           monkeypatch) -> None:
    """persist unset on Dask: the chunks stay in the workers' memory when all of them fit in
    half the workers' total memory_limit, else in mapped files on their disks ("disk") when
    the files fit in half the free space of the workers' disks, else they are made again
    every round (False); the
    choice, its reason and the estimate are recorded, the estimate is within 10 % of the
    chunks' measured bytes, and the answers are the streamed ones bit for bit. A real
    LocalCluster of 2 workers with memory_limit 2 MB each (Dask's own pause/terminate
    thresholds off so the tiny limit only informs the choice)."""
    import logging

    import dask
    from distributed import Client, LocalCluster

    off = {"distributed.worker.memory.target": False, "distributed.worker.memory.spill": False,
           "distributed.worker.memory.pause": False,
           "distributed.worker.memory.terminate": False}
    with dask.config.set(off):
        cl = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                          memory_limit="2MB", dashboard_address=":0",
                          silence_logs=logging.ERROR)
        client = Client(cl)
        try:
            compute = {"engine": "dask", "scheduler": cl.scheduler_address, "chunk_flights": 2}
            one = pipeline.run(_problem(compute, count=1), tmp_path / "one", quiet=True)
            three = pipeline.run(_problem(compute), tmp_path / "three", quiet=True)
            # no disk share at all: the files cannot fit either, the maps are made again
            monkeypatch.setattr(persist_mod, "PERSIST_DISK_SHARE", 1e-12)
            again = pipeline.run(_problem(compute), tmp_path / "again", quiet=True)
        finally:
            client.close()
            cl.close()
    c1, c3 = one["compute"], three["compute"]
    assert c1["persist"] is True and c1["persist_choice"]["persist"] is True
    assert c3["persist"] == "disk" and c3["persist_choice"]["persist"] == "disk"
    for c in (c1, c3):
        ch = c["persist_choice"]
        assert ch["workers_memory_bytes"] == 2 * 2_000_000 and ch["share"] == 0.5
        assert ch["estimated_bytes"] == pytest.approx(c["chunk_bytes_total"], rel=0.1)
        assert "memory_limit" in ch["reason"]
    assert (c1["persist_choice"]["estimated_bytes"] <= 2e6
            < c3["persist_choice"]["estimated_bytes"])
    assert _numbers(three) == _numbers(streamed)
    ca = again["compute"]
    assert ca["persist"] is False and ca["persist_choice"]["persist"] is False
    assert "made again every round" in ca["persist_choice"]["reason"]
    assert "GB free" in ca["persist_choice"]["reason"]
    assert ca["persist_choice"]["estimated_spill_bytes"] < ca["persist_choice"]["estimated_bytes"]
    assert _numbers(again) == _numbers(streamed)


NOISE = {"gyro_arw": "0.002 deg/sqrt(h)", "accel_vrw": "25 ug/sqrt(Hz)"}


@pytest.mark.parametrize(("extra", "noise"), [
    ({}, None), ({"velocity_mps": 5.0}, None), ({"kind": "square"}, None),
    ({"confidence": 0.95}, NOISE), ({"confidence": 0.95, "velocity_mps": 5.0}, NOISE),
    ({}, NOISE)])
def test_spill_estimate_is_the_chunks_file_size(extra, noise) -> None:
    """The estimate of the chunks' files with persist = "disk" is within 5 % of what a real
    chunk writes (:attr:`Chunk.spill_bytes`), with and without random errors (then the rows
    and each kind's σ are written too)."""
    from tolsynth.app.fleet import flight_source
    from tolsynth.app.memory import spill_bytes_estimate

    d = copy.deepcopy(DEMO)
    d["trajectories"] = {"synthetic": {"count": 4, "seed": 1, "duration_s": DURATION,
                                       "dt_s": 1.0}}
    d["tolerance"] |= {"horizon_s": DURATION} | extra
    if noise is not None:
        d["noise"] = dict(noise)
    d["output"] = {"plots": False, "report": False, "verify": False}
    problem = Problem.from_dict(d, source="<spill test>")
    source = flight_source(problem)
    written = source.chunk([0, 1, 2, 3]).spill_bytes
    assert spill_bytes_estimate(problem) == pytest.approx(written, rel=0.05)

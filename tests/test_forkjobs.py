"""forkjobs.split_run: the child's work comes back from the forked child or, when the child
fails in any way, is done in this process; the answer is the same either way.

Independent answers: the process ids (who did the work), the values computed serially, and
a solve's figures drawn with and without the fork (byte-identical PNG files, same captions).
"""

from __future__ import annotations

import json
import os
import signal
import threading
import time
import tomllib
from pathlib import Path

import pytest

from tolsynth.app import forkjobs

PARENT = os.getpid()
ROOT = Path(__file__).resolve().parents[1]

needs_fork = pytest.mark.skipif(not forkjobs.fork_safe(), reason="no safe fork here")


@needs_fork
def test_child_work_done_in_a_child_process():
    child, mine = forkjobs.split_run(lambda: {"pid": os.getpid(), "x": [1, 2.5]},
                                     lambda: os.getpid())
    assert mine == PARENT
    assert child["pid"] != PARENT and child["x"] == [1, 2.5]


def _fails_in_child(how: str):
    def work():
        if os.getpid() != PARENT:
            if how == "raise":
                raise RuntimeError("boom")
            if how == "kill":
                os.kill(os.getpid(), signal.SIGKILL)
            if how == "hang":
                time.sleep(60)
            if how == "garbage":
                return {1, 2}                    # not JSON: the child cannot send it
        return {"pid": os.getpid()}
    return work


@needs_fork
@pytest.mark.parametrize("how", ["raise", "kill", "garbage", "hang"])
def test_failed_child_work_is_redone_here(how, monkeypatch):
    monkeypatch.setattr(forkjobs, "MIN_WAIT_S", 0.5)
    t0 = time.perf_counter()
    child, mine = forkjobs.split_run(_fails_in_child(how), lambda: "parent")
    assert mine == "parent"
    assert child == {"pid": PARENT}               # done here, after the child failed
    assert time.perf_counter() - t0 < 20.0        # a hanging child is killed, not awaited


def test_no_fork_with_other_threads_alive():
    stop = threading.Event()
    t = threading.Thread(target=stop.wait)
    t.start()
    try:
        assert not forkjobs.fork_safe()
        child, mine = forkjobs.split_run(lambda: os.getpid(), lambda: os.getpid())
        assert child == mine == PARENT
    finally:
        stop.set()
        t.join()


def test_parent_error_propagates_and_child_is_reaped():
    def bad():
        raise ValueError("parent failed")
    with pytest.raises(ValueError, match="parent failed"):
        forkjobs.split_run(lambda: time.sleep(0.2) or 1, bad)
    with pytest.raises(ChildProcessError):
        os.waitpid(-1, os.WNOHANG)                # no child left behind


@needs_fork
def test_solve_figures_identical_with_and_without_fork(tmp_path, monkeypatch):
    from tolsynth.app import pipeline
    from tolsynth.app.problem import Problem

    d = tomllib.loads((ROOT / "problems" / "bench_36.toml").read_text())
    d["trajectories"]["synthetic"].update(count=2, duration_s=400.0)
    d["tolerance"].update(radius_m=1000.0, horizon_s=400.0)
    d["output"] = {"plots": True, "report": False, "verify": True}
    prob = Problem.from_dict(d, source="<fork>")
    forked: list[bool] = []
    real = forkjobs.fork_safe
    monkeypatch.setattr(forkjobs, "fork_safe", lambda: forked.append(real()) or forked[-1])
    pipeline.run(prob, tmp_path / "fork", quiet=True)
    assert forked == [True]
    monkeypatch.setattr(forkjobs, "fork_safe", lambda: False)
    pipeline.run(prob, tmp_path / "serial", quiet=True)
    a = json.loads((tmp_path / "fork" / "summary.json").read_text())
    b = json.loads((tmp_path / "serial" / "summary.json").read_text())
    assert a["figures"] == b["figures"] and list(a["figures"]) == list(b["figures"])
    assert a["figure_captions"] == b["figure_captions"]
    assert len(a["figures"]) >= 4
    for name in a["figures"].values():
        assert (tmp_path / "fork" / name).read_bytes() == (tmp_path / "serial" / name).read_bytes()

"""forkjobs.split_run: the child's work comes back from the forked child or, when the child
fails in any way, is done in this process; the answer is the same either way.

Independent answers: the process ids (who did the work), the values computed serially, and
a solve's figures drawn with and without the fork (byte-identical PNG files, same captions).
The fork cases run in a fresh interpreter: threads left by other tests (a Dask cluster's IO
loop, tqdm's monitor) rightly make :func:`forkjobs.fork_safe` refuse to fork.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest

from tolsynth.app import forkjobs

ROOT = Path(__file__).resolve().parents[1]

linux = pytest.mark.skipif(not sys.platform.startswith("linux") or (os.cpu_count() or 1) < 2,
                           reason="forking is used on Linux with >= 2 cores only")


def _fresh(code: str, timeout: float = 120.0) -> dict:
    """Run ``code`` in a new interpreter (this tree first on the path); its last stdout
    line is JSON."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env["MPLBACKEND"] = "Agg"
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], env=env, cwd=ROOT,
                         capture_output=True, text=True, timeout=timeout)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


@linux
def test_child_work_done_in_a_child_process():
    got = _fresh("""
        import json, os
        from tolsynth.app import forkjobs
        safe = forkjobs.fork_safe()
        child, mine = forkjobs.split_run(lambda: {"pid": os.getpid(), "x": [1, 2.5]},
                                         lambda: os.getpid())
        print(json.dumps({"safe": safe, "parent": os.getpid(), "child": child, "mine": mine}))
    """)
    assert got["safe"] and got["mine"] == got["parent"]
    assert got["child"]["pid"] != got["parent"] and got["child"]["x"] == [1, 2.5]


@linux
@pytest.mark.parametrize("how", ["raise", "kill", "garbage", "hang"])
def test_failed_child_work_is_redone_here(how):
    got = _fresh(f"""
        import json, os, signal, time
        from tolsynth.app import forkjobs
        forkjobs.MIN_WAIT_S = 0.5
        parent = os.getpid()
        def work():
            if os.getpid() != parent:
                how = {how!r}
                if how == "raise":
                    raise RuntimeError("boom")
                if how == "kill":
                    os.kill(os.getpid(), signal.SIGKILL)
                if how == "hang":
                    time.sleep(60)
                if how == "garbage":
                    return {{1, 2}}            # not JSON: the child cannot send it
            return {{"pid": os.getpid()}}
        t0 = time.perf_counter()
        child, mine = forkjobs.split_run(work, lambda: "parent")
        try:
            os.waitpid(-1, os.WNOHANG)
            left = True
        except ChildProcessError:
            left = False
        print(json.dumps({{"parent": parent, "child": child, "mine": mine, "left": left,
                          "s": time.perf_counter() - t0}}))
    """)
    assert got["mine"] == "parent"
    assert got["child"] == {"pid": got["parent"]}       # done here, after the child failed
    assert not got["left"]                              # the child was reaped
    assert got["s"] < 20.0                              # a hanging child is killed


def test_no_fork_with_other_threads_alive():
    stop = threading.Event()
    t = threading.Thread(target=stop.wait)
    t.start()
    try:
        assert not forkjobs.fork_safe()
        child, mine = forkjobs.split_run(lambda: os.getpid(), lambda: os.getpid())
        assert child == mine == os.getpid()
    finally:
        stop.set()
        t.join()


def test_parent_error_propagates():
    def bad():
        raise ValueError("parent failed")
    with pytest.raises(ValueError, match="parent failed"):
        forkjobs.split_run(lambda: time.sleep(0.2) or 1, bad)


@linux
def test_solve_figures_identical_with_and_without_fork(tmp_path):
    got = _fresh(f"""
        import json, tomllib
        from pathlib import Path
        from tolsynth.app import forkjobs, pipeline
        from tolsynth.app.problem import Problem
        d = tomllib.loads(Path("problems/bench_36.toml").read_text())
        d["trajectories"]["synthetic"].update(count=2, duration_s=400.0)
        d["tolerance"].update(radius_m=1000.0, horizon_s=400.0)
        d["output"] = {{"plots": True, "report": False, "verify": True}}
        prob = Problem.from_dict(d, source="<fork>")
        out = Path({str(tmp_path)!r})
        forked = []
        real = forkjobs.fork_safe
        forkjobs.fork_safe = lambda: forked.append(real()) or forked[-1]
        pipeline.run(prob, out / "fork", quiet=True)
        forkjobs.fork_safe = lambda: False
        pipeline.run(prob, out / "serial", quiet=True)
        print(json.dumps({{"forked": forked}}))
    """, timeout=300.0)
    assert got["forked"] == [True]
    a = json.loads((tmp_path / "fork" / "summary.json").read_text())
    b = json.loads((tmp_path / "serial" / "summary.json").read_text())
    assert a["figures"] == b["figures"] and list(a["figures"]) == list(b["figures"])
    assert a["figure_captions"] == b["figure_captions"]
    assert len(a["figures"]) >= 4
    for name in a["figures"].values():
        assert (tmp_path / "fork" / name).read_bytes() == (tmp_path / "serial" / name).read_bytes()
    # the tables, written by this process while the child draws: the same files and records
    csvs = sorted(p.name for p in (tmp_path / "fork").glob("*.csv"))
    assert csvs == sorted(p.name for p in (tmp_path / "serial").glob("*.csv"))
    assert "tolerances.csv" in csvs
    for name in csvs:
        assert (tmp_path / "fork" / name).read_bytes() == (tmp_path / "serial" / name).read_bytes()
    assert a["ranking"] == b["ranking"] and a["verdicts"] == b["verdicts"]
    assert list(a["timings"]) == list(b["timings"]) and a["timings"]["tables"] > 0

"""glibc heap reuse inside engine tasks: page faults counted in a process started with the
Dask nanny's ``MALLOC_TRIM_THRESHOLD_`` (which switches off glibc's dynamic mmap threshold)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from tolsynth.compute import heap, tasks

PROBE = r"""
import json, resource, time
import numpy as np
from tolsynth.compute.heap import IDLE_S, heap_reuse

def minflt():
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt

def faults(n=200, size=2**20 // 8):
    before = minflt()
    for _ in range(n):
        a = np.ones(size)          # 1 MiB (under NumPy's huge-page size), every page written
        a += 1.0
        del a
    return minflt() - before

def working_set(rounds=4, n=128):
    # 128 MiB alive at once, then freed: the heap's free top is 128 MiB each round
    before = minflt()
    for _ in range(rounds):
        arrays = [np.ones(2**20 // 8) for _ in range(n)]
        del arrays
    return minflt() - before

outside = faults()
with heap_reuse():
    faults(2)                      # the heap grows once
    inside = faults()
    working_set(1)
    kept = working_set()           # not trimmed within a task
with heap_reuse():                 # the next task at once: the heap was not given back
    next_task = working_set()
time.sleep(IDLE_S + 1.0)           # idle: the nanny's setting is back
after = faults()
print(json.dumps({"outside": outside, "inside": inside, "kept": kept,
                  "next_task": next_task, "after": after}))
"""

glibc = pytest.mark.skipif(heap._libc() is None or not sys.platform.startswith("linux"),
                           reason="glibc's mallopt is needed")


def _run(env_extra: dict[str, str]) -> dict[str, int]:
    env = {k: v for k, v in os.environ.items() if k not in heap.THRESHOLD_VARIABLES}
    env.update(env_extra)
    out = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True,
                         text=True, check=True)
    return json.loads(out.stdout)


@glibc
def test_static_threshold_refaults_and_heap_reuse_stops_it() -> None:
    # 200 arrays of 256 pages: a fresh mmap each faults in every page (≥ 200 × 256)
    r = _run({"MALLOC_TRIM_THRESHOLD_": "65536"})
    pages = 200 * 256
    assert r["outside"] >= pages
    assert r["inside"] < pages / 10          # reused heap: no first touch
    # 4 rounds of a 128 MiB working set (32 768 pages each): trimmed past 64 MiB, every
    # round would fault all of it in again; kept, within a task and into the next one
    # that follows at once, almost none
    assert r["kept"] < 32768 / 10 and r["next_task"] < 32768 / 10
    assert r["after"] >= pages               # the nanny's setting is back once idle


@glibc
def test_no_threshold_variable_means_no_change() -> None:
    # glibc's dynamic threshold already reuses the heap after the first free
    r = _run({})
    assert r["outside"] < 200 * 256 / 4 and r["inside"] < 200 * 256 / 10
    assert r["after"] < 200 * 256 / 4


def test_engine_tasks_run_inside_heap_reuse() -> None:
    for name in ("_make_chunk", "_scan_chunk", "_check_chunk", "_scan_fresh", "_check_fresh",
                 "_flights_chunk", "_flights_fresh", "_full_maps"):
        fn = getattr(tasks, name)
        assert fn.__wrapped__.__name__ == name     # wrapped by with_heap_reuse
        assert fn.__module__ == tasks.__name__     # still pickled by reference

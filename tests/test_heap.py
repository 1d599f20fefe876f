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
import json, resource
import numpy as np
from tolsynth.compute.heap import heap_reuse

def faults(n=200, size=2**20 // 8):
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(n):
        a = np.ones(size)          # 1 MiB (under NumPy's huge-page size), every page written
        a += 1.0
        del a
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before

outside = faults()
with heap_reuse():
    faults(2)                      # the heap grows once
    inside = faults()
after = faults()
print(json.dumps({"outside": outside, "inside": inside, "after": after}))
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
    assert r["after"] >= pages               # the nanny's setting is back after the block


@glibc
def test_no_threshold_variable_means_no_change() -> None:
    # glibc's dynamic threshold already reuses the heap after the first free
    r = _run({})
    assert r["outside"] < 200 * 256 / 4 and r["inside"] < 200 * 256 / 10


def test_engine_tasks_run_inside_heap_reuse() -> None:
    for name in ("_make_chunk", "_scan_chunk", "_check_chunk", "_scan_fresh", "_check_fresh",
                 "_flights_chunk", "_flights_fresh", "_full_maps"):
        fn = getattr(tasks, name)
        assert fn.__wrapped__.__name__ == name     # wrapped by with_heap_reuse
        assert fn.__module__ == tasks.__name__     # still pickled by reference

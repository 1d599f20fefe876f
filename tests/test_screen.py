"""Screened checks of a streamed solve whose maps are made again every pass: the flight
bounds are upper bounds of the exact per-flight maxima (and exact for the scan's own
probes), and a solve so screened gives the summary of one that keeps its chunks while it
makes far fewer flights again."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.test_engine import _numbers
from tolsynth.app import pipeline
from tolsynth.app.fleet import flight_source
from tolsynth.app.problem import DEMO, Problem
from tolsynth.compute import screen as scr
from tolsynth.compute.reduce import flight_maxima, scan
from tolsynth.compute.source import FlightSource

DURATION = 900.0
COUNT = 12


def _problem(persist: bool) -> Problem:
    d = copy.deepcopy(DEMO)
    d["trajectories"] = {"synthetic": {"count": COUNT, "seed": 4, "duration_s": DURATION,
                                       "dt_s": 1.0, "profile": "airliner"}}
    d["tolerance"].update(horizon_s=DURATION, radius_m=400.0)
    d.pop("tighten", None)
    d["risk"] = {"support": "exact"}
    d["compute"] = {"engine": "local", "chunk_flights": 3, "persist": persist}
    d["output"] = {"plots": False, "report": False, "verify": False}
    return Problem.from_dict(d, source="<screen test>")


@pytest.fixture(scope="module")
def chunk():
    """A real chunk of 3 flights, its scan (the box probe of the unit cube) and screen."""
    src = flight_source(_problem(False))
    ch = src.chunk([0, 1, 2])
    probes = [("box", np.ones(src.model().m))]
    part = scan(ch, probes, 4, False, src.stride_counts(ch.mapset))
    return ch, probes, scr.screen_of(ch, probes, part)


@settings(max_examples=25, deadline=None)
@given(kind=st.sampled_from(["box", "ball", "point", "ellipsoid"]),
       seed=st.integers(0, 2**31 - 1))
def test_flight_bounds_bound_the_exact_maxima(chunk, kind, seed) -> None:
    ch, _, sc = chunk
    m = ch.rows.m
    rng = np.random.default_rng(seed)
    val = rng.lognormal(size=m) * 10.0 ** rng.uniform(-2, 2, size=m)
    if kind == "ball":
        val = float(val[0])
    elif kind == "point":
        val = val * rng.choice([-1.0, 1.0], size=m)
    elif kind == "ellipsoid":
        B = rng.normal(size=(m, m)) * val
        val = B @ B.T
    probe = (kind, val)
    ub, exact = scr.flight_bounds(sc, [probe])
    fl, ratio, _ = flight_maxima(ch, [probe])
    assert list(fl) == list(sc.flights) and not exact.any()
    assert np.all(ub[0] >= ratio[0])
    if kind == "ball":                      # r · max σ₁ is attained: the bound is the maximum
        np.testing.assert_allclose(ub[0], ratio[0], rtol=1e-13)


def test_the_scans_probe_is_known_exactly(chunk) -> None:
    ch, probes, sc = chunk
    ub, exact = scr.flight_bounds(sc, probes)
    _, ratio, _ = flight_maxima(ch, probes)
    assert exact.all()
    np.testing.assert_array_equal(ub, ratio)


def test_screened_solve_equals_the_kept_one_and_makes_fewer_flights(tmp_path, monkeypatch
                                                                    ) -> None:
    made: list[int] = []
    real = FlightSource.chunk

    def counting(self, flights):
        made.append(len(flights))
        return real(self, flights)

    monkeypatch.setattr(FlightSource, "chunk", counting)
    kept = pipeline.run(_problem(True), tmp_path / "kept", quiet=True)
    assert sum(made) == COUNT                       # made once, kept for every pass
    made.clear()
    screened = pipeline.run(_problem(False), tmp_path / "screened", quiet=True)
    passes = screened["compute"]["rounds"]
    assert passes >= 2                              # the scan and at least one check
    # the scan makes every flight; the checks only those whose bounds reach a threshold
    assert sum(made) - COUNT < (passes - 1) * COUNT
    assert _numbers(kept) == _numbers(screened)

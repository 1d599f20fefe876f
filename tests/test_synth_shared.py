"""One of each: epoch selection (MapSet.stack and Requirement.epochs), R(t) interpolation,
the 2×2 largest eigenvalue, ALIGNMENTS."""

from __future__ import annotations

import numpy as np
import pytest

from tolsynth.core import errormodel, maps
from tolsynth.sim import ins
from tolsynth.synth.requirements import CircularTolerance, build_rows, interpolate_tolerance

from .test_solve import SIX, make_mapset


def test_stack_and_requirement_select_the_same_epochs() -> None:
    ms = make_mapset(SIX, E=200, seed=2)                  # t = 0, 10, …, 990 s per flight
    req = CircularTolerance(2000.0, horizon_s=500.0, stride_s=30.0)
    expect = np.flatnonzero((ms.t <= 500.0) & (np.round(ms.t) % 30 == 0))
    np.testing.assert_array_equal(req.epochs(ms), expect)
    np.testing.assert_array_equal(np.flatnonzero(maps.select_epochs(ms.t, 500.0, 30.0)), expect)


def test_tolerance_table_interpolation() -> None:
    table = np.array([[600.0, 300.0], [0.0, 100.0], [1200.0, 300.0]])   # unsorted rows
    t = np.array([-5.0, 0.0, 300.0, 600.0, 900.0, 5000.0])
    np.testing.assert_allclose(interpolate_tolerance(table, t),
                               [100.0, 100.0, 200.0, 300.0, 300.0, 300.0], rtol=1e-15)


def test_largest_eigenvalue_2x2_and_ellipsoid_ratio() -> None:
    ms = make_mapset(SIX, E=40, seed=3)
    rows = build_rows(ms, CircularTolerance(2000.0))
    rng = np.random.default_rng(0)
    B = rng.normal(size=(6, 6)) * 1e-5
    ref = np.linalg.svd(rows.G @ B, compute_uv=False)[:, 0]
    np.testing.assert_allclose(rows.ellipsoid_ratio(B @ B.T), ref, rtol=1e-9)
    s1, _ = rows.sigma()
    np.testing.assert_allclose(s1, np.linalg.svd(rows.G, compute_uv=False)[:, 0], rtol=1e-9)


@pytest.mark.parametrize("module", [maps, ins])
def test_alignments_defined_once(module) -> None:
    assert module.ALIGNMENTS is errormodel.ALIGNMENTS

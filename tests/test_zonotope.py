"""Exact zonotope maxima vs brute-force vertex enumeration (2^m vertices, m ≤ 12)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tolsynth.synth import zonotope


def _brute_all(N: np.ndarray, h: np.ndarray) -> np.ndarray:
    return np.array([zonotope.brute_force_max_norm(n, h)[0] for n in N])


@pytest.mark.parametrize("m", [1, 2, 3, 5, 8, 12])
def test_max_norm_matches_brute_force(m: int) -> None:
    rng = np.random.default_rng(m)
    N = rng.normal(size=(20, 2, m)) * rng.uniform(0.01, 10.0, size=m)
    h = rng.uniform(0.0, 3.0, size=m)
    vals, verts = zonotope.max_norm_box(N, h)
    ref = _brute_all(N, h)
    np.testing.assert_allclose(vals, ref, rtol=1e-13, atol=1e-15)
    # the returned vertex is a box vertex attaining the value
    assert np.all(np.abs(np.abs(verts) - h) <= 1e-15)
    np.testing.assert_allclose(np.linalg.norm(np.einsum("erm,em->er", N, verts), axis=1), vals,
                               rtol=1e-13)
    pv, pverts = zonotope.max_norm_box_patterns(N, h)           # O(m²) sign-pattern route
    np.testing.assert_allclose(pv, ref, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(np.einsum("erm,em->er", N, pverts), axis=1), ref,
                               rtol=1e-13)


def test_degenerate_matrices() -> None:
    rng = np.random.default_rng(7)
    m = 7
    h = rng.uniform(0.5, 2.0, size=m)
    a = rng.normal(size=(2, 1))
    cases = [
        np.zeros((2, m)),                                            # epoch 0
        a @ rng.normal(size=(1, m)),                                 # rank 1
        np.c_[rng.normal(size=(2, 3)), np.zeros((2, 4))],            # zero columns
        np.c_[a, 2 * a, -a, rng.normal(size=(2, 4))],                # parallel columns
        np.r_[rng.normal(size=(1, m)), np.zeros((1, m))],            # one row only
    ]
    N = np.stack(cases)
    vals, verts = zonotope.max_norm_box(N, h)
    np.testing.assert_allclose(vals, _brute_all(N, h), rtol=1e-13, atol=1e-300)
    np.testing.assert_allclose(np.linalg.norm(np.einsum("erm,em->er", N, verts), axis=1), vals,
                               rtol=1e-13, atol=1e-300)
    np.testing.assert_allclose(zonotope.max_norm_box_patterns(N, h)[0], vals, rtol=1e-13)
    assert vals[0] == 0.0


def test_patterns_do_not_depend_on_h() -> None:
    rng = np.random.default_rng(3)
    m = 9
    N = rng.normal(size=(15, 2, m))
    s = zonotope.sign_patterns(N)
    assert s.shape == (15, m, m) and s.dtype == np.int8
    for _ in range(5):
        h = rng.uniform(0.0, 5.0, size=m)
        y = np.einsum("ekj,erj->ekr", s.astype(float), N * h)
        best = np.linalg.norm(y, axis=2).max(axis=1)
        np.testing.assert_allclose(best, _brute_all(N, h), rtol=1e-13)
    # single matrix form
    assert zonotope.sign_patterns(N[0]).shape == (m, m)


def test_square_tolerance_brute_force() -> None:
    rng = np.random.default_rng(11)
    m = 10
    N = rng.normal(size=(12, 2, m))
    h = rng.uniform(0.1, 1.0, size=m)
    vals, r, vert = zonotope.max_abs_box(N, h)
    signs = 1.0 - 2.0 * ((np.arange(2 ** m)[:, None] >> np.arange(m)) & 1)
    pts = signs * h
    ref = np.abs(np.einsum("erm,pm->epr", N, pts)).max(axis=(1, 2))
    np.testing.assert_allclose(vals, ref, rtol=1e-13)
    np.testing.assert_allclose(np.abs(np.einsum("em,em->e", N[np.arange(12), r], vert)), vals,
                               rtol=1e-13)


def test_chunking_consistent(monkeypatch) -> None:
    rng = np.random.default_rng(5)
    N = rng.normal(size=(50, 2, 6))
    h = rng.uniform(size=6)
    a, _ = zonotope.max_norm_box(N, h)
    monkeypatch.setattr(zonotope, "CHUNK", 7)
    b, _ = zonotope.max_norm_box(N, h)
    np.testing.assert_array_equal(a, b)


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 8), st.integers(0, 2 ** 31 - 1))
def test_property_brute_force(m: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    N = rng.normal(size=(2, m)) * (rng.uniform(size=m) > 0.2)
    h = rng.uniform(0.0, 2.0, size=m)
    v, x = zonotope.max_norm_box(N, h)
    ref, _ = zonotope.brute_force_max_norm(N, h)
    assert abs(v - ref) <= 1e-12 * max(ref, 1.0)
    assert abs(np.linalg.norm(N @ x) - v) <= 1e-12 * max(ref, 1.0)
    assert abs(zonotope.max_norm_box_patterns(N, h)[0] - ref) <= 1e-12 * max(ref, 1.0)

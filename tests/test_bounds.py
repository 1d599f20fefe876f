"""Block bounds of the streamed checks: every bound is an upper bound of the exact
ratio on every row of its block, and the pruned evaluation gives the exact maximum, its row
and every row above the floor, the same as evaluating every row; a chunk spilled to disk
gives the same reductions and leaves no file behind."""

from __future__ import annotations

import dataclasses
import os

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tolsynth.compute.bounds import BLOCK, BlockBounds, block_bounds, pruned_ratio
from tolsynth.compute.reduce import check, probe_ratio
from tolsynth.compute.source import Chunk
from tolsynth.synth.requirements import Rows, concat_rows


def _rows(rng: np.random.Generator, K: int, m: int, linear_share: float = 0.0
          ) -> tuple[Rows, np.ndarray]:
    """Random smooth-in-time rows of a few flights (the shape of real maps: slowly varying)."""
    t = np.linspace(0.0, 1.0, K)[:, None, None]
    G = (rng.normal(size=(1, 2, m)) * t + rng.normal(size=(1, 2, m)) * np.sin(7 * t)
         + 0.3 * rng.normal(size=(K, 2, m)))
    lin = rng.random(K) < linear_share
    G[lin, 1, :] = 0.0
    flights = np.sort(rng.integers(0, 4, K))
    rows = Rows(G, lin, np.arange(K), np.zeros(K, np.int64), np.ones(K), ["b"], ["m"], ["c"])
    return rows, flights


def _probes(rng: np.random.Generator, m: int, scale: float) -> list:
    h = scale * rng.uniform(0.2, 1.0, m)
    B = rng.normal(size=(m, m)) * scale
    return [("box", h), ("point", h * rng.choice([-1.0, 1.0], m)), ("ball", np.array(scale)),
            ("sigma", None), ("ellipsoid", B @ B.T)]


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), K=st.integers(1, 400), m=st.integers(1, 9),
       scale=st.floats(0.01, 2.0), linear=st.sampled_from([0.0, 0.3, 1.0]))
def test_bounds_are_upper_bounds_and_pruning_is_exact(seed, K, m, scale, linear) -> None:
    rng = np.random.default_rng(seed)
    rows, flights = _rows(rng, K, m, linear)
    bb = block_bounds(rows, flights, size=7)
    # blocks: consecutive, cover every row once, never span two flights, at most 7 rows
    assert bb.start[0] == 0 and bb.start[-1] == K and np.all(np.diff(bb.start) >= 1)
    assert np.all(np.diff(bb.start) <= 7)
    for a, b in zip(bb.start[:-1], bb.start[1:], strict=True):
        assert len(set(flights[a:b])) == 1
    which = np.repeat(np.arange(bb.n), np.diff(bb.start))
    for probe in _probes(rng, m, scale):
        exact = probe_ratio(rows, probe)
        bound = bb.bound(probe)
        assert np.all(exact <= bound[which] * (1 + 1e-12) + 1e-300)
        # the exact formulas on a subset of rows may sum the m terms in another order
        # (BLAS kernels depend on the row count): equal to m rounding errors
        rtol = 4 * m * np.finfo(float).eps
        for floor in (np.inf, 1.0, float(np.median(exact))):
            got = pruned_ratio(rows, bb, probe, floor, first=1)
            k = int(np.argmax(exact))
            assert got.max() == pytest.approx(exact[k], rel=rtol, abs=0)
            above = exact > floor * (1 + rtol)
            np.testing.assert_allclose(got[above], exact[above], rtol=rtol, atol=0)
            got2, evaluated = pruned_ratio(rows, bb, probe, floor, first=1,
                                           with_evaluated=True)
            assert np.array_equal(got2, got) and np.all(got[~evaluated] == 0.0)
            assert np.all(bound[which][~evaluated] < max(min(floor, exact.max()), 0) + 1e-300
                          ) or not (~evaluated).any()
            np.testing.assert_allclose(got[evaluated], exact[evaluated], rtol=rtol, atol=0)
        # grouped by flight: every flight's maximum exact
        block_flight = flights[bb.start[:-1]]
        got = pruned_ratio(rows, bb, probe, np.inf, group=block_flight)
        for f in np.unique(flights):
            sel = flights == f
            assert got[sel].max() == pytest.approx(exact[sel].max(), rel=rtol, abs=0)


def test_blocks_break_at_flights_and_requirement_blocks() -> None:
    rng = np.random.default_rng(3)
    a, fa = _rows(rng, 150, 4)
    b, _ = _rows(rng, 150, 4)
    rows = concat_rows([a, b])
    flights = np.r_[fa, fa]
    bb = block_bounds(rows, flights)
    for s, e in zip(bb.start[:-1], bb.start[1:], strict=True):
        assert len(set(rows.block[s:e])) == 1 and len(set(flights[s:e])) == 1
        assert e - s <= BLOCK


@pytest.fixture(scope="module")
def chunk() -> Chunk:
    """A real chunk: 3 synthetic flights of 20 min, circular 2 km (the engine tests' set)."""
    from tests.test_engine import _problem
    from tolsynth.app.fleet import flight_source

    return flight_source(_problem(count=3)).chunk(np.arange(3))


def _same(a, b, top: int = 1) -> None:
    """Same bits; the count of violated rows only where rows are looked for (top > 0)."""
    for k in ("max_ratio", "arg_flight", "arg_t") + (("n_violated",) if top else ()):
        assert np.array_equal(getattr(a, k), getattr(b, k)), k
    for ta, tb in zip(a.top, b.top, strict=True):
        for x, y in zip(ta, tb, strict=True):
            assert np.array_equal(x, y)
    for k in ("flight", "t", "F"):
        assert np.array_equal(getattr(a.epochs, k), getattr(b.epochs, k))


def test_check_with_bounds_equals_every_row_evaluated(chunk) -> None:
    """The chunk's block bounds change no bit of a check (boxes near and far from binding)."""
    # the reference evaluates every row: bounds that rule nothing out
    bb = chunk.bounds
    big = 1e100                                   # finite: inf·0 would make NaN bounds
    every = BlockBounds(bb.start, np.full_like(bb.gabs, big), np.full_like(bb.s1, big))
    plain = dataclasses.replace(chunk, bounds=every)
    assert np.all(pruned_ratio(chunk.rows, every, ("sigma", None)) == chunk.rows.sigma()[0])
    s1 = chunk.rows.sigma()[0]
    r = 1.0 / s1.max()                                         # the ball radius
    rng = np.random.default_rng(0)
    for f in (0.3, 1.0, 1.02, 3.0):
        h = f * r * rng.uniform(0.3, 1.5, chunk.rows.m)
        probes = [("box", h), ("point", -h), ("ball", np.array(f * r)), ("sigma", None),
                  ("ellipsoid", np.diag(h ** 2))]
        for top in (0, 50):
            _same(check(plain, probes, top), check(chunk, probes, top), top)


def test_spilled_chunk_same_reductions_no_file_left(chunk, tmp_path) -> None:
    spilled = chunk.spill(tmp_path)
    assert os.listdir(tmp_path) == []                          # unlinked at once
    assert isinstance(spilled.mapset.F, np.memmap)
    assert spilled.resident_bytes < chunk.resident_bytes / 20
    assert np.array_equal(spilled.rows.G, chunk.rows.G)
    r = 1.0 / chunk.s1.max()
    h = 1.1 * r * np.ones(chunk.rows.m)
    probes = [("box", h), ("ball", np.array(r))]
    _same(check(chunk, probes, 20), check(spilled, probes, 20))
    spilled.release()                                          # pages dropped, data kept
    _same(check(chunk, probes, 20), check(spilled, probes, 20))
    # sent to another process (Dask moves data between workers): spilled again there
    import pickle

    moved = pickle.loads(pickle.dumps(spilled))
    assert moved.spilled and moved.mapset.F._mmap is not spilled.mapset.F._mmap
    _same(check(chunk, probes, 20), check(moved, probes, 20))
    assert 0 in moved.mapset.V.strides and 0 in moved.mapset.A.strides   # NaN views stay
    assert moved.nbytes == chunk.nbytes and moved.resident_bytes == spilled.resident_bytes
    plain = pickle.loads(pickle.dumps(chunk))                  # in memory: stays in memory
    assert not plain.spilled
    _same(check(chunk, probes, 20), check(plain, probes, 20))
    # and its size: position-only maps keep V and A as NaN views, which a move must not
    # materialise (NumPy pickles a broadcast view as a full array)
    assert all(st == 0 for st in chunk.mapset.V.strides)
    for moved_chunk in (moved, plain):
        assert moved_chunk.nbytes == chunk.nbytes
        for a in (moved_chunk.mapset.V, moved_chunk.mapset.A):
            assert all(st == 0 for st in a.strides) and np.isnan(a).all()


def test_spilled_position_chunk_keeps_only_the_maps(chunk, tmp_path) -> None:
    """A circular tolerance's rows G = F D⁻¹/R are not written next to F: the file holds
    t, traj, F (E epochs), row_flight and σ₁ (K rows); the rows made again from the mapped
    F are the same bits as those made with the chunk (every field)."""
    spilled = chunk.spill(tmp_path)
    E, K, m = len(chunk.mapset), chunk.rows.K, chunk.rows.m
    mapped = {id(a._mmap) for a in spilled._epoch_arrays().values()
              if isinstance(a, np.memmap)}
    assert len(mapped) == 1
    size = next(a for a in spilled._epoch_arrays().values() if isinstance(a, np.memmap))
    expected = E * (8 + 8 + 2 * m * 8) + K * (8 + 8)
    assert expected <= len(size._mmap) < expected + 5 * 64          # 64-byte padding each
    assert spilled.held_rows is None
    a, b = chunk.rows, spilled.rows
    for k in ("G", "linear", "epoch", "block", "tol"):
        assert np.array_equal(getattr(a, k), getattr(b, k)), k
    assert (a.labels, a.units, a.kinds) == (b.labels, b.units, b.kinds)
    assert spilled.nbytes == chunk.nbytes             # the rows count where they are used

"""Exact shortcuts of the figures and the verify stage give the full computation's answer.

Independent answers: :meth:`Rows.sigma` (σ₁ with the singular vectors), the zonotope
maximum of every row (:meth:`Rows.box_ratio`, itself tested against the sign-pattern
enumeration in test_zonotope.py) and ``plane_section`` with any chunk size.
"""

from __future__ import annotations

import numpy as np
import pytest

from tolsynth.synth.figdata import plane_section
from tolsynth.synth.requirements import Rows


def _rows(rng: np.random.Generator, k: int = 3000, m: int = 7, lin: float = 0.0) -> Rows:
    G = rng.standard_normal((k, 2, m)) * rng.lognormal(0.0, 1.0, (k, 1, m))
    linear = rng.random(k) < lin
    G[linear, 1, :] = 0.0
    G[5] = G[17]                                  # an exact tie: the first row must win
    return Rows(G, linear, np.arange(k), np.zeros(k, int), np.ones(k), ["pos"], ["m"],
                ["circular"])


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("lin", [0.0, 0.2])
def test_box_argmax_equals_argmax_over_every_row(seed, lin):
    rng = np.random.default_rng(seed)
    rows = _rows(rng, lin=lin)
    for h in (rng.lognormal(0.0, 1.0, rows.m), np.ones(rows.m)):
        vals, verts = rows.box_ratio(h)
        k, v, x = rows.box_argmax(h)
        assert k == int(np.argmax(vals))
        assert v == vals[k]
        assert np.array_equal(x, verts[k])
    # the tie: a box that only the duplicated rows reach
    G = np.zeros((30, 2, 3))
    G[:, 0, 0] = 1.0
    G[[4, 9], 0, 0] = 2.0
    tie = Rows(G, np.zeros(30, bool), np.arange(30), np.zeros(30, int), np.ones(30), ["pos"],
               ["m"], ["circular"])
    assert tie.box_argmax(np.ones(3))[0] == 4


def test_sigma_max_equals_sigma():
    rows = _rows(np.random.default_rng(4), lin=0.2)
    assert np.array_equal(rows.sigma_max(), rows.sigma()[0])


def test_plane_section_does_not_depend_on_chunk():
    rng = np.random.default_rng(6)
    rows = _rows(rng, k=5000, m=5)
    rows.G[:, :, 3] *= 1e-9                       # a nearly unbounded direction: no filter
    for i, j in ((0, 1), (2, 3)):
        ref = plane_section(rows.G, i, j, chunk=4096)
        for chunk in (7, 512, 100000):
            got = plane_section(rows.G, i, j, chunk=chunk)
            assert np.array_equal(got.boundary, ref.boundary)
            assert np.array_equal(got.active, ref.active)

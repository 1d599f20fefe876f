"""Speed-ups that must not change results: each fast path against the former
implementation (kept here as the reference) or the function it replaces.

* zonotope.max_norm_box — contiguous row arrays and a cheaper fold of the angle to
  [0, π): bit-identical values and vertices, including zero, collinear and axis-aligned
  generators (angle exactly 0, π, −π and tiny negative angles);
* maps: the outputs of every epoch written by the recursion as T_i y_i
  (maps._output_transform) instead of a second pass (maps._to_outputs): equal to
  round-off (≤ 1e-15 of each output's scale) for both equation families and both output
  sets.
"""

from __future__ import annotations

import numpy as np
import pytest

from tolsynth.core import maps as mp
from tolsynth.sim import flights
from tolsynth.synth import zonotope


def reference_max_norm_box(N: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The former max_norm_box (angle sort on (c, 2, m) stacks), kept as the reference."""
    Ns = np.asarray(N, float)
    E, _, m = Ns.shape
    hE = np.broadcast_to(np.asarray(h, float), (E, m))
    g = Ns * hE[:, None, :]
    ang = np.arctan2(g[:, 1, :], g[:, 0, :])
    flip = (ang < 0.0) | (ang >= np.pi)
    sgn = np.where(flip, -1.0, 1.0)
    gp = g * sgn[:, None, :]
    order = np.argsort(np.where(flip, ang + np.pi, ang) % np.pi, axis=1)
    gs = np.take_along_axis(gp, order[:, None, :], axis=2)
    cs = np.concatenate([np.zeros((E, 2, 1)), np.cumsum(gs, axis=2)], axis=2)
    v = 2.0 * cs - cs[:, :, -1:]
    nrm = np.einsum("crk,crk->ck", v, v)
    k = np.argmax(nrm, axis=1)
    rank = np.empty_like(order)
    np.put_along_axis(rank, order, np.arange(m)[None, :].repeat(E, 0), axis=1)
    s = np.where(rank < k[:, None], 1.0, -1.0) * sgn
    return np.sqrt(nrm[np.arange(E), k]), s * hE


def _hard_stack(rng: np.random.Generator, E: int, m: int) -> np.ndarray:
    N = rng.standard_normal((E, 2, m))
    q = E // 6
    N[:q, :, 3:] = 0.0                                  # zero generators (rest epochs)
    N[q:2 * q, 1, :] = 0.0                              # angles exactly 0 and π
    N[2 * q:3 * q, 1, :] = -1e-300                      # tiny negative angles → ±π, −0
    N[2 * q:3 * q, 0, :5] = -1.0
    N[3 * q:4 * q] = N[3 * q:4 * q, :, :1]              # collinear generators
    N[4 * q:5 * q] = np.round(N[4 * q:5 * q])           # ties in angle
    return N


@pytest.mark.parametrize("m", [3, 21])
def test_max_norm_box_bit_identical(m: int) -> None:
    rng = np.random.default_rng(m)
    N = _hard_stack(rng, 9000, m)
    for h in (rng.uniform(0.1, 1.0, m), rng.uniform(0.0, 1.0, (9000, m)) * (rng.random(m) > 0.2)):
        v, x = zonotope.max_norm_box(N, h)
        v0, x0 = reference_max_norm_box(N, h)
        np.testing.assert_array_equal(v, v0)
        np.testing.assert_array_equal(x, x0)
        v_only, none = zonotope.max_norm_box(N, h, with_vertex=False)
        np.testing.assert_array_equal(v_only, v0)
        assert none is None
    single = zonotope.max_norm_box(N[7], h[7])
    assert single[0] == v0[7] and np.array_equal(single[1], x0[7])


@pytest.mark.parametrize("equations", ["complete", "paper"])
@pytest.mark.parametrize("rows", [7, 2])
def test_output_transform_equals_to_outputs(equations: str, rows: int) -> None:
    """T_i y_i (maps._output_transform) = maps._to_outputs(y_i) for real kinematics of two
    manoeuvring flights and random states."""
    trajs = [flights.generate_member(3, k, duration_s=400.0) for k in range(2)]
    kin, _ = mp._stacked_kinematics(trajs, equations)
    rng = np.random.default_rng(1)
    y = rng.standard_normal(kin["c"].shape[:-2] + (7, 21)) * np.array(
        [1e3, 1e3, 1.0, 1.0, 1e-3, 1e-3, 1e-3])[:, None]
    ref = mp._to_outputs(y[..., :rows, :].copy() if rows == 2 else y.copy(), kin, equations)
    t = mp._output_transform(kin, equations, rows)
    out = t @ y
    assert out.shape == ref.shape
    scale = np.abs(ref).max(axis=(0, 1, 3), keepdims=True)
    assert np.all(np.abs(out - ref) <= 1e-15 * scale)
    # the recursion's sum over T's structural non-zeros: the same product, and T is zero
    # outside them
    sparse = mp._apply_outputs(t, y, equations, np.empty_like(ref))
    assert np.all(np.abs(sparse - ref) <= 1e-15 * scale)
    mask = np.zeros(t.shape[-2:], dtype=bool)
    for r, cols in enumerate(mp._output_columns(equations, rows)):
        mask[r, list(cols)] = True
    assert not np.any(t[..., ~mask])


def test_build_rows_cache_is_exact_and_safe() -> None:
    """build_rows returns the cached rows only for the same MapSet and equal requirements;
    they equal freshly built rows, are read-only, and are dropped with their MapSet."""
    import gc

    from tolsynth.core.errormodel import ErrorModel
    from tolsynth.synth import requirements as rq

    model = ErrorModel.named("biases")
    maps = mp.compute_maps_many([flights.generate_member(3, 0, duration_s=300.0)], model)
    ms = mp.MapSet.stack(maps, 300.0)
    req = [rq.CircularTolerance(1000.0, 300.0)]
    a = rq.build_rows(ms, req)
    assert rq.build_rows(ms, req) is a
    assert rq.build_rows(ms, [rq.CircularTolerance(1000.0, 300.0)]) is not a   # new object
    b = rq.build_rows(ms, [rq.CircularTolerance(500.0, 300.0)])
    np.testing.assert_array_equal(b.G, 2.0 * a.G)
    fresh = rq.concat_rows([r.rows(ms) for r in req])
    np.testing.assert_array_equal(a.G, fresh.G)
    with pytest.raises(ValueError):
        a.G[0, 0, 0] = 1.0
    req[0].radius_m = 2000.0                   # a changed attribute is a different key
    assert rq.build_rows(ms, req) is not a
    n = len(rq._ROWS_CACHE)
    del ms, a, b, fresh
    gc.collect()
    assert len(rq._ROWS_CACHE) < n


def test_cross_and_nav_rates_bit_identical() -> None:
    """attitude.cross = np.cross (broadcast shapes too); increments.nav_rates = its former
    np.stack formulation — so the INS (which uses both in every step) is unchanged."""
    from tolsynth.core import attitude, earth, increments

    rng = np.random.default_rng(2)
    for sa, sb in (((5, 3), (5, 3)), ((3,), (7, 3)), ((4, 1, 3), (6, 3)), ((2000, 3),) * 2):
        a, b = rng.standard_normal(sa), rng.standard_normal(sb)
        np.testing.assert_array_equal(attitude.cross(a, b), np.cross(a, b))
    lat, ve, vn = rng.uniform(-1.3, 1.3, 50), rng.normal(0, 200, 50), rng.normal(0, 200, 50)
    h = rng.uniform(0, 1e4, 50)
    w_in, u, radii = increments.nav_rates(lat, ve, vn, h)
    sl, cl = np.sin(lat), np.cos(lat)
    d = 1.0 - earth.E2 * sl * sl
    r_n, r_m = earth.A / np.sqrt(d) + h, earth.A * (1.0 - earth.E2) / d**1.5 + h
    u0 = np.stack([np.zeros_like(lat), earth.RATE * cl, earth.RATE * sl], axis=-1)
    w0 = np.stack([-vn / r_m, ve / r_n + u0[..., 1], ve * sl / cl / r_n + u0[..., 2]], axis=-1)
    np.testing.assert_array_equal(u, u0)
    np.testing.assert_array_equal(w_in, w0)
    np.testing.assert_array_equal(radii, np.stack([r_n, r_m], axis=-1))
    w_s, u_s, r_s = increments.nav_rates(0.5, 100.0, -20.0, 1000.0)       # scalars
    assert w_s.shape == (3,) and u_s.shape == (3,) and r_s.shape == (2,)

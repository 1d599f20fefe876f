"""Guaranteed-set solvers vs independent answers: closed forms, brute-force vertex
enumeration, one-shot formulations with all epochs, Clarabel's dual bound."""

from __future__ import annotations

import json

import cvxpy as cp
import numpy as np
import pandas as pd
import pytest

from tolsynth.core import earth
from tolsynth.core.errormodel import ErrorModel
from tolsynth.core.maps import MapSet
from tolsynth.errors import InfeasibleError, InputError, UnboundedError
from tolsynth.synth import solve
from tolsynth.synth.requirements import (
    AttitudeTolerance,
    CircularTolerance,
    SquareTolerance,
    VelocityTolerance,
    build_rows,
)
from tolsynth.synth.results import write_tables

R = 2000.0
RHO = R / earth.R_STAR


def make_mapset(names, E: int = 120, ntraj: int = 2, seed: int = 0, zero_cols=()) -> MapSet:
    """Random maps with the physics' scale (ball radius ~1e-5 in κ), epoch 0 = 0."""
    model = ErrorModel(names)
    rng = np.random.default_rng(seed)
    m = model.m
    n = E // ntraj
    t = np.tile(np.arange(n, dtype=float) * 10.0, ntraj)
    traj = np.repeat(np.arange(ntraj), n)
    N = rng.normal(size=(len(t), 2, m)) * (0.3 + t[:, None, None] / t.max()) \
        * rng.uniform(0.2, 3.0, size=m) * 3.0
    N[t == 0] = 0.0
    for j in zero_cols:
        N[:, :, j] = 0.0
    F = N * earth.R_STAR * model.scale
    V = F * 1e-3 * rng.uniform(0.5, 2.0, size=(len(t), 1, 1))
    A = np.concatenate([F, F[:, :1]], axis=1) * 1e-7
    return MapSet(t, traj, F, V, A, model, tuple(f"flight{i}" for i in range(ntraj)))


SIX = ["nu0_1", "nu0_2", "nu0_3", "df0_1", "df0_2", "df0_3"]
FIVE = ["nu0_1", "nu0_2", "df0_1", "df0_2", "Gamma_11"]


@pytest.fixture(scope="module")
def ms6() -> MapSet:
    return make_mapset(SIX, E=200, seed=1)


def _vertices(m: int) -> np.ndarray:
    return 1.0 - 2.0 * ((np.arange(2 ** m)[:, None] >> np.arange(m)) & 1)


def brute_box_ratio(mapset: MapSet, h_kappa: np.ndarray, rho=RHO) -> float:
    """max over epochs and all 2^m vertices of ||N κ|| / ρ*."""
    pts = _vertices(mapset.m) * h_kappa
    return float(np.linalg.norm(np.einsum("erm,pm->epr", mapset.N, pts), axis=2).max() / rho)


# ------------------------------------------------------------------------------ ball
def test_ball_closed_form_and_cross_check(ms6: MapSet) -> None:
    res = solve.ball(ms6, CircularTolerance(R))
    s1 = np.linalg.svd(ms6.N, compute_uv=False)[:, 0]
    r_ref = RHO / s1.max()
    assert res.radius == pytest.approx(r_ref, rel=1e-12)
    assert abs(res.radius_difference) <= 1e-6 * r_ref
    # tangent point touches the tolerance at its epoch and nowhere exceeds it
    err = np.linalg.norm(ms6.N @ res.tangent_kappa, axis=1)
    assert err[res.epoch] == pytest.approx(RHO, rel=1e-10)
    assert err.max() <= RHO * (1 + 1e-10)
    assert np.linalg.norm(res.tangent_kappa) == pytest.approx(r_ref, rel=1e-12)
    # per-trajectory radii (paper Table 2) and the overall minimum
    per = res.per_trajectory
    for k, name in enumerate(ms6.names):
        sel = ms6.traj == k
        assert per[name]["radius"] == pytest.approx(RHO / s1[sel].max(), rel=1e-12)
    assert min(v["radius"] for v in per.values()) == pytest.approx(res.radius, rel=1e-14)
    c = res.certificate
    assert c.guaranteed and c.duality_gap <= 1e-6
    s = json.loads(json.dumps(res.summary()))
    assert set(s) >= {"radius", "worst_point_si", "trajectory", "time_s", "per_trajectory"}
    assert s["worst_point_si"]["nu0_1"] == pytest.approx(res.tangent_kappa[0] / earth.T_STAR)


def test_ball_radius_table_and_unbounded() -> None:
    ms = make_mapset(SIX, E=100)
    # R(t) as a table: the binding epoch weighs error against the local tolerance
    tab = np.array([[0.0, 500.0], [500.0, 4000.0]])
    res = solve.ball(ms, CircularTolerance(radius_fn=tab))
    rho_t = np.interp(ms.t, tab[:, 0], tab[:, 1]) / earth.R_STAR
    s1 = np.linalg.svd(ms.N, compute_uv=False)[:, 0]
    assert res.radius == pytest.approx(np.min(rho_t[s1 > 0] / s1[s1 > 0]), rel=1e-12)
    zero = make_mapset(SIX, E=20)
    zero.F[:] = 0.0
    with pytest.raises(UnboundedError):
        solve.ball(zero, CircularTolerance(R))


# ------------------------------------------------------------------------------ box
def test_uniform_box_closed_form_vs_brute_force() -> None:
    ms = make_mapset(FIVE, E=80, seed=3)
    res = solve.box(ms, CircularTolerance(R))
    h = res.halfwidth_kappa
    assert np.allclose(h, h[0])
    t_brute = 1.0 / brute_box_ratio(ms, np.ones(5))
    assert res.uniform_closed_form == pytest.approx(t_brute, rel=1e-12)
    assert h[0] == pytest.approx(t_brute, rel=1e-6)
    assert brute_box_ratio(ms, h) <= 1 + 1e-9
    assert brute_box_ratio(ms, h * (1 + 1e-5)) > 1           # tight
    c = res.certificate
    assert c.guaranteed and c.gap <= 1e-6 and c.max_violation <= 1e-6
    assert c.duality_gap <= 1e-6
    # Clarabel's primal objective is the scaled uniform factor (−1 at the optimum)
    assert -c.primal_objective == pytest.approx(1.0, rel=1e-6)
    assert abs(res.summary()["uniform_relative_difference"]) <= 1e-6
    fast = solve.box(ms, CircularTolerance(R), cross_check=False)
    assert fast.scale_t == res.uniform_closed_form and fast.certificate.guaranteed


def test_uniform_box_with_shape() -> None:
    ms = make_mapset(SIX, E=100, seed=4)
    shape = {"nu0": "0.01 deg/h", "df0": "50 ug"}
    res = solve.box(ms, CircularTolerance(R), shape=shape)
    w = np.array([0.01 * np.pi / 180 / 3600] * 3 + [50e-6 * 9.80665] * 3) * ms.model.scale
    t_ref = 1.0 / brute_box_ratio(ms, w)
    np.testing.assert_allclose(res.halfwidth_kappa, t_ref * w, rtol=1e-6)


@pytest.mark.filterwarnings("ignore:geo_mean is being approximated")
def _one_shot_logvolume(ms: MapSet, rho: float, cap_kappa: np.ndarray) -> np.ndarray:
    """All epochs × all 2^m vertices in one CVXPY problem (independent of sign patterns)."""
    m = ms.m
    sc = 1.0 / brute_box_ratio(ms, np.ones(m), rho=rho)          # cube: scale to O(1)
    x = cp.Variable(m, nonneg=True)
    V = _vertices(m)
    M = (ms.N[:, None, :, :] * V[None, :, None, :]).reshape(-1, 2, m) * sc / rho
    cons = [cp.SOC(np.ones(len(M)), cp.vstack([M[:, 0] @ x, M[:, 1] @ x]), axis=0),
            x <= cap_kappa / sc]
    cp.Problem(cp.Maximize(cp.geo_mean(x)), cons).solve(solver=cp.CLARABEL)
    return x.value * sc


@pytest.mark.filterwarnings("ignore:geo_mean is being approximated")
def test_logvolume_constraint_generation_vs_one_shot() -> None:
    ms = make_mapset(FIVE, E=160, seed=5)
    res = solve.box(ms, CircularTolerance(R), objective="logvolume", initial_rows=4, batch=5)
    ref = _one_shot_logvolume(ms, RHO, np.asarray(res.options["cap_kappa"]))
    gm = lambda v: float(np.exp(np.mean(np.log(v))))  # noqa: E731
    assert gm(res.halfwidth_kappa) == pytest.approx(gm(ref), rel=1e-6)
    assert brute_box_ratio(ms, res.halfwidth_kappa) <= 1 + 1e-9
    c = res.certificate
    assert c.rounds > 1                       # constraint generation actually iterated
    assert c.guaranteed and c.gap <= 1e-6 and c.max_violation <= 1e-6
    assert c.duality_gap <= 1e-6
    assert c.active_epochs < len(ms)


def test_square_tolerance_lp_vs_brute_force() -> None:
    ms = make_mapset(FIVE, E=80, seed=6)
    res = solve.box(ms, SquareTolerance(R), objective="logvolume")
    h = res.halfwidth_kappa
    pts = _vertices(5) * h
    worst = np.abs(np.einsum("erm,pm->epr", ms.N, pts)).max() / RHO
    assert worst <= 1 + 1e-9
    assert res.certificate.gap <= 1e-6
    # uniform square box: closed form Σ|N_rj| w_j
    u = solve.box(ms, SquareTolerance(R))
    assert u.halfwidth_kappa[0] == pytest.approx(RHO / np.abs(ms.N).sum(axis=2).max(), rel=1e-6)


def test_groups_caps_floors_fixed(ms6: MapSet) -> None:
    req = CircularTolerance(R)
    cap = 2e-4 * 9.80665
    res = solve.box(ms6, req, objective="logvolume", groups=["nu0"],
                    caps={"df0": cap}, floors={"df0_3": 1e-6})
    hs = res.halfwidth_si
    assert hs[0] == pytest.approx(hs[1], rel=1e-12) and hs[1] == pytest.approx(hs[2], rel=1e-12)
    assert np.all(hs[3:] <= cap * (1 + 1e-9)) and hs[5] >= 1e-6 * (1 - 1e-6)
    assert res.certificate.guaranteed
    # a fixed known value enters the constraint but is not optimised
    fixed_val = 0.5 * hs[0]
    fx = solve.box(ms6, req, objective="logvolume", fixed={"nu0_1": fixed_val})
    assert fx.halfwidth_si[0] == pytest.approx(fixed_val, rel=1e-14)
    assert fx.certificate.guaranteed and fx.certificate.gap <= 1e-6
    assert brute_box_ratio(ms6, fx.halfwidth_kappa) <= 1 + 1e-9


def test_typed_errors(ms6: MapSet) -> None:
    req = CircularTolerance(R)
    with pytest.raises(InfeasibleError, match="fixed values alone"):
        solve.box(ms6, req, fixed={"nu0_1": "10 deg/h"})
    with pytest.raises(InfeasibleError, match="floor of 'df0_1'"):
        solve.box(ms6, req, objective="logvolume", floors={"df0_1": "1 m/s^2"})
    with pytest.raises(InfeasibleError, match="floors"):
        solve.box(ms6, req, objective="logvolume", floors={"df0_1": "1 m/s^2"},
                  caps={"df0_1": "2 m/s^2"}, validity_caps=False)
    with pytest.raises(InfeasibleError, match="validity limit"):
        solve.box(ms6, req, objective="logvolume", floors={"df0_1": "1 m/s^2"},
                  caps={"df0_1": "2 m/s^2"})
    with pytest.raises(InputError, match="objective"):
        solve.box(ms6, req, objective="volume")
    with pytest.raises(InputError, match="unknown parameter or group"):
        solve.box(ms6, req, caps={"nu9": 1.0})
    with pytest.raises(InputError):
        solve.box(ms6, req, caps={"nu0_1": "1 furlong"})
    with pytest.raises(InputError):
        CircularTolerance(-1.0)
    dead = make_mapset(SIX, E=60, zero_cols=(2,))
    with pytest.raises(UnboundedError, match="nu0_3"):
        solve.box(dead, req, objective="logvolume", default_cap_factor=None,
                  validity_caps=False)
    valid = solve.box(dead, req, objective="logvolume", default_cap_factor=None)
    assert valid.halfwidth_si[2] == pytest.approx(dead.model.validity_caps()[2], rel=1e-9)
    ok = solve.box(dead, req, objective="logvolume")       # default caps make it bounded
    assert ok.halfwidth_kappa[2] == pytest.approx(10 * ok.options["t_cube"], rel=1e-9)


def test_velocity_and_attitude_requirements(ms6: MapSet) -> None:
    reqs = [CircularTolerance(R), VelocityTolerance(1.0), AttitudeTolerance(tilt_rad=1e-3,
                                                                            azimuth_rad=2e-3)]
    rows = build_rows(ms6, reqs)
    assert set(rows.labels) == {"position circular", "velocity circular", "attitude tilt",
                                "attitude azimuth"}
    res = solve.box(ms6, reqs, objective="logvolume")
    assert res.certificate.guaranteed
    h = res.halfwidth_kappa
    pts = _vertices(6) * h
    D = ms6.model.scale
    vmax = np.linalg.norm(np.einsum("erm,pm->epr", ms6.V / D, pts), axis=2).max()
    tilt = np.linalg.norm(np.einsum("erm,pm->epr", ms6.A[:, :2] / D, pts), axis=2).max()
    az = np.abs(np.einsum("em,pm->ep", ms6.A[:, 2] / D, pts)).max()
    assert vmax <= 1.0 * (1 + 1e-9) and tilt <= 1e-3 * (1 + 1e-9) and az <= 2e-3 * (1 + 1e-9)
    assert brute_box_ratio(ms6, h) <= 1 + 1e-9


def test_horizon_and_stride(ms6: MapSet) -> None:
    req = CircularTolerance(R, horizon_s=300.0, stride_s=20.0)
    rows = build_rows(ms6, req)
    t = ms6.t[rows.epoch]
    assert t.max() <= 300.0 and np.all(np.mod(t, 20.0) == 0)


# ------------------------------------------------------------------------------ worst case
def test_worst_case_box_ball_point(ms6: MapSet) -> None:
    req = CircularTolerance(R)
    spec = {"nu0": "0.005 deg/h", "df0": "30 ug"}
    wc = solve.worst_case(ms6, req, spec)
    h = wc.spec_kappa
    pts = _vertices(6) * h
    err = np.linalg.norm(np.einsum("erm,pm->epr", ms6.N, pts), axis=2) * earth.R_STAR
    assert wc.max_error_m == pytest.approx(err.max(), rel=1e-12)
    e, p = np.unravel_index(np.argmax(err), err.shape)
    assert wc.time_s == ms6.t[e] and wc.trajectory == ms6.names[ms6.traj[e]]
    # the reported combination, flown through the maps, gives the maximum error
    z = wc.combination_si
    assert np.linalg.norm(ms6.F[wc.epoch] @ z) == pytest.approx(err.max(), rel=1e-12)
    cv = wc.curves
    assert len(cv["time_s"]) == np.sum(ms6.traj == ms6.traj[wc.epoch])
    assert cv["error_m"].max() == pytest.approx(err.max(), rel=1e-12)
    assert np.all(cv["envelope_m"] >= cv["error_m"] - 1e-9)
    s = json.loads(json.dumps(wc.summary()))
    assert set(s) >= {"max_error_m", "trajectory", "time_s", "combination_si"}
    # ball: r σ₁
    r = 1e-5
    wb = solve.worst_case(ms6, req, r)
    s1 = np.linalg.svd(ms6.F / ms6.model.scale, compute_uv=False)[:, 0]
    assert wb.max_error_m == pytest.approx(r * s1.max(), rel=1e-12)
    # point: direct
    zp = np.array([1e-8, -2e-8, 0.0, 1e-4, 0.0, -3e-4])
    wp = solve.worst_case(ms6, req, zp, kind="point")
    assert wp.max_error_m == pytest.approx(np.linalg.norm(ms6.F @ zp, axis=1).max(), rel=1e-12)


def test_worst_case_with_linear_limits() -> None:
    ms = make_mapset(["nu0_1", "nu0_2", "df0_1"], E=30, seed=9)
    req = CircularTolerance(R)
    h_si = np.array([1e-8, 1e-8, 2e-4])
    free = solve.worst_case(ms, req, h_si)
    # an inactive limit leaves the exact box answer within the grid bound
    loose = solve.worst_case(ms, req, h_si, linear=(np.array([[1.0, 0, 0]]), np.array([1.0])))
    assert loose.max_error_m == pytest.approx(free.max_error_m, rel=1e-6)
    # an active limit: nu0_1 + nu0_2 ≤ 0.5e-8; Monte-Carlo points never beat the reported max
    A, b = np.array([[1.0, 1.0, 0.0]]), np.array([0.5e-8])
    lim = solve.worst_case(ms, req, h_si, linear=(A, b))
    assert lim.max_error_m < free.max_error_m
    assert lim.bound_upper >= lim.max_error_m
    assert (lim.bound_upper - lim.max_error_m) <= 1e-5 * lim.max_error_m
    z = lim.combination_si
    assert np.all(np.abs(z) <= h_si * (1 + 1e-6)) and A @ z <= b + 1e-14
    rng = np.random.default_rng(0)
    Z = rng.uniform(-1, 1, size=(20000, 3)) * h_si
    Z = Z[Z @ A[0] <= b[0]]
    mc = np.linalg.norm(np.einsum("erm,pm->epr", ms.F, Z), axis=2).max()
    assert mc <= lim.bound_upper * (1 + 1e-9)


# ------------------------------------------------------------------------------ ellipsoid
def _mapset_from_N(Ns: list[np.ndarray], names) -> MapSet:
    model = ErrorModel(names)
    N = np.stack(Ns)
    F = N * earth.R_STAR * model.scale
    t = np.arange(len(N), dtype=float)
    return MapSet(t, np.zeros(len(N), int), F, F, np.concatenate([F, F[:, :1]], 1), model,
                  ("f",))


def test_ellipsoid_closed_forms() -> None:
    # |κ1| ≤ aρ*, |κ2| ≤ bρ* → the axis-aligned ellipse with semi-axes aρ*, bρ*
    a, b = 2e-2, 5e-3
    ms = _mapset_from_N([np.zeros((2, 2)), np.array([[1 / a, 0], [0, 0]]),
                         np.array([[0, 1 / b], [0, 0]])], ["nu0_1", "nu0_2"])
    el = solve.ellipsoid(ms, CircularTolerance(R))
    np.testing.assert_allclose(sorted(el.semi_axes), sorted([a * RHO, b * RHO]), rtol=1e-5)
    assert el.certificate.guaranteed and el.certificate.gap <= 1e-6
    # a single full-rank epoch ||Nκ|| ≤ ρ* (m = 2): the ellipse is exactly that set
    N = np.array([[3.0, 1.0], [-1.0, 2.0]])
    ms = _mapset_from_N([N], ["nu0_1", "nu0_2"])
    el = solve.ellipsoid(ms, CircularTolerance(R))
    np.testing.assert_allclose(el.shape_kappa, RHO ** 2 * np.linalg.inv(N.T @ N), rtol=1e-5)


def test_ellipsoid_vs_one_shot() -> None:
    ms = make_mapset(["nu0_1", "nu0_2", "df0_1", "df0_2"], E=60, seed=2)
    el = solve.ellipsoid(ms, CircularTolerance(R), initial_rows=2, batch=3)
    # one-shot: all epochs, log det, X in κ / ρ* units
    G = ms.N / RHO
    sc = 1.0 / np.linalg.svd(G, compute_uv=False)[:, 0].max()
    Bv = cp.Variable((4, 4), PSD=True)                 # B = Bᵀ ⪰ 0, ||G_i B||₂ ≤ 1 as LMIs
    cons = [cp.bmat([[np.eye(2), (G[i] * sc) @ Bv], [Bv @ (G[i] * sc).T, np.eye(4)]]) >> 0
            for i in range(len(G)) if np.any(G[i])]
    cp.Problem(cp.Maximize(cp.log_det(Bv)), cons).solve(solver=cp.CLARABEL)
    B = Bv.value * sc
    gm_ref = float(np.exp(np.mean(np.log(np.linalg.eigvalsh(B)))))
    assert el.geo_mean_radius == pytest.approx(gm_ref, rel=1e-5)
    sig = np.linalg.svd(G @ el.B, compute_uv=False)[:, 0]
    assert sig.max() <= 1 + 1e-9
    assert el.certificate.guaranteed and el.certificate.rounds > 1


# ------------------------------------------------------------------------------ tools & tables
def test_geometry_tools(ms6: MapSet) -> None:
    req = CircularTolerance(R)
    sv = solve.epoch_svd(ms6)
    s_ref = np.linalg.svd(ms6.N, compute_uv=False)
    np.testing.assert_allclose(sv.sigma, s_ref, rtol=1e-12, atol=1e-300)
    ns = sv.null_space(50)
    assert ns.shape == (6, 4) and np.abs(ms6.N[50] @ ns).max() < 1e-12 * s_ref[50, 0]
    rng = np.random.default_rng(0)
    smp = solve.sample_set(ms6, req, 500, rng, pairs=[(0, 3)])
    ratio_ref = np.linalg.norm(np.einsum("erm,nm->enr", ms6.N, smp["samples"]), axis=2).max(0)
    np.testing.assert_allclose(smp["ratio"], ratio_ref / RHO, rtol=1e-10)
    sec = smp["sections"][(0, 3)]
    pt = np.zeros(6)
    pt[[0, 3]] = sec[10]
    assert np.linalg.norm(ms6.N @ pt, axis=1).max() == pytest.approx(RHO, rel=1e-10)
    bx = solve.box(ms6, req, objective="logvolume")
    rk = solve.ranking(ms6, req, bx)
    assert list(rk.columns[:3]) == ["parameter", "group", "svd_score"]
    assert rk["svd_score"].is_monotonic_decreasing and "box_share" in rk
    assert rk["box_share"].sum() == pytest.approx(1.0)


def test_tables_and_summary(ms6: MapSet, tmp_path) -> None:
    req = CircularTolerance(R)
    results = {"ball": solve.ball(ms6, req), "box": solve.box(ms6, req),
               "worst_case": solve.worst_case(ms6, req, {"nu0": "0.01 deg/h"}),
               "ellipsoid": solve.ellipsoid(ms6, req)}
    csv, xlsx = write_tables(results, tmp_path)
    df = pd.read_csv(csv)
    assert set(df["problem"]) == set(results)
    box_rows = df[df["problem"] == "box"]
    assert list(box_rows["parameter"]) == SIX
    np.testing.assert_allclose(box_rows["halfwidth_si"], results["box"].halfwidth_si, rtol=1e-12)
    assert {"halfwidth_nav", "nav_unit", "si_unit", "halfwidth_dimensionless"} <= set(df.columns)
    sheets = pd.read_excel(xlsx, sheet_name=None)
    assert set(sheets) - {"tolerances", "certificates"} == set(results)
    np.testing.assert_allclose(sheets["ball"]["tangent_si"], results["ball"].tangent_si,
                               rtol=1e-12)
    # each result's summary() is what summary.json holds (JSON round trip as written)
    summ = json.loads(json.dumps({k: v.summary() for k, v in results.items()}))
    b = summ["box"]
    assert set(b) >= {"halfwidth_si", "halfwidth_dimensionless", "gap", "max_violation",
                      "guaranteed"}
    assert b["guaranteed"] is True and b["max_violation"] <= 1e-6


def test_real_maps_box_certified() -> None:
    from tolsynth.core import maps
    from tolsynth.sim import flights

    model = ErrorModel.named("standard21")
    trajs = flights.generate_set(2, seed=3, duration_s=1200.0)
    ms = MapSet.stack(maps.compute_maps_many(trajs, model))
    req = CircularTolerance(R)
    b = solve.ball(ms, req)
    assert abs(b.radius_difference) <= 1e-6 * b.radius
    u = solve.box(ms, req)
    assert u.scale_t == pytest.approx(u.uniform_closed_form, rel=1e-6)
    lv = solve.box(ms, req, objective="logvolume", groups=["nu0"])
    for r in (u, lv):
        c = r.certificate
        assert c.guaranteed and c.gap <= 1e-6 and c.max_violation <= 1e-6
        assert c.active_epochs < len(ms)

"""Synthetic flights: reproducibility, physics, exactness of the IMU (independent checks)."""

from __future__ import annotations

import numpy as np
import pytest

from tolsynth.core import attitude, earth
from tolsynth.core.errormodel import ErrorModel
from tolsynth.core.trajectory import is_at_rest, read_trajectory
from tolsynth.sim import flights, ins

U_ECEF = np.array([0.0, 0.0, earth.RATE])


@pytest.fixture(scope="module")
def flight():
    return flights.generate_flight(np.random.default_rng(2024), duration_s=1800.0)


@pytest.fixture(scope="module")
def fine_flight():
    """0.1-s sampled flight for finite-difference checks of the IMU."""
    return flights.generate_flight(np.random.default_rng(99), duration_s=900.0, dt=0.1,
                                   lat_deg=62.0, bank_limit_deg=60.0, aoa_deg=3.0)


def _ecef_frames(tr):
    """Position, and body → ECEF rotation, at every epoch."""
    r = earth.lla_to_ecef(tr.lat, tr.lon, tr.alt)
    c_enu_ecef = np.swapaxes(earth.ecef_to_enu_matrix(tr.lat, tr.lon), -1, -2)
    return r, c_enu_ecef, c_enu_ecef @ tr.c_body_to_enu()


def test_reproducible_and_seed_sensitive():
    a = flights.generate_flight(np.random.default_rng(5), duration_s=600.0)
    b = flights.generate_flight(np.random.default_rng(5), duration_s=600.0)
    c = flights.generate_flight(np.random.default_rng(6), duration_s=600.0)
    for k in ("time", "lat", "lon", "alt", "v_enu", "heading", "pitch", "roll", "f_body",
              "omega_body"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k))
    assert not np.allclose(a.lat, c.lat)


def test_generate_set_names_and_independence_from_count(tmp_path):
    s3 = flights.generate_set(3, seed=17, duration_s=400.0)
    s2 = flights.generate_set(2, seed=17, duration_s=400.0)
    assert [t.name for t in s3] == ["synthetic_000", "synthetic_001", "synthetic_002"]
    np.testing.assert_array_equal(s3[1].f_body, s2[1].f_body)
    lats = [t.lat[0] for t in s3]
    assert len(set(lats)) == 3 and all(abs(x) <= np.radians(75.0) for x in lats)
    paths = flights.write_set(s3, tmp_path)
    back = read_trajectory(paths[2])
    assert back.name == "synthetic_002" and back.imu_source == "given"
    np.testing.assert_allclose(back.f_body, s3[2].f_body, rtol=1e-10, atol=1e-12)


def test_rest_at_start(flight):
    t_al = flight.meta["alignment_s"]
    assert 60.0 <= t_al <= 120.0
    rest = flight.time < t_al
    assert np.all(flight.v_enu[rest] == 0.0)
    c = flight.c_body_to_enu()[rest]
    g = earth.gravity(flight.lat[rest], flight.alt[rest])
    f_expect = np.einsum("nji,nj->ni", c, np.stack([0 * g, 0 * g, g], -1))
    w_expect = np.einsum("nji,nj->ni", c, earth.earth_rate_enu(flight.lat[rest]))
    np.testing.assert_allclose(flight.f_body[rest], f_expect, atol=1e-12)
    np.testing.assert_allclose(flight.omega_body[rest], w_expect, atol=1e-16)
    assert is_at_rest(flight, 0.0) and is_at_rest(flight, t_al - 5.0)
    assert not is_at_rest(flight, 1000.0)


def test_envelope_and_bank_limit():
    for seed in range(4):
        tr = flights.generate_flight(np.random.default_rng(seed), duration_s=3600.0,
                                     bank_limit_deg=45.0)
        roll = np.degrees(np.abs(tr.roll))
        assert roll.max() <= 45.0 + 1e-9
        assert roll.max() > 25.0                                # turns near the limit happen
        speed = np.linalg.norm(tr.v_enu, axis=1)
        assert speed.max() <= 250.0 and speed[-1] >= 60.0
        airborne = tr.time > tr.meta["alignment_s"] + 200.0
        assert np.all(tr.alt[airborne] > tr.alt[0] + 300.0)     # stays well above the field
        assert np.degrees(np.abs(tr.pitch)).max() < 15.0
        kinds = {m[0].split()[0] for m in tr.meta["manoeuvres"]}
        assert {"rest", "takeoff-run", "climb", "turn"} <= kinds


def test_coordinated_turns(flight):
    """Steady banked flight: lateral specific force ≈ 0 (vs g·tan γ if uncoordinated)."""
    roll_rate = np.gradient(flight.roll, flight.time)
    pitch_rate = np.gradient(flight.pitch, flight.time)
    steady = ((np.abs(flight.roll) > np.radians(20.0)) & (np.abs(roll_rate) < 1e-6)
              & (np.abs(pitch_rate) < 1e-6))
    assert steady.sum() > 50
    fz = np.abs(flight.f_body[steady, 2])
    g_tan = earth.GE * np.tan(np.abs(flight.roll[steady]))
    assert fz.max() < 0.1 and np.all(fz < 0.02 * g_tan)


@pytest.mark.parametrize("which, bound", [("flight", 0.5), ("fine_flight", 5e-4)])
def test_positions_integrate_velocities(which, bound, request):
    """ECEF displacement per step = trapezoid of the ECEF velocity, to O(dt³ |v''| / 12).

    |v''| <= V ω² ≈ 250 · 0.15² ≈ 6 m/s³: 0.5 m for 1-s steps, 5e-4 m for 0.1-s steps.
    """
    tr = request.getfixturevalue(which)
    r, c_enu_ecef, _ = _ecef_frames(tr)
    v_e = np.einsum("nij,nj->ni", c_enu_ecef, tr.v_enu)
    dt = np.diff(tr.time)[:, None]
    resid = np.linalg.norm(np.diff(r, axis=0) - 0.5 * dt * (v_e[1:] + v_e[:-1]), axis=1)
    assert resid.max() < bound and np.median(resid) < 0.1 * bound


def test_specific_force_matches_ecef_finite_differences(fine_flight):
    """f = d²r/dt² (ECEF) + 2u × dr/dt + g·up, from positions only (independent of the model)."""
    tr = fine_flight
    h = 0.1
    r, c_enu_ecef, c_b_ecef = _ecef_frames(tr)
    v = (r[2:] - r[:-2]) / (2 * h)
    a = (r[2:] - 2 * r[1:-1] + r[:-2]) / h**2
    up = c_enu_ecef[1:-1, :, 2]
    f_ecef = a + 2 * np.cross(U_ECEF, v) + earth.gravity(tr.lat, tr.alt)[1:-1, None] * up
    f_model = np.einsum("nij,nj->ni", c_b_ecef[1:-1], tr.f_body[1:-1])
    err = np.linalg.norm(f_ecef - f_model, axis=1)
    assert np.median(err) < 1e-5 and err.max() < 5e-3


def test_angular_rate_matches_attitude_finite_differences(fine_flight):
    """ω_ib = Rᵀu + vee(log(R₋ᵀR₊))/2h with R body → ECEF, from the Euler angles only."""
    tr = fine_flight
    h = 0.1
    _, _, rb = _ecef_frames(tr)
    d = np.swapaxes(rb[:-2], -1, -2) @ rb[2:]
    # log map of a small rotation: vee((D − Dᵀ)/2) · θ/sin θ
    s = 0.5 * np.stack([d[:, 2, 1] - d[:, 1, 2], d[:, 0, 2] - d[:, 2, 0],
                        d[:, 1, 0] - d[:, 0, 1]], -1)
    sn = np.linalg.norm(s, axis=1, keepdims=True)
    phi = s * np.where(sn > 0, np.arcsin(np.clip(sn, 0, 1)) / np.where(sn > 0, sn, 1), 1.0)
    w_mid = phi / (2 * h)
    w = w_mid + np.einsum("nji,j->ni", rb[1:-1], U_ECEF)
    err = np.linalg.norm(w - tr.omega_body[1:-1], axis=1)
    assert np.median(err) < 1e-8 and err.max() < 2e-4


def test_static():
    tr = flights.generate_static(600.0, 1.0, lat_deg=-33.0, heading_deg=123.0, pitch_deg=2.0,
                                 roll_deg=-1.0, alt_m=500.0)
    assert tr.n == 601 and np.all(tr.v_enu == 0.0)
    c = attitude.body_to_enu(np.radians(123.0), np.radians(2.0), np.radians(-1.0))
    g = float(earth.gravity(np.radians(-33.0), 500.0))
    np.testing.assert_allclose(tr.f_body, np.tile(c.T @ [0, 0, g], (601, 1)), atol=1e-13)
    u = earth.RATE * np.array([0.0, np.cos(np.radians(-33.0)), np.sin(np.radians(-33.0))])
    np.testing.assert_allclose(tr.omega_body, np.tile(c.T @ u, (601, 1)), atol=1e-18)
    assert is_at_rest(tr, 300.0)


def test_same_flight_at_any_dt_and_ins_reproduces_it():
    """dt = 0.1 flight subsampled = dt = 1 flight; a fine-step nonlinear INS flies it."""
    coarse = flights.generate_flight(np.random.default_rng(8), duration_s=600.0)
    fine = flights.generate_flight(np.random.default_rng(8), duration_s=600.0, dt=0.1)
    sub = fine._take(slice(None, None, 10))
    np.testing.assert_allclose(sub.lat, coarse.lat, atol=1e-11)
    np.testing.assert_allclose(sub.f_body, coarse.f_body, atol=1e-8)
    np.testing.assert_allclose(sub.omega_body, coarse.omega_body, atol=1e-11)
    model = ErrorModel.named("biases")
    res = ins.fly(fine, model, np.zeros(model.m), alignment="ground")
    assert res.circular_error[0].max() < 1.0          # metres after 10 min of manoeuvres
    assert np.abs(res.att_err[0]).max() < 1e-5        # rad

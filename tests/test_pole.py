"""Flights over and near the poles: the IMU derived from the kinematics (in ECEF there, where
the ENU axes, the heading and the transport rate turn fast and flip across the pole).

Independent answers: the closed form of the specific force and angular rate along a
constant-speed meridian at constant altitude (exact on the WGS-84 ellipsoid), and the
nonlinear INS of :mod:`tolsynth.sim.ins` flying the derived IMU with zero sensor errors.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from tolsynth.core import earth
from tolsynth.core.trajectory import (
    Trajectory,
    imu_from_kinematics,
    imu_from_kinematics_ecef,
    trajectory_from_frame,
)

SPEED = 250.0
ALT = 10_000.0


def meridian_over_pole(duration: float = 1200.0, dt: float = 1.0, t_pole: float = 600.0,
                       lon_deg: float = 20.0) -> dict[str, np.ndarray]:
    """Contract columns of a flight north along the meridian ``lon_deg`` at constant speed
    and geodetic altitude, over the North Pole at ``t_pole`` and south along lon + 180°.

    χ = the latitude continued past 90° (χ > 90: the other side), dχ/dt = v/(R_M(χ) + h)
    solved to 1e-13 relative (R_M depends on sin²χ, symmetric about 90°)."""
    from scipy.integrate import solve_ivp

    t = np.arange(0.0, duration + dt / 2, dt)

    def rate(_t: float, chi: np.ndarray) -> np.ndarray:
        return SPEED / earth.principal_radii(chi, ALT)[1]

    half = np.pi / 2
    parts = []
    for side, end in ((t < t_pole, t[0]), (t >= t_pole, t[-1])):
        if side.any():
            ts = t[side] if end > t_pole else t[side][::-1]
            sol = solve_ivp(rate, (t_pole, end), [half], t_eval=ts, method="DOP853",
                            rtol=1e-13, atol=1e-15)
            parts.append(sol.y[0] if end > t_pole else sol.y[0][::-1])
    chi = np.concatenate(parts)
    after = chi >= half
    lat = np.where(after, np.pi - chi, chi)
    z = 0.0 * t
    return {"time_s": t, "lat_deg": np.degrees(lat),
            "lon_deg": np.where(after, lon_deg + 180.0, lon_deg), "alt_m": ALT + z,
            "ve_mps": z, "vn_mps": np.where(after, -SPEED, SPEED), "vu_mps": z,
            "heading_deg": np.where(after, 180.0, 0.0), "pitch_deg": z, "roll_deg": z}


def meridian_closed_form(lat: np.ndarray, after: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact (f_body, ω_body) of :func:`meridian_over_pole` (body x along the track, y up,
    z right wing): f = (0, g − v²/(R_M + h), −2 u v sin φ) — gravity less the centripetal
    acceleration of the meridian section, plus Coriolis — and ω = Earth rate + the turn of
    the track about the wing, (±u cos φ, u sin φ, −v/(R_M + h)) (+ before the pole)."""
    _, r_m = earth.principal_radii(lat, ALT)
    g = earth.gravity(lat, ALT)
    z = 0.0 * lat
    f = np.stack([z, g - SPEED**2 / r_m, -2.0 * earth.RATE * SPEED * np.sin(lat)], -1)
    sign = np.where(after, -1.0, 1.0)
    w = np.stack([sign * earth.RATE * np.cos(lat), earth.RATE * np.sin(lat),
                  -SPEED / r_m], -1)
    return f, w


def ecef_to_lla(r: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Geodetic (lat, lon [rad], h [m]) of ECEF points (n, 3), by fixed-point iteration
    on the latitude (pole-safe: no division by cos φ), converged to round-off."""
    x, y, z = r[:, 0], r[:, 1], r[:, 2]
    p = np.hypot(x, y)
    lat = np.arctan2(z, p * (1.0 - earth.E2))
    for _ in range(20):
        s = np.sin(lat)
        n = earth.A / np.sqrt(1.0 - earth.E2 * s * s)
        h = p * np.cos(lat) + z * s - earth.A * np.sqrt(1.0 - earth.E2 * s * s)
        lat = np.arctan2(z, p * (1.0 - earth.E2 * n / (n + h)))
    return lat, np.arctan2(y, x), h


def great_circle_pass(miss_m: float, duration: float = 1200.0, dt: float = 1.0
                      ) -> dict[str, np.ndarray]:
    """Contract columns of a flight along a circle of radius ρ = a + 10 km about the Earth's
    centre at constant speed (250 m/s) passing ``miss_m`` (along the sphere) from the North
    Pole at mid-flight; heading and pitch along the velocity, no roll. Exact ECEF
    position and velocity, converted to geodetic and ENU (altitude varies by the ellipsoid's
    flattening, the velocities are consistent with the positions)."""
    rho = earth.A + ALT
    delta = miss_m / rho
    t = np.arange(0.0, duration + dt / 2, dt)
    s = SPEED * (t - duration / 2) / rho
    a_ax, b_ax = np.array([np.sin(delta), 0.0, np.cos(delta)]), np.array([0.0, 1.0, 0.0])
    r = rho * (np.cos(s)[:, None] * a_ax + np.sin(s)[:, None] * b_ax)
    v_e = SPEED * (-np.sin(s)[:, None] * a_ax + np.cos(s)[:, None] * b_ax)
    lat, lon, h = ecef_to_lla(r)
    v = np.einsum("nij,nj->ni", earth.ecef_to_enu_matrix(lat, lon), v_e)
    return {"time_s": t, "lat_deg": np.degrees(lat), "lon_deg": np.degrees(lon) % 360.0,
            "alt_m": h, "ve_mps": v[:, 0], "vn_mps": v[:, 1], "vu_mps": v[:, 2],
            "heading_deg": np.degrees(np.arctan2(v[:, 0], v[:, 1])),
            "pitch_deg": np.degrees(np.arctan2(v[:, 2], np.hypot(v[:, 0], v[:, 1]))),
            "roll_deg": 0.0 * t}


@pytest.mark.parametrize("t_pole", [600.0, 600.5])     # the pole on a row / between rows
def test_over_the_pole_imu_is_the_closed_form(tmp_path, t_pole: float) -> None:
    """Meridian over the North Pole, 250 m/s, 10 km, 1 Hz, read from a CSV (so the input
    checks see it): accepted, and the derived IMU is the closed form. Tolerances: the CSV's
    %.12g of lat/lon (≤ 1e-10 deg ≈ 2e-12 rad per row) tilts the ENU axes by that much;
    differentiated at 1 Hz (spline gain < 10) that is < 1e-8 m/s² and < 1e-10 rad/s. The ENU
    derivation was off by 317 m/s² and 2 rad/s here."""
    from tolsynth.core.trajectory import read_trajectory, write_trajectory

    cols = meridian_over_pole(t_pole=t_pole)
    path = tmp_path / "polar.csv"
    pd.DataFrame(cols).to_csv(path, index=False, float_format="%.12g")
    tr = read_trajectory(path)
    assert tr.imu_source == "kinematics" and tr.n == 1201
    assert np.degrees(tr.lat).max() > 89.998          # 125 m from the pole or on it
    f0, w0 = meridian_closed_form(tr.lat, cols["lon_deg"] > 100.0)
    assert np.abs(tr.f_body - f0).max() < 1e-7
    assert np.abs(tr.omega_body - w0).max() < 1e-9
    # in magnitude: gravity less the centripetal acceleration of the meridian (R_M + h)
    _, r_m = earth.principal_radii(tr.lat, ALT)
    closed = np.hypot(earth.gravity(tr.lat, ALT) - SPEED**2 / r_m,
                      2.0 * earth.RATE * SPEED * np.sin(tr.lat))
    assert np.abs(np.linalg.norm(tr.f_body, axis=1) - closed).max() < 1e-7
    # written with its IMU and read back: the IMU-motion check accepts it
    write_trajectory(tr, tmp_path / "with_imu.csv")
    back = read_trajectory(tmp_path / "with_imu.csv")
    assert back.imu_source == "given" and isinstance(back, Trajectory)


def test_far_from_the_pole_both_derivations_agree_with_the_closed_form() -> None:
    """The same meridian sampled at 42-49° latitude: the ENU derivation (used below
    POLAR_LAT_DEG, unchanged) and the ECEF one both give the closed form; bounds: round-off
    of the spline derivative (1e-12 m/s², 1e-15 rad/s), the closed form itself is exact."""
    cols = meridian_over_pole(t_pole=600.0 + np.radians(45.0) * 6.36e6 / SPEED)
    tr = trajectory_from_frame(pd.DataFrame(cols))
    assert 40.0 < np.degrees(tr.lat).min() and np.degrees(tr.lat).max() < 50.0
    f0, w0 = meridian_closed_form(tr.lat, np.zeros(tr.n, bool))
    args = (tr.time, tr.lat, tr.lon, tr.alt, tr.v_enu, tr.heading, tr.pitch, tr.roll)
    for f, w in (imu_from_kinematics(*args), imu_from_kinematics_ecef(*args)):
        assert np.abs(f - f0).max() < 1e-11
        assert np.abs(w - w0).max() < 1e-14


def test_ins_flies_the_derived_imu_past_the_pole() -> None:
    """A great circle 1 km from the North Pole (89.991°), IMU derived from the kinematics,
    flown by the nonlinear INS (RK4 on cubic interpolation of the IMU, ENU mechanisation)
    with zero sensor errors: the drift is the INS's own integration error, so it converges
    with the number of RK4 substeps. With the ENU-derived IMU it stayed at ~10 m whatever
    the substeps; here measured 4.3 m (1 substep) → 4e-4 m (10); bound 0.01 m at 8 substeps
    (the integration accuracy of the other INS tests: < 1 mm exact increments, < 10 m
    cubic RK4 at 1 s on manoeuvring flights)."""
    from tolsynth.core.errormodel import ErrorModel
    from tolsynth.sim import ins

    tr = trajectory_from_frame(pd.DataFrame(great_circle_pass(1000.0, duration=400.0)))
    assert np.degrees(tr.lat).max() > 89.99
    model = ErrorModel.named("standard21")
    drift = {}
    for sub in (1, 8):
        r = ins.fly(tr, model, np.zeros(model.m), "none", interp="cubic", substeps=sub)
        drift[sub] = float(r.circular_error.max())
    assert drift[8] < 0.01
    assert drift[8] < drift[1] / 100.0


def test_maps_refuse_a_flight_too_close_to_the_pole() -> None:
    """The error equations are in the ENU frame, singular at the pole: a flight whose ENU
    axes turn by more than MAX_POLAR_TURN_DEG between rows is refused with one line naming
    the flight, row and time; 10 km from the pole at 1 Hz (1.4°/row) is solved, finite."""
    from tolsynth.core.errormodel import ErrorModel
    from tolsynth.core.maps import compute_maps
    from tolsynth.errors import TrajectoryError

    model = ErrorModel.named("standard21")
    over = trajectory_from_frame(pd.DataFrame(meridian_over_pole()), source="over.csv")
    with pytest.raises(TrajectoryError) as exc:
        compute_maps(over, model, "none")
    msg = str(exc.value)
    assert "\n" not in msg
    assert msg.startswith("over.csv, row 601")
    assert "t = 600 s" in msg and "North Pole" in msg and "singular" in msg
    assert "crosses the pole" in msg and "sample the flight finer" not in msg
    near = trajectory_from_frame(pd.DataFrame(great_circle_pass(1000.0, duration=120.0)),
                                 source="near")
    with pytest.raises(TrajectoryError, match=r"near, row \d+.*: t = \d+ s: the flight is "
                       r"[\d.]+ km from the North Pole"):
        compute_maps(near, model, "none")
    with pytest.raises(TrajectoryError, match="sample the flight finer"):   # passes beside it
        compute_maps(near, model, "none")
    ok = compute_maps(trajectory_from_frame(pd.DataFrame(great_circle_pass(
        10_000.0, duration=120.0))), model, "none")
    assert np.isfinite(ok.states).all()

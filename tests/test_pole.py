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
from tolsynth.core.trajectory import (Trajectory, imu_from_kinematics, imu_from_kinematics_ecef,
                                      trajectory_from_frame)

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

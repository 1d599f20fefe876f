"""The IMU (specific force and angular rate, body axes) of a flight from its kinematics.

Part of :mod:`tolsynth.core.trajectory` (which re-exports every name).
"""

from __future__ import annotations

import numpy as np

from tolsynth.core import attitude, earth
from tolsynth.errors import TrajectoryError

#: A flight with any |latitude| above this [deg] gets its IMU derived in ECEF
#: (:func:`imu_from_kinematics_ecef`); below it the ENU formulas are well conditioned.
POLAR_LAT_DEG = 85.0


# ====================================================================== IMU from kinematics
def imu_from_rates(lat: np.ndarray, alt: np.ndarray, v_enu: np.ndarray, dv_enu: np.ndarray,
                   heading: np.ndarray, pitch: np.ndarray, roll: np.ndarray,
                   heading_rate: np.ndarray, pitch_rate: np.ndarray, roll_rate: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Specific force and absolute angular rate in body axes from kinematics and rates.

    With C = C(ψ, ϑ, γ) body → ENU, u the Earth rate and Ω the (full) transport rate of
    the ENU frame (``earth.transport_rate_enu``)::

        f_enu  = dV/dt + (2u + Ω) × V + (0, 0, g(φ, h)),      f_body = Cᵀ f_enu
        ω_body = Cᵀ (u + Ω + ω_rel),
        ω_rel  = −ψ̇ e_U + ϑ̇ (cos ψ, −sin ψ, 0) + γ̇ C e_x

    (heading turns about −Up, pitch about the horizontal right-wing axis, roll about the
    body x axis).

    Parameters
    ----------
    lat
        Geodetic latitude, shape (n,), in rad.
    alt
        Height above the ellipsoid, shape (n,), in m.
    v_enu
        Ground velocity, ENU components, shape (n, 3), in m/s.
    dv_enu
        Time derivative of the ENU velocity components, shape (n, 3), in m/s².
    heading, pitch, roll
        Euler angles of the body frame, shape (n,), in rad (heading clockwise from North).
    heading_rate, pitch_rate, roll_rate
        Their time derivatives ψ̇, ϑ̇, γ̇, shape (n,), in rad/s.

    Returns
    -------
    f_body : np.ndarray
        Specific force in the body frame, shape (n, 3), in m/s².
    omega_body : np.ndarray
        Absolute angular rate in the body frame, shape (n, 3), in rad/s.
    """
    lat, alt = np.asarray(lat, float), np.asarray(alt, float)
    v = np.asarray(v_enu, float)
    c = attitude.body_to_enu(heading, pitch, roll)
    u = earth.earth_rate_enu(lat)
    rho = earth.transport_rate_enu(lat, alt, v)
    f_enu = np.asarray(dv_enu, float) + np.cross(2.0 * u + rho, v)
    f_enu[:, 2] += earth.gravity(lat, alt)
    psi = np.asarray(heading, float)
    zero = np.zeros_like(psi)
    w_rel = (np.stack([zero, zero, -np.asarray(heading_rate, float)], -1)
             + np.asarray(pitch_rate, float)[:, None] * np.stack([np.cos(psi), -np.sin(psi),
                                                                   zero], -1)
             + np.asarray(roll_rate, float)[:, None] * c[:, :, 0])
    f_body = np.einsum("nji,nj->ni", c, f_enu)
    omega_body = np.einsum("nji,nj->ni", c, u + rho + w_rel)
    return f_body, omega_body


def imu_from_kinematics(time: np.ndarray, lat: np.ndarray, lon: np.ndarray, alt: np.ndarray,
                        v_enu: np.ndarray, heading: np.ndarray, pitch: np.ndarray,
                        roll: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Derive (f_body, ω_body) (n, 3) from sampled kinematics (radians, SI).

    dV/dt and the Euler-angle rates (ψ̇, ϑ̇, γ̇) are the analytic derivatives of
    interpolating cubic splines (not-a-knot) through the velocity components and the
    unwrapped Euler angles; then :func:`imu_from_rates`. ``lon`` is accepted for symmetry
    (the Earth terms do not depend on it). Needs the attitude away from pitch ±90°.

    A flight that comes within 90° − :data:`POLAR_LAT_DEG` of a pole (where the ENU axes,
    the heading and the transport rate V_E tan φ/(R_N + h) turn fast, and flip across the
    pole) is derived in ECEF instead, for all its epochs: :func:`imu_from_kinematics_ecef`.

    Parameters
    ----------
    time
        Sample times, strictly increasing, shape (n,), in s.
    lat, lon
        Geodetic latitude and longitude, shape (n,), in rad.
    alt
        Height above the ellipsoid, shape (n,), in m.
    v_enu
        Ground velocity, ENU components, shape (n, 3), in m/s.
    heading, pitch, roll
        Euler angles of the body frame, shape (n,), in rad (heading clockwise from North).

    Returns
    -------
    f_body : np.ndarray
        Specific force in the body frame, shape (n, 3), in m/s².
    omega_body : np.ndarray
        Absolute angular rate in the body frame, shape (n, 3), in rad/s.

    Raises
    ------
    TrajectoryError
        Fewer than 2 epochs.
    """
    t = np.asarray(time, float) - float(time[0])
    v = np.asarray(v_enu, float)
    if t.shape[0] >= 2 and np.any(np.abs(np.asarray(lat, float)) > np.radians(POLAR_LAT_DEG)):
        return imu_from_kinematics_ecef(time, lat, lon, alt, v_enu, heading, pitch, roll)
    ang = np.stack([np.unwrap(np.asarray(heading, float)), np.asarray(pitch, float),
                    np.unwrap(np.asarray(roll, float))], axis=-1)
    if t.shape[0] < 2:
        raise TrajectoryError("need at least 2 epochs to derive the IMU from kinematics")
    from scipy.interpolate import CubicSpline

    dv = CubicSpline(t, v, axis=0)(t, 1)
    rates = CubicSpline(t, ang, axis=0)(t, 1)
    return imu_from_rates(lat, alt, v, dv, heading, pitch, roll,
                          rates[:, 0], rates[:, 1], rates[:, 2])


def imu_from_kinematics_ecef(time: np.ndarray, lat: np.ndarray, lon: np.ndarray,
                             alt: np.ndarray, v_enu: np.ndarray, heading: np.ndarray,
                             pitch: np.ndarray, roll: np.ndarray
                             ) -> tuple[np.ndarray, np.ndarray]:
    """(f_body, ω_body) (n, 3) from sampled kinematics, differentiated in ECEF (pole-safe).

    With M the ECEF → ENU rotation at (φ, λ), C = C(ψ, ϑ, γ) body → ENU, the ECEF velocity
    v_e = Mᵀ V and the body → ECEF attitude C_e = Mᵀ C are smooth along any flight, also
    over a pole (where V, ψ and the ENU axes flip). Their derivatives are the analytic
    derivatives of interpolating cubic splines (not-a-knot) through the components of v_e
    and the nine elements of C_e; with Ω_ie = (0, 0, u) and U_e the geodetic up (row 3 of M)::

        f_e    = dv_e/dt + 2 Ω_ie × v_e + g(φ, h) U_e,          f_body = C_eᵀ f_e
        ω_body = vee(skew(C_eᵀ dC_e/dt)) + C_eᵀ Ω_ie

    (the same quantities as :func:`imu_from_rates`, without Euler-angle or ENU-component
    rates).

    Parameters
    ----------
    time : ndarray, shape (n,)
        Sample times [s], increasing.
    lat, lon : ndarray, shape (n,)
        Geodetic latitude and longitude [rad].
    alt : ndarray, shape (n,)
        Height above the ellipsoid [m].
    v_enu : ndarray, shape (n, 3)
        Ground velocity, ENU components [m/s].
    heading, pitch, roll : ndarray, shape (n,)
        Euler angles of the body frame [rad] (heading clockwise from north).

    Returns
    -------
    f_body : ndarray, shape (n, 3)
        Specific force in the body frame [m/s²].
    omega_body : ndarray, shape (n, 3)
        Inertial angular rate in the body frame [rad/s].
    """
    t = np.asarray(time, float) - float(time[0])
    if t.shape[0] < 2:
        raise TrajectoryError("need at least 2 epochs to derive the IMU from kinematics")
    from scipy.interpolate import CubicSpline

    lat, lon, alt = (np.asarray(x, float) for x in (lat, lon, alt))
    m = earth.ecef_to_enu_matrix(lat, lon)
    v_e = np.einsum("nji,nj->ni", m, np.asarray(v_enu, float))
    c_e = np.swapaxes(m, -1, -2) @ attitude.body_to_enu(heading, pitch, roll)
    dv_e = CubicSpline(t, v_e, axis=0)(t, 1)
    dc_e = CubicSpline(t, c_e.reshape(-1, 9), axis=0)(t, 1).reshape(-1, 3, 3)
    w_ie = np.array([0.0, 0.0, earth.RATE])
    f_e = dv_e + np.cross(2.0 * w_ie, v_e) + earth.gravity(lat, alt)[:, None] * m[:, 2, :]
    rel = np.swapaxes(c_e, -1, -2) @ dc_e
    rel = 0.5 * (rel - np.swapaxes(rel, -1, -2))
    w_eb = np.stack([rel[:, 2, 1], rel[:, 0, 2], rel[:, 1, 0]], axis=-1)
    f_body = np.einsum("nji,nj->ni", c_e, f_e)
    omega_body = w_eb + np.einsum("nji,j->ni", c_e, w_ie)
    return f_body, omega_body

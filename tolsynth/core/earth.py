"""WGS-84 Earth model: radii of curvature, normal gravity, Earth rate.

All angles in radians, lengths in metres, SI throughout.
"""

from __future__ import annotations

import numpy as np

#: Equatorial radius a [m] (also the length scale R* of the paper, eq. 3.1).
A = 6378137.0
#: Flattening.
F = 1.0 / 298.257223563
#: First eccentricity squared.
E2 = F * (2.0 - F)
#: Earth rotation rate u [rad/s].
RATE = 7.292115e-5
#: Normal gravity at the equator g_e [m/s^2].
GE = 9.7803253359
#: Normal gravity at the pole [m/s^2].
GP = 9.8321849378
#: Somigliana constant k.
_K = (1.0 - F) * GP / GE - 1.0
#: GM [m^3/s^2] and m = omega^2 a^2 b / GM, used in the free-air correction.
GM = 3.986004418e14
_B = A * (1.0 - F)
_M = RATE**2 * A**2 * _B / GM

#: Time scale T* = sqrt(a / g_e) [s] (paper eq. 3.1).
T_STAR = float(np.sqrt(A / GE))
#: Length scale R* = a [m].
R_STAR = A


def principal_radii(lat: np.ndarray | float, alt: np.ndarray | float = 0.0
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Radii of curvature plus altitude.

    Returns ``(r_east, r_north)``: the prime-vertical radius R_N + h (curvature of the
    east-west section) and the meridian radius R_M + h (north-south section), metres.
    """
    lat = np.asarray(lat, dtype=float)
    s2 = np.sin(lat) ** 2
    d = 1.0 - E2 * s2
    r_n = A / np.sqrt(d)
    r_m = A * (1.0 - E2) / d**1.5
    return r_n + alt, r_m + alt


def gravity(lat: np.ndarray | float, alt: np.ndarray | float = 0.0) -> np.ndarray:
    """Magnitude of WGS-84 normal gravity [m/s^2] (Somigliana + second-order free-air term)."""
    lat = np.asarray(lat, dtype=float)
    alt = np.asarray(alt, dtype=float)
    s2 = np.sin(lat) ** 2
    g0 = GE * (1.0 + _K * s2) / np.sqrt(1.0 - E2 * s2)
    return g0 * (1.0 - 2.0 / A * (1.0 + F + _M - 2.0 * F * s2) * alt + 3.0 / A**2 * alt**2)


def earth_rate_enu(lat: np.ndarray | float) -> np.ndarray:
    """Earth rate in ENU axes, shape ``lat.shape + (3,)`` [rad/s]: (0, u cos φ, u sin φ)."""
    lat = np.asarray(lat, dtype=float)
    return np.stack([np.zeros_like(lat), RATE * np.cos(lat), RATE * np.sin(lat)], axis=-1)


def transport_rate_enu(lat: np.ndarray, alt: np.ndarray, v_enu: np.ndarray) -> np.ndarray:
    """Angular rate of the ENU frame relative to the Earth, in ENU axes [rad/s].

    Ω = (−V_N/(R_M+h), V_E/(R_N+h), V_E tan φ/(R_N+h)).
    """
    r_east, r_north = principal_radii(lat, alt)
    ve, vn = v_enu[..., 0], v_enu[..., 1]
    return np.stack([-vn / r_north, ve / r_east, ve * np.tan(lat) / r_east], axis=-1)


def lla_to_ecef(lat: np.ndarray, lon: np.ndarray, alt: np.ndarray) -> np.ndarray:
    """Geodetic → ECEF [m], shape ``(..., 3)``."""
    lat, lon, alt = (np.asarray(x, dtype=float) for x in (lat, lon, alt))
    r_n = A / np.sqrt(1.0 - E2 * np.sin(lat) ** 2)
    cl = np.cos(lat)
    return np.stack([(r_n + alt) * cl * np.cos(lon), (r_n + alt) * cl * np.sin(lon),
                     (r_n * (1.0 - E2) + alt) * np.sin(lat)], axis=-1)


def ecef_to_enu_matrix(lat: np.ndarray, lon: np.ndarray) -> np.ndarray:
    """Rotation matrix ECEF → ENU at (lat, lon), shape ``(..., 3, 3)``."""
    lat, lon = np.asarray(lat, dtype=float), np.asarray(lon, dtype=float)
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    z = np.zeros_like(lat)
    rows = [np.stack([-so, co, z], -1), np.stack([-sl * co, -sl * so, cl], -1),
            np.stack([cl * co, cl * so, sl], -1)]
    return np.stack(rows, axis=-2)


def horizontal_offset_enu(lat0: np.ndarray, lon0: np.ndarray, alt0: np.ndarray,
                          lat1: np.ndarray, lon1: np.ndarray, alt1: np.ndarray) -> np.ndarray:
    """ENU offset (metres, shape ``(..., 3)``) of point 1 from point 0, exact via ECEF."""
    d = lla_to_ecef(lat1, lon1, alt1) - lla_to_ecef(lat0, lon0, alt0)
    return np.einsum("...ij,...j->...i", ecef_to_enu_matrix(lat0, lon0), d)

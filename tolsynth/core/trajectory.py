"""Trajectory: time, position, velocity, attitude and body-frame IMU along a flight.

Arrays (n = number of epochs): ``time`` (n,) s; ``lat``, ``lon`` (n,) rad; ``alt`` (n,) m;
``v_enu`` (n, 3) m/s; ``heading``, ``pitch``, ``roll`` (n,) rad; ``f_body`` (n, 3) m/s²
specific force and ``omega_body`` (n, 3) rad/s absolute angular rate, body axes
(x forward, y up, z right wing).

File format (contract): CSV or Parquet with the columns :data:`COLUMNS`
(degrees, metres, m/s) and optionally all six :data:`IMU_COLUMNS`. Without IMU columns the
IMU is derived from the kinematics (:func:`imu_from_kinematics`, ``imu_source='kinematics'``).
A Parquet file may also hold many flights (column ``flight``): :mod:`tolsynth.core.trajset`
lists them and reads each alone with the same validation (:func:`trajectory_from_frame`).

Row numbers in error messages are **data-row numbers counted from 1** (the first line after
the header is row 1); for CSV files the message also gives the file line (row + 1).
Nothing is silently fixed: every check below refuses the file with a one-line
:class:`~tolsynth.errors.TrajectoryError`.

Validation (in this order):

1. the file exists, is readable, is not empty and has at least :data:`MIN_ROWS` data rows;
2. all :data:`COLUMNS` are present; IMU columns are either all present or all absent;
3. every used value is numeric and finite (empty cells, NaN, inf are refused);
4. time strictly increases; no step exceeds ``GAP_FACTOR`` × the median step or
   ``GAP_MAX_S`` s;
5. latitude in [−90, 90], longitude in [−180, 360), |pitch| <= 90, |roll| <= 180 degrees;
6. angles that are evidently in radians (:func:`_check_radians`): refused only on clear
   evidence from the velocities, never from the ranges alone (a flight that holds its
   heading within a few degrees is fine):

   * heading: at >= 10 epochs with horizontal speed > 5 m/s, the values taken as radians
     agree with the track angle atan2(v_E, v_N) (median difference < 10°) while taken as
     degrees they do not (median difference > 30°), and all |heading| <= 2π;
   * pitch: at >= 10 epochs with horizontal speed > 30 m/s where the flight-path angle
     atan2(v_U, v_H) varies (std > 1°), the pitch values regress on the flight-path angle
     in radians with slope in [0.5, 2] and correlation > 0.8 (as degrees the slope
     would be ≈ 57), and all |pitch| <= π/2;
   * roll: the same regression against the coordinated-turn bank atan(V_H ψ̇_track / g)
     (std > 5°), all |roll| <= π;
7. positions agree with velocities: over every window of ``WINDOW_S`` = 60 s ending at a
   row, the displacement between the positions and the integral of the velocities
   (trapezoid), both in ECEF (so the turning of the local axes near the poles and across
   them is accounted for), differ by at most ``WINDOW_REL`` × path length +
   ``WINDOW_ABS_M`` (5 % + 200 m); the first row whose window fails is named;
8. physical plausibility (:func:`check_plausible`, before 6–7): altitude in [−500 m, 100 km],
   speed <= 1500 m/s, vertical speed <= 500 m/s, acceleration <= 200 m/s², heading in
   [−360, 720] degrees; with IMU columns |f| <= 200 m/s², |ω| <= 10 rad/s and |f| = g ± 10 %
   at rest; a column named twice in the header is refused.
"""

from __future__ import annotations

import math
import os
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from tolsynth.core import attitude, earth, readers
from tolsynth.errors import AlignmentError, OutputError, TrajectoryError

if TYPE_CHECKING:               # pandas and SciPy are imported where used (start-up time)
    import pandas as pd

#: Required columns (contract).
COLUMNS: tuple[str, ...] = ("time_s", "lat_deg", "lon_deg", "alt_m", "ve_mps", "vn_mps",
                            "vu_mps", "heading_deg", "pitch_deg", "roll_deg")
#: Optional IMU columns, body axes (x forward, y up, z right wing): specific force [m/s²]
#: and absolute angular rate (including the Earth rate) [rad/s].
IMU_COLUMNS: tuple[str, ...] = ("fx_mps2", "fy_mps2", "fz_mps2", "wx_radps", "wy_radps",
                                "wz_radps")
MIN_ROWS = 2
GAP_FACTOR = 5.0
GAP_MAX_S = 60.0
WINDOW_S = 60.0
WINDOW_REL = 0.05
WINDOW_ABS_M = 200.0
#: Physical plausibility (:func:`check_plausible`, one place for every trajectory file):
#: altitude [m], speed [m/s], vertical speed [m/s], acceleration from the velocities
#: [m/s²], heading [deg], |specific force| [m/s²], |angular rate| [rad/s], and the
#: specific force at rest as a fraction of g.
ALT_RANGE_M = (-500.0, 100_000.0)
MAX_SPEED_MPS = 1500.0
MAX_VSPEED_MPS = 500.0
MAX_ACCEL_MPS2 = 200.0
HEADING_RANGE_DEG = (-360.0, 720.0)
MAX_SPECIFIC_FORCE_MPS2 = 200.0
MAX_RATE_RADPS = 10.0
REST_F_TOLERANCE = 0.1
#: Thresholds of :func:`is_at_rest`.
REST_SPEED_MPS = 0.05
REST_RATE_RADPS = 5.0 * math.pi / 180.0 / 3600.0
#: A flight with any |latitude| above this [deg] gets its IMU derived in ECEF
#: (:func:`imu_from_kinematics_ecef`); below it the ENU formulas are well conditioned.
POLAR_LAT_DEG = 85.0
#: Float format used by :func:`write_trajectory` (round-trips maps to ~1e-10 relative).
FLOAT_FORMAT = "%.12g"

@dataclass(frozen=True, eq=False)
class Trajectory:
    """A flight: true kinematics and the ideal IMU along it, every array indexed by epoch (n,).

    ``time`` s; ``lat``, ``lon`` rad; ``alt`` m (WGS-84 ellipsoid); ``v_enu`` (n, 3) m/s; ``heading`` (clockwise from North), ``pitch``, ``roll`` rad; ``f_body`` (n, 3) m/s² specific force and ``omega_body`` (n, 3) rad/s angular rate in the body frame (x forward, y up, z right wing; see the package docstring)."""
    time: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    alt: np.ndarray
    v_enu: np.ndarray
    heading: np.ndarray
    pitch: np.ndarray
    roll: np.ndarray
    f_body: np.ndarray
    omega_body: np.ndarray
    name: str = "trajectory"
    source: str | None = None
    #: 'given' (IMU columns in the file / exact synthetic IMU) or 'kinematics' (derived).
    imu_source: str = "given"
    meta: dict = field(default_factory=dict)

    def __repr__(self) -> str:
        return (f"Trajectory(name={self.name!r}, n={self.n}, duration={self.duration:.0f} s, "
                f"imu={self.imu_source})")

    @property
    def n(self) -> int:
        """Number of epochs."""
        return int(self.time.shape[0])

    @property
    def duration(self) -> float:
        """time[-1] − time[0] [s]."""
        return float(self.time[-1] - self.time[0])

    def c_body_to_enu(self) -> np.ndarray:
        """(n, 3, 3) body → ENU."""
        return attitude.body_to_enu(self.heading, self.pitch, self.roll)

    def _frame(self) -> tuple[np.ndarray, np.ndarray]:
        """(ε (n,), ENU → model (n, 3, 3)), computed once per trajectory (the instance is
        frozen; ``dataclasses.replace`` makes a new one without the cache)."""
        cached = self.__dict__.get("_frame_cache")
        if cached is None:
            r_east, _ = earth.principal_radii(self.lat, self.alt)
            rate = -self.v_enu[:, 0] * np.tan(self.lat) / r_east
            eps = np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1])
                                                   * np.diff(self.time))])
            cached = (eps, attitude.enu_to_model(eps))
            object.__setattr__(self, "_frame_cache", cached)
        return cached

    def wander(self) -> np.ndarray:
        """Wander angle ε (n,) rad of the model frame: ε(0) = 0, dε/dt = −V_E tan φ/(R_E+h)."""
        return self._frame()[0].copy()

    def enu_to_model(self) -> np.ndarray:
        """(n, 3, 3) ENU → model frame (computed once per trajectory)."""
        return self._frame()[1].copy()

    def c_body_to_model(self) -> np.ndarray:
        """C' (n, 3, 3): body → model frame ('geographic, relatively free azimuth')."""
        return self._frame()[1] @ self.c_body_to_enu()

    def v_model(self) -> np.ndarray:
        """V' (n, 3): velocity in model-frame axes."""
        return np.einsum("nij,nj->ni", self._frame()[1], self.v_enu)

    def earth_rate_model(self) -> np.ndarray:
        """u' (n, 3): Earth rate in model-frame axes."""
        return np.einsum("nij,nj->ni", self._frame()[1], earth.earth_rate_enu(self.lat))

    def omega_model(self) -> np.ndarray:
        """ω' (n, 3): absolute angular rate of the model frame in its own axes.

        u + horizontal transport rate (the model frame does not turn about the vertical
        relative to the Earth).
        """
        rho = earth.transport_rate_enu(self.lat, self.alt, self.v_enu)
        rho[:, 2] = 0.0
        w = earth.earth_rate_enu(self.lat) + rho
        return np.einsum("nij,nj->ni", self._frame()[1], w)

    def with_imu(self, f_body: np.ndarray, omega_body: np.ndarray, imu_source: str
                 ) -> Trajectory:
        """A copy with the IMU arrays replaced (``imu_source`` 'given' or 'kinematics')."""
        return replace(self, f_body=f_body, omega_body=omega_body, imu_source=imu_source)

    def until(self, t_end: float) -> Trajectory:
        """The part with time − time[0] <= t_end."""
        k = int(np.searchsorted(self.time - self.time[0], t_end + 1e-9, side="right"))
        return self._take(slice(0, k))

    def _take(self, idx: slice | np.ndarray) -> Trajectory:
        arrays = {k: getattr(self, k)[idx] for k in
                  ("time", "lat", "lon", "alt", "v_enu", "heading", "pitch", "roll",
                   "f_body", "omega_body")}
        return replace(self, **arrays)

    # ------------------------------------------------------------------ I/O helpers
    def to_frame(self) -> pd.DataFrame:
        """The trajectory as a DataFrame with the contract columns (degrees) + IMU columns."""
        data = {
            "time_s": self.time, "lat_deg": np.degrees(self.lat),
            "lon_deg": np.degrees(self.lon), "alt_m": self.alt,
            "ve_mps": self.v_enu[:, 0], "vn_mps": self.v_enu[:, 1], "vu_mps": self.v_enu[:, 2],
            "heading_deg": np.degrees(self.heading), "pitch_deg": np.degrees(self.pitch),
            "roll_deg": np.degrees(self.roll),
        }
        for k, col in enumerate(IMU_COLUMNS[:3]):
            data[col] = self.f_body[:, k]
        for k, col in enumerate(IMU_COLUMNS[3:]):
            data[col] = self.omega_body[:, k]
        import pandas as pd

        return pd.DataFrame(data)

    @classmethod
    def from_frame(cls, df: pd.DataFrame, source: str | None = None, name: str | None = None
                   ) -> Trajectory:
        """Validate a DataFrame with the contract columns and build a Trajectory.

        See :func:`trajectory_from_frame`.
        """
        return trajectory_from_frame(df, source=source, name=name)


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
    body x axis). ``dv_enu`` is the time derivative of the ENU velocity components.
    Shapes: (n,) and (n, 3); returns ((n, 3), (n, 3)).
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
    rates). Radians, SI; shapes (n,), (n, 3); returns ((n, 3), (n, 3)).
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


def _rest_deviation(traj: Trajectory, k: int) -> tuple[float, float]:
    """(speed [m/s], |ω_body − Cᵀu| [rad/s]) at epoch k."""
    speed = float(np.linalg.norm(traj.v_enu[k]))
    c = attitude.body_to_enu(traj.heading[k], traj.pitch[k], traj.roll[k])
    dw = float(np.linalg.norm(traj.omega_body[k] - c.T @ earth.earth_rate_enu(traj.lat[k])))
    return speed, dw


def is_at_rest(traj: Trajectory, t_s: float = 0.0) -> bool:
    """True when at ``time[0] + t_s`` (nearest epoch) the vehicle is at rest.

    Speed < :data:`REST_SPEED_MPS` and |ω_body − Cᵀu| < :data:`REST_RATE_RADPS` (5 deg/h).
    """
    k = int(np.argmin(np.abs(traj.time - traj.time[0] - t_s)))
    speed, dw = _rest_deviation(traj, k)
    return speed < REST_SPEED_MPS and dw < REST_RATE_RADPS


def require_rest(traj: Trajectory) -> None:
    """Raise :class:`~tolsynth.errors.AlignmentError` (one line) unless the trajectory starts
    at rest — ground self-alignment (paper 1.4) needs it."""
    speed, dw = _rest_deviation(traj, 0)
    if speed >= REST_SPEED_MPS or dw >= REST_RATE_RADPS:
        raise AlignmentError(
            f"{traj.source or traj.name}: alignment 'ground' needs the flight to start at rest, "
            f"but at t = {traj.time[0]:g} s the speed is {speed:.3g} m/s (limit "
            f"{REST_SPEED_MPS} m/s) and the angular rate differs from the Earth rate by "
            f"{np.degrees(dw) * 3600:.3g} deg/h (limit {np.degrees(REST_RATE_RADPS) * 3600:.3g} "
            f"deg/h); use alignment 'none'")


#: The largest turn [deg] of the local-level (ENU) axes about the vertical between two rows
#: that the maps accept (:func:`require_clear_of_poles`). The error equations are written in
#: that frame, which is singular at a pole: its azimuth turns by Δλ sin φ per step (π across
#: the pole). Measured (tests/test_pole.py flights, 250 m/s, 1 h-scale maps F: FᵀF of 1-s
#: against 0.25-s sampling): 0.3e-3 relative at 1.4°/row (10 km from the pole), 2.5e-3 at 2.9°,
#: 1.2e-2 at 4.8°, 0.32 at 14° (1 km), 33× at 100 m; 1e-7 at mid-latitudes.
MAX_POLAR_TURN_DEG = 2.0


def require_clear_of_poles(traj: Trajectory) -> None:
    """Raise :class:`~tolsynth.errors.TrajectoryError` (one line, naming the flight, the row
    and its time) when the ENU axes turn by more than :data:`MAX_POLAR_TURN_DEG` about the
    vertical between consecutive rows, i.e. the flight passes too close to a pole for its
    sampling (≈ v Δt / 2° from the pole: 7 km at 250 m/s and 1 Hz, 0.7 km at 10 Hz)."""
    if traj.n < 2 or not np.any(np.abs(traj.lat) > np.radians(POLAR_LAT_DEG)):
        return
    dlon = (np.diff(traj.lon) + np.pi) % (2.0 * np.pi) - np.pi
    turn = np.abs(dlon * np.sin(0.5 * (traj.lat[1:] + traj.lat[:-1])))
    bad = np.flatnonzero(turn > np.radians(MAX_POLAR_TURN_DEG))
    if not bad.size:
        return
    k = int(bad[0]) + 1
    ecef = earth.lla_to_ecef(traj.lat, traj.lon, np.zeros(traj.n))
    pole = "North" if traj.lat[k] > 0 else "South"
    d_km = float(np.hypot(ecef[k - 1:k + 1, 0], ecef[k - 1:k + 1, 1]).min()) / 1e3
    raise TrajectoryError(
        f"t = {traj.time[k] - traj.time[0]:g} s: the flight is {d_km:.3g} km from the "
        f"{pole} Pole and the local-level (ENU) frame of the error equations, singular at "
        f"the pole, turns by {np.degrees(turn[k - 1]):.3g} deg about the vertical from the "
        f"previous row (limit {MAX_POLAR_TURN_DEG:g} deg); sample the flight finer or keep "
        "it farther from the pole", source=traj.source or traj.name, row=k + 1,
        column="lat_deg/lon_deg")


# ====================================================================== reading and writing
def read_trajectory(path: str | Path, name: str | None = None) -> Trajectory:
    """Read and validate a trajectory file (``.csv`` [optionally ``.gz``] or ``.parquet``).

    See the module docstring for the columns, the checks and the row-number convention.
    Without IMU columns the IMU comes from :func:`imu_from_kinematics`
    (``imu_source='kinematics'``), otherwise from the file (``'given'``). The reader is picked
    by :func:`tolsynth.core.readers.find` (kind ``"trajectory"``; formats registered below).
    """
    p = Path(path)
    src = str(p)
    df, fmt = read_trajectory_frame(p)
    return trajectory_from_frame(df, source=src, name=name or p.name.split(".")[0],
                                 line_offset=1 if fmt.text else None)


def read_trajectory_frame(path: str | Path, columns: list[str] | None = None
                          ) -> tuple[pd.DataFrame, readers.Format]:
    """The raw frame of a trajectory file (not validated) and the format that read it.

    ``columns``: read only these (e.g. ``["time_s"]``). Raises :class:`TrajectoryError` with a
    one-line reason (file not found, empty, unparsable, corrupt)."""
    p = Path(path)
    if not p.is_file():
        raise TrajectoryError("file not found", source=str(p))
    return readers.read_frame("trajectory", p, columns)


def _read_parquet(p: Path, src: str, columns: Sequence[str] | None) -> pd.DataFrame:
    """A one-flight Parquet file (:func:`tolsynth.core.parquetset.read_single`: column types
    checked; a file of many flights is listed by :mod:`tolsynth.core.trajset`)."""
    from tolsynth.core import parquetset

    return parquetset.read_single(p, src, columns, COLUMNS + IMU_COLUMNS)


def _read_csv(p: Path, src: str, columns: Sequence[str] | None) -> pd.DataFrame:
    """A trajectory CSV as a frame. The common case — every cell a finite number — is parsed
    straight to floats by pandas' C parser (the same values as the text path's
    ``pd.to_numeric``: bit-identical on the shipped and generated flights); anything else is
    read again as text so that the validation can name the row, column and value. ~5× faster
    for a clean 1-h file (58 → 11 ms)."""
    import pandas as pd

    usecols = None if columns is None else list(columns)
    try:
        frame = pd.read_csv(p, dtype=float, keep_default_na=False, skipinitialspace=True,
                            comment=None, usecols=usecols)
        if frame.shape[1] and np.isfinite(frame.to_numpy()).all():
            return frame
    except Exception:  # noqa: BLE001, S110 - the text path below reports what is wrong
        pass
    try:
        return pd.read_csv(p, dtype=str, keep_default_na=False, skipinitialspace=True,
                           comment=None, usecols=usecols)
    except pd.errors.EmptyDataError:
        raise TrajectoryError("file is empty (no header, no data)", source=src) from None
    except (pd.errors.ParserError, UnicodeDecodeError, ValueError) as exc:
        raise TrajectoryError(f"cannot parse CSV ({_first_line(exc)})", source=src) from None
    except (EOFError, OSError, zlib.error) as exc:   # truncated or corrupt .gz
        raise TrajectoryError(f"cannot read the file: corrupt or truncated "
                              f"({_first_line(exc)})", source=src) from None


# Trajectory formats (adding one: a reader above + one line here; see tolsynth.core.readers).
readers.register("trajectory", "parquet", _read_parquet, suffixes=(".parquet", ".pq"),
                 gzip=False, text=False)
readers.register("trajectory", "csv", _read_csv, suffixes=(".csv",), default=True)
# other tools' trajectory CSVs (gnss-ins-sim, pyins), claimed by their headers
from tolsynth.core import toolformats  # noqa: E402,F401  (registers its formats)


def write_trajectory(traj: Trajectory, path: str | Path, *, command: str = "write",
                     inputs: tuple[str | Path, ...] = (), overwrite: bool = True) -> Path:
    """Write the contract columns + IMU columns to ``.csv`` (``%.12g``) or ``.parquet``,
    atomically (temporary sibling, then rename; see :mod:`tolsynth.outputs`)."""
    from tolsynth.outputs import write_file

    p = Path(path)
    parquet = is_parquet(p)
    if parquet:
        require_parquet_engine(f"--out {os.fspath(path)}")
    df = traj.to_frame()

    def writer(fh) -> None:
        if parquet:
            try:
                df.to_parquet(fh, index=False)
            except ImportError as exc:      # an engine that is installed but cannot load
                raise OutputError(f"--out {os.fspath(path)}: writing Parquet needs the "
                                  f"package 'pyarrow' ({_first_line(exc)}); install it or "
                                  "write .csv") from None
        else:
            fh.write(csv_bytes(df))

    write_file(p, writer, command=command, inputs=inputs, overwrite=overwrite)
    return p


#: The packages pandas can write and read Parquet with (either is enough).
PARQUET_ENGINES = ("pyarrow", "fastparquet")


def is_parquet(path: str | Path) -> bool:
    """Whether ``path`` names a Parquet file (``.parquet`` or ``.pq``)."""
    return Path(path).suffix.lower() in (".parquet", ".pq")


def require_parquet_engine(shown: str) -> None:
    """Refuse (one line, exit 2) before any work when no Parquet engine can be imported;
    ``shown`` is the option and path for the message, e.g. ``"--out x.parquet"``."""
    import importlib

    for name in PARQUET_ENGINES:
        try:
            importlib.import_module(name)
            return
        except ImportError:
            continue
    raise OutputError(f"{shown}: writing Parquet needs the package 'pyarrow', which is not "
                      "installed (pip install pyarrow), or write .csv")


def csv_bytes(df: pd.DataFrame) -> bytes:
    """``df.to_csv(index=False, float_format=FLOAT_FORMAT)`` encoded, byte for byte.

    A frame of finite float64 columns with plain names (every trajectory tolsynth writes)
    is formatted one whole row per C-level ``%`` operation (~20× faster than pandas, which
    formats value by value in Python); anything else goes through pandas.
    """
    names = [str(c) for c in df.columns]
    vals = df.to_numpy()
    plain = all(c.isidentifier() for c in names) and len(names) > 0
    if not (plain and all(dt == np.float64 for dt in df.dtypes) and np.isfinite(vals).all()):
        return df.to_csv(index=False, float_format=FLOAT_FORMAT).encode()
    row = ",".join([FLOAT_FORMAT] * len(names))
    lines = [",".join(names)] + [row % r for r in map(tuple, vals.tolist())]
    return (os.linesep.join(lines) + os.linesep).encode()


def trajectory_from_frame(df: pd.DataFrame, source: str | None = None, name: str | None = None,
                          line_offset: int | None = None) -> Trajectory:
    """Validate ``df`` (contract columns; strings or numbers) and build a Trajectory.

    ``line_offset``: file line of data row 1 minus 1 (1 for a CSV with one header line), used
    only to add "(line N)" to messages; ``None`` for non-text sources.
    """
    src = source or "trajectory"
    df = df.rename(columns=lambda c: str(c).strip())
    if df.shape[0] == 0:
        raise TrajectoryError("no data rows (only a header)", source=src)
    cols = set(df.columns)
    for c in df.columns:
        base, _, num = str(c).rpartition(".")
        if num.isdigit() and base in cols and base in COLUMNS + IMU_COLUMNS:
            raise TrajectoryError("column appears twice in the header; keep one", source=src,
                                  column=base)
    if len(set(df.columns)) != len(df.columns):
        dup = next(c for c in df.columns if list(df.columns).count(c) > 1)
        raise TrajectoryError("column appears twice in the header; keep one", source=src,
                              column=str(dup))
    for col in COLUMNS:
        if col not in cols:
            raise TrajectoryError(f"missing column in the header (required: {', '.join(COLUMNS)})",
                                  source=src, column=col)
    present = [c for c in IMU_COLUMNS if c in cols]
    if present and len(present) < len(IMU_COLUMNS):
        missing = [c for c in IMU_COLUMNS if c not in cols]
        raise TrajectoryError(f"IMU columns present only partially (have {', '.join(present)}; "
                              f"all six or none are needed)", source=src, column=missing[0])
    use = list(COLUMNS) + (list(IMU_COLUMNS) if present else [])
    vals = {c: _numeric(df[c], c, src, line_offset) for c in use}
    if df.shape[0] < MIN_ROWS:
        raise TrajectoryError(f"only {df.shape[0]} data row(s); at least {MIN_ROWS} needed",
                              source=src)

    def fail(msg: str, i: int, col: str) -> None:
        raise TrajectoryError(msg + _line(i, line_offset), source=src, row=i + 1, column=col)

    t = vals["time_s"]
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0.0)
    if bad.size:
        i = int(bad[0]) + 1
        what = "duplicated" if dt[bad[0]] == 0.0 else "decreasing"
        fail(f"time {t[i]:g} s is not after the previous row's {t[i - 1]:g} s ({what} time)",
             i, "time_s")
    med = float(np.median(dt))
    limit = min(GAP_FACTOR * med, GAP_MAX_S)
    bad = np.flatnonzero(dt > limit)
    if bad.size:
        i = int(bad[0]) + 1
        fail(f"gap of {dt[bad[0]]:g} s before this row (limit {limit:g} s = min({GAP_FACTOR:g} × "
             f"median step {med:g} s, {GAP_MAX_S:g} s))", i, "time_s")
    for col, lo, hi, closed_hi in (("lat_deg", -90.0, 90.0, True),
                                   ("lon_deg", -180.0, 360.0, False),
                                   ("pitch_deg", -90.0, 90.0, True),
                                   ("roll_deg", -180.0, 180.0, True)):
        x = vals[col]
        out = (x < lo) | ((x > hi) if closed_hi else (x >= hi))
        if out.any():
            i = int(np.flatnonzero(out)[0])
            fail(f"value {x[i]:g} out of [{lo:g}, {hi:g}{']' if closed_hi else ')'} degrees",
                 i, col)

    lat, lon = np.radians(vals["lat_deg"]), np.radians(vals["lon_deg"])
    alt = vals["alt_m"]
    v = np.stack([vals["ve_mps"], vals["vn_mps"], vals["vu_mps"]], axis=-1)
    issue = check_plausible(vals, present=bool(present))
    if issue is not None:
        fail(*issue)
    radians_issue = _check_radians(t, lat, alt, v, vals["heading_deg"], vals["pitch_deg"],
                                   vals["roll_deg"])
    if radians_issue is not None:
        i, col, msg = radians_issue
        fail(msg, i, col)
    pos_issue = _check_positions(t, lat, lon, alt, v)
    if pos_issue is not None:
        i, msg = pos_issue
        fail(msg, i, "lat_deg/lon_deg/alt_m")

    heading, pitch, roll = (np.radians(vals[c]) for c in ("heading_deg", "pitch_deg", "roll_deg"))
    if present:
        f_body = np.stack([vals[c] for c in IMU_COLUMNS[:3]], axis=-1)
        omega_body = np.stack([vals[c] for c in IMU_COLUMNS[3:]], axis=-1)
        imu_source = "given"
        imu_issue = _check_imu_motion(t, lat, lon, alt, v, heading, pitch, roll, f_body,
                                      omega_body)
        if imu_issue is not None:
            fail(*imu_issue)
    else:
        f_body, omega_body = imu_from_kinematics(t, lat, lon, alt, v, heading, pitch, roll)
        imu_source = "kinematics"
    return Trajectory(time=t, lat=lat, lon=lon, alt=alt, v_enu=v, heading=heading, pitch=pitch,
                      roll=roll, f_body=f_body, omega_body=omega_body,
                      name=name or (Path(source).name.split(".")[0] if source else "trajectory"),
                      source=source, imu_source=imu_source)


# ====================================================================== validation helpers
def check_plausible(vals: dict[str, np.ndarray], present: bool
                    ) -> tuple[str, int, str] | None:
    """Physical plausibility of a trajectory's columns (degrees, metres, m/s, IMU SI).

    Altitude within :data:`ALT_RANGE_M`, speed <= :data:`MAX_SPEED_MPS`, vertical speed
    <= :data:`MAX_VSPEED_MPS`, acceleration between rows <= :data:`MAX_ACCEL_MPS2`, heading
    within :data:`HEADING_RANGE_DEG`; with IMU columns |f| <= :data:`MAX_SPECIFIC_FORCE_MPS2`,
    |ω| <= :data:`MAX_RATE_RADPS`, and at rest (speed < :data:`REST_SPEED_MPS` on this row and
    the next) |f| = g within :data:`REST_F_TOLERANCE` (free fall at rest is impossible).
    Returns (message, row index, column) of the first offence, or None.
    """
    def first(mask: np.ndarray) -> int:
        return int(np.flatnonzero(mask)[0])

    alt = vals["alt_m"]
    lo, hi = ALT_RANGE_M
    bad = (alt < lo) | (alt > hi)
    if bad.any():
        i = first(bad)
        return (f"altitude {alt[i]:g} m out of [{lo:g}, {hi:g}] m (below the Earth's surface "
                "or above any aircraft)", i, "alt_m")
    v = np.stack([vals["ve_mps"], vals["vn_mps"], vals["vu_mps"]], axis=-1)
    with np.errstate(over="ignore"):
        speed = np.linalg.norm(v, axis=1)
    if (speed > MAX_SPEED_MPS).any():
        i = first(speed > MAX_SPEED_MPS)
        return (f"speed {speed[i]:.4g} m/s exceeds {MAX_SPEED_MPS:g} m/s (not an aircraft)"
                + _speed_unit_hint(vals), i, "ve_mps/vn_mps/vu_mps")
    if (np.abs(v[:, 2]) > MAX_VSPEED_MPS).any():
        i = first(np.abs(v[:, 2]) > MAX_VSPEED_MPS)
        return (f"vertical speed {v[i, 2]:.4g} m/s exceeds ±{MAX_VSPEED_MPS:g} m/s"
                + _speed_unit_hint(vals), i, "vu_mps")
    t = vals["time_s"]
    if t.size > 1:
        m = earth.ecef_to_enu_matrix(np.radians(vals["lat_deg"]), np.radians(vals["lon_deg"]))
        v_e = np.einsum("nji,nj->ni", m, v)       # ECEF: ENU axes flip across a pole
        acc = np.linalg.norm(np.diff(v_e, axis=0), axis=1) / np.diff(t)
        if (acc > MAX_ACCEL_MPS2).any():
            i = first(acc > MAX_ACCEL_MPS2) + 1
            return (f"acceleration {acc[i - 1]:.4g} m/s² from the previous row exceeds "
                    f"{MAX_ACCEL_MPS2:g} m/s² (≈ 20 g)", i, "ve_mps/vn_mps/vu_mps")
    hd = vals["heading_deg"]
    lo, hi = HEADING_RANGE_DEG
    if ((hd < lo) | (hd > hi)).any():
        i = first((hd < lo) | (hd > hi))
        return f"value {hd[i]:g} out of [{lo:g}, {hi:g}] degrees", i, "heading_deg"
    if not present:
        return None
    f = np.stack([vals[c] for c in IMU_COLUMNS[:3]], axis=-1)
    w = np.stack([vals[c] for c in IMU_COLUMNS[3:]], axis=-1)
    with np.errstate(over="ignore"):                        # 1e300 → inf: refused below
        fn, wn = np.linalg.norm(f, axis=1), np.linalg.norm(w, axis=1)
    if (fn > MAX_SPECIFIC_FORCE_MPS2).any():
        i = first(fn > MAX_SPECIFIC_FORCE_MPS2)
        return (f"specific force |f| = {fn[i]:.4g} m/s² exceeds {MAX_SPECIFIC_FORCE_MPS2:g} "
                "m/s² (≈ 20 g)", i, "fx_mps2/fy_mps2/fz_mps2")
    if (wn > MAX_RATE_RADPS).any():
        i = first(wn > MAX_RATE_RADPS)
        return (f"angular rate |ω| = {wn[i]:.4g} rad/s exceeds {MAX_RATE_RADPS:g} rad/s", i,
                "wx_radps/wy_radps/wz_radps")
    g = earth.gravity(np.radians(vals["lat_deg"]), alt)
    rest = speed < REST_SPEED_MPS
    rest[:-1] &= rest[1:]
    bad = rest & (np.abs(fn - g) > REST_F_TOLERANCE * g)
    if bad.any():
        i = first(bad)
        return (f"specific force |f| = {fn[i]:.4g} m/s² at rest (speed {speed[i]:.3g} m/s); "
                f"at rest it must be g = {g[i]:.4g} m/s² within {REST_F_TOLERANCE:.0%} "
                "(free fall or wrong units?)", i, "fx_mps2/fy_mps2/fz_mps2")
    return None



#: Unit mix-ups :func:`_speed_unit_hint` recognises: (horizontal, vertical) unit and their
#: factors to m/s, most common first (ADS-B and flight-data exports: kt and ft/min).
_SPEED_MIXUPS = tuple((h, fh, u, fu) for h, fh in (("m/s", 1.0), ("kt", 1852.0 / 3600.0),
                                                    ("ft/s", 0.3048), ("km/h", 1.0 / 3.6))
                      for u, fu in (("m/s", 1.0), ("ft/min", 0.3048 / 60.0),
                                    ("kt", 1852.0 / 3600.0), ("ft/s", 0.3048))
                      if (h, u) != ("m/s", "m/s"))


def _measured_factors(vals: dict[str, np.ndarray]) -> tuple[float, float]:
    """(horizontal, vertical) factor by which the positions say the velocity columns must
    be multiplied: distance between the rows over ∫ speed dt (trapezoid), NaN where there is
    too little motion to tell (< 1 km along, < 100 m of climb)."""
    t, v = vals["time_s"], np.stack([vals[c] for c in ("ve_mps", "vn_mps", "vu_mps")], -1)
    dt = np.diff(t)
    ecef = earth.lla_to_ecef(np.radians(vals["lat_deg"]), np.radians(vals["lon_deg"]),
                             vals["alt_m"])
    moved = float(np.sum(np.linalg.norm(np.diff(ecef, axis=0), axis=1)))
    vh = np.hypot(v[:, 0], v[:, 1])
    along = float(np.sum(0.5 * (vh[1:] + vh[:-1]) * dt))
    climb = float(np.sum(np.abs(np.diff(vals["alt_m"]))))
    rate = float(np.sum(np.abs(0.5 * (v[1:, 2] + v[:-1, 2]) * dt)))
    return (moved / along if moved > 1e3 and along > 0 else math.nan,
            climb / rate if climb > 100.0 and rate > 0 else math.nan)


def _speed_unit_hint(vals: dict[str, np.ndarray]) -> str:
    """" — are the velocity columns in kt and ft/min? …" when reading them in such units
    (:data:`_SPEED_MIXUPS`) makes every row a plausible aircraft speed and agrees with the
    positions (:func:`_measured_factors`, within 10 %, where measurable); else ""."""
    v = np.stack([vals[c] for c in ("ve_mps", "vn_mps", "vu_mps")], -1)
    vh, vu = np.hypot(v[:, 0], v[:, 1]), np.abs(v[:, 2])
    kh, ku = _measured_factors(vals) if v.shape[0] > 1 else (math.nan, math.nan)

    def agrees(k: float, f: float) -> bool:
        return math.isnan(k) or abs(k / f - 1.0) < 0.1

    for (h, fh, u, fu), fa in ((m, fa) for m in _SPEED_MIXUPS for fa in (1.0, 0.3048)):
        if (agrees(kh, fh) and agrees(ku * fa, fu)      # fa: the altitude in m or in ft
                and np.all(np.hypot(vh * fh, vu * fu) <= MAX_SPEED_MPS)
                and np.all(vu * fu <= MAX_VSPEED_MPS)):
            which = [f"{c}={h}" for c in ("ve_mps", "vn_mps") if h != "m/s"]
            which += ["vu_mps=" + u] if u != "m/s" else []
            feet = fa != 1.0 and not math.isnan(ku)
            words = " and ".join(dict.fromkeys(x for x in (h, u) if x != "m/s"))
            return (f" — are the velocity columns in {words}{' and the altitude in feet' if feet else ''}? "
                    f"convert them, e.g. `tolsynth import-traj FILE --out TRAJ.csv --units "
                    f"{','.join(which + (['alt_m=ft'] if feet else []))}`")
    return ""


#: Given IMU columns against the IMU the kinematics imply (:func:`imu_from_kinematics`):
#: the median difference over the flight may not exceed these (0.1 g, ≈ 1.1 deg/s). Real
#: IMUs and exact synthetic ones agree far better (the derived IMU reproduces the maps to
#: < 0.1 %); a median beyond them means wrong units (ft/s², deg/s), axes or signs, or a
#: specific force that does not belong to the motion (free fall in flight).
IMU_MOTION_F_MPS2 = 0.1 * 9.80665
IMU_MOTION_W_RADPS = 0.02
IMU_MOTION_MIN_ROWS = 20
#: Accepted least-squares scale of the given IMU signal against the implied one.
IMU_MOTION_SCALE = (0.8, 1.25)


def _check_imu_motion(t: np.ndarray, lat: np.ndarray, lon: np.ndarray, alt: np.ndarray,
                      v: np.ndarray, heading: np.ndarray, pitch: np.ndarray, roll: np.ndarray,
                      f_body: np.ndarray, omega_body: np.ndarray
                      ) -> tuple[str, int, str] | None:
    """(message, row index, columns) when the given IMU does not belong to the motion."""
    if t.size < IMU_MOTION_MIN_ROWS:
        return None
    f_kin, w_kin = imu_from_kinematics(t, lat, lon, alt, v, heading, pitch, roll)
    for given, kin, limit, floor, unit, cols in (
            (f_body, f_kin, IMU_MOTION_F_MPS2, 1.0, "m/s²", "fx_mps2/fy_mps2/fz_mps2"),
            (omega_body, w_kin, IMU_MOTION_W_RADPS, 0.005, "rad/s",
             "wx_radps/wy_radps/wz_radps")):
        diff = np.linalg.norm(given - kin, axis=1)
        med = float(np.median(diff))
        if med > limit:
            i = int(np.argmax(diff))
            return (f"IMU columns do not match the motion: median |given − implied by the "
                    f"positions, velocities and attitude| = {med:.3g} {unit} (> {limit:.3g} "
                    f"{unit}; wrong units, axes or signs?), largest here", i, cols)
        # the scale of the given signal against the implied one (least squares), where the
        # motion makes it measurable: catches deg/s for rad/s in a mostly straight flight
        big = np.linalg.norm(kin, axis=1) > floor
        if big.sum() >= IMU_MOTION_MIN_ROWS:
            scale = float(np.sum(given[big] * kin[big]) / np.sum(kin[big] * kin[big]))
            if not IMU_MOTION_SCALE[0] <= scale <= IMU_MOTION_SCALE[1]:
                i = int(np.flatnonzero(big)[0])
                return (f"IMU columns do not match the motion: they are {scale:.3g} × the "
                        f"signal implied by the positions, velocities and attitude where it "
                        f"exceeds {floor:g} {unit} (wrong units or signs?)", i, cols)
    return None


_NAN_WORDS = {"nan", "-nan", "+nan", "na", "n/a", "nat", "null", "none", "<na>"}


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


def _line(i: int, line_offset: int | None) -> str:
    return "" if line_offset is None else f" (file line {i + 1 + line_offset})"


def _numeric(series: pd.Series, col: str, src: str, line_offset: int | None) -> np.ndarray:
    """Column → finite float array; refuses empty, non-numeric, NaN and infinite values."""
    if series.dtype.kind in "fiu":
        x = series.to_numpy(dtype=float)
        text = None
    else:
        import pandas as pd

        text = series.astype(str).str.strip()
        x = pd.to_numeric(text, errors="coerce").to_numpy(dtype=float)
    bad = ~np.isfinite(x)
    if not bad.any():
        return x
    i = int(np.flatnonzero(bad)[0])
    if text is not None and np.isnan(x[i]):
        s = str(text.iloc[i])
        if len(s) > 40:                # a cell that swallowed a row (stray quote): its start
            s = s[:37] + "..."
        if s == "":
            msg = "empty value"
        elif s.lower() in _NAN_WORDS:
            msg = f"value {s!r} is NaN (not a number)"
        else:
            msg = f"non-numeric value {s!r}"
    elif np.isnan(x[i]):
        msg = "value is NaN (missing)"
    else:
        msg = f"value {x[i]} is not finite"
    raise TrajectoryError(msg + _line(i, line_offset), source=src, row=i + 1, column=col)


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def _slope_corr(y: np.ndarray, x: np.ndarray) -> tuple[float, float]:
    xc, yc = x - x.mean(), y - y.mean()
    sxx, syy = float(xc @ xc), float(yc @ yc)
    if sxx <= 0.0 or syy <= 0.0:
        return 0.0, 0.0
    sxy = float(xc @ yc)
    return sxy / sxx, sxy / math.sqrt(sxx * syy)


def _check_radians(t: np.ndarray, lat: np.ndarray, alt: np.ndarray, v: np.ndarray,
                   heading: np.ndarray, pitch: np.ndarray, roll: np.ndarray
                   ) -> tuple[int, str, str] | None:
    """Evidence that angle columns hold radians (see the module docstring, item 6).

    Returns (row index, column, message) of the first offending row, or None.
    """
    vh = np.hypot(v[:, 0], v[:, 1])
    moving = vh > 5.0
    if moving.sum() >= 10 and np.all(np.abs(heading) <= 2.0 * np.pi + 1e-9):
        track = np.arctan2(v[:, 0], v[:, 1])
        d_deg = np.abs(_wrap(np.radians(heading) - track))[moving]
        d_rad = np.abs(_wrap(heading - track))[moving]
        if np.median(d_rad) < np.radians(10.0) and np.median(d_deg) > np.radians(30.0):
            idx = np.flatnonzero(moving)
            k = int(idx[np.flatnonzero((d_deg > np.radians(30.0)) & (d_rad < np.radians(10.0)))[0]])
            return k, "heading_deg", (
                f"heading looks like radians: {heading[k]:g} agrees with the velocity track "
                f"angle {np.degrees(track[k]):.1f} deg only if read as radians "
                f"(median mismatch {np.degrees(np.median(d_deg)):.0f} deg as degrees, "
                f"{np.degrees(np.median(d_rad)):.1f} deg as radians); convert to degrees")
    fast = vh > 30.0
    if fast.sum() >= 10:
        fpa = np.arctan2(v[:, 2], vh)
        found = _follows_in_radians(pitch, fpa, fast, np.pi / 2, np.radians(1.0), "pitch_deg",
                                    "pitch", "the flight-path angle atan2(vu, vh)")
        if found:
            return found
        track = np.unwrap(np.arctan2(v[:, 0], v[:, 1]))
        bank = np.arctan(vh * np.gradient(track, t) / earth.gravity(lat, alt))
        return _follows_in_radians(roll, bank, fast, np.pi, np.radians(5.0), "roll_deg",
                                   "roll", "the coordinated-turn bank atan(V·dtrack/dt / g)")
    return None


def _follows_in_radians(angle: np.ndarray, ref: np.ndarray, mask: np.ndarray, limit: float,
                        min_spread: float, column: str, what: str, ref_text: str
                        ) -> tuple[int, str, str] | None:
    """An angle column that tracks a kinematic reference angle ``ref`` (radians) with slope
    0.5–2 and correlation > 0.8 holds radians (degrees would give a slope ≈ 57)."""
    if not (np.all(np.abs(angle) <= limit) and np.std(ref[mask]) > min_spread):
        return None
    slope, corr = _slope_corr(angle[mask], ref[mask])
    if not (0.5 <= slope <= 2.0 and corr > 0.8):
        return None
    return _first_mismatch(angle, ref, mask), column, (
        f"{what} looks like radians: it follows {ref_text} in radians (slope {slope:.2f}, "
        f"correlation {corr:.2f}; degrees would give slope ≈ 57); convert to degrees")


def _first_mismatch(x: np.ndarray, ref: np.ndarray, mask: np.ndarray) -> int:
    worse = mask & (np.abs(np.radians(x) - ref) > np.abs(x - ref)) & (np.abs(ref) > np.radians(1.0))
    idx = np.flatnonzero(worse)
    return int(idx[0]) if idx.size else int(np.flatnonzero(mask)[0])


def _check_positions(t: np.ndarray, lat: np.ndarray, lon: np.ndarray, alt: np.ndarray,
                     v: np.ndarray) -> tuple[int, str] | None:
    """Positions vs integrated velocities over trailing windows of WINDOW_S (item 7)."""
    dt = np.diff(t)[:, None]
    # integrate in ECEF: the local ENU axes turn with the position (fast near the poles, and
    # across a pole East and North flip), ECEF does not
    v_e = np.einsum("nji,nj->ni", earth.ecef_to_enu_matrix(lat, lon), v)
    s = np.concatenate([np.zeros((1, 3)), np.cumsum(0.5 * (v_e[1:] + v_e[:-1]) * dt, axis=0)])
    ecef = earth.lla_to_ecef(lat, lon, alt)
    speed = np.linalg.norm(v, axis=1)
    path = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * dt[:, 0])])
    j = np.arange(1, t.shape[0])
    i = np.searchsorted(t, t[j] - WINDOW_S - 1e-9, side="left")
    i = np.minimum(i, j - 1)
    d_pos = ecef[j] - ecef[i]
    mis = np.linalg.norm(d_pos - (s[j] - s[i]), axis=1)
    lim = WINDOW_REL * (path[j] - path[i]) + WINDOW_ABS_M
    bad = np.flatnonzero(mis > lim)
    if not bad.size:
        return None
    b = int(bad[0])
    k, k0 = int(j[b]), int(i[b])
    return k, (f"position disagrees with the integrated velocities: {mis[b]:.0f} m off over "
               f"{t[k] - t[k0]:g} s from row {k0 + 1} (limit {WINDOW_REL * 100:g}% of "
               f"{path[k] - path[k0]:.0f} m + {WINDOW_ABS_M:g} m)")

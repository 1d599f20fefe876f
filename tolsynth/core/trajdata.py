"""The :class:`Trajectory` of a flight, built from a validated frame
(:func:`trajectory_from_frame`), and the checks the error equations need of it: at rest at
the start (ground alignment), clear of the poles (the ENU frame is singular there).

A facade, :mod:`tolsynth.core.trajectory`, re-exports everything here with the readers,
writers, validation and IMU derivation (see its docstring for the file contract).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from tolsynth.core import attitude, earth
from tolsynth.core.trajcheck import (
    COLUMNS,
    IMU_COLUMNS,
    MIN_ROWS,
    REST_RATE_RADPS,
    REST_SPEED_MPS,
    _check_header,
    _check_imu_motion,
    _check_positions,
    _check_radians,
    _check_ranges,
    _check_times,
    _line,
    _numeric,
    check_plausible,
)
from tolsynth.core.trajimu import POLAR_LAT_DEG, imu_from_kinematics
from tolsynth.errors import AlignmentError, TrajectoryError

if TYPE_CHECKING:               # pandas is imported where used (start-up time)
    import pandas as pd

@dataclass(frozen=True, eq=False)
class Trajectory:
    """A flight: true kinematics and the ideal IMU along it, every array indexed by epoch.

    Read from a file by :func:`~tolsynth.core.trajio.read_trajectory`, built from a frame by
    :func:`trajectory_from_frame` or generated (:mod:`tolsynth.sim.flights`). SI inside:
    angles in rad, lengths in m.

    Attributes
    ----------
    time
        Epoch times, strictly increasing, shape (n,), in s.
    lat, lon
        Geodetic latitude and longitude (WGS-84), shape (n,), in rad.
    alt
        Height above the WGS-84 ellipsoid, shape (n,), in m.
    v_enu
        Ground velocity, east, north, up components, shape (n, 3), in m/s.
    heading, pitch, roll
        Euler angles of the body frame, shape (n,), in rad (heading clockwise from North).
    f_body
        Specific force in the body frame (x forward, y up, z right wing), shape (n, 3), in
        m/s².
    omega_body
        Absolute angular rate (including the Earth rate) in the body frame, shape (n, 3),
        in rad/s.
    name
        Name of the flight (file stem by default).
    source
        The file it was read from (None: built in memory).
    imu_source
        ``'given'`` (IMU columns in the file, or the exact synthetic IMU) or
        ``'kinematics'`` (derived by :func:`~tolsynth.core.trajimu.imu_from_kinematics`).
    meta
        Free-form provenance (e.g. the generator and its settings, or the ADS-B import).
    """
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
        """Duration ``time[-1] − time[0]``, in s."""
        return float(self.time[-1] - self.time[0])

    def c_body_to_enu(self) -> np.ndarray:
        """The true attitude as a rotation matrix.

        Returns
        -------
        np.ndarray
            C body → ENU at every epoch, shape (n, 3, 3) (columns: the body axes in ENU).
        """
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
        """Wander angle of the model frame, ε(0) = 0, dε/dt = −V_E tan φ/(R_E+h).

        Returns
        -------
        np.ndarray
            ε at every epoch (trapezoid integral of the rate), shape (n,), in rad (a copy).
        """
        return self._frame()[0].copy()

    def enu_to_model(self) -> np.ndarray:
        """The rotation from the local ENU axes to the model frame (computed once).

        Returns
        -------
        np.ndarray
            ENU → model rotation at every epoch, the turn by the wander angle ε about Up
            (model axis 1 = cos ε E + sin ε N), shape (n, 3, 3) (a copy).
        """
        return self._frame()[1].copy()

    def c_body_to_model(self) -> np.ndarray:
        """The attitude C' relative to the model frame ('geographic, relatively free azimuth').

        Returns
        -------
        np.ndarray
            C' body → model frame at every epoch, shape (n, 3, 3).
        """
        return self._frame()[1] @ self.c_body_to_enu()

    def v_model(self) -> np.ndarray:
        """The velocity V' in model-frame axes.

        Returns
        -------
        np.ndarray
            V' at every epoch, shape (n, 3), in m/s.
        """
        return np.einsum("nij,nj->ni", self._frame()[1], self.v_enu)

    def earth_rate_model(self) -> np.ndarray:
        """The Earth rate u' in model-frame axes.

        Returns
        -------
        np.ndarray
            u' at every epoch, shape (n, 3), in rad/s.
        """
        return np.einsum("nij,nj->ni", self._frame()[1], earth.earth_rate_enu(self.lat))

    def omega_model(self) -> np.ndarray:
        """ω' (n, 3): absolute angular rate of the model frame in its own axes.

        u + horizontal transport rate (the model frame does not turn about the vertical
        relative to the Earth).

        Returns
        -------
        np.ndarray
            ω' at every epoch, shape (n, 3), in rad/s.
        """
        rho = earth.transport_rate_enu(self.lat, self.alt, self.v_enu)
        rho[:, 2] = 0.0
        w = earth.earth_rate_enu(self.lat) + rho
        return np.einsum("nij,nj->ni", self._frame()[1], w)

    def with_imu(self, f_body: np.ndarray, omega_body: np.ndarray, imu_source: str
                 ) -> Trajectory:
        """A copy with the IMU arrays replaced.

        Parameters
        ----------
        f_body
            Specific force in body axes, shape (n, 3), in m/s².
        omega_body
            Absolute angular rate in body axes, shape (n, 3), in rad/s.
        imu_source
            ``'given'`` or ``'kinematics'``.

        Returns
        -------
        Trajectory
            The same flight with the new IMU (nothing is checked).
        """
        return replace(self, f_body=f_body, omega_body=omega_body, imu_source=imu_source)

    def until(self, t_end: float) -> Trajectory:
        """The first part of the flight.

        Parameters
        ----------
        t_end
            Keep the epochs with ``time - time[0] <= t_end``, in s.

        Returns
        -------
        Trajectory
            The epochs up to ``t_end`` (all of them when ``t_end`` ≥ the duration).
        """
        k = int(np.searchsorted(self.time - self.time[0], t_end + 1e-9, side="right"))
        return self._take(slice(0, k))

    def _take(self, idx: slice | np.ndarray) -> Trajectory:
        arrays = {k: getattr(self, k)[idx] for k in
                  ("time", "lat", "lon", "alt", "v_enu", "heading", "pitch", "roll",
                   "f_body", "omega_body")}
        return replace(self, **arrays)

    # ------------------------------------------------------------------ I/O helpers
    def to_frame(self) -> pd.DataFrame:
        """The trajectory as a frame of the file contract.

        Returns
        -------
        pandas.DataFrame
            n rows, the columns :data:`~tolsynth.core.trajcheck.COLUMNS` (time in s, angles
            in degrees, altitude in m, velocities in m/s) then
            :data:`~tolsynth.core.trajcheck.IMU_COLUMNS` (m/s², rad/s).
        """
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

        Parameters
        ----------
        df
            The frame (see :func:`trajectory_from_frame`).
        source
            The file it came from, for messages and :attr:`source` (None: in memory).
        name
            Name of the flight (None: the file stem of ``source``, else ``'trajectory'``).

        Returns
        -------
        Trajectory
            The validated flight.

        Raises
        ------
        TrajectoryError
            The first failed check, in one line (see :func:`trajectory_from_frame`).
        """
        return trajectory_from_frame(df, source=source, name=name)


def trajectory_from_frame(df: pd.DataFrame, source: str | None = None, name: str | None = None,
                          line_offset: int | None = None) -> Trajectory:
    """Validate ``df`` (contract columns; strings or numbers) and build a Trajectory.

    Runs the checks of :mod:`tolsynth.core.trajectory` in order; without IMU columns the
    IMU is derived from the kinematics (``imu_source='kinematics'``).

    Parameters
    ----------
    df
        One row per epoch with the columns :data:`~tolsynth.core.trajcheck.COLUMNS` (time
        in s, angles in degrees, altitude in m, velocities in m/s) and optionally all six
        :data:`~tolsynth.core.trajcheck.IMU_COLUMNS` (m/s², rad/s); names are stripped.
    source
        The file it came from, named in messages (None: ``'trajectory'``).
    name
        Name of the flight (None: the file stem of ``source``, else ``'trajectory'``).
    line_offset
        File line of data row 1 minus 1 (1 for a CSV with one header line), used only to
        add "(line N)" to messages; ``None`` for non-text sources.

    Returns
    -------
    Trajectory
        The flight in SI (angles in rad).

    Raises
    ------
    TrajectoryError
        The first failed check, in one line naming the source, the data row (from 1) and
        the column.
    """
    src = source or "trajectory"
    df = df.rename(columns=lambda c: str(c).strip())
    present = _check_header(df, src)
    use = list(COLUMNS) + (list(IMU_COLUMNS) if present else [])
    vals = {c: _numeric(df[c], c, src, line_offset) for c in use}
    if df.shape[0] < MIN_ROWS:
        raise TrajectoryError(f"only {df.shape[0]} data row(s); at least {MIN_ROWS} needed",
                              source=src)

    def fail(msg: str, i: int, col: str) -> None:
        raise TrajectoryError(msg + _line(i, line_offset), source=src, row=i + 1, column=col)

    issue = _check_times(vals["time_s"]) or _check_ranges(vals)
    if issue is not None:
        fail(*issue)
    t = vals["time_s"]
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


def _rest_deviation(traj: Trajectory, k: int) -> tuple[float, float]:
    """(speed [m/s], |ω_body − Cᵀu| [rad/s]) at epoch k."""
    speed = float(np.linalg.norm(traj.v_enu[k]))
    c = attitude.body_to_enu(traj.heading[k], traj.pitch[k], traj.roll[k])
    dw = float(np.linalg.norm(traj.omega_body[k] - c.T @ earth.earth_rate_enu(traj.lat[k])))
    return speed, dw


def is_at_rest(traj: Trajectory, t_s: float = 0.0) -> bool:
    """Whether the vehicle is at rest at one epoch.

    At rest: speed < :data:`REST_SPEED_MPS` and |ω_body − Cᵀu| < :data:`REST_RATE_RADPS`
    (5 deg/h), u the Earth rate.

    Parameters
    ----------
    traj
        The flight.
    t_s
        Time from the first epoch, in s; the nearest epoch is tested.

    Returns
    -------
    bool
        True when the vehicle is at rest there.
    """
    k = int(np.argmin(np.abs(traj.time - traj.time[0] - t_s)))
    speed, dw = _rest_deviation(traj, k)
    return speed < REST_SPEED_MPS and dw < REST_RATE_RADPS


def require_rest(traj: Trajectory) -> None:
    """Refuse a flight that does not start at rest — ground self-alignment (paper 1.4) needs it.

    Parameters
    ----------
    traj
        The flight; its first epoch is tested as in :func:`is_at_rest`.

    Raises
    ------
    AlignmentError
        In one line: the speed and the angular rate at the first epoch against their limits.
    """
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
    sampling (≈ v Δt / 2° from the pole: 7 km at 250 m/s and 1 Hz, 0.7 km at 10 Hz).

    Parameters
    ----------
    traj : Trajectory
        The flight to check (its ``lat``, ``lon`` (n,) [rad] and ``time`` (n,) [s]).
    """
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
        f"t = {traj.time[k] - traj.time[0]:g} s: the flight is {d_km:.2f} km from the "
        f"{pole} Pole and the local-level (ENU) frame of the error equations, singular at "
        f"the pole, turns by {np.degrees(turn[k - 1]):.3g} deg about the vertical from the "
        f"previous row (limit {MAX_POLAR_TURN_DEG:g} deg); " + (
            "the flight crosses the pole, which these error equations cannot carry it "
            "across: split it at the pole or route it around"
            if abs(dlon[k - 1]) > 0.5 * np.pi else
            "sample the flight finer or keep it farther from the pole"),
        source=traj.source or traj.name, row=k + 1, column="lat_deg/lon_deg")

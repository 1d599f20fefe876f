"""Trajectory: time, position, velocity, attitude and body-frame IMU along a flight.

Arrays (n = number of epochs): ``time`` (n,) s; ``lat``, ``lon`` (n,) rad; ``alt`` (n,) m;
``v_enu`` (n, 3) m/s; ``heading``, ``pitch``, ``roll`` (n,) rad; ``f_body`` (n, 3) m/s²
specific force and ``omega_body`` (n, 3) rad/s absolute angular rate, body axes
(x forward, y up, z right wing).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from . import attitude, earth


@dataclass(frozen=True, eq=False)
class Trajectory:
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
        return int(self.time.shape[0])

    @property
    def duration(self) -> float:
        return float(self.time[-1] - self.time[0])

    def c_body_to_enu(self) -> np.ndarray:
        """(n, 3, 3) body → ENU."""
        return attitude.body_to_enu(self.heading, self.pitch, self.roll)

    def wander(self) -> np.ndarray:
        """Wander angle ε (n,) rad of the model frame: ε(0) = 0, dε/dt = −V_E tan φ/(R_E+h)."""
        r_east, _ = earth.principal_radii(self.lat, self.alt)
        rate = -self.v_enu[:, 0] * np.tan(self.lat) / r_east
        dt = np.diff(self.time)
        return np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * dt)])

    def enu_to_model(self) -> np.ndarray:
        """(n, 3, 3) ENU → model frame."""
        return attitude.enu_to_model(self.wander())

    def c_body_to_model(self) -> np.ndarray:
        """C' (n, 3, 3): body → model frame ('geographic, relatively free azimuth')."""
        return self.enu_to_model() @ self.c_body_to_enu()

    def v_model(self) -> np.ndarray:
        """V' (n, 3): velocity in model-frame axes."""
        return np.einsum("nij,nj->ni", self.enu_to_model(), self.v_enu)

    def earth_rate_model(self) -> np.ndarray:
        """u' (n, 3): Earth rate in model-frame axes."""
        return np.einsum("nij,nj->ni", self.enu_to_model(), earth.earth_rate_enu(self.lat))

    def omega_model(self) -> np.ndarray:
        """ω' (n, 3): absolute angular rate of the model frame in its own axes.

        u + horizontal transport rate (the model frame does not turn about the vertical
        relative to the Earth).
        """
        rho = earth.transport_rate_enu(self.lat, self.alt, self.v_enu)
        rho[:, 2] = 0.0
        w = earth.earth_rate_enu(self.lat) + rho
        return np.einsum("nij,nj->ni", self.enu_to_model(), w)

    def with_imu(self, f_body: np.ndarray, omega_body: np.ndarray, imu_source: str
                 ) -> Trajectory:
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

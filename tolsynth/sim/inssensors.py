"""The corrupted sensors of the nonlinear INS and its initial state.

The constant instrument errors z (K, m) injected into the true IMU samples of a
:class:`Trajectory` (f' = f + Δf_z, ω' = ω + ν_z on the true f, ω; paper 1.1), the
self-alignment at rest from the corrupted sensors (TRIAD) and the initial-attitude
parameters, and the checks of a batch z and of a random-noise sample. The equations
are in :mod:`tolsynth.sim.ins`.
"""

from __future__ import annotations

import numpy as np

from tolsynth.core import attitude
from tolsynth.core.errormodel import ErrorModel
from tolsynth.core.noise import SensorNoise
from tolsynth.core.trajectory import Trajectory, require_rest
from tolsynth.errors import InputError


def triad_alignment(f_meas: np.ndarray, w_meas: np.ndarray) -> np.ndarray:
    """Self-alignment at rest: C (…, 3, 3) body → ENU from measured f' and ω' (body axes).

    Up = f'/|f'| (at rest the specific force points up), north = horizontal part of ω'
    (Earth rate), east = north × up; the rows of C are east, north, up in body axes.

    Parameters
    ----------
    f_meas
        Measured specific force in body axes, shape (…, 3), in m/s².
    w_meas
        Measured angular rate in body axes, shape (…, 3), in rad/s (not parallel to
        ``f_meas``: undefined at the poles).

    Returns
    -------
    np.ndarray
        C body → ENU, shape (…, 3, 3), orthonormal.
    """
    up = f_meas / np.linalg.norm(f_meas, axis=-1, keepdims=True)
    wh = w_meas - np.sum(w_meas * up, axis=-1, keepdims=True) * up
    north = wh / np.linalg.norm(wh, axis=-1, keepdims=True)
    east = np.cross(north, up)
    return np.stack([east, north, up], axis=-2)


def _as_batch(model: ErrorModel, z: np.ndarray) -> np.ndarray:
    z = np.asarray(z, dtype=float)
    if z.ndim == 1:
        z = z[None, :]
    if z.ndim != 2 or z.shape[1] != model.m:
        raise InputError(f"error vector z: expected shape (m,) or (K, m) with m = {model.m} "
                         f"({', '.join(model.names)}), got {np.shape(z)}")
    return z


def _setup(traj: Trajectory, model: ErrorModel, zb: np.ndarray, alignment: str,
           noise: SensorNoise | None, interp: str) -> tuple[np.ndarray, ...]:
    """Sensor errors along the trajectory on the true f, ω (K, n, 3) each, the measured
    f', ω', the true attitude and the initial computed attitude (alignment, initial-attitude
    parameters): (c_true, c0, df, dw, f_m, w_m)."""
    k_runs, n = zb.shape[0], traj.n
    df, dw = model.sensor_errors(zb, traj.f_body, traj.omega_body)
    f_m = traj.f_body[None] + df
    w_m = traj.omega_body[None] + dw
    c_true = traj.c_body_to_enu()
    if noise is not None:
        _check_noise(noise, k_runs, n, interp)
    if alignment == "ground":
        require_rest(traj)             # same test as the linear maps
        if noise is None:
            c0 = triad_alignment(f_m[:, 0], w_m[:, 0])
        else:                          # the sensors averaged over the alignment period
            c0 = triad_alignment(f_m[:, 0] + noise.accel_align, w_m[:, 0] + noise.gyro_align)
    else:
        c0 = np.broadcast_to(c_true[0], (k_runs, 3, 3)).copy()
    init = model.initial_attitude_columns() @ zb.T          # (3, K) rotation in ENU (= model at 0)
    if np.any(init):
        c0 = np.einsum("kij,kjl->kil", attitude.rotvec_to_matrix(-init.T), c0)
    return c_true, c0, df, dw, f_m, w_m


def _check_noise(noise: SensorNoise, k_runs: int, n: int, interp: str) -> None:
    """Shapes of a noise sample against K runs and n epochs; increments scheme only."""
    if interp != "increments":
        raise InputError("random sensor noise is injected by the 'increments' scheme only")
    for name, arr, shape in (("accel", noise.accel, (k_runs, n - 1, 3)),
                             ("gyro", noise.gyro, (k_runs, n - 1, 3)),
                             ("accel_align", noise.accel_align, (k_runs, 3)),
                             ("gyro_align", noise.gyro_align, (k_runs, 3))):
        if np.shape(arr) != shape:
            raise InputError(f"noise.{name}: expected shape {shape}, got {np.shape(arr)}")

"""The 'cubic' / 'linear' schemes of the nonlinear INS: classical RK4 between epochs.

The IMU samples (instantaneous values at the epochs) are interpolated inside each
interval (Lagrange through 4 neighbouring samples, or linearly) and integrated with
``substeps`` RK4 steps per interval; C is re-orthonormalised after each step. Accuracy
against the 'increments' scheme: :mod:`tolsynth.sim.ins`.
"""

from __future__ import annotations

import numpy as np

from tolsynth.core import attitude, earth
from tolsynth.core.trajectory import Trajectory


def _interp_weights(time: np.ndarray, fracs: np.ndarray, interp: str
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Interpolation of epoch samples inside each interval [t_i, t_{i+1}].

    Returns ``nodes`` (n−1, p) sample indices and ``weights`` (n−1, S, p) so that the value
    at t_i + s_q (t_{i+1} − t_i) is Σ_p weights[i, q, p] x[nodes[i, p]]. ``'linear'``: p = 2
    (the brief's default: samples are instantaneous values, linear in between);
    ``'cubic'``: p = 4, Lagrange through t_{i−1} … t_{i+2} (window shifted at the ends),
    error O(Δt⁴) instead of O(Δt²).
    """
    n = time.shape[0]
    i = np.arange(n - 1)
    if interp == "linear" or n < 4:
        nodes = np.stack([i, i + 1], axis=1)
        w = np.stack([1.0 - fracs, fracs], axis=-1)
        return nodes, np.broadcast_to(w, (n - 1,) + w.shape)
    first = np.clip(i - 1, 0, n - 4)
    nodes = first[:, None] + np.arange(4)[None, :]                      # (n−1, 4)
    tn = time[nodes]                                                     # (n−1, 4)
    tau = time[i, None] + fracs[None, :] * (time[i + 1] - time[i])[:, None]   # (n−1, S)
    w = np.ones((n - 1, fracs.size, 4))
    for a in range(4):
        for b in range(4):
            if a != b:
                w[:, :, a] *= (tau - tn[:, None, b]) / (tn[:, None, a] - tn[:, None, b])
    return nodes, w


def _derivatives(lat: np.ndarray, vh: np.ndarray, c: np.ndarray, f_m: np.ndarray,
                 w_m: np.ndarray, h: float, vu: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Right-hand sides (dφ, dλ, dV_EN, dC) for K runs at one instant."""
    k = lat.shape[0]
    sl, cl = np.sin(lat), np.cos(lat)
    d = 1.0 - earth.E2 * sl * sl
    r_n = earth.A / np.sqrt(d) + h                      # R_N + h (east-west section)
    r_m = earth.A * (1.0 - earth.E2) / d**1.5 + h       # R_M + h (meridian)
    ve, vn = vh[:, 0], vh[:, 1]
    # u + Ω and 2u + Ω in ENU
    om = np.empty((k, 3))
    om[:, 0] = -vn / r_m
    om[:, 1] = ve / r_n
    om[:, 2] = ve * sl / cl / r_n
    u_n, u_u = earth.RATE * cl, earth.RATE * sl
    w_in = om.copy()
    w_in[:, 1] += u_n
    w_in[:, 2] += u_u
    w_cor = w_in.copy()
    w_cor[:, 1] += u_n
    w_cor[:, 2] += u_u
    cf = np.einsum("kij,kj->ki", c, f_m)
    # horizontal components of −(2u + Ω) × V with V = (ve, vn, vu)
    dv = np.empty((k, 2))
    dv[:, 0] = cf[:, 0] - (w_cor[:, 1] * vu - w_cor[:, 2] * vn)
    dv[:, 1] = cf[:, 1] - (w_cor[:, 2] * ve - w_cor[:, 0] * vu)
    dc = c @ attitude.skew(w_m) - attitude.skew(w_in) @ c
    return vn / r_m, ve / (r_n * cl), dv, dc


def _start(traj: Trajectory, c0: np.ndarray) -> tuple[np.ndarray, ...]:
    """True initial position/velocity for the K runs, attitude c0 (K, 3, 3), and the output
    arrays lat, lon (n, K), V_EN (n, K, 2), C (n, K, 3, 3) with epoch 0 filled."""
    k_runs, n = c0.shape[0], traj.n
    lat = np.full(k_runs, traj.lat[0])
    lon = np.full(k_runs, traj.lon[0])
    vh = np.broadcast_to(traj.v_enu[0, :2], (k_runs, 2)).copy()
    out_lat = np.empty((n, k_runs))
    out_lon = np.empty((n, k_runs))
    out_vh = np.empty((n, k_runs, 2))
    out_c = np.empty((n, k_runs, 3, 3))
    out_lat[0], out_lon[0], out_vh[0], out_c[0] = lat, lon, vh, c0
    return lat, lon, vh, c0, out_lat, out_lon, out_vh, out_c


def _fly_rk4(traj: Trajectory, c0: np.ndarray, f_m: np.ndarray, w_m: np.ndarray,
             substeps: int, interp: str
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Classical RK4 on the interpolated IMU samples ('cubic' / 'linear'); returns per-epoch
    (lat (n, K), lon (n, K), V_EN (n, K, 2), C (n, K, 3, 3))."""
    k_runs, n = c0.shape[0], traj.n
    lat, lon, vh, c, out_lat, out_lon, out_vh, out_c = _start(traj, c0)
    fracs = np.linspace(0.0, 1.0, 2 * substeps + 1)
    # Inputs stacked per epoch: measured f', ω' of all runs and the aided h, V_U.
    sig = np.concatenate([np.moveaxis(f_m, 0, 1).reshape(n, -1),
                          np.moveaxis(w_m, 0, 1).reshape(n, -1),
                          traj.alt[:, None], traj.v_enu[:, 2:3]], axis=1)   # (n, 6K + 2)
    nodes, weights = _interp_weights(traj.time, fracs, interp)   # (n−1, p), (n−1, S, p)
    k3 = 3 * k_runs

    for i in range(n - 1):
        dt = (traj.time[i + 1] - traj.time[i]) / substeps
        vals = weights[i] @ sig[nodes[i]]                          # (S, 6K + 2)
        ins_ = [(vals[q, :k3].reshape(k_runs, 3), vals[q, k3:2 * k3].reshape(k_runs, 3),
                 vals[q, -2], vals[q, -1]) for q in range(fracs.size)]
        for j in range(substeps):
            in0, in1, in2 = ins_[2 * j], ins_[2 * j + 1], ins_[2 * j + 2]
            k1 = _derivatives(lat, vh, c, *in0)
            k2 = _derivatives(lat + 0.5 * dt * k1[0], vh + 0.5 * dt * k1[2],
                              c + 0.5 * dt * k1[3], *in1)
            k3_ = _derivatives(lat + 0.5 * dt * k2[0], vh + 0.5 * dt * k2[2],
                               c + 0.5 * dt * k2[3], *in1)
            k4 = _derivatives(lat + dt * k3_[0], vh + dt * k3_[2], c + dt * k3_[3], *in2)
            w6 = dt / 6.0
            lat = lat + w6 * (k1[0] + 2.0 * k2[0] + 2.0 * k3_[0] + k4[0])
            lon = lon + w6 * (k1[1] + 2.0 * k2[1] + 2.0 * k3_[1] + k4[1])
            vh = vh + w6 * (k1[2] + 2.0 * k2[2] + 2.0 * k3_[2] + k4[2])
            c = c + w6 * (k1[3] + 2.0 * k2[3] + 2.0 * k3_[3] + k4[3])
            # first-order re-orthonormalisation (errors per step are O(1e-15))
            c = 1.5 * c - 0.5 * (c @ np.swapaxes(c, -1, -2) @ c)
        out_lat[i + 1], out_lon[i + 1], out_vh[i + 1], out_c[i + 1] = lat, lon, vh, c

    return out_lat, out_lon, out_vh, out_c

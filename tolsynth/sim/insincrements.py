"""The 'increments' mechanisation of the nonlinear INS (the default scheme).

Exact true body-rotation and velocity increments from the trajectory's attitude and
velocity samples, the corrupted INS propagated over each interval by an explicit
predictor and a trapezoid corrector (equations in :mod:`tolsynth.sim.ins`). All K runs
of a batch, of one trajectory or of several with the same number of epochs
(:class:`_IncrementInputs`), share one Python loop over the epochs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tolsynth.core import attitude
from tolsynth.core.errormodel import ErrorModel
from tolsynth.core.increments import frame_increment as _frame_increment
from tolsynth.core.increments import nav_rates as _nav_rates
from tolsynth.core.increments import true_increments as _true_increments
from tolsynth.core.noise import SensorNoise
from tolsynth.core.trajectory import Trajectory

#: Corrector passes per epoch of the increments scheme (the implicit trapezoid terms
#: contract fast and the predictor is exact for z = 0: a second pass changes the FD maps
#: by ~5e-7 relative in FᵀF, a third by 1e-11).
_CORRECTOR_PASSES = 1


def _small_rotation(theta: np.ndarray) -> np.ndarray:
    """exp([θ×]) (…, 3, 3) for |θ| ≲ 1e-3 rad (series Rodrigues, error ≲ |θ|⁵/120)."""
    t2 = np.sum(theta * theta, axis=-1)[..., None, None]
    k = attitude.skew(theta)
    return np.eye(3) + (1.0 - t2 / 6.0) * k + (0.5 - t2 / 24.0) * (k @ k)


@dataclass(eq=False)
class _IncrementInputs:
    """Inputs of the increments loop for K runs (:func:`_increments_inputs`), stacked per
    epoch with a run axis: the trajectory's own arrays have a run axis of length 1 (one
    trajectory, broadcast over its runs) or K (runs of several trajectories of the same
    number of epochs, :func:`fly_many`); the per-run ones always K.

    ``dt`` (n−1, ·) s; ``h``, ``vu`` (n, ·) aided altitude [m] and vertical velocity [m/s];
    ``c_true`` (n, ·, 3, 3); ``dvf`` (n−1, ·, 3) true velocity increments; ``cor_t``,
    ``rate_t`` (n, ·, 2) and ``dpos_t`` (n−1, ·, 2) the smooth terms and position increments
    along the true trajectory; ``e_body`` (n−1, K, 3, 3) computed body increments; ``df_n``
    (n, K, 3) accelerometer errors; ``acc_k`` (n−1, K, 3) accelerometer noise or None;
    ``lat0``, ``lon0`` (K,), ``vh0`` (K, 2), ``c0`` (K, 3, 3) the initial state."""

    dt: np.ndarray
    h: np.ndarray
    vu: np.ndarray
    c_true: np.ndarray
    dvf: np.ndarray
    cor_t: np.ndarray
    rate_t: np.ndarray
    dpos_t: np.ndarray
    e_body: np.ndarray
    df_n: np.ndarray
    acc_k: np.ndarray | None
    lat0: np.ndarray
    lon0: np.ndarray
    vh0: np.ndarray
    c0: np.ndarray

    @staticmethod
    def concatenate(parts: list[_IncrementInputs]) -> _IncrementInputs:
        """The runs of several trajectories (same number of epochs) in one batch."""
        if len(parts) == 1:
            return parts[0]
        per_run = {"e_body", "df_n", "acc_k", "lat0", "lon0", "vh0", "c0"}
        counts = [p.c0.shape[0] for p in parts]
        out = {}
        for name in _IncrementInputs.__dataclass_fields__:
            vals = [getattr(p, name) for p in parts]
            if name == "acc_k" and any(v is None for v in vals):
                if not all(v is None for v in vals):
                    raise ValueError("fly_many: noise for some trajectories only")
                out[name] = None
                continue
            axis = 0 if name in ("lat0", "lon0", "vh0", "c0") else 1
            if name not in per_run:           # trajectory arrays: one copy per run
                vals = [np.repeat(v, k, axis=1) for v, k in zip(vals, counts, strict=True)]
            out[name] = np.concatenate(vals, axis=axis)
        return _IncrementInputs(**out)


def _state_terms(lat_: np.ndarray, vh_: np.ndarray, h: np.ndarray, vu: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """u + Ω, horizontal (2u + Ω) × V (g_vec is vertical), (R_N + h, R_M + h) and
    (dφ/dt, dλ/dt) for K runs (h, vu broadcast against lat_ (K,))."""
    w_in, u, radii = _nav_rates(lat_, vh_[:, 0], vh_[:, 1], h)
    v3 = np.empty((lat_.shape[0], 3))
    v3[:, :2] = vh_
    v3[:, 2] = np.reshape(vu, (-1,))
    cor = attitude.cross(w_in + u, v3)[:, :2]
    return w_in, cor, radii, _pos_rates(lat_, vh_, radii)


def _pos_rates(lat_: np.ndarray, vh_: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """(dφ/dt, dλ/dt) (K, 2)."""
    out = np.empty(vh_.shape[:1] + (2,))
    out[:, 0] = vh_[:, 1] / radii[:, 1]
    out[:, 1] = vh_[:, 0] / (radii[:, 0] * np.cos(lat_))
    return out


def _increments_inputs(traj: Trajectory, c_true: np.ndarray, c0: np.ndarray, df: np.ndarray,
                       dw: np.ndarray, model: ErrorModel, zb: np.ndarray,
                       noise: SensorNoise | None = None) -> _IncrementInputs:
    """Everything the increments loop needs for the K runs of one trajectory, all epochs at
    once (see :func:`_fly_increments`)."""
    dt_all = np.diff(traj.time)
    dphi, dvf = _true_increments(traj, c_true)
    # Measured body increments (K, n−1, 3): rotation vector of the corrupted rate ω' = ω + ν_z.
    # Δφ = ∫ω dt + (Δt²/12) ω_k × ω_{k+1} (coning term, exact for a rate linear in t), so
    # ∫ω dt = Δφ − cone(ω) and Δφ' = Δφ + ∫ν_z dt + cone(ω') − cone(ω); ∫ν_z dt = Δt ν_z(f̄, ω̄)
    # with the interval means f̄ (trapezoid) and ω̄ = ∫ω dt / Δt (the model is affine in f, ω).
    dtc = dt_all[:, None]
    w_s = traj.omega_body
    cone = (dtc * dtc / 12.0) * np.cross(w_s[:-1], w_s[1:])
    f_bar = 0.5 * (traj.f_body[:-1] + traj.f_body[1:])
    _, nu_bar = model.sensor_errors(zb, f_bar, (dphi - cone) / dtc)
    w_c = w_s[None] + dw
    dphi_c = (dphi[None] + dtc[None] * nu_bar
              + (dtc * dtc / 12.0)[None] * np.cross(w_c[:, :-1], w_c[:, 1:]) - cone[None])
    acc_k = None
    if noise is not None:
        gn = noise.gyro
        dphi_c += dtc[None] * gn + (dtc * dtc / 12.0)[None] * (
            np.cross(w_c[:, :-1], gn) + np.cross(gn, w_c[:, 1:]))
        acc_k = np.swapaxes(noise.accel, 0, 1)                     # (n−1, K, 3)
    # computed body increments exp([(Δφ_k + δφ_k)×]), all intervals at once: (n−1, K, 3, 3)
    e_body = attitude.rotvec_to_matrix(np.swapaxes(dphi_c, 0, 1))
    df_n = np.swapaxes(df, 0, 1)                                   # (n, K, 3)
    h_all, vu_all = traj.alt, traj.v_enu[:, 2]
    # the same smooth terms along the TRUE trajectory: the computed ones enter as
    # differences from them, so that the exact true increments carry the motion
    _, cor_t, _, rate_t = _state_terms(traj.lat, traj.v_enu[:, :2], h_all, vu_all)
    dpos_t = np.stack([np.diff(traj.lat), np.diff(traj.lon)], axis=1)
    dpos_t[:, 1] = np.mod(dpos_t[:, 1] + np.pi, 2.0 * np.pi) - np.pi
    k_runs = c0.shape[0]
    return _IncrementInputs(
        dt=dt_all[:, None], h=h_all[:, None], vu=vu_all[:, None], c_true=c_true[:, None],
        dvf=dvf[:, None], cor_t=cor_t[:, None], rate_t=rate_t[:, None],
        dpos_t=dpos_t[:, None], e_body=e_body, df_n=df_n, acc_k=acc_k,
        lat0=np.full(k_runs, traj.lat[0]), lon0=np.full(k_runs, traj.lon[0]),
        vh0=np.broadcast_to(traj.v_enu[0, :2], (k_runs, 2)).copy(), c0=c0)


def _fly_increments(traj: Trajectory, c_true: np.ndarray, c0: np.ndarray, df: np.ndarray,
                    dw: np.ndarray, model: ErrorModel, zb: np.ndarray,
                    noise: SensorNoise | None = None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The increments mechanisation (:mod:`tolsynth.sim.ins`) for K runs; returns per-epoch
    (lat (n, K), lon (n, K), V_EN (n, K, 2), C (n, K, 3, 3)). ``noise``: random sensor
    errors held over each interval (zero-order hold), added to the accelerometer errors at
    both ends of the interval and to the measured body increment (∫ = Δt n_k, with the
    change of the coning term (Δt²/12)(ω'_k × n_k + n_k × ω'_{k+1}))."""
    return _increments_loop(_increments_inputs(traj, c_true, c0, df, dw, model, zb, noise))


def _increments_loop(p: _IncrementInputs
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The epoch loop of the increments scheme on :class:`_IncrementInputs` (K runs, of one
    trajectory or several): per-epoch (lat (n, K), lon (n, K), V_EN (n, K, 2),
    C (n, K, 3, 3))."""
    n, k_runs = p.df_n.shape[0], p.c0.shape[0]
    lat, lon, vh, c = p.lat0, p.lon0, p.vh0, p.c0
    out_lat = np.empty((n, k_runs))
    out_lon = np.empty((n, k_runs))
    out_vh = np.empty((n, k_runs, 2))
    out_c = np.empty((n, k_runs, 3, 3))
    out_lat[0], out_lon[0], out_vh[0], out_c[0] = lat, lon, vh, c
    c_true, dvf, cor_t, rate_t, dpos_t = p.c_true, p.dvf, p.cor_t, p.rate_t, p.dpos_t
    ct_t = np.swapaxes(c_true, -1, -2)
    dvf_col = dvf[..., None]                                 # (n−1, ·, 3, 1)
    df_n, acc_k, e_body = p.df_n, p.acc_k, p.e_body

    w0, cor0, _, rate0 = _state_terms(lat, vh, p.h[0], p.vu[0])
    for i in range(n - 1):
        dt = p.dt[i][:, None]                                # (·, 1)
        h1, vu1, ct1 = p.h[i + 1], p.vu[i + 1], ct_t[i + 1]
        pos0 = np.empty((lat.shape[0], 2))
        pos0[:, 0], pos0[:, 1] = lat, lon
        r0 = c @ ct_t[i]                                     # R_err(t_k) = C_c C_trueᵀ
        df0_i = df_n[i] if acc_k is None else df_n[i] + acc_k[i]
        df1_i = df_n[i + 1] if acc_k is None else df_n[i + 1] + acc_k[i]
        cdf0 = np.einsum("kij,kj->ki", c, df0_i)
        cb = c @ e_body[i]                                   # C_c(t_k) exp([(Δφ + δφ)×])
        dcor0 = cor0 - cor_t[i]
        drate0 = rate0 - rate_t[i]
        # predictor: the computed − true smooth terms held constant over the interval
        vh1 = (vh + (r0 @ dvf_col[i])[:, :2, 0] + dt * cdf0[:, :2]
               - 0.5 * dt * (cor_t[i] + cor_t[i + 1]) - dt * dcor0)
        pos1 = pos0 + dpos_t[i] + dt * drate0
        # corrector(s): trapezoid / midpoint, implicit in the state at t_{k+1}
        for _ in range(_CORRECTOR_PASSES):
            w1, cor1, radii1, _ = _state_terms(pos1[:, 0], vh1, h1, vu1)
            c1 = _small_rotation(-_frame_increment(w0, w1, p.dt[i])) @ cb
            r_mid = 0.5 * (r0 + c1 @ ct1)
            r_mid = 1.5 * r_mid - 0.5 * (r_mid @ np.swapaxes(r_mid, -1, -2) @ r_mid)
            cdf1 = np.einsum("kij,kj->ki", c1, df1_i)
            vh1 = (vh + (r_mid @ dvf_col[i])[:, :2, 0]
                   + 0.5 * dt * (cdf0[:, :2] + cdf1[:, :2] - cor0 - cor1))
            rate1 = _pos_rates(pos1[:, 0], vh1, radii1)
            pos1 = pos0 + dpos_t[i] + 0.5 * dt * (drate0 + rate1 - rate_t[i + 1])
        lat, lon, vh = pos1[:, 0], pos1[:, 1], vh1
        c = 1.5 * c1 - 0.5 * (c1 @ np.swapaxes(c1, -1, -2) @ c1)
        w0, cor0, _, rate0 = _state_terms(lat, vh, h1, vu1)
        out_lat[i + 1], out_lon[i + 1], out_vh[i + 1], out_c[i + 1] = lat, lon, vh, c
    return out_lat, out_lon, out_vh, out_c

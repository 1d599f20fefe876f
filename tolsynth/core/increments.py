"""Exact per-interval increments of a trajectory's true motion, and the rotation helpers
they need — shared by the nonlinear INS (:mod:`tolsynth.sim.ins`) and the complete linear error
model (:mod:`tolsynth.core.maps`), which both integrate strapdown *increments*.

Shapes: a trajectory of n epochs has n − 1 intervals; increments are (n − 1, 3).
ENU axes, SI units, rotation vectors in radians.
"""

from __future__ import annotations

import numpy as np

from tolsynth.core import attitude, earth
from tolsynth.core.trajectory import Trajectory


def rotvec_from_matrix(r: np.ndarray) -> np.ndarray:
    """Rotation vector φ (…, 3) with exp([φ×]) = r for rotations r (…, 3, 3), |φ| < π.

    θ = atan2(|a|, (tr r − 1)/2) with a = vee((r − rᵀ)/2) = sin θ · axis: accurate for
    small angles (no arccos of a number near 1).
    """
    a = np.empty(r.shape[:-1])
    np.subtract(r[..., 2, 1], r[..., 1, 2], out=a[..., 0])
    np.subtract(r[..., 0, 2], r[..., 2, 0], out=a[..., 1])
    np.subtract(r[..., 1, 0], r[..., 0, 1], out=a[..., 2])
    a *= 0.5
    s = np.sqrt(a[..., 0] * a[..., 0] + a[..., 1] * a[..., 1] + a[..., 2] * a[..., 2])
    c = 0.5 * (r[..., 0, 0] + r[..., 1, 1] + r[..., 2, 2] - 1.0)
    th = np.arctan2(s, c)
    small = s < 1e-8
    fac = np.where(small, 1.0 + th * th / 6.0, th / np.where(small, 1.0, s))
    return a * fac[..., None]


def nav_rates(lat: np.ndarray, ve: np.ndarray, vn: np.ndarray, h: np.ndarray | float
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """u + Ω (…, 3) and u (…, 3) in ENU, and (R_N + h, R_M + h), exactly as
    :func:`tolsynth.sim.ins._derivatives` (WGS-84 radii)."""
    sl, cl = np.sin(lat), np.cos(lat)
    d = 1.0 - earth.E2 * sl * sl
    r_n = earth.A / np.sqrt(d) + h
    r_m = earth.A * (1.0 - earth.E2) / d**1.5 + h
    # components assigned into preallocated arrays (np.stack costs more than the
    # arithmetic for the few runs of one INS step); shapes as np.stack gave them
    u1, u2 = earth.RATE * cl, earth.RATE * sl
    w0, w1, w2 = -vn / r_m, ve / r_n + u1, ve * sl / cl / r_n + u2
    u = np.empty(np.shape(cl) + (3,))
    u[..., 0] = 0.0
    u[..., 1] = u1
    u[..., 2] = u2
    w_in = np.empty(np.broadcast(w0, w1, w2).shape + (3,))
    w_in[..., 0] = w0
    w_in[..., 1] = w1
    w_in[..., 2] = w2
    radii = np.empty(np.broadcast(r_n, r_m).shape + (2,))
    radii[..., 0] = r_n
    radii[..., 1] = r_m
    return w_in, u, radii


def frame_increment(w0: np.ndarray, w1: np.ndarray, dt: np.ndarray | float) -> np.ndarray:
    """Rotation vector of a frame with angular rate w(t) (its own axes) over one interval
    from the end-point rates: trapezoid + the coning term (Δt²/12) w₀ × w₁ (exact to
    O(Δt³ ẅ) for a rate linear in t). For the ENU frame |w| ≲ 1.5e-4 rad/s, so the
    neglected terms are ≲ 1e-12 rad per second."""
    dt = np.asarray(dt, dtype=float)[..., None]
    return 0.5 * dt * (w0 + w1) + (dt * dt / 12.0) * attitude.cross(w0, w1)


def specific_force_terms(w_in: np.ndarray, u: np.ndarray, v: np.ndarray, g: np.ndarray
                          ) -> np.ndarray:
    """(2u + Ω) × V − g_vec (…, 3): dV/dt = C f − this (g_vec = (0, 0, −g))."""
    out = np.cross(w_in + u, v)
    out[..., 2] += g
    return out


def true_increments(traj: Trajectory, c_true: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact per-interval increments (n−1, 3) of the true motion from the kinematic samples.

    Body rotation relative to inertial space Δφ_k: C_ib(t_{k+1}) = C_ib(t_k) exp([Δφ_k×])
    with C_ib = C_in C_nb, i.e. exp([Δφ_k×]) = C_nb(t_k)ᵀ exp([Δθ_n,k×]) C_nb(t_{k+1}),
    Δθ_n,k the rotation of the ENU frame (rate u + Ω along the true trajectory,
    :func:`frame_increment`). Velocity increment due to specific force (ENU):
    Δv_f,k = ∫ C_nb f dt = V(t_{k+1}) − V(t_k) + ∫[(2u + Ω) × V − g_vec] dt (trapezoid).
    """
    dphi, dv, _ = true_increments_and_frame(traj, c_true)
    return dphi, dv


def true_increments_and_frame(traj: Trajectory, c_true: np.ndarray
                              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`true_increments` (Δφ_k, Δv_f,k) and the ENU frame's rotation Δθ_k (n−1, 3)
    of each interval it is computed from (:func:`frame_increment` of u + Ω)."""
    dt = np.diff(traj.time)
    w_in, u, _ = nav_rates(traj.lat, traj.v_enu[:, 0], traj.v_enu[:, 1], traj.alt)
    dth = frame_increment(w_in[:-1], w_in[1:], dt)
    rel = np.swapaxes(c_true[:-1], -1, -2) @ attitude.rotvec_to_matrix(dth) @ c_true[1:]
    dphi = rotvec_from_matrix(rel)
    a = specific_force_terms(w_in, u, traj.v_enu, earth.gravity(traj.lat, traj.alt))
    dv = np.diff(traj.v_enu, axis=0) + 0.5 * dt[:, None] * (a[:-1] + a[1:])
    return dphi, dv, dth


def left_jacobian(phi: np.ndarray) -> np.ndarray:
    """J_l(φ) (…, 3, 3) = Σ [φ×]ᵏ/(k+1)! = ∫₀¹ exp(s[φ×]) ds of rotation vectors φ (…, 3):
    exp([φ×]) − I = J_l(φ)[φ×], and a body-frame perturbation δ of a rotation increment φ
    moves the frame at the interval's start by J_l(φ) δ."""
    th = np.linalg.norm(phi, axis=-1)[..., None, None]
    k = attitude.skew(phi)
    small = th < 1e-4
    ts = np.where(small, 1.0, th)
    a = np.where(small, 0.5 - th**2 / 24.0, (1.0 - np.cos(ts)) / ts**2)
    b = np.where(small, 1.0 / 6.0 - th**2 / 120.0, (ts - np.sin(ts)) / ts**3)
    return np.eye(3) + a * k + b * (k @ k)

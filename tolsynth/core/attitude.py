"""Attitude matrices: body (x forward, y up, z right wing) → ENU / model frame.

Heading ψ clockwise from North, pitch ϑ nose-up positive, roll γ right-wing-down positive,
radians. ``C`` maps body coordinates to ENU coordinates; its columns are the body axes
written in ENU, first column (sin ψ cos ϑ, cos ψ cos ϑ, sin ϑ) (paper's C', with the sin γ
of misprint E1 restored in elements (1,3) and (2,3)).
"""

from __future__ import annotations

import numpy as np


def body_to_enu(heading: np.ndarray, pitch: np.ndarray, roll: np.ndarray) -> np.ndarray:
    """C (body → ENU), shape ``heading.shape + (3, 3)``; angles in radians."""
    psi, theta, gamma = (np.asarray(a, dtype=float) for a in (heading, pitch, roll))
    sp, cp = np.sin(psi), np.cos(psi)
    st, ct = np.sin(theta), np.cos(theta)
    sg, cg = np.sin(gamma), np.cos(gamma)
    x = np.stack([sp * ct, cp * ct, st], axis=-1)
    y = np.stack([cp * sg - sp * st * cg, -sp * sg - cp * st * cg, cg * ct], axis=-1)
    z = np.stack([cp * cg + sp * st * sg, -sp * cg + cp * st * sg, -sg * ct], axis=-1)
    return np.stack([x, y, z], axis=-1)


def euler_from_body_to_enu(c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inverse of :func:`body_to_enu`: (heading in [0, 2π), pitch, roll) in radians."""
    heading = np.mod(np.arctan2(c[..., 0, 0], c[..., 1, 0]), 2.0 * np.pi)
    pitch = np.arcsin(np.clip(c[..., 2, 0], -1.0, 1.0))
    roll = np.arctan2(-c[..., 2, 2], c[..., 2, 1])
    return heading, pitch, roll


def enu_to_model(wander: np.ndarray) -> np.ndarray:
    """Rotation ENU → model frame for wander angle ε (model axis 1 = cos ε E + sin ε N).

    Shape ``wander.shape + (3, 3)``.
    """
    e = np.asarray(wander, dtype=float)
    c, s = np.cos(e), np.sin(e)
    z, o = np.zeros_like(e), np.ones_like(e)
    return np.stack([np.stack([c, s, z], -1), np.stack([-s, c, z], -1),
                     np.stack([z, z, o], -1)], axis=-2)


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b of 3-vectors (…, 3), broadcast: the formula of ``np.cross`` (bit-identical,
    c₀ = a₁b₂ − a₂b₁, …) without its axis handling, which costs more than the products
    for the few vectors of one step of the INS."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    out = np.empty(np.broadcast(a, b).shape)
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    np.subtract(a1 * b2, a2 * b1, out=out[..., 0])
    np.subtract(a2 * b0, a0 * b2, out=out[..., 1])
    np.subtract(a0 * b1, a1 * b0, out=out[..., 2])
    return out


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrix [v×], shape ``v.shape[:-1] + (3, 3)``."""
    v = np.asarray(v, dtype=float)
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1] = -v[..., 2]
    out[..., 0, 2] = v[..., 1]
    out[..., 1, 0] = v[..., 2]
    out[..., 1, 2] = -v[..., 0]
    out[..., 2, 0] = -v[..., 1]
    out[..., 2, 1] = v[..., 0]
    return out


def rotvec_to_matrix(phi: np.ndarray) -> np.ndarray:
    """Rodrigues: rotation matrix exp([φ×]) of rotation vectors, shape ``(..., 3, 3)``.

    exp([φ×]) = I + a [φ×] + b [φ×]², a = sin θ/θ, b = (1 − cos θ)/θ², θ = |φ|, with
    [φ×]² = φφᵀ − θ² I written entry by entry (a batched product of the 3 × 3 matrices
    costs several times as much for long arrays)."""
    phi = np.asarray(phi, dtype=float)
    th2 = phi[..., 0] * phi[..., 0] + phi[..., 1] * phi[..., 1] + phi[..., 2] * phi[..., 2]
    th = np.sqrt(th2)
    small = th < 1e-8
    th_safe = np.where(small, 1.0, th)
    a = np.where(small, 1.0 - th2 / 6.0, np.sin(th_safe) / th_safe)
    b = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(th_safe)) / th_safe**2)
    out = (b[..., None] * phi)[..., :, None] * phi[..., None, :]
    diag = 1.0 - b * th2
    for i in range(3):
        out[..., i, i] += diag
    ap = a[..., None] * phi
    out[..., 0, 1] -= ap[..., 2]
    out[..., 0, 2] += ap[..., 1]
    out[..., 1, 0] += ap[..., 2]
    out[..., 1, 2] -= ap[..., 0]
    out[..., 2, 0] -= ap[..., 1]
    out[..., 2, 1] += ap[..., 0]
    return out


def orthonormalize(c: np.ndarray) -> np.ndarray:
    """Nearest rotation matrix (polar decomposition via SVD), shape ``(..., 3, 3)``."""
    u, _, vt = np.linalg.svd(c)
    return u @ vt

"""Finite-difference maps of the nonlinear INS: the reference for the linear maps.

Central differences of :func:`tolsynth.sim.insflight.fly` in the paper's
dimensionless steps κ = D z (eq. 3.1), all 2m runs in one batch; and the rotation
invariant per-epoch discrepancy of two map stacks. :class:`FDMaps` deliberately does
not reuse :class:`tolsynth.core.maps.Maps`: the reference INS shares no code with the
linear model it verifies (tests/test_architecture.py), and it carries the total
attitude error φ (``PHI``) as well.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tolsynth.core.errormodel import ErrorModel, dimensionless
from tolsynth.core.trajectory import Trajectory
from tolsynth.errors import InputError
from tolsynth.sim.insflight import fly

#: Default finite-difference step in the paper's dimensionless units κ = D z (eq. 3.1).
#: The inscribed ball of the paper has radius 1.1e-5 for a 2 km tolerance, i.e. the
#: most sensitive direction gives ≈ 2000 m / 1.1e-5 per unit κ; a step of 5e-7 gives
#: ≲ 100 m at 1 h: nonlinearity (relative ~ (Δr/R)² and attitude-error² after central
#: differencing) and round-off (≲ 1e-6 m on 100 m) are both negligible.
DEFAULT_KAPPA_STEP = 5e-7


@dataclass(eq=False)
class FDMaps:
    """Finite-difference maps of one trajectory (same meaning as :class:`tolsynth.core.maps.Maps`).

    Built by :func:`fd_maps`; :attr:`N` = F D⁻¹ / R* (paper 3.2) gives the dimensionless
    maps.

    Attributes
    ----------
    t
        Epoch times from the first epoch, shape (n,), in s.
    F
        Position error Δr per SI unit of each parameter, model-frame axes 1, 2, shape
        (n, 2, m), in m per unit.
    V
        Velocity error ΔV (computed − true), model-frame axes, shape (n, 2, m), in m/s per
        unit.
    A
        The paper's attitude errors (α₁, α₂, β₃), shape (n, 3, m), in rad per unit.
    PHI
        Total attitude error φ in model-frame axes (:mod:`tolsynth.sim.ins`), shape
        (n, 3, m), in rad per unit.
    model
        The error model of the m columns.
    trajectory
        Name of the trajectory.
    options
        How the maps were made: ``alignment``, ``substeps``, ``interp``, ``method``
        (``'fd'``) and ``steps_si`` (the steps δ_j, shape (m,), SI).
    """

    t: np.ndarray
    F: np.ndarray
    V: np.ndarray
    A: np.ndarray
    PHI: np.ndarray
    model: ErrorModel
    trajectory: str = "trajectory"
    options: dict = field(default_factory=dict)

    @property
    def N(self) -> np.ndarray:
        """Dimensionless finite-difference maps N = F D⁻¹ (n, 2, m)."""
        return dimensionless(self.F, self.model)

    @property
    def params(self) -> tuple[str, ...]:
        """Parameter names (m,)."""
        return self.model.names


def fd_steps(model: ErrorModel, rel_step: float | np.ndarray | None = None) -> np.ndarray:
    """Finite-difference steps in SI: ``rel_step`` in κ units divided by D_jj.

    Parameters
    ----------
    model
        The error model (gives the scales D_jj).
    rel_step
        The step in the paper's dimensionless units κ = D z (eq. 3.1), a scalar or shape
        (m,); None → :data:`DEFAULT_KAPPA_STEP`.

    Returns
    -------
    np.ndarray
        The step δ_j of each parameter, shape (m,), in its SI unit.

    Raises
    ------
    InputError
        A step that is not positive and finite.
    """
    step = DEFAULT_KAPPA_STEP if rel_step is None else rel_step
    step = np.broadcast_to(np.asarray(step, dtype=float), (model.m,))
    if np.any(~np.isfinite(step)) or np.any(step <= 0):
        raise InputError("finite-difference rel_step must be positive and finite")
    return step / model.scale


def fd_maps(traj: Trajectory, model: ErrorModel, alignment: str = "ground",
            rel_step: float | np.ndarray | None = None, substeps: int = 1,
            interp: str = "increments") -> FDMaps:
    """Position, velocity and attitude maps by central differences of :func:`fly`.

    All 2m runs (z = ±δ_j e_j, δ = :func:`fd_steps`) are flown in ONE vectorised batch;
    column j is (x(+δ_j e_j) − x(−δ_j e_j)) / (2 δ_j).

    Parameters
    ----------
    traj
        The flight.
    model
        The error model: the m parameters.
    alignment, substeps, interp
        As :func:`tolsynth.sim.insflight.fly`.
    rel_step
        Steps in κ units (scalar or shape (m,); None: :data:`DEFAULT_KAPPA_STEP`).

    Returns
    -------
    FDMaps
        ``F`` (n, 2, m) in m per SI unit (model-frame axes), ``V`` (n, 2, m) velocity
        error ΔV in m/s per SI unit, ``A`` (n, 3, m) the paper's attitude errors
        (α₁, α₂, β₃) and ``PHI`` (n, 3, m) total attitude error φ, in rad per SI unit (see
        :mod:`tolsynth.sim.ins`).

    Raises
    ------
    InputError
        A step that is not positive and finite, or as :func:`tolsynth.sim.insflight.fly`.
    """
    m = model.m
    h = fd_steps(model, rel_step)
    z = np.concatenate([np.diag(h), -np.diag(h)])           # (2m, m)
    res = fly(traj, model, z, alignment, substeps, interp)
    den = 2.0 * h                                            # (m,)

    def diff(x: np.ndarray) -> np.ndarray:                   # (2m, n, d) → (n, d, m)
        return np.moveaxis((x[:m] - x[m:]), 0, -1) / den

    return FDMaps(res.time, diff(res.pos_err), diff(res.vel_err), diff(res.att_err),
                  diff(res.phi_err), model, traj.name,
                  {"alignment": alignment, "substeps": substeps, "interp": interp,
                   "method": "fd", "steps_si": h})


def finite_difference_maps(traj: Trajectory, model: ErrorModel, alignment: str = "ground",
                           rel_step: float | np.ndarray | None = None, substeps: int = 1,
                           interp: str = "increments") -> np.ndarray:
    """Position-error maps F by central differences of the nonlinear INS.

    See :func:`fd_maps` (which gives V and A as well).

    Parameters
    ----------
    traj
        The flight.
    model
        The error model: the m parameters.
    alignment, substeps, interp
        As :func:`tolsynth.sim.insflight.fly`.
    rel_step
        Steps in κ units (scalar or shape (m,); None: :data:`DEFAULT_KAPPA_STEP`).

    Returns
    -------
    np.ndarray
        F, shape (n, 2, m), in m per SI unit of each parameter, model-frame axes.

    Raises
    ------
    InputError
        As :func:`fd_maps`.
    """
    return fd_maps(traj, model, alignment, rel_step, substeps, interp).F


def map_discrepancy(n_ref: np.ndarray, n_other: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-epoch relative differences of two map stacks (n, 2, m), rotation invariant.

    Use dimensionless maps N so that all parameters weigh as in the paper's κ-space
    (FᵀF in SI would be dominated by the gyro columns).

    Parameters
    ----------
    n_ref
        The reference maps, shape (n, 2, m) (an epoch where they are all zero, such as
        t = 0 of position maps, gives NaN).
    n_other
        The maps compared with them, shape (n, 2, m).

    Returns
    -------
    ftf : np.ndarray
        ||FᵀF_other − FᵀF_ref||_F / ||FᵀF_ref||_F per epoch, shape (n,), dimensionless.
    sigma : np.ndarray
        |σ₁_other − σ₁_ref| / σ₁_ref per epoch (σ₁ the largest singular value), shape
        (n,), dimensionless.
    """
    g_ref = np.einsum("nim,nik->nmk", n_ref, n_ref)
    g_oth = np.einsum("nim,nik->nmk", n_other, n_other)
    ftf = np.linalg.norm(g_oth - g_ref, axis=(1, 2)) / np.linalg.norm(g_ref, axis=(1, 2))
    s_ref = np.linalg.norm(n_ref, 2, axis=(1, 2))
    s_oth = np.linalg.norm(n_other, 2, axis=(1, 2))
    return ftf, np.abs(s_oth - s_ref) / s_ref

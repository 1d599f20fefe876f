"""Initial state of the error equations (paper 1.4): self-alignment errors at rest plus the
initial-attitude parameters, per unit of the error parameters z."""

from __future__ import annotations

import numpy as np

from tolsynth.core import earth
from tolsynth.core.errorequations import _printed_c, resolve_equations
from tolsynth.core.errormodel import ALIGNMENTS, ErrorModel
from tolsynth.core.trajectory import Trajectory, require_rest
from tolsynth.errors import InputError


def initial_state(traj: Trajectory, model: ErrorModel, alignment: str = "ground",
                  equations: str = "complete") -> np.ndarray:
    """Initial state (7, m) per unit z: alignment errors plus initial-attitude parameters.

    Rows 4–6 are the attitude errors at t = 0 (α₁, α₂, β₃ = φ_E, φ_N, φ_U: the model frame is
    ENU at t = 0); position and velocity errors start at zero.
    ``ground``: self-alignment at rest from the corrupted sensors at t = 0 (the *total*
    errors, E4). ``complete``: the linearised TRIAD of :func:`tolsynth.sim.ins.triad_alignment`
    with the true f_n, ω_n at t = 0 (:func:`_triad_errors`); ``paper``: (1.4) corrected,
    α₁ = −Δf₂/g, α₂ = Δf₁/g, β₃ = ν₁/(u cos φ) + Δf₁ tg φ / g with ν = −C'ν_z (E3) — the
    same at rest; ``printed``: biases only and the printed sign of the gyro entries.
    ``none``: perfect initial attitude.

    Parameters
    ----------
    traj
        The flight; for ``'ground'`` it must start at rest (its IMU at t = 0 is used).
    model
        The error model: the m parameters z, SI.
    alignment
        ``'ground'`` or ``'none'``.
    equations
        ``'complete'``, ``'paper'`` (alias ``'corrected'``) or ``'printed'``.

    Returns
    -------
    np.ndarray
        The state y₀ = B z per SI unit of each parameter, shape (7, m), rows
        :data:`~tolsynth.core.errorequations.OUTPUTS`: rows 0–3 (position in m, velocity
        in m/s) zero, rows 4–6 the attitude errors in rad per unit.

    Raises
    ------
    InputError
        An unknown ``alignment`` or ``equations``.
    AlignmentError
        ``'ground'`` for a flight that does not start at rest
        (:func:`~tolsynth.core.trajdata.require_rest`).
    """
    equations = resolve_equations(equations)
    b = np.zeros((7, model.m))
    b[4:7] = model.initial_attitude_columns()
    if alignment == "none":
        return b
    if alignment != "ground":
        raise InputError(f"unknown alignment '{alignment}' (use one of: {', '.join(ALIGNMENTS)})")
    require_rest(traj)
    jf, jw = model.sensor_jacobians(traj.f_body[:1], traj.omega_body[:1])
    if equations == "complete":
        b[4:7] += _triad_errors(traj, jf[0], jw[0])
    else:
        b[4:7] += _paper_alignment(traj, model, jf[0], jw[0], equations)
    return b


def _triad_errors(traj: Trajectory, jf: np.ndarray, jw: np.ndarray) -> np.ndarray:
    """φ(0) (3, m) of TRIAD self-alignment (up = f'/|f'|, north = horizontal part of ω') per
    unit z, linearised about the true sensors at t = 0; ``jf``, ``jw`` (3, m) the sensor
    Jacobians there. With δf = C Δf_z, δω = C ν_z in ENU:
    φ_E = −δf_N/|f|, φ_N = δf_E/|f|, φ_U = −(δω_E − ω_U φ_N)/ω_N."""
    c0 = traj._take(slice(0, 1)).c_body_to_enu()[0]    # the first epoch's attitude only
    df, dw = c0 @ jf, c0 @ jw
    f_abs = float(np.linalg.norm(traj.f_body[0]))
    w_n = c0 @ traj.omega_body[0]
    phi = np.empty((3, jf.shape[1]))
    phi[0] = -df[1] / f_abs
    phi[1] = df[0] / f_abs
    phi[2] = -(dw[0] - w_n[2] * phi[1]) / w_n[1]
    return phi


def _paper_alignment(traj: Trajectory, model: ErrorModel, jf: np.ndarray, jw: np.ndarray,
                     equations: str) -> np.ndarray:
    """(α₁, α₂, β₃)(0) (3, m) of the paper's (1.4), corrected (E3, E4) or as printed."""
    first = traj._take(slice(0, 1))
    c = first.c_body_to_model()[0] if equations == "paper" else _printed_c(first)[0]
    if equations == "printed":
        bias = np.array([p.source == "one" for p in model.params], dtype=float)
        jf, jw = jf * bias, jw * bias
    df = c @ jf
    nu = -(c @ jw)
    g = float(earth.gravity(traj.lat[0], traj.alt[0]))
    u_h = earth.RATE * np.cos(traj.lat[0])
    gyro_sign = 1.0 if equations == "paper" else -1.0  # misprint E3
    return np.stack([-df[1] / g, df[0] / g,
                     gyro_sign * nu[0] / u_h + df[0] * np.tan(traj.lat[0]) / g])

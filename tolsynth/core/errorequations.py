"""The continuous linear INS error equations ẏ = A y + G z (paper 1.2–2.1) and their options.

The state and output rows (:data:`STATE`, :data:`STATE_COMPLETE`, :data:`OUTPUTS`), the
choices of equations and steps (:data:`EQUATIONS`, :data:`STEPS`, :func:`resolve_equations`,
:func:`default_step`), the per-epoch kinematics (:func:`_kinematics`), the matrices A and the
sensor-channel forcing S of the complete tangent-linear model (:func:`_matrices_complete`)
and of the paper's equations (:func:`_matrices_paper`), and the spreading of S to the error
parameters (:func:`_sensor_columns`, :func:`_forcing`). Discretised by
:mod:`tolsynth.core.transitions`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from tolsynth.core import attitude, earth, increments
from tolsynth.core.errormodel import ALIGNMENTS, ErrorModel
from tolsynth.core.trajectory import Trajectory
from tolsynth.errors import InputError

#: State of the paper's horizontal error equations (2.1): y = (Δr₁, Δr₂, δV₁, δV₂, α₁, α₂, β₃).
STATE = ("dr_1", "dr_2", "dV_1", "dV_2", "alpha_1", "alpha_2", "beta_3")
#: State of the complete model (ENU): x = (δr_E, δr_N, δV_E, δV_N, φ_E, φ_N, φ_U).
STATE_COMPLETE = ("dr_E", "dr_N", "dV_E", "dV_N", "phi_E", "phi_N", "phi_U")
#: Rows of :attr:`Maps.states` for every choice of equations (model-frame axes).
OUTPUTS = ("dr_1", "dr_2", "DV_1", "DV_2", "alpha_1", "alpha_2", "beta_3")
#: Discrete steps: ``increments`` (default of the complete model: strapdown increments,
#: :func:`_discrete_increments`), ``heun`` (default of the paper's equations: second-order
#: trapezoidal transition) and ``euler`` (the paper's 2.2).
STEPS = ("increments", "heun", "euler")
#: ``complete`` (default): the tangent-linear model of the nonlinear strapdown mechanisation
#: of :mod:`tolsynth.sim.ins`; ``paper``: the paper's equations (1.2) with the misprints fixed
#: (corrections E1–E4; ``corrected`` is the earlier name of it); ``printed``: (1.2) as printed.
EQUATIONS = ("complete", "paper", "printed")
EQUATION_ALIASES = {"corrected": "paper"}


def resolve_equations(equations: str) -> str:
    """The canonical name of an equations option (``corrected`` → ``paper``).

    Parameters
    ----------
    equations
        One of :data:`EQUATIONS` or an alias of :data:`EQUATION_ALIASES`.

    Returns
    -------
    str
        The name in :data:`EQUATIONS`.

    Raises
    ------
    InputError
        An unknown name (the message lists the choices).
    """
    name = EQUATION_ALIASES.get(equations, equations)
    if name not in EQUATIONS:
        raise InputError(f"unknown equations '{equations}' (use one of: {', '.join(EQUATIONS)}; "
                         f"'corrected' = 'paper')")
    return name


def _printed_c(traj: Trajectory) -> np.ndarray:
    """C' with the paper's misprint E1 (sin γ missing in elements (1,3) and (2,3))."""
    psi = traj.heading + traj.wander()
    st, cg = np.sin(traj.pitch), np.cos(traj.roll)
    sp, cp = np.sin(psi), np.cos(psi)
    c = attitude.body_to_enu(psi, traj.pitch, traj.roll)   # body → model (ψ_g = ψ + ε)
    c[:, 0, 2] = cp * cg + sp * st
    c[:, 1, 2] = -sp * cg + cp * st
    return c


def _kinematics(traj: Trajectory, equations: str) -> dict[str, np.ndarray]:
    """Per-epoch quantities (n leading) of the chosen equations (:data:`EQUATIONS`)."""
    if equations == "complete":
        return _kinematics_complete(traj)
    return _kinematics_paper(traj, equations)


def _kinematics_paper(traj: Trajectory, equations: str) -> dict[str, np.ndarray]:
    """Per-epoch quantities of the paper's error equations (n leading): C', V', u', ω', g,
    model-axis curvatures k₁ = 1/R₁, k₂ = 1/R₂, and the sensor signals."""
    eps = traj.wander()
    c = traj.c_body_to_model() if equations == "paper" else _printed_c(traj)
    r_east, r_north = earth.principal_radii(traj.lat, traj.alt)
    ce, se = np.cos(eps), np.sin(eps)
    return {
        "c": c, "v": traj.v_model(), "u": traj.earth_rate_model(), "w": traj.omega_model(),
        "g": earth.gravity(traj.lat, traj.alt),
        # curvature of the model axes' normal sections (diagonal of the rotated tensor)
        "k1": ce**2 / r_east + se**2 / r_north,
        "k2": se**2 / r_east + ce**2 / r_north,
        # φ₃ − β₃ = tg φ Δr_E / (R_E + h), Δr_E = cos ε Δr₁ − sin ε Δr₂
        "conv": (np.tan(traj.lat) / r_east)[:, None] * np.stack([ce, -se], axis=-1),
        "f_body": traj.f_body, "omega_body": traj.omega_body,
    }


#: Terms of the complete tangent-linear model that :func:`compute_maps` can leave out
#: (``omit_terms``), to measure what each coupling is worth (benchmarks/map_couplings.py).
COMPLETE_TERMS = ("f_horizontal", "f_vertical", "v_up", "coriolis", "earth_rate_errors",
                  "transport_rate_errors", "radius_derivatives")


def _kinematics_complete(traj: Trajectory) -> dict[str, np.ndarray]:
    """Per-epoch quantities of the complete model (ENU, n leading): C (body → ENU), V (n, 3),
    f_n = C f_body, latitude, R_N + h, R_M + h and dR_N/dφ, dR_M/dφ, the horizontal 2 × 2
    block of the ENU → model rotation (the turn by the wander angle), the sensor signals
    and the exact increments of each interval (body rotation Δφ_k and velocity due to
    specific force Δv_f,k, :func:`tolsynth.core.increments.true_increments`)."""
    c = traj.c_body_to_enu()
    s2 = np.sin(traj.lat) ** 2
    d = 1.0 - earth.E2 * s2
    sc = np.sin(traj.lat) * np.cos(traj.lat)
    r_east, r_north = earth.principal_radii(traj.lat, traj.alt)
    dphi, dvf, dtheta = increments.true_increments_and_frame(traj, c)
    pad = np.zeros((1, 3))
    return {
        "c": c, "v": traj.v_enu, "f_n": np.einsum("nij,nj->ni", c, traj.f_body),
        # exact increments of interval k → k+1 in row k (last row: zero)
        "dphi": np.concatenate([dphi, pad]), "dvf": np.concatenate([dvf, pad]),
        "dtheta": np.concatenate([dtheta, pad]),
        "lat": traj.lat, "re": r_east, "rm": r_north,
        "dre": earth.A * earth.E2 * sc / d**1.5,
        "drm": 3.0 * earth.A * (1.0 - earth.E2) * earth.E2 * sc / d**2.5,
        "g": earth.gravity(traj.lat, traj.alt),
        "l": np.ascontiguousarray(traj.enu_to_model()[:, :2, :2]),   # horizontal block
        "f_body": traj.f_body, "omega_body": traj.omega_body,
    }


def _matrices_complete(kin: dict[str, np.ndarray], omit: frozenset[str] = frozenset()
                       ) -> tuple[np.ndarray, np.ndarray]:
    """A (…, 7, 7) and the sensor-channel forcing S (…, 7, 6) of the complete tangent-linear
    model of the strapdown mechanisation of :mod:`tolsynth.sim.ins` (ENU, altitude aided).

    State x = (δr_E, δr_N, δV_E, δV_N, φ_E, φ_N, φ_U): horizontal position error [m] at the
    true point, velocity error (computed − true) [m/s], attitude error φ of the computed
    frame (C_c = (I − [φ×]) C) [rad]. With δh = δV_U = 0 (aided vertical channel)::

        δṙ_N = δV_N + ḣ δr_N/(R_M+h)
        δṙ_E = δV_E + (ḣ/(R_N+h) + φ̇ q) δr_E − V_E q δr_N/(R_M+h),  q = R_N'/(R_N+h) − tg φ
        δV̇   = [f_n ×] φ + C Δf_z − (2u + Ω) × δV − (2δu + δΩ) × V      (E, N rows)
        φ̇    = −(u + Ω) × φ + δu + δΩ − C ν_z

    with f_n = C f_body the specific force in ENU (all three components), V = (V_E, V_N, V_U),
    δu, δΩ the Earth and transport rates' changes with the computed latitude and velocity
    (WGS-84 radii and their latitude derivatives R_N', R_M'). ``omit`` leaves out named
    couplings (:data:`COMPLETE_TERMS`) for the measurement of what each is worth.
    A is built by :func:`_matrices_complete_bl` (batch last) and moved to batch first.
    """
    a = np.ascontiguousarray(np.moveaxis(_matrices_complete_bl(kin, omit), (0, 1), (-2, -1)))
    c = kin["c"]
    s = np.zeros(c.shape[:-2] + (7, 6))
    s[..., 2:4, 0:3] = c[..., 0:2, :]                         # Δf = C Δf_z (E, N)
    s[..., 4:7, 3:6] = -c                                     # −C ν_z
    return a, s


def _matrices_complete_bl(kin: dict[str, np.ndarray], omit: frozenset[str] = frozenset(),
                          out: np.ndarray | None = None) -> np.ndarray:
    """A of :func:`_matrices_complete` with the batch last: (7, 7, …) — every entry written
    as one contiguous array (the fast layout for the strapdown-increment step). ``out``: an
    array (7, 7, …) zero outside the entries this writes (the same ones for any ``omit``),
    e.g. a reused one."""
    lat, re, rm = kin["lat"], kin["re"], kin["rm"]
    v, f_n = kin["v"], kin["f_n"]
    ve, vn, vu = v[..., 0], v[..., 1], (np.zeros_like(lat) if "v_up" in omit else v[..., 2])
    fe, fn, fu = f_n[..., 0], f_n[..., 1], f_n[..., 2]
    if "f_horizontal" in omit:
        fe, fn = np.zeros_like(lat), np.zeros_like(lat)
    if "f_vertical" in omit:
        fu = kin["g"]
    sl, cl = np.sin(lat), np.cos(lat)
    tl = sl / cl
    zero = np.zeros_like(lat)
    dre, drm = (zero, zero) if "radius_derivatives" in omit else (kin["dre"], kin["drm"])
    rate = earth.RATE
    # u + Ω (w) and 2u + Ω (c) in ENU
    om_e, om_n, om_u = -vn / rm, ve / re, ve * tl / re
    w_e, w_n, w_u = om_e, rate * cl + om_n, rate * sl + om_u
    c_u = 2.0 * rate * sl + om_u
    # partials of u and Ω along columns 1 (δr_N), 2 (δV_E), 3 (δV_N): p[i][col]
    pu = [[zero] * 3, [zero] * 3, [zero] * 3]
    if "earth_rate_errors" not in omit:
        pu[1][0] = -rate * sl / rm
        pu[2][0] = rate * cl / rm
    po = [[zero] * 3, [zero] * 3, [zero] * 3]
    if "transport_rate_errors" not in omit:
        po[0] = [vn * drm / rm**3, zero, -1.0 / rm]
        po[1] = [-ve * dre / (re**2 * rm), 1.0 / re, zero]
        po[2] = [ve * (1.0 / (cl**2 * re) - tl * dre / re**2) / rm, tl / re, zero]
    a = np.zeros((7, 7) + lat.shape) if out is None else out
    q = dre / re - tl
    a[0, 2] = 1.0
    a[0, 0] = vu / re + vn / rm * q
    a[0, 1] = -ve * q / rm
    a[1, 3] = 1.0
    a[1, 1] = vu / rm
    for col in range(3):       # V × (2δu + δΩ), rows E, N
        w0, w1, w2 = (2.0 * pu[i][col] + po[i][col] for i in range(3))
        a[2, col + 1] = -vu * w1 + vn * w2
        a[3, col + 1] = vu * w0 - ve * w2
        for i in range(3):     # δu + δΩ into the attitude rows
            a[4 + i, col + 1] = pu[i][col] + po[i][col]
    a[2, 5], a[2, 6], a[3, 4], a[3, 6] = -fu, fn, fu, -fe        # f_n × φ
    if "coriolis" not in omit:                                     # −(2u + Ω) × δV
        a[2, 3] += c_u
        a[3, 2] -= c_u
    a[4, 5], a[4, 6], a[5, 4] = w_u, -w_n, -w_u                    # −(u + Ω) × φ
    a[5, 6], a[6, 4], a[6, 5] = w_e, w_n, -w_e
    return a


def _sensor_columns(model: ErrorModel, f_body: np.ndarray, omega_body: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Sensor channel (m,) of each parameter — 0–2 accelerometer axes, 3–5 gyro axes — and
    its signal (..., m): 1 (bias), f_body[col] or ω_body[col]; 0 for initial-attitude ones."""
    channel = np.array([p.row + (3 if p.sensor == "gyro" else 0) for p in model.params])
    signal = np.ones(f_body.shape[:-1] + (model.m,))
    for k, p in enumerate(model.params):
        if p.source == "f":
            signal[..., k] = f_body[..., p.col]
        elif p.source == "w":
            signal[..., k] = omega_body[..., p.col]
        elif p.source == "init":
            signal[..., k] = 0.0
    return channel, signal


def _matrices(kin: dict[str, np.ndarray], equations: str,
              omit: frozenset[str] = frozenset()) -> tuple[np.ndarray, np.ndarray]:
    """A (…, 7, 7) and S (…, 7, 6) of the chosen equations (:data:`EQUATIONS`)."""
    if equations == "complete":
        return _matrices_complete(kin, omit)
    return _matrices_paper(kin, equations)


def _paper_entries(kin: dict[str, np.ndarray]) -> dict[tuple[int, int], np.ndarray | float]:
    """The non-zero entries A[i, j] of the paper's equations (1.2) (any leading shape of
    ``kin``): the one definition behind :func:`_matrices_paper` and the structured steps
    of :func:`_paper_transitions` (20 of the 49 entries; the unit couplings as floats)."""
    v, u, w, g, k1, k2 = (kin[k] for k in ("v", "u", "w", "g", "k1", "k2"))
    return {
        (0, 2): 1.0, (0, 6): v[..., 1], (1, 3): 1.0, (1, 6): -v[..., 0],
        (2, 5): -g, (2, 3): 2.0 * u[..., 2], (3, 4): g, (3, 2): -2.0 * u[..., 2],
        (4, 3): -k2, (4, 0): -u[..., 2] * k1, (4, 5): w[..., 2], (4, 6): -u[..., 1],
        (5, 2): k1, (5, 1): -u[..., 2] * k2, (5, 4): -w[..., 2], (5, 6): u[..., 0],
        (6, 0): w[..., 0] * k1, (6, 1): w[..., 1] * k2, (6, 4): w[..., 1], (6, 5): -w[..., 0],
    }


def _paper_forcing_channels(kin: dict[str, np.ndarray], equations: str,
                            out: np.ndarray | None = None) -> np.ndarray:
    """The sensor-channel forcing S (…, 7, 6) of the paper's equations (written into
    ``out`` if given, which must be zero outside the rows 2–6)."""
    c, v = kin["c"], kin["v"]
    sign = 1.0 if equations == "paper" else -1.0  # misprint E2
    s = np.zeros(c.shape[:-2] + (7, 6)) if out is None else out
    # accelerometer channels: Δf = C' Δf_z enters δV̇₁, δV̇₂
    s[..., 2, 0:3] = c[..., 0, :]
    s[..., 3, 0:3] = c[..., 1, :]
    # gyro channels: ν = −C' ν_z enters α̇, β̇ and, through ν₃, δV̇ (E2)
    s[..., 4:7, 3:6] = -c
    s[..., 2, 3:6] = sign * v[..., 1, None] * c[..., 2, :]
    s[..., 3, 3:6] = -sign * v[..., 0, None] * c[..., 2, :]
    return s


def _matrices_paper(kin: dict[str, np.ndarray], equations: str) -> tuple[np.ndarray, np.ndarray]:
    """A (..., 7, 7) and the sensor-channel forcing S (..., 7, 6) from kinematics with any
    leading shape: ẏ = A y + S (Δf_z, ν_z). G = S J with the sparse sensor Jacobian J, so
    column k of G is S[:, channel_k] · signal_k (:func:`_sensor_columns`)."""
    g = kin["g"]
    a = np.zeros(g.shape + (7, 7))
    for (i, j), val in _paper_entries(kin).items():
        a[..., i, j] = val
    return a, _paper_forcing_channels(kin, equations)


def _forcing(s: np.ndarray, channel: np.ndarray, signal: np.ndarray,
             out: np.ndarray | None = None) -> np.ndarray:
    """G (..., 7, m) = S[:, channel] · signal: the columns of S picked by the product with
    the 0/1 matrix E (6, m) (E[channel_k, k] = 1; exact, for finite S: each sum has one
    non-zero term), then scaled by the signals — the values of
    ``np.take(S, channel, axis=-1) * signal``, in less than half its time. ``out``: G's
    array."""
    pick = np.zeros((s.shape[-1], signal.shape[-1]))
    pick[channel, np.arange(signal.shape[-1])] = 1.0
    out = np.matmul(s, pick, out=out)
    return np.multiply(out, signal[..., None, :], out=out)


def system_matrices(traj: Trajectory, model: ErrorModel, equations: str = "complete"
                    ) -> tuple[np.ndarray, np.ndarray]:
    """A (n, 7, 7) and G (n, 7, m) of ẏ = A y + G z along the trajectory.

    ``equations='complete'`` (default): x = :data:`STATE_COMPLETE`, see
    :func:`_matrices_complete`. ``'paper'``: y = (Δr₁, Δr₂, δV₁, δV₂, α₁, α₂, β₃), the
    paper's (1.2) with the misprints fixed (corrections E1–E4):
    δV̇₁ = −g α₂ + 2u'₃ δV₂ − V'₂ ν₃ + Δf₁, δV̇₂ = g α₁ − 2u'₃ δV₁ + V'₁ ν₃ + Δf₂,
    ν = −C'ν_z, Δf = C'Δf_z; ``'printed'`` reproduces (1.2) as printed (E1, E2).

    Parameters
    ----------
    traj
        The flight (n epochs).
    model
        The error model: the m parameters z, SI.
    equations
        ``'complete'``, ``'paper'`` (alias ``'corrected'``) or ``'printed'``.

    Returns
    -------
    a : np.ndarray
        The state matrix A at every epoch, shape (n, 7, 7), SI: it maps the state (m,
        m/s, rad) to its rates (m/s, m/s², rad/s).
    g : np.ndarray
        The forcing G per SI unit of each parameter, shape (n, 7, m): the rates of the
        state rows (m/s, m/s², rad/s) per unit of z_j (zero for initial-attitude
        parameters, which enter the initial state only).

    Raises
    ------
    InputError
        An unknown ``equations``.
    """
    equations = resolve_equations(equations)
    kin = _kinematics(traj, equations)
    a, s = _matrices(kin, equations)
    channel, signal = _sensor_columns(model, kin["f_body"], kin["omega_body"])
    return a, _forcing(s, channel, signal)


def default_step(equations: str) -> str:
    """The default discrete step of a choice of equations.

    Parameters
    ----------
    equations
        One of :data:`EQUATIONS` or an alias (``'corrected'``).

    Returns
    -------
    str
        ``'increments'`` for the complete model, ``'heun'`` for the paper's (and the
        printed) equations.

    Raises
    ------
    InputError
        An unknown ``equations``.
    """
    return "increments" if resolve_equations(equations) == "complete" else "heun"


def _validate_options(alignment: str, step: str | None, equations: str,
                      omit_terms: Sequence[str] = ()) -> tuple[str, str, frozenset[str]]:
    """Checks the options; returns the canonical equations, step and omitted terms."""
    if alignment not in ALIGNMENTS:
        raise InputError(f"unknown alignment '{alignment}' (use one of: {', '.join(ALIGNMENTS)})")
    equations = resolve_equations(equations)
    step = default_step(equations) if step is None else step
    if step not in STEPS:
        raise InputError(f"unknown step '{step}' (use one of: {', '.join(STEPS)})")
    if step == "increments" and equations != "complete":
        raise InputError(f"step 'increments' integrates the complete model; equations "
                         f"'{equations}' use 'heun' or 'euler'")
    omit = frozenset(omit_terms)
    bad = sorted(omit - set(COMPLETE_TERMS))
    if bad or (omit and equations != "complete"):
        raise InputError(f"omit_terms {bad or sorted(omit)}: only terms of the complete model "
                         f"can be omitted ({', '.join(COMPLETE_TERMS)})")
    return equations, step, omit

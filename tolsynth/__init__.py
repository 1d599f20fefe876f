"""tolsynth — guaranteed instrument-error tolerances for strapdown inertial navigation.

Given a position-accuracy requirement (e.g. circular error ≤ 2 km up to 1 h) and a set of
representative flights, tolsynth builds the linear maps from constant instrument errors z to
the horizontal position error at every epoch, writes the *guaranteed set*
Z = ∩_i {z : ||F_i z|| ≤ R} as second-order cones and solves for the largest inscribed ball,
the largest box (independent per-sensor tolerances) and the worst error of a spec sheet.
Source: Zheleznov, Kozlov, Kuznetsov, Molchanov, Fomichev (2025), "Guaranteeing domains of
SINS instrumental errors" (DOI 10.31857/S0002338825020076), with its misprints corrected.

Conventions (the manual; every module follows it)
-------------------------------------------------

Frames
    ENU: local geographic frame, axis 1 East, 2 North, 3 Up.
    Model frame (paper: "geographic frame with relatively free azimuth"): equals ENU at
    t = 0 and afterwards does not rotate about the vertical relative to the Earth; it is
    ENU turned about Up by the wander angle ε (model axis 1 = cos ε·E + sin ε·N),
    dε/dt = −V_E tan φ / (R_E + h). Position errors Δr₁, Δr₂, velocity errors and
    attitude errors are in model axes; the circular error ||Δr|| is frame independent.
    Body (instrument) axes: x forward, y up, z right wing (the paper's convention).

Angles and signs
    Heading ψ clockwise from North, pitch ϑ nose-up positive, roll γ right-wing-down
    positive. ``C'`` (body → model frame, ``attitude.body_to_enu`` then
    ``attitude.enu_to_model``) has the body axes as columns, the first
    (sin ψ cos ϑ, cos ψ cos ϑ, sin ϑ). Radians inside; degrees only in files.

Error model (paper 1.1)
    Δf_z = Δf⁰ + Γ f'_z (Γ₁₂ = Γ₁₃ = Γ₃₂ = 0), ν_z = ν⁰ + Θ ω'_z. Parameter order of
    ``standard21``: nu0_1 nu0_2 nu0_3 df0_1 df0_2 df0_3 Gamma_11 Gamma_21 Gamma_22
    Gamma_23 Gamma_31 Gamma_33 Theta_11 Theta_12 Theta_13 Theta_21 Theta_22 Theta_23
    Theta_31 Theta_32 Theta_33. Groups: nu0, df0, Gamma_scale (11, 22, 33),
    Gamma_misalignment (21, 23, 31), Theta_scale, Theta_misalignment; extensions:
    gsens (Kg_i, g-sensitive drift), attitude0 (alpha0_1, alpha0_2, beta0_3).

Units
    SI inside: rad/s (gyro drifts), m/s² (accelerometer biases), 1 (scale factors and
    misalignments, rad). Navigation units at the edges: deg/h, µg ("ug") or m/s², ppm,
    arcsec. Dimensionless scaling (paper 3.1): R* = a (WGS-84 equatorial radius),
    T* = sqrt(a/g_e), κ = D z with D = diag(T*,T*,T*, T*²/R*,…, 1,…,1), ρ* = R/R*,
    N_i = F_i D⁻¹ / R*. Every table column names its unit.

Error equations (default: the complete tangent-linear model of the INS)
    ``equations='complete'`` (:func:`tolsynth.core.errorequations._matrices_complete`): the
    linearisation of the strapdown mechanisation that :mod:`tolsynth.sim.ins` flies (ENU,
    altitude aided),
    state x = (δr_E, δr_N, δV_E, δV_N, φ_E, φ_N, φ_U), C_computed = (I − [φ×]) C::

        δV̇ = f_n × φ + C Δf_z − (2u + Ω) × δV − (2δu + δΩ) × V
        φ̇  = −(u + Ω) × φ + δu + δΩ − C ν_z

    with all three components of f_n, V (incl. V_U) and the latitude/velocity dependence
    of u and Ω; ground self-alignment = linearised TRIAD. Integrated with strapdown
    increments (``step='increments'``): exact body-rotation and velocity increments of
    each interval, implicit trapezoid elsewhere. Outputs are rotated to the model frame:
    Δr₁, Δr₂, ΔV₁, ΔV₂, α₁, α₂ and β₃ = φ_U − tg φ Δr_E/(R_N + h).
    ``equations='paper'`` (alias ``'corrected'``): the paper's (1.2) with y = (Δr₁, Δr₂,
    δV₁, δV₂, α₁, α₂, β₃), corrected (E1–E4): δV̇₁ = −g α₂ + 2u'₃ δV₂ − V'₂ ν₃ + Δf₁,
    δV̇₂ = g α₁ − 2u'₃ δV₁ + V'₁ ν₃ + Δf₂ (E2), ν = −C'ν_z, Δf = C'Δf_z, alignment (1.4)
    with the total errors (E4) and β₃(0) = ν₁/(u cos φ) + Δf₁ tg φ / g (E3); right in
    norm (FᵀF ≈ 1 %) but 7–15 % off in weak directions of z, where it neglects the
    horizontal specific force × azimuth error and replaces f_U by g.
    ``equations='printed'`` reproduces the paper as printed, for comparison only.

Array shapes
    Trajectory arrays: (n,) or (n, 3). Maps of one trajectory: ``F``, ``N``, ``V``
    (n, 2, m), ``A`` (n, 3, m). A :class:`~tolsynth.core.maps.MapSet` stacks E epochs of many
    trajectories: ``N`` (E, 2, m), ``t`` (E,), ``traj`` (E,). Sign patterns of the box
    problem: (E, P, m). Epoch 0 is the first row of a trajectory file.

Guarantees
    A result is reported as *guaranteed* only after an exact NumPy check (independent of
    the solver) of every epoch of every trajectory up to the horizon — not only of the
    ``stride_s`` grid the constraints were generated on (the pipeline re-solves on all
    epochs when an epoch between grid points violates the tolerance). The box check is
    exact through the sign patterns of the 2-D zonotopes N_i·box. And it must hold for the
    nonlinear INS, not only for its linearisation (:mod:`tolsynth.synth.linearity`): results stay
    inside the linear model's validity limits (``ErrorModel.validity_caps``: 0.1 deg/h,
    1 mg, 1000 ppm, 1 mrad) and every result's extreme points (ball tangent point, box
    binding vertex, ellipsoid semi-axis ends, worst-case vertex) are flown through the INS,
    which must stay within the tolerance to the linear model's accuracy (1 %).

Verification
    :mod:`tolsynth.sim.ins` is a nonlinear strapdown INS (altitude aided, self-aligned at rest
    from its own corrupted sensors) that integrates exact per-interval increments of the
    trajectory; central finite differences of it agree with the complete linear maps to
    0.02 % in FᵀF and within [0.9998, 1.0002] in amplitude in every direction carrying
    ≥ 0.1 % of the strongest response, and the error-free run reproduces the trajectory to
    round-off.

Modules (layers, lowest first; a module imports only from its own layer or below)
    base: errors, outputs, limits.
    core: earth, attitude, units, errormodel, readers, trajectory, increments, maps.
    io: adsb.  sim: flights, ins (the reference; imports nothing it verifies).
    synth: requirements, zonotope, objectives, solve, checks, certify, linearity, results,
    geometry, verdicts.  compute: source, reduce, engine (the per-chunk reductions of a
    streamed solve; LocalEngine, DaskEngine).  viz: plots, report.  app: problem, inputs,
    tasks, fleet, pipeline (answers, figures, console, runrecord), solution, commands,
    cli (cliparser).

Python API (a flat namespace, python-control style)
    ``tolsynth.solve(problem, out=None, *, engine=None, progress=False) -> Solution``;
    ``tolsynth.load_problem(path) -> Problem`` and ``Problem.with_spec(scale=…)`` /
    ``with_tolerance(radius_m=…)`` for trade studies; the result classes (``BallResult``,
    ``BoxResult``, ``WorstCaseResult``, ``EllipsoidResult``, ``TightenResult``,
    ``Certificate``), the requirements (``CircularTolerance`` …) and the errors
    (``InputError``, ``ProblemError``, ``SolverError`` …) are all ``tolsynth.<Name>``.
    summary.json's contract is the JSON Schema ``tolsynth/schema/summary.schema.json``
    (:func:`summary_schema`).
"""

__version__ = "0.1.0"

import importlib as _importlib

#: Public names and the module each lives in, imported on first use (PEP 562): importing
#: ``tolsynth`` (e.g. for ``tolsynth --help``) does not load NumPy, SciPy or pandas.
_LAZY = {
    # the entry point and its problem
    "solve": "tolsynth.app.solution", "Solution": "tolsynth.app.solution",
    "load_problem": "tolsynth.app.problem", "default_problem": "tolsynth.app.problem",
    "Problem": "tolsynth.app.problem",
    # results
    "BallResult": "tolsynth.synth.results", "BoxResult": "tolsynth.synth.results",
    "WorstCaseResult": "tolsynth.synth.results", "EllipsoidResult": "tolsynth.synth.results",
    "Certificate": "tolsynth.synth.results", "TightenResult": "tolsynth.synth.tighten",
    "Verdict": "tolsynth.synth.verdicts",
    # requirements, models, maps, trajectories, spec sheets
    "CircularTolerance": "tolsynth.synth.requirements",
    "SquareTolerance": "tolsynth.synth.requirements",
    "VelocityTolerance": "tolsynth.synth.requirements",
    "AttitudeTolerance": "tolsynth.synth.requirements",
    "ErrorModel": "tolsynth.core.errormodel", "MapSet": "tolsynth.core.maps",
    "Maps": "tolsynth.core.maps", "compute_maps": "tolsynth.core.maps",
    "compute_maps_many": "tolsynth.core.maps", "Trajectory": "tolsynth.core.trajectory",
    "SpecSheet": "tolsynth.core.specsheet", "read_spec_sheet": "tolsynth.core.specsheet",
    "summary_schema": "tolsynth.schema",
    # errors
    "TolsynthError": "tolsynth.errors", "InputError": "tolsynth.errors",
    "ProblemError": "tolsynth.errors", "UnitError": "tolsynth.errors",
    "TrajectoryError": "tolsynth.errors", "SolverError": "tolsynth.errors",
    "InfeasibleError": "tolsynth.errors", "UnboundedError": "tolsynth.errors",
}

__all__ = sorted(_LAZY) + ["__version__"]


def __getattr__(name: str) -> object:
    """``tolsynth.ErrorModel`` and the other public names, imported when first used."""
    if name in _LAZY:
        value = getattr(_importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'tolsynth' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))

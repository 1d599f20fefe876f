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

Error equations (paper 1.2, corrected; NOTES §3)
    y = (Δr₁, Δr₂, δV₁, δV₂, α₁, α₂, β₃), ẏ = A(t) y + G(t) z, with
    δV̇₁ = −g α₂ + 2u'₃ δV₂ − V'₂ ν₃ + Δf₁ and δV̇₂ = g α₁ − 2u'₃ δV₁ + V'₁ ν₃ + Δf₂
    (E2), ν = −C'ν_z, Δf = C'Δf_z. Ground self-alignment (1.4) with the *total* sensor
    errors at t = 0 (E4) and β₃(0) = ν₁/(u cos φ) + Δf₁ tg φ / g (E3).
    ``equations='printed'`` reproduces the paper as printed, for comparison only.

Array shapes
    Trajectory arrays: (n,) or (n, 3). Maps of one trajectory: ``F``, ``N``, ``V``
    (n, 2, m), ``A`` (n, 3, m). A :class:`~tolsynth.maps.MapSet` stacks E epochs of many
    trajectories: ``N`` (E, 2, m), ``t`` (E,), ``traj`` (E,). Sign patterns of the box
    problem: (E, P, m). Epoch 0 is the first row of a trajectory file.

Guarantees
    A result is reported as *guaranteed* only after an exact NumPy check (independent of
    the solver) of every epoch of every trajectory up to the horizon — not only of the
    ``stride_s`` grid the constraints were generated on (the pipeline re-solves on all
    epochs when an epoch between grid points violates the tolerance). The box check is
    exact through the sign patterns of the 2-D zonotopes N_i·box.

Verification
    :mod:`tolsynth.ins` is a nonlinear strapdown INS (altitude aided, self-aligned at rest
    from its own corrupted sensors) that integrates exact per-interval increments of the
    trajectory; central finite differences of it agree with the linear maps to ~1 % in
    FᵀF, and the error-free run reproduces the trajectory to round-off.

Modules
    earth, attitude, units, errormodel, trajectory, flights, adsb, maps, ins,
    requirements, zonotope, solve, results, plots, report, problem, pipeline, cli, errors.
"""

__version__ = "0.1.0"

from .errormodel import ErrorModel  # noqa: E402
from .errors import TolsynthError  # noqa: E402
from .maps import Maps, MapSet, compute_maps, compute_maps_many  # noqa: E402
from .trajectory import Trajectory  # noqa: E402

__all__ = ["ErrorModel", "MapSet", "Maps", "Trajectory", "TolsynthError", "compute_maps",
           "compute_maps_many", "__version__"]

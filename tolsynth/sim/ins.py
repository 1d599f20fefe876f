"""Nonlinear strapdown INS: the ground truth for the linear error model.

:func:`fly` runs a full nonlinear strapdown mechanisation along a :class:`Trajectory` whose
``f_body`` / ``omega_body`` are the TRUE IMU (body axes x forward, y up, z right wing;
specific force and absolute angular rate). The INS's sensors are corrupted by constant
instrument errors z (paper 1.1)::

    f'_z = f_z + Δf_z,   Δf_z = Δf⁰ + Γ f_z,
    ω'_z = ω_z + ν_z,    ν_z  = ν⁰ + Θ ω_z.

The paper writes Γ f'_z and Θ ω'_z with the *measured* quantities; the difference is of
second order in z (Γ Δf_z, Θ ν_z) and cancels in central differences, so the true f, ω
are used here.

Mechanisation (ENU navigation frame, WGS-84 via :mod:`tolsynth.core.earth`), per run:

    dφ/dt = V_N / (R_M + h),       dλ/dt = V_E / ((R_N + h) cos φ),
    dV/dt = C f' − (2u + Ω) × V + g,           g = (0, 0, −g(φ, h)),
    dC/dt = C [ω'×] − [(u + Ω)×] C,            C: body → ENU,

with u the Earth rate and Ω the transport rate (both in ENU). The vertical channel is
AIDED: h and V_U are taken from the trajectory (the paper assumes zero vertical-channel
errors), so only V_E, V_N are integrated. All K runs of a batch z (K, m) are integrated
together (one Python loop over epochs). Two integration schemes (``interp``):

**'increments' (default).** Real strapdown sensors deliver *increments* (integrated
rate and integrated specific force over the sampling interval), not instantaneous
values, and the attitude/velocity samples of a trajectory determine the true increments
EXACTLY, whatever the body did between the epochs. Per interval [t_k, t_{k+1}]:

* body rotation relative to inertial space, C_ib(t_{k+1}) = C_ib(t_k) exp([Δφ_k×]):
  exp([Δφ_k×]) = C(t_k)ᵀ exp([Δθ_n,k×]) C(t_{k+1}), C = ``traj.c_body_to_enu()`` and
  Δθ_n,k the rotation of the ENU frame (u + Ω along the true trajectory, ≲ 1.5e-4 rad/s):
  trapezoid + coning term (Δt²/12) w_k × w_{k+1} (:func:`_frame_increment`);
* velocity increment due to specific force, Δv_f,k = ∫ C f dt
  = V(t_{k+1}) − V(t_k) + ∫[(2u + Ω) × V − g] dt (smooth terms by trapezoid).

The corrupted INS then propagates, fully nonlinear in its attitude, velocity and position
errors::

    C_c(t_{k+1}) = exp(−[Δθ_c×]) C_c(t_k) exp([Δφ'_k×]),
    V_c(t_{k+1}) = V_c(t_k) + R̄ Δv_f,k + ½Δt (C_c Δf_z|_k + C_c Δf_z|_{k+1})
                   − ½Δt ([(2u + Ω) × V − g]_c,k + […]_c,k+1),
    φ_c, λ_c:  true increment + trapezoid of the (computed − true) rates dφ/dt, dλ/dt,

with Δθ_c the rotation of the COMPUTED ENU frame (its u + Ω at the computed position and
velocity, same formula as Δθ_n), R̄ the re-orthonormalised mean of the exact error
rotation R = C_c Cᵀ at t_k and t_{k+1} (so C_c f' ≈ R C f), and the measured body
increment Δφ'_k = Δφ_k + Δt ν_z(f̄, ω̄) + cone(ω') − cone(ω): ∫ν_z dt from the model at the
interval means f̄ (trapezoid) and ω̄ = (Δφ_k − cone(ω))/Δt (the model is affine in f, ω),
cone(ω) = (Δt²/12) ω_k × ω_{k+1} the coning part of a rotation vector (a gyro integrates
ω; Δφ = ∫ω dt + cone). The terms at t_{k+1} make the step implicit: explicit predictor
(computed − true smooth terms held constant) and one corrector pass (a second pass
changes the FD maps by ~5e-7 relative in FᵀF). Second order in Δt for the (slow) error
dynamics; with z = 0 the INS reproduces the trajectory to round-off (≲ 1e-7 m, 1e-9″ in
1 h, 1-s synthetic and ADS-B flights alike), since every true increment is exact and
the computed smooth terms then equal the true ones. FD maps from 1-s increments agree
with those from a 0.1-s RK4 INS to ~1e-4 in FᵀF.

**'cubic' / 'linear'.** Classical RK4 between epochs on the IMU samples (instantaneous
values at the epochs) interpolated in between, optionally with ``substeps`` RK4 steps per
interval; C is re-orthonormalised after each step. ``'cubic'``: Lagrange through 4
neighbouring samples, error O(Δt⁴); ``'linear'``: O(Δt²). With 1-s samples of a
manoeuvring flight the interpolation error of the body rates during roll-in/out
(coning-like, not cancelled over a ramp) dominates the error-free drift: on
tolsynth.sim.flights 1-h flights it is 0.9–18 km with cubic and 60–165 km with linear
interpolation, versus 0.5–1.2 m for the same flights sampled at 0.1 s. For
finite-difference maps this is a common-mode error (it moves the point of linearisation):
FD maps from the 1-s cubic INS agree with those from a 0.1-s INS to ≲ 1 % in FᵀF, the
linear interpolation ones only to 5–9 %. ``substeps`` applies to these modes only.

Alignment: ``'ground'`` = self-alignment at rest at t = 0 from the corrupted sensors by
TRIAD (up = f'/|f'|, north along the horizontal part of ω', east = north × up); to first
order it reproduces the paper's (1.4) with the total errors (corrections E3, E4).
``'none'`` = perfect initial attitude. Initial position and velocity are true.
Initial-attitude parameters (``alpha0_1``, ``alpha0_2``, ``beta0_3``) rotate the computed
frame at t = 0 after alignment.

Error conventions of :class:`FlightResult` (computed − true):

* position error: horizontal offset of the computed point from the true point, ENU metres
  (exact via ECEF, :func:`earth.horizontal_offset_enu`) and in model-frame axes
  (ENU rotated by the trajectory's wander angle, ``traj.enu_to_model()``);
* velocity error: ΔV = V_computed − V_true, horizontal, model-frame axes;
* total attitude error φ (``phi_err``): rotation vector of the INS's computed navigation
  frame relative to the true ENU frame, C_true C_computedᵀ ≈ I + [φ×], in model-frame
  axes — the error of the INS's heading/pitch/roll outputs. A bias Δf₁ at ground alignment
  tilts the computed vertical by α₂ = Δf₁/g about axis 2.
* the paper's (α₁, α₂, β₃) (``att_err``, comparable with :class:`tolsynth.core.maps.Maps` ``A``):
  α₁, α₂ = φ₁, φ₂ and β₃ = φ₃ − tg φ Δr_E/(R_N + h), the azimuth error relative to the
  geographic frame at the computed position (meridian convergence removed). Checked
  against the linear maps: after this correction A agrees to 5e-5 (φ₃ itself differs by 6%).
* the velocity error ΔV compares components: computed (in the ENU frame at the computed
  position) − true. It differs from δV + β₃ × V' (paper) by the same meridian-convergence
  rotation, tg φ Δr_E/(R_N + h) × V'.

This module is a facade over the modules by concept (every name is re-exported from them):

- :mod:`tolsynth.sim.insflight` — :func:`fly`, :func:`fly_many`, :func:`error_history`,
  :class:`FlightResult` (the computed − true errors);
- :mod:`tolsynth.sim.inssensors` — the corrupted sensors, :func:`triad_alignment` and the
  initial state;
- :mod:`tolsynth.sim.insincrements` — the 'increments' mechanisation (default);
- :mod:`tolsynth.sim.insrk4` — the 'cubic' / 'linear' RK4 schemes;
- :mod:`tolsynth.sim.fdmaps` — :func:`fd_maps`, :class:`FDMaps`, :func:`fd_steps`,
  :func:`finite_difference_maps`, :func:`map_discrepancy`.
"""

from __future__ import annotations

from tolsynth.core.errormodel import ALIGNMENTS
from tolsynth.sim.fdmaps import (
    DEFAULT_KAPPA_STEP,
    FDMaps,
    fd_maps,
    fd_steps,
    finite_difference_maps,
    map_discrepancy,
)
from tolsynth.sim.insflight import (
    INTERPOLATIONS,
    FlightResult,
    _finish,
    _result,
    error_history,
    fly,
    fly_many,
)
from tolsynth.sim.insincrements import (
    _CORRECTOR_PASSES,
    _fly_increments,
    _IncrementInputs,
    _increments_inputs,
    _increments_loop,
    _pos_rates,
    _small_rotation,
    _state_terms,
)
from tolsynth.sim.insrk4 import _derivatives, _fly_rk4, _interp_weights, _start
from tolsynth.sim.inssensors import _as_batch, _check_noise, _setup, triad_alignment

__all__ = ["ALIGNMENTS", "fly", "fly_many", "error_history", "FlightResult", "INTERPOLATIONS",
           "triad_alignment", "fd_maps", "fd_steps", "finite_difference_maps",
           "map_discrepancy", "FDMaps", "DEFAULT_KAPPA_STEP", "_CORRECTOR_PASSES",
           "_IncrementInputs", "_as_batch", "_check_noise", "_derivatives", "_finish",
           "_fly_increments", "_fly_rk4", "_increments_inputs", "_increments_loop",
           "_interp_weights", "_pos_rates", "_result", "_setup", "_small_rotation",
           "_start", "_state_terms"]

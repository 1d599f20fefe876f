"""Linear error maps: closed-form static behaviour, alignment equilibria, options, shapes."""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import static_trajectory
from tolsynth.core import earth
from tolsynth.core.errormodel import ErrorModel
from tolsynth.core.maps import MapSet, compute_maps, compute_maps_many
from tolsynth.errors import AlignmentError, InputError


def _body(traj, v_enu):
    """Body-axis vector whose ENU image at t = 0 is ``v_enu``."""
    return traj.c_body_to_enu()[0].T @ np.asarray(v_enu, float)


def test_schuler_closed_form_unaligned(static45):
    """North accelerometer bias b, perfect initial attitude, at rest:
    ||Δr(t)|| = (b/ω_s²)(1 − cos ω_s t), ω_s² = g/R. The Earth-rate (Foucault) coupling turns
    the error's direction; its effect on the amplitude is of order (u/ω_s)² ≈ 0.4%."""
    model = ErrorModel.named("biases")
    mp = compute_maps(static45, model, alignment="none")
    b = 1e-4
    z = np.zeros(6)
    z[3:] = _body(static45, [0.0, b, 0.0])
    dr = np.linalg.norm(mp.F @ z, axis=1)
    g = float(earth.gravity(static45.lat[0], static45.alt[0]))
    r_e, r_n = earth.principal_radii(static45.lat[0], static45.alt[0])
    ws = np.sqrt(g / r_n)
    pred = b / ws**2 * (1.0 - np.cos(ws * mp.t))
    big = pred > 0.2 * pred.max()
    assert np.max(np.abs(dr[big] - pred[big]) / pred[big]) < 0.01


@pytest.mark.parametrize("lat", [10.0, 45.0, 70.0])
def test_ground_alignment_equilibrium(lat):
    """After self-alignment at rest an east accelerometer bias and an east gyro drift are in
    equilibrium (α₂ = Δf₁/g, β₃ = ν₁/(u cos φ) + Δf₁ tg φ/g, paper 1.4): no position error.
    A north bias is not (α̇₂ = u₃ Δf₂ / g ≠ 0) and must move the position."""
    traj = static_trajectory(lat_deg=lat, heading_deg=57.0, pitch_deg=3.0, roll_deg=-2.0)
    model = ErrorModel.named("biases")
    mp = compute_maps(traj, model, alignment="ground")
    z = np.zeros(6)
    z[:3] = -_body(traj, [1e-7, 0.0, 0.0])        # ν = −C'ν_z: east drift 1e-7 rad/s
    z[3:] = _body(traj, [1e-4, 0.0, 0.0])         # east accelerometer bias
    resting = np.abs(mp.F @ z).max()
    z_north = np.zeros(6)
    z_north[3:] = _body(traj, [0.0, 1e-4, 0.0])
    moving = np.abs(mp.F @ z_north).max()
    assert moving > 1.0
    assert resting < 1e-6 * moving + 1e-6


def test_euler_converges_to_heun(static45):
    """Both steps converge to the same maps; Heun is second order, Euler first order."""
    model = ErrorModel.named("biases")
    fine = compute_maps(static_trajectory(dt=0.25), model, alignment="none")
    ref = fine.F[::4]
    errs = {}
    for step in ("euler", "heun"):
        for dt in (1.0, 2.0):
            mp = compute_maps(static_trajectory(dt=dt), model, alignment="none", step=step)
            errs[step, dt] = np.abs(mp.F - ref[::int(dt)]).max() / np.abs(ref).max()
    assert errs["heun", 1.0] < errs["euler", 1.0] / 10
    assert 1.6 < errs["euler", 2.0] / errs["euler", 1.0] < 2.4       # first order
    assert errs["heun", 2.0] / errs["heun", 1.0] > 3.0               # second order


def test_shapes_and_scaling(static45):
    model = ErrorModel.named("standard21")
    mp = compute_maps(static45, model)
    n = static45.n
    assert mp.F.shape == (n, 2, 21) and mp.N.shape == (n, 2, 21)
    assert mp.V.shape == (n, 2, 21) and mp.A.shape == (n, 3, 21)
    np.testing.assert_allclose(mp.N * earth.R_STAR * model.scale, mp.F)
    assert np.all(mp.F[0] == 0.0)
    pos = compute_maps(static45, model, outputs="position")
    np.testing.assert_array_equal(pos.F, mp.F)
    with pytest.raises(InputError, match="outputs='all'"):
        _ = pos.V


def test_many_equals_single_with_different_lengths():
    model = ErrorModel.named("biases")
    a, b = static_trajectory(duration_s=600), static_trajectory(duration_s=900, lat_deg=-30)
    many = compute_maps_many([a, b], model, chunk=100)
    for traj, mp in zip([a, b], many, strict=True):
        single = compute_maps(traj, model)
        np.testing.assert_allclose(mp.F, single.F, rtol=1e-12, atol=1e-9)
        assert mp.F.shape[0] == traj.n


def test_printed_equations_differ(static45):
    model = ErrorModel.named("standard21")
    a = compute_maps(static45, model, equations="corrected")
    b = compute_maps(static45, model, equations="printed")
    assert np.abs(a.F - b.F).max() > 0.1 * np.abs(a.F).max()


def test_ground_alignment_refused_when_moving(static45):
    from dataclasses import replace
    moving = replace(static45, v_enu=static45.v_enu + np.array([5.0, 0.0, 0.0]))
    with pytest.raises(AlignmentError, match="start at rest"):
        compute_maps(moving, ErrorModel.named("biases"), alignment="ground")
    compute_maps(moving, ErrorModel.named("biases"), alignment="none")


def test_bad_options(static45):
    model = ErrorModel.named("biases")
    for kw in ({"alignment": "sky"}, {"step": "rk9"}, {"equations": "typo"}):
        with pytest.raises(InputError):
            compute_maps(static45, model, **kw)


def test_initial_attitude_parameters_superpose(static45):
    """Linearity: maps with ground alignment = maps without alignment + the response to the
    initial attitude errors (α₁, α₂, β₃)(0) = B z that alignment produces (paper 2.4)."""
    from tolsynth.core.maps import initial_state
    names = list(ErrorModel.named("biases").names) + ["alpha0_1", "alpha0_2", "beta0_3"]
    model = ErrorModel(names)
    ground = compute_maps(static45, model, alignment="ground")
    none = compute_maps(static45, model, alignment="none")
    b = initial_state(static45, ErrorModel.named("biases"), alignment="ground")[4:7]  # (3, 6)
    expected = none.F[:, :, :6] + none.F[:, :, 6:] @ b
    np.testing.assert_allclose(ground.F[:, :, :6], expected, rtol=1e-9,
                               atol=1e-9 * np.abs(expected).max())
    # the attitude parameters themselves are unaffected by the alignment option
    np.testing.assert_allclose(ground.F[:, :, 6:], none.F[:, :, 6:])


def test_mapset_stack_horizon_stride(static45):
    model = ErrorModel.named("biases")
    mp = compute_maps(static45, model)
    ms = MapSet.stack([mp, mp], horizon_s=600.0, stride_s=60.0)
    assert len(ms) == 2 * 11
    assert ms.t.max() == 600.0 and set(ms.traj) == {0, 1}

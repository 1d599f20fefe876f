"""Property tests: attitude matrices and unit conversions."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from tolsynth.core import attitude, units

angles = st.tuples(st.floats(0.0, 2 * math.pi - 1e-9),
                   st.floats(-math.pi / 2 + 1e-3, math.pi / 2 - 1e-3),
                   st.floats(-math.pi + 1e-6, math.pi - 1e-6))


@settings(max_examples=200, deadline=None)
@given(angles)
def test_body_to_enu_is_rotation_and_inverts(a):
    psi, theta, gamma = a
    c = attitude.body_to_enu(psi, theta, gamma)
    np.testing.assert_allclose(c.T @ c, np.eye(3), atol=1e-12)
    assert abs(np.linalg.det(c) - 1.0) < 1e-12
    # first column = forward axis (sin ψ cos ϑ, cos ψ cos ϑ, sin ϑ); y axis up when level
    np.testing.assert_allclose(c[:, 0], [math.sin(psi) * math.cos(theta),
                                         math.cos(psi) * math.cos(theta), math.sin(theta)],
                               atol=1e-12)
    h, p, r = attitude.euler_from_body_to_enu(c)
    dh = (float(h) - psi + math.pi) % (2 * math.pi) - math.pi
    assert abs(dh) < 1e-7 and abs(float(p) - theta) < 1e-7 and abs(float(r) - gamma) < 1e-7


@settings(max_examples=100, deadline=None)
@given(angles)
def test_roll_right_wing_down_and_heading_clockwise(a):
    psi, theta, gamma = a
    c = attitude.body_to_enu(psi, theta, gamma)
    # right wing (body z) goes down (negative Up) for positive roll
    assert math.copysign(1.0, -c[2, 2]) == math.copysign(1.0, math.sin(gamma) * math.cos(theta)) \
        or abs(math.sin(gamma)) < 1e-9
    c90 = attitude.body_to_enu(math.pi / 2, 0.0, 0.0)
    np.testing.assert_allclose(c90[:, 0], [1.0, 0.0, 0.0], atol=1e-15)   # heading 90° = East


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(sorted(units.UNITS)), st.data(),
       st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False))
def test_to_si_from_si_round_trip(dim, data, value):
    unit = data.draw(st.sampled_from(sorted(units.UNITS[dim])))
    si = units.to_si(value, unit, dim)
    assert math.isclose(units.from_si(si, unit, dim), value, rel_tol=1e-12, abs_tol=1e-300)
    text = f"{value!r} {unit}"
    assert math.isclose(units.parse_quantity(text, dim), si, rel_tol=1e-12, abs_tol=1e-300)


def test_known_conversions():
    assert math.isclose(units.parse_quantity("0.01 deg/h", "rate"),
                        0.01 * math.pi / 180 / 3600, rel_tol=1e-15)
    assert math.isclose(units.parse_quantity("50 ug", "acceleration"), 50e-6 * 9.80665)
    assert math.isclose(units.parse_quantity("20 ppm", "ratio"), 20e-6)
    assert math.isclose(units.parse_quantity("10 arcsec", "angle"), 10 * math.pi / 180 / 3600)


@settings(deadline=None)
@given(st.floats(-3.0, 3.0), angles)
def test_model_frame_rotation_and_gyro_heading(wander, a):
    """ENU → model frame is a rotation about Up by the wander angle ε (model axis 1 =
    cos ε E + sin ε N), so body → model is C' = R(ε) C, with gyro heading ψ_g = ψ + ε, and
    the circular error is frame independent."""
    r = attitude.enu_to_model(np.array(wander))
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(r), 1.0)
    np.testing.assert_allclose(r.T @ np.array([1.0, 0.0, 0.0]),
                               [np.cos(wander), np.sin(wander), 0.0], atol=1e-12)
    np.testing.assert_allclose(r[2], [0.0, 0.0, 1.0], atol=1e-15)
    hd, pt, rl = a
    c_model = r @ attitude.body_to_enu(np.array(hd), np.array(pt), np.array(rl))
    np.testing.assert_allclose(c_model, attitude.body_to_enu(np.array(hd + wander),
                                                             np.array(pt), np.array(rl)),
                               atol=1e-12)
    dr = np.array([123.0, -45.0, 0.0])
    assert np.isclose(np.linalg.norm((r @ dr)[:2]), np.linalg.norm(dr[:2]))

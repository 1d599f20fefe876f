"""Integration of the kinematic flight model of :mod:`tolsynth.sim.flights`: the
fourth-order cumulative quadrature, the position/heading integration on a fine grid and
the exact kinematics and IMU at the output epochs (SI: rad, m, m/s, s)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import numpy as np

from tolsynth.core import earth
from tolsynth.core.trajectory import imu_from_rates

__all__ = ["cumulative_integral", "fly_schedule", "assemble_kinematics", "time_grid"]


class Controls(Protocol):
    """Control histories evaluated at times (:class:`tolsynth.sim.flights.Schedule`)."""

    def evaluate(self, key: str, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Value and time derivative of control ``key`` at times ``t`` (n,), SI."""
        ...


def cumulative_integral(f: np.ndarray, h: float) -> np.ndarray:
    """Fourth-order cumulative integral (n,) of samples f (n,) on a uniform grid of step h.

    Interior panels use h/24 (−f₋₁ + 13f₀ + 13f₁ − f₂); the end panels the one-sided
    cubic rules h/24 (9f₀ + 19f₁ − 5f₂ + f₃) and its mirror.
    """
    n = f.shape[0]
    if n < 4:
        return np.concatenate([[0.0], np.cumsum(0.5 * h * (f[1:] + f[:-1]))])
    # h/24 (((−f₋₁ + 13 f₀) + 13 f₁) − f₂) element by element, in two buffers
    panel, work = np.empty(n - 1), np.empty(n - 3)
    inner = panel[1:-1]
    np.multiply(f[1:-2], 13.0, out=inner)
    np.subtract(inner, f[:-3], out=inner)
    np.multiply(f[2:-1], 13.0, out=work)
    np.add(inner, work, out=inner)
    np.subtract(inner, f[3:], out=inner)
    np.multiply(inner, h / 24.0, out=inner)
    panel[0] = h / 24.0 * (9.0 * f[0] + 19.0 * f[1] - 5.0 * f[2] + f[3])
    panel[-1] = h / 24.0 * (9.0 * f[-1] + 19.0 * f[-2] - 5.0 * f[-3] + f[-4])
    out = np.empty(n)
    out[0] = 0.0
    np.cumsum(panel, out=out[1:])
    return out


def fly_schedule(sched: Controls, time: np.ndarray, lat0: float, lon0: float, alt0: float,
                 psi0: float, fine: int) -> dict[str, np.ndarray]:
    """Integrate the kinematic model on a grid ``fine`` times denser than ``time``.

    Parameters
    ----------
    sched
        The control histories (speed m/s, fpa and bank rad).
    time
        Uniform output epochs, shape (n,), in s.
    lat0, lon0, alt0, psi0
        Start latitude, longitude (rad), altitude (m) and heading (rad).
    fine
        Integration substeps per output step.

    Returns
    -------
    dict of str to np.ndarray
        ``lat``, ``lon`` (rad), ``alt`` (m), ``psi`` (track, rad), each shape (n,), and
        ``g0`` (normal gravity at the start, m/s², a 0-d array).
    """
    n = time.shape[0]
    h = float(time[1] - time[0]) / fine
    tf = time[0] + h * np.arange((n - 1) * fine + 1)
    g0 = float(earth.gravity(lat0, 0.0))
    v, _ = sched.evaluate("speed", tf)
    th, _ = sched.evaluate("fpa", tf)
    gam, _ = sched.evaluate("bank", tf)
    v_safe = np.maximum(v, 1.0)
    psi_dot = g0 * runwise(np.tan, gam) / v_safe
    psi = psi0 + cumulative_integral(psi_dot, h)
    alt = alt0 + cumulative_integral(v * runwise(np.sin, th), h)
    cos_th = runwise(np.cos, th)
    vn = v * runwise(np.cos, psi) * cos_th
    ve = v * runwise(np.sin, psi) * cos_th
    lat = _latitude(lat0, vn, alt, h)
    lon = lon0 + cumulative_integral(ve / (_prime_vertical_radius(lat, alt) * np.cos(lat)), h)
    sl = slice(None, None, fine)
    return {"lat": lat[sl], "lon": lon[sl], "alt": alt[sl], "psi": psi[sl], "g0": np.array(g0)}


def runwise(f: Callable[[np.ndarray], np.ndarray], x: np.ndarray) -> np.ndarray:
    """``f(x)`` for an element-wise ``f`` (n,), evaluated once per run of equal consecutive
    values of ``x`` (n,) and repeated along the run: the same bits as ``f(x)``, cheaper
    where ``x`` is piecewise constant (a control between its ramps, the track between
    turns). Falls back to ``f(x)`` when runs are short."""
    n = x.shape[0]
    if n < 2:
        return f(x)
    new = np.empty(n, bool)
    new[0] = True
    np.not_equal(x[1:], x[:-1], out=new[1:])
    start = np.flatnonzero(new)
    if start.shape[0] > n // 4:
        return f(x)
    return np.repeat(f(x[start]), np.diff(np.append(start, n)))


def _prime_vertical_radius(lat: np.ndarray, alt: np.ndarray) -> np.ndarray:
    """R_N + h (n,), element by element exactly as
    :func:`tolsynth.core.earth.principal_radii` computes it (without its R_M)."""
    s2 = np.sin(lat) ** 2
    d = 1.0 - earth.E2 * s2
    return earth.A / np.sqrt(d) + alt


def _meridian_radius(lat: np.ndarray, alt: np.ndarray, out: np.ndarray) -> np.ndarray:
    """R_M + h into ``out`` (n,), element by element exactly as
    :func:`tolsynth.core.earth.principal_radii` computes it (without its R_N); ``lat`` (n,)
    or one value for all."""
    x = np.sin(lat, out=out[: lat.shape[0]])
    np.square(x, out=x)
    np.multiply(x, earth.E2, out=x)
    np.subtract(1.0, x, out=x)
    np.power(x, 1.5, out=x)
    np.divide(earth.A * (1.0 - earth.E2), x, out=x)
    return np.add(x, alt, out=out)


def _latitude(lat0: float, vn: np.ndarray, alt: np.ndarray, h: float) -> np.ndarray:
    """Latitude (n,) [rad] on the fine grid: the fixed point of φ = φ₀ + ∫ V_N / (R_M(φ) + h)
    (fourth-order quadrature), iterated from φ = φ₀ until it moves by < 1e-15 rad (at most
    6 passes). The first pass has φ = φ₀ everywhere: R_M of one sample, the same bits."""
    lat = np.full(vn.shape, lat0)
    work = np.empty(vn.shape)
    for it in range(6):
        rate = _meridian_radius(lat[:1] if it == 0 else lat, alt, work)
        np.divide(vn, rate, out=rate)
        new = cumulative_integral(rate, h)
        np.add(new, lat0, out=new)
        np.subtract(new, lat, out=work)
        done = np.max(np.abs(work, out=work)) < 1e-15
        lat = new
        if done:
            break
    return lat


def assemble_kinematics(sched: Controls, time: np.ndarray, st: dict[str, np.ndarray]
                        ) -> dict[str, np.ndarray]:
    """Exact kinematics and IMU at the output epochs from the integrated state.

    Parameters
    ----------
    sched
        The control histories (speed m/s, fpa, bank and aoa rad).
    time
        Output epochs, shape (n,), in s.
    st
        The output of :func:`fly_schedule` on ``time``.

    Returns
    -------
    dict of str to np.ndarray
        ``v_enu`` (n, 3) m/s, ``heading``, ``pitch``, ``roll`` (n,) rad, ``f_body`` (n, 3)
        m/s², ``omega_body`` (n, 3) rad/s.
    """
    v, v_dot = sched.evaluate("speed", time)
    th, th_dot = sched.evaluate("fpa", time)
    gam, gam_dot = sched.evaluate("bank", time)
    aoa, aoa_dot = sched.evaluate("aoa", time)
    psi = st["psi"]
    psi_dot = float(st["g0"]) * np.tan(gam) / np.maximum(v, 1.0)
    sp, cp, sth, cth = np.sin(psi), np.cos(psi), np.sin(th), np.cos(th)
    e = np.stack([sp * cth, cp * cth, sth], -1)
    de_dpsi = np.stack([cp * cth, -sp * cth, np.zeros_like(th)], -1)
    de_dth = np.stack([-sp * sth, -cp * sth, cth], -1)
    v_enu = v[:, None] * e
    dv = (v_dot[:, None] * e + (v * psi_dot)[:, None] * de_dpsi
          + (v * th_dot)[:, None] * de_dth)
    pitch = th + aoa
    f_body, omega_body = imu_from_rates(st["lat"], st["alt"], v_enu, dv, psi, pitch, gam,
                                        psi_dot, th_dot + aoa_dot, gam_dot)
    return {"v_enu": v_enu, "heading": np.mod(psi, 2.0 * np.pi), "pitch": pitch, "roll": gam,
            "f_body": f_body, "omega_body": omega_body}


def time_grid(duration_s: float, dt: float) -> np.ndarray:
    """Epochs ``0, dt, 2 dt, …`` up to ``duration_s`` (n,), in s; ValueError unless
    ``dt > 0`` and ``duration_s > 2 dt``."""
    if not (dt > 0.0 and duration_s > 2.0 * dt):
        raise ValueError(f"need dt > 0 and duration_s > 2 dt (got dt={dt}, duration_s={duration_s})")
    n = int(np.floor(duration_s / dt + 1e-9)) + 1
    return dt * np.arange(n)

"""Synthetic manoeuvring flights with an exact IMU (seeded, reproducible).

Kinematic model (no wind): airspeed V(t), flight-path angle ϑ(t), bank γ(t) and angle of
attack α(t) are sums of smooth steps ``Δ · S((t − t₀)/τ)`` with the septic smoothstep
S(x) = 35x⁴ − 84x⁵ + 70x⁶ − 20x⁷ (C³: rates and angular accelerations are continuous).
The track turns as a coordinated turn, ψ̇ = g₀ tan γ / V (g₀ = normal gravity at the start
point), so the lateral specific force f_z ≈ 0. Then

    V_ENU = V (sin ψ cos ϑ, cos ψ cos ϑ, sin ϑ),
    ψ = ψ₀ + ∫ψ̇,  h = h₀ + ∫V_U,  φ = φ₀ + ∫V_N/(R_M + h),  λ = λ₀ + ∫V_E/((R_N + h) cos φ)

integrated on a fine grid (step <= 0.05 s) with a fourth-order cumulative quadrature (φ by
fixed-point iteration, which converges to machine precision in a few sweeps because R_M
depends on φ only weakly). Attitude: heading = ψ (track), pitch = ϑ + α, roll = γ.
The IMU is evaluated analytically from the state and its exact time derivatives
(:func:`tolsynth.core.trajectory.imu_from_rates`), not from splines.

A flight: rest on the ground for the alignment, a take-off run, rotation and climb, then a
random sequence of coordinated turns (up to the bank limit), S-turns, climbs, descents,
climbing turns, speed changes and straight legs. Every range and probability of that
sequence is a field of a mission profile (:class:`tolsynth.sim.profiles.Profile`); the
``default`` profile (the generator's original constants): alignment 60–120 s, speeds
0 → 60–250 m/s, altitudes kept >= 500 m above the field after the climb. Ramps last >= ``min_ramp_s``
(8 s) × max(1, dt), so for dt <= 1 the same rng state gives the same flight at any dt:
``generate_flight(rng, dt=0.1)`` sampled every 10th epoch equals the dt = 1 flight to
quadrature accuracy (a 0.1-s RK4 INS reproduces it to ~0.2 m in 30 min; at 1-s steps the
INS's own interpolation of the IMU samples dominates).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tolsynth.core import earth
from tolsynth.core.trajectory import Trajectory, imu_from_rates, write_trajectory
from tolsynth.sim.flightpath import (
    assemble_kinematics,
    cumulative_integral,
    fly_schedule,
    time_grid,
)
from tolsynth.sim.profiles import MANOEUVRES, Profile, resolve_profile

_KEYS = ("speed", "fpa", "bank", "aoa")
# the integration's former private names, now in tolsynth.sim.flightpath
_cumulative, _fly, _assemble, _time_grid = (cumulative_integral, fly_schedule,
                                            assemble_kinematics, time_grid)


def _smoothstep(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Septic smoothstep S(x) on [0, 1] (clipped outside) and its derivative dS/dx."""
    x = np.clip(x, 0.0, 1.0)
    x3 = x**3
    s = x3 * x * (35.0 + x * (-84.0 + x * (70.0 - 20.0 * x)))
    ds = 140.0 * x3 * (1.0 - x) ** 3
    return s, ds


@dataclass
class Schedule:
    """Control histories as sums of smooth steps.

    Keys: ``speed`` (airspeed, m/s), ``fpa`` (flight-path angle, rad), ``bank`` (rad),
    ``aoa`` (angle of attack, rad).

    Attributes
    ----------
    base
        {key: value at t = 0}, SI.
    steps
        {key: list of (t0 in s, duration in s, delta in SI)}, in the order added.
    """

    base: dict[str, float] = field(default_factory=lambda: dict.fromkeys(_KEYS, 0.0))
    steps: dict[str, list[tuple[float, float, float]]] = field(
        default_factory=lambda: {k: [] for k in _KEYS})

    def add(self, key: str, t0: float, duration: float, delta: float) -> float:
        """Add a smooth step (a zero ``delta`` adds nothing).

        Parameters
        ----------
        key
            ``'speed'``, ``'fpa'``, ``'bank'`` or ``'aoa'``.
        t0
            Start of the ramp, in s.
        duration
            Length of the ramp, in s (> 0).
        delta
            Change of the control over the ramp, SI (m/s or rad).

        Returns
        -------
        float
            The end time ``t0 + duration`` of the ramp, in s.
        """
        if delta != 0.0:
            self.steps[key].append((float(t0), float(duration), float(delta)))
        return t0 + duration

    def value_at_end(self, key: str) -> float:
        """The value of ``key`` after all its scheduled changes.

        Parameters
        ----------
        key
            A control key (``'speed'``, ``'fpa'``, ``'bank'``, ``'aoa'``).

        Returns
        -------
        float
            Base value plus every delta, SI (m/s or rad).
        """
        return self.base[key] + sum(d for _, _, d in self.steps[key])

    def evaluate(self, key: str, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Value and time derivative of control ``key`` at times ``t`` (n,).

        u(t) = u₀ + Σ_k Δ_k S((t − t0_k)/τ_k): a step contributes Δ_k once t ≥ t0_k + τ_k
        (S(1) = 1 exactly) and needs S only on the samples inside its ramp, so on sorted
        ``t`` the sum costs O(n + samples inside ramps): the finished steps by a cumulative
        sum of their Δ_k over the sample where each ramp ends, the ramps by one vectorised
        S evaluation of all their samples, scattered with ``bincount``.

        Parameters
        ----------
        key
            A control key (``'speed'``, ``'fpa'``, ``'bank'``, ``'aoa'``).
        t
            Times, shape (n,) (any shape works; unsorted is sorted internally), in s.

        Returns
        -------
        value, rate : np.ndarray
            u(t) in SI (m/s or rad) and du/dt (m/s² or rad/s), each of the shape (n,)
            of ``t``.
        """
        t = np.asarray(t, float)
        val = np.full(t.shape, self.base[key])
        rate = np.zeros(t.shape)
        if not self.steps[key]:
            return val, rate
        if t.ndim != 1 or (t.size > 1 and np.any(np.diff(t) < 0.0)):
            order = np.argsort(t, axis=None, kind="stable")
            v_s, r_s = self.evaluate(key, t.reshape(-1)[order])
            val.reshape(-1)[order] += v_s - self.base[key]
            rate.reshape(-1)[order] = r_s
            return val, rate
        t0, dur, dlt = np.array(self.steps[key]).T          # (K,) each
        n = t.shape[0]
        lo = np.searchsorted(t, t0, side="right")           # first sample with x > 0
        hi = np.maximum(np.searchsorted(t, t0 + dur, side="left"), lo)  # first with x ≥ 1
        # finished steps: Δ_k from sample hi_k on
        val += np.cumsum(np.bincount(hi, weights=dlt, minlength=n + 1)[:n])
        # ramps: every sample lo_k <= j < hi_k of every step k at once
        cnt = hi - lo
        if cnt.sum():
            k = np.repeat(np.arange(t0.shape[0]), cnt)
            j = np.arange(int(cnt.sum())) + np.repeat(lo - (np.cumsum(cnt) - cnt), cnt)
            s, ds = _smoothstep((t[j] - t0[k]) / dur[k])
            val += np.bincount(j, weights=s * dlt[k], minlength=n)
            rate += np.bincount(j, weights=ds * (dlt / dur)[k], minlength=n)
        return val, rate

    def onsets(self) -> np.ndarray:
        """Sorted start and end times of all steps (where higher derivatives jump).

        Returns
        -------
        np.ndarray
            Unique times, shape (k,), in s.
        """
        ts = [x for k in _KEYS for (t0, d, _) in self.steps[k] for x in (t0, t0 + d)]
        return np.unique(np.array(ts, float))


@dataclass
class _Plan:
    rng: np.random.Generator
    sched: Schedule
    bank_limit: float     # rad
    profile: Profile
    min_ramp: float = 8.0  # shortest smooth step [s]
    t: float = 0.0        # planning clock [s]
    speed: float = 0.0    # planned speed after all steps so far [m/s]
    height: float = 0.0   # estimated height above the field [m]
    log: list = field(default_factory=list)

    def uniform(self, lo_hi: tuple[float, float]) -> float:
        return float(self.rng.uniform(lo_hi[0], lo_hi[1]))

    def bank_pick(self) -> float:
        lo = min(np.radians(self.profile.bank_deg[0]), 0.5 * self.bank_limit)
        return float(self.rng.uniform(lo, self.bank_limit)) * float(self.rng.choice([-1.0, 1.0]))

    def roll_time(self, dbank: float) -> float:
        # mean roll rate 3–8 deg/s (peak ≈ 2.19 × mean for the septic smoothstep), and no
        # ramp shorter than min_ramp (≥ 8 samples: 1-s maps and splines resolve it)
        return max(self.min_ramp, abs(dbank) / np.radians(self.uniform(self.profile.roll_rate_dps)))

    def turn(self, t_end: float) -> None:
        b = self.bank_pick()
        rate = earth.GE * np.tan(abs(b)) / self.speed
        hold = min(float(np.radians(self.uniform(self.profile.turn_deg))) / rate,
                   self.profile.turn_max_s)
        t0 = self.t
        t1 = self.sched.add("bank", t0, self.roll_time(b), b) + hold
        self.t = self.sched.add("bank", t1, self.roll_time(b), -b)
        self.log.append(("turn", t0, self.t))

    def s_turn(self, t_end: float) -> None:
        b = self.bank_pick()
        rate = earth.GE * np.tan(abs(b)) / self.speed
        hold = min(float(np.radians(self.uniform(self.profile.s_turn_deg))) / rate,
                   self.profile.s_turn_max_s)
        t0 = self.t
        t = self.sched.add("bank", t0, self.roll_time(b), b) + hold
        lo, hi = self.profile.s_turn_reversals
        for _ in range(int(self.rng.integers(int(lo), int(hi) + 1))):
            b = -b
            t = self.sched.add("bank", t, self.roll_time(2 * b), 2 * b) + hold
        self.t = self.sched.add("bank", t, self.roll_time(b), -b)
        self.log.append(("s-turn", t0, self.t))

    def vertical(self, t_end: float, with_turn: bool = False) -> None:
        p, h = self.profile, self.height
        if h < p.direction_band_m[0]:
            up = True
        elif h > p.direction_band_m[1]:
            up = False
        else:
            up = bool(self.rng.random() < 0.5)
        gamma = np.radians(self.uniform(p.vertical_climb_fpa_deg) if up
                           else -self.uniform(p.vertical_descent_fpa_deg))
        dh = float(self.uniform(p.height_change_m))
        floor, ceiling = p.altitude_band_m
        dh = min(dh, max(ceiling - h, 0.0)) if up else min(dh, max(h - floor, 0.0))
        ramp = max(float(self.uniform(p.fpa_ramp_s)), self.min_ramp)
        if p.strict_band:
            # the shortest climb/descent (5-s hold) gains V sin ϑ (5 s + ramp): no steeper
            # than that reaches dh, so the band is never left
            if dh < 1.0:
                t0 = self.t
                self.t += 2.0 * ramp + 5.0
                self.log.append(("level", t0, self.t))
                return
            s_max = min(dh / (self.speed * (5.0 + ramp)), 1.0)
            gamma = float(np.sign(gamma) * min(abs(gamma), np.arcsin(s_max)))
        hold = max(dh / (self.speed * abs(np.sin(gamma))) - ramp, 5.0)
        t0 = self.t
        t1 = self.sched.add("fpa", t0, ramp, gamma) + hold
        self.t = self.sched.add("fpa", t1, ramp, -gamma)
        self.height += self.speed * np.sin(gamma) * (hold + ramp)
        if with_turn:
            b = self.bank_pick() * p.climbing_turn_bank_factor
            dur = self.roll_time(b)
            # bank only while the flight-path angle is steady (coordinated, f_z ≈ 0)
            mid = max(hold - 2.0 * dur - 4.0, 0.0)
            t2 = self.sched.add("bank", t0 + ramp + 2.0, dur, b) + mid
            self.sched.add("bank", t2, dur, -b)
            self.t = max(self.t, t2 + dur)
        kind = ("climb" if up else "descent") + (" with turn" if with_turn else "")
        self.log.append((kind, t0, self.t))

    def speed_change(self, t_end: float) -> None:
        target = self.uniform(self.profile.cruise_speed_mps)
        dv = target - self.speed
        dur = max(abs(dv) / self.uniform(self.profile.speed_accel_mps2), 2.0 * self.min_ramp)
        t0 = self.t
        self.t = self.sched.add("speed", t0, dur, dv)
        self.speed = target
        self.log.append(("speed", t0, self.t))

    def straight(self, t_end: float) -> None:
        t0 = self.t
        self.t += self.uniform(self.profile.straight_s)
        self.log.append(("straight", t0, self.t))


def _plan_flight(rng: np.random.Generator, duration: float, bank_limit: float,
                 aoa: float, min_ramp: float, profile: Profile) -> tuple[Schedule, list, float]:
    p = profile
    sched = Schedule()
    plan = _Plan(rng, sched, bank_limit, p, min_ramp)
    rot = max(8.0, min_ramp)
    t_align = plan.uniform(p.align_s)
    plan.log.append(("rest", 0.0, t_align))
    # take-off run: 0 → rotation speed with a smooth acceleration (peak ≈ 2–4 m/s²)
    v_rot = plan.uniform(p.rotation_speed_mps)
    t_rot = sched.add("speed", t_align, plan.uniform(p.takeoff_run_s), v_rot)
    plan.log.append(("takeoff-run", t_align, t_rot))
    # rotation and climb, accelerating to the climb speed
    gamma = np.radians(plan.uniform(p.climb_fpa_deg))
    v_climb = plan.uniform(p.climb_speed_mps)
    sched.add("fpa", t_rot, rot, gamma)
    sched.add("aoa", t_rot, rot, aoa)
    t_acc = sched.add("speed", t_rot + 5.0, plan.uniform(p.climb_accel_s), v_climb - v_rot)
    dh = plan.uniform(p.initial_climb_m)
    v_mean = 0.5 * (v_rot + v_climb)
    if p.strict_band:    # reach dh: solve for the hold with the speed history as scheduled
        hold = _climb_hold(sched, t_rot, rot, gamma, dh, t_acc - t_rot)
    else:
        hold = max(dh / (v_mean * np.sin(gamma)) - rot, t_acc - t_rot)
    t_lvl = sched.add("fpa", t_rot + rot + hold, rot, -gamma)
    plan.log.append(("climb", t_rot, t_lvl))
    plan.t, plan.speed = t_lvl, v_climb
    plan.height = (_height_gain(sched, t_rot, t_lvl + rot) if p.strict_band
                   else v_mean * np.sin(gamma) * (hold + rot))
    probs = np.array(p.mix)
    if abs(probs.sum() - 1.0) > 1e-12:
        probs = probs / probs.sum()
    while plan.t < duration - 30.0:
        plan.t += plan.uniform(p.gap_s)
        kind = MANOEUVRES[int(rng.choice(len(MANOEUVRES), p=probs))]
        if kind == "turn":
            plan.turn(duration)
        elif kind == "s_turn":
            plan.s_turn(duration)
        elif kind == "vertical":
            plan.vertical(duration)
        elif kind == "climbing_turn":
            plan.vertical(duration, with_turn=True)
        elif kind == "speed":
            plan.speed_change(duration)
        else:
            plan.straight(duration)
    return sched, plan.log, t_align


def _height_gain(sched: Schedule, t0: float, t1: float) -> float:
    """∫ V sin ϑ dt [m] over [t0, t1] of the schedule (0.1-s fourth-order quadrature)."""
    n = max(int(np.ceil((t1 - t0) / 0.1)), 4)
    t = np.linspace(t0, t1, n + 1)
    v, _ = sched.evaluate("speed", t)
    th, _ = sched.evaluate("fpa", t)
    return float(cumulative_integral(v * np.sin(th), (t1 - t0) / n)[-1])


def _climb_hold(sched: Schedule, t_rot: float, rot: float, gamma: float, dh: float,
                min_hold: float) -> float:
    """Hold [s] at ϑ = gamma of the initial climb (pitch ramps of ``rot`` s at both ends)
    that gains ``dh`` [m] with the speed as scheduled, and >= ``min_hold`` (the end of the
    acceleration, after which the speed is constant: a longer hold adds V sin γ per s)."""
    trial = Schedule(base=dict(sched.base), steps={k: list(v) for k, v in sched.steps.items()})
    trial.add("fpa", t_rot + rot + min_hold, rot, -gamma)
    gain_min = _height_gain(trial, t_rot, t_rot + 2.0 * rot + min_hold)
    v_climb = sched.value_at_end("speed")
    return min_hold + max(dh - gain_min, 0.0) / (v_climb * np.sin(gamma))


def generate_flight(rng: np.random.Generator, duration_s: float = 3600.0, dt: float = 1.0,
                    lat_deg: float | None = None, lon_deg: float | None = None,
                    heading_deg: float | None = None, bank_limit_deg: float | None = None,
                    name: str = "synthetic", alt_m: float | None = None,
                    aoa_deg: float = 0.0, min_ramp_s: float = 8.0,
                    profile: Profile | str = "default") -> Trajectory:
    """One seeded manoeuvring flight of a mission profile, with an exact IMU.

    See the module docstring and :mod:`tolsynth.sim.profiles`. Keywords left None are
    drawn from the profile's boxes.

    Parameters
    ----------
    rng
        Drives every random choice (same state → identical arrays).
    duration_s
        Flight length, in s; output epochs every ``dt`` from 0 to ``duration_s``, the
        first ``profile.align_s`` seconds at rest (ground alignment).
    dt
        Output sampling step, in s (> 0, ``duration_s > 2 dt``).
    lat_deg, lon_deg
        Start latitude (within ±75) and longitude, in degrees.
    heading_deg
        Initial heading ψ₀, in degrees.
    bank_limit_deg
        Largest bank, in degrees, in (0, 85); replaces the upper end of the profile's
        ``bank_deg``.
    name
        The trajectory's name.
    alt_m
        Field elevation, in m.
    aoa_deg
        Angle of attack added to the pitch after rotation (pitch = ϑ + α), in degrees.
    min_ramp_s
        Shortest smooth step of bank, flight-path angle and speed, in s (times
        max(1, dt)); longer ramps are easier for 1-s integrators (a 1-s RK4 INS on the
        exact IMU drifts ~ (8 s / ramp)⁵).
    profile
        A :class:`~tolsynth.sim.profiles.Profile` or a name of
        :data:`~tolsynth.sim.profiles.PROFILES` (``"default"``: the original generator).

    Returns
    -------
    Trajectory
        n = floor(duration_s/dt) + 1 epochs; ``meta`` holds the manoeuvre log, the step
        onsets, the :class:`Schedule` and the profile.

    Raises
    ------
    ValueError
        ``dt``/``duration_s``, latitude or bank limit out of range.
    """
    p = resolve_profile(profile)
    lat0 = np.radians(float(rng.uniform(*p.lat_deg)) if lat_deg is None else float(lat_deg))
    lon0 = np.radians(float(rng.uniform(*p.lon_deg)) if lon_deg is None else float(lon_deg))
    psi0 = np.radians(float(rng.uniform(*p.heading_deg)) if heading_deg is None
                      else float(heading_deg))
    alt0 = float(rng.uniform(*p.field_elevation_m)) if alt_m is None else float(alt_m)
    bank_limit_deg = p.bank_deg[1] if bank_limit_deg is None else float(bank_limit_deg)
    if abs(lat0) > np.radians(75.0) + 1e-12:
        raise ValueError(f"lat_deg must be within ±75 (got {np.degrees(lat0):g})")
    if not 0.0 < bank_limit_deg < 85.0:
        raise ValueError(f"bank_limit_deg must be in (0, 85) (got {bank_limit_deg:g})")
    sched, log, t_align = _plan_flight(rng, float(duration_s), np.radians(bank_limit_deg),
                                       np.radians(aoa_deg),
                                       float(min_ramp_s) * max(1.0, float(dt)), p)
    time = time_grid(float(duration_s), float(dt))
    fine = max(4, int(np.ceil(dt / 0.05 - 1e-9)))
    st = fly_schedule(sched, time, lat0, lon0, alt0, psi0, fine)
    out = assemble_kinematics(sched, time, st)
    lon = (st["lon"] + np.pi) % (2.0 * np.pi) - np.pi
    meta = {"generator": "tolsynth.sim.flights.generate_flight", "alignment_s": t_align,
            "bank_limit_deg": float(bank_limit_deg), "aoa_deg": float(aoa_deg),
            "manoeuvres": log, "onsets": sched.onsets(), "schedule": sched, "profile": p}
    return Trajectory(time=time, lat=st["lat"], lon=lon, alt=st["alt"], v_enu=out["v_enu"],
                      heading=out["heading"], pitch=out["pitch"], roll=out["roll"],
                      f_body=out["f_body"], omega_body=out["omega_body"], name=name,
                      source=None, imu_source="given", meta=meta)


def generate_set(count: int, seed: int, duration_s: float = 3600.0, dt: float = 1.0,
                 profile: Profile | str = "default", **kw: object) -> list[Trajectory]:
    """``count`` i.i.d. flights of a profile, named ``synthetic_000`` ….

    Flight k is :func:`generate_member` (seed, k, ...), so it does not depend on ``count``.

    Parameters
    ----------
    count
        Number of flights.
    seed
        Seed of the set.
    duration_s
        Flight length, in s.
    dt
        Sampling step, in s.
    profile
        A :class:`~tolsynth.sim.profiles.Profile` or a profile name.
    **kw
        Further keywords of :func:`generate_flight` (latitudes, headings, manoeuvres vary
        unless fixed there).

    Returns
    -------
    list of Trajectory
        The flights, k = 0 … count − 1.
    """
    return [generate_member(seed, k, duration_s, dt, profile=profile, **kw)
            for k in range(int(count))]


def generate_member(seed: int, k: int, duration_s: float = 3600.0, dt: float = 1.0,
                    profile: Profile | str = "default", **kw: object) -> Trajectory:
    """Flight k of the set ``seed`` of mission profile ``profile``.

    Seeded by child k of SeedSequence(seed) (``SeedSequence(seed, spawn_key=(k,))``): every
    (seed, k) has its own, statistically independent random stream, so the flights are
    independent and identically distributed across the index k and across seeds (flight
    k of seed s and flight j of seed r are independent draws from the same profile
    whenever (s, k) ≠ (r, j)); flight k does not depend on how many flights are made. With
    dt ≤ 1 s the manoeuvres do not depend on dt: the same flight can be had on a finer grid
    (used to give the nonlinear INS densely sampled IMU data for verification).

    Parameters
    ----------
    seed
        Seed of the set.
    k
        Index of the flight in the set (≥ 0).
    duration_s
        Flight length, in s.
    dt
        Sampling step, in s.
    profile
        A :class:`~tolsynth.sim.profiles.Profile` or a profile name.
    **kw
        Further keywords of :func:`generate_flight`.

    Returns
    -------
    Trajectory
        The flight, named ``synthetic_<kkk>``.
    """
    ss = np.random.SeedSequence(int(seed), spawn_key=(int(k),))
    return generate_flight(np.random.default_rng(ss), duration_s=duration_s, dt=dt,
                           name=f"synthetic_{int(k):03d}", profile=profile,
                           **kw)  # type: ignore[arg-type]


def write_set(trajs: list[Trajectory], directory: str | Path) -> list[Path]:
    """Write each trajectory to ``directory/<name>.csv`` in the contract format.

    Parameters
    ----------
    trajs
        The trajectories (unique names).
    directory
        Output directory, created if missing; existing files of the same name are replaced.

    Returns
    -------
    list of Path
        The files written, in the order of ``trajs``.
    """
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    return [write_trajectory(t, d / f"{t.name}.csv") for t in trajs]


def generate_static(duration_s: float = 3600.0, dt: float = 1.0, lat_deg: float = 45.0,
                    heading_deg: float = 0.0, lon_deg: float = 0.0, alt_m: float = 0.0,
                    pitch_deg: float = 0.0, roll_deg: float = 0.0,
                    name: str = "static") -> Trajectory:
    """A vehicle at rest for ``duration_s``: f_body = Cᵀ(0, 0, g), ω_body = Cᵀ u.

    Parameters
    ----------
    duration_s
        Length, in s.
    dt
        Sampling step, in s.
    lat_deg, lon_deg
        Position, in degrees.
    heading_deg, pitch_deg, roll_deg
        Constant attitude, in degrees.
    alt_m
        Altitude, in m.
    name
        The trajectory's name.

    Returns
    -------
    Trajectory
        Epochs every ``dt`` from 0 to ``duration_s``, zero velocity, exact IMU.
    """
    time = time_grid(float(duration_s), float(dt))
    n = time.shape[0]
    full = np.full
    lat = full(n, np.radians(lat_deg))
    alt = full(n, float(alt_m))
    heading, pitch, roll = (full(n, np.radians(a)) for a in (heading_deg, pitch_deg, roll_deg))
    zeros = np.zeros((n, 3))
    f_body, omega_body = imu_from_rates(lat, alt, zeros, zeros, heading, pitch, roll,
                                        zeros[:, 0], zeros[:, 0], zeros[:, 0])
    return Trajectory(time=time, lat=lat, lon=full(n, np.radians(lon_deg)), alt=alt,
                      v_enu=zeros.copy(), heading=heading, pitch=pitch, roll=roll,
                      f_body=f_body, omega_body=omega_body, name=name, imu_source="given",
                      meta={"generator": "tolsynth.sim.flights.generate_static"})

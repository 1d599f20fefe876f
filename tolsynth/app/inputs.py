"""Inputs of a solve: the problem's flights (validated against its horizon and stride) and
its requirement objects, a parameter dict as a vector, and one combination flown through
the nonlinear INS. Shared by :mod:`tolsynth.app.pipeline` and :mod:`tolsynth.app.commands`.
"""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING, Any

import numpy as np

from tolsynth.app.problem import Problem
from tolsynth.core.errormodel import ErrorModel
from tolsynth.core.maps import select_epochs
from tolsynth.errors import ProblemError

if TYPE_CHECKING:
    from tolsynth.core.trajectory import Trajectory

__all__ = ["load_flights", "check_epochs", "build_requirements", "si_vector",
           "fly_combination", "progress_bar"]


def progress_bar(total: int, desc: str, quiet: bool, unit: str = "") -> Any:
    """Progress on stderr (:func:`tolsynth.progress.progress`): a tqdm bar on a terminal,
    plain log lines otherwise, nothing when ``quiet``."""
    from tolsynth.progress import progress

    return progress(total, desc, quiet=quiet, unit=unit, stream=sys.stderr)


def load_flights(problem: Problem, quiet: bool = True) -> list:
    """The problem's trajectories (synthetic set or files), validated against the horizon.

    Files: one flight per file, or many per multi-flight Parquet file
    (:func:`tolsynth.core.trajset.list_flights`, the same flights in the same order as the
    compute engine's :class:`~tolsynth.compute.source.FlightSource`).

    Parameters
    ----------
    problem
        The problem ([trajectories] and [tolerance] horizon).
    quiet
        False: progress of reading the files on stderr.

    Returns
    -------
    list of Trajectory
        The flights, in flight order.

    Raises
    ------
    ProblemError
        A flight shorter than ``horizon_s`` (and the trajectory readers' errors).
    """
    ts = problem.trajectories
    if ts.synthetic:
        from tolsynth.sim.flights import generate_set

        trajs = generate_set(int(ts.count or 1), int(ts.seed or 0),
                             duration_s=float(ts.duration_s or 0.0), dt=float(ts.dt_s),
                             profile=ts.profile or "default")
        labels = [t.name for t in trajs]
    else:
        from tolsynth.core.trajset import list_flights, read_flight

        refs = list_flights(ts.files)        # unique names (same stem: stem_k), flight order
        trajs = []
        bar = progress_bar(len(refs), "reading flights", quiet, unit="flights")
        for ref in refs:
            trajs.append(read_flight(ref))
            bar.update()
        bar.close()
        labels = [r.label for r in refs]
    h = problem.tolerance.horizon_s
    if h is not None:
        for t, label in zip(trajs, labels, strict=True):
            if t.duration + 1e-6 < h:
                raise ProblemError(f"{problem.source}: [tolerance] horizon_s: {h:g} s is longer "
                                   f"than the flight {label} ({t.duration:g} s)")
    return trajs


def check_epochs(problem: Problem, trajs: list) -> int:
    """Refuse a [tolerance] that leaves no epoch 0 < t <= horizon on the stride grid
    (:func:`tolsynth.core.maps.select_epochs`, the selection of the requirements).

    Parameters
    ----------
    problem
        The problem (its [tolerance] horizon and stride).
    trajs
        The flights.

    Returns
    -------
    int
        The number of epochs kept, over all flights.

    Raises
    ------
    ProblemError
        Naming ``horizon_s`` or ``stride_s`` when no epoch is left.
    """
    tol = problem.tolerance
    total, any_in_horizon, steps = 0, False, []
    for tr in trajs:
        t = np.asarray(tr.time, float) - float(tr.time[0])
        steps.append(float(t[1]) if t.size > 1 else float("inf"))
        in_horizon = (t > 0) & select_epochs(t, tol.horizon_s)
        any_in_horizon |= bool(in_horizon.any())
        total += int((in_horizon & select_epochs(t, None, tol.stride_s)).sum())
    if total:
        return total
    if not any_in_horizon:
        raise ProblemError(f"{problem.source}: [tolerance] horizon_s: {tol.horizon_s:g} s is "
                           f"shorter than one sample of the flights (first step "
                           f"{min(steps):g} s): no epoch to constrain")
    raise ProblemError(f"{problem.source}: [tolerance] stride_s: {tol.stride_s:g} s hits no "
                       f"sample time of the flights (first step {min(steps):g} s) up to the "
                       "horizon; use a multiple of the sampling step")


def build_requirements(problem: Problem, *, stride: bool = True) -> list:
    """Requirement objects of :mod:`tolsynth.synth.requirements` for the problem's [tolerance].

    Parameters
    ----------
    problem
        The problem (its [tolerance]).
    stride
        False drops the epoch stride: the requirements then cover every epoch (used for
        the all-epoch certification of :func:`tolsynth.app.tasks.certify_all_epochs`).

    Returns
    -------
    list
        The position requirement (circular or square), then velocity and attitude ones
        when given.
    """
    from dataclasses import replace

    from tolsynth.synth import requirements as rq

    tol = problem.tolerance if stride else replace(problem.tolerance, stride_s=None)
    table = np.array(tol.radius_table, float) if tol.radius_table else None
    reqs: list = []
    if tol.kind == "circular":
        reqs.append(rq.CircularTolerance(tol.radius_m, tol.horizon_s, tol.stride_s,
                                         radius_fn=table))
    else:
        reqs.append(rq.SquareTolerance(tol.radius_m, tol.horizon_s, tol.stride_s,
                                       **({"radius_fn": table} if table is not None else {})))
    if tol.velocity_mps is not None:
        reqs.append(rq.VelocityTolerance(tol.velocity_mps, tol.horizon_s, tol.stride_s))
    if tol.tilt_rad is not None or tol.azimuth_rad is not None:
        reqs.append(rq.AttitudeTolerance(tol.tilt_rad, tol.azimuth_rad, tol.horizon_s,
                                         tol.stride_s))
    return reqs


def si_vector(model: ErrorModel, values: dict[str, float], default: float = 0.0) -> np.ndarray:
    """{param: SI} → (m,) in the model's order (``default`` where a parameter is absent)."""
    return np.array([values.get(n, default) for n in model.names], float)


def fly_combination(traj: Trajectory, model: ErrorModel, z_si: np.ndarray, alignment: str) -> tuple[np.ndarray, float]:
    """Circular error [m] of the nonlinear INS caused by z, and the zero-error run's drift.

    Runs z and 0 in one batch; the error caused by z is ||δr(z) − δr(0)|| (removes the
    INS's own discretisation/IMU-sampling drift, reported as the second value = max ||δr(0)||).
    """
    from tolsynth.sim import ins

    res = ins.fly(traj, model, np.stack([np.asarray(z_si, float), np.zeros(model.m)]),
                  alignment=alignment)
    pe = np.asarray(res.pos_err)
    return np.linalg.norm(pe[0] - pe[1], axis=-1), float(np.max(np.asarray(
        res.circular_error)[1]))

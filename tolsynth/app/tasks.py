"""What a problem asks for, as typed tasks: one :class:`Task` per result (ball, a box per
objective, worst case, ellipsoid), each with its solver call, and the all-epoch
certification of a result solved on the stride grid.

The task ``name`` is the result's key in summary.json (``ball``, ``box_uniform``,
``box_logvolume``, ``worst_case``, ``ellipsoid``); code decides by ``kind`` and
``objective``, never by parsing the name.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from tolsynth.app.inputs import si_vector
from tolsynth.app.problem import Problem

if TYPE_CHECKING:
    from tolsynth.core.maps import MapSet
    from tolsynth.synth.requirements import Reqs
    from tolsynth.synth.results import BoxResult

__all__ = ["Task", "plan_tasks", "solve_box", "all_epoch_violation", "certify_all_epochs"]

#: Result kinds, in the order the pipeline solves them.
KINDS = ("ball", "box", "worst_case", "ellipsoid")

Solver = Callable[["MapSet", "Reqs"], Any]


@dataclass(frozen=True)
class Task:
    """One result to compute.

    ``kind`` 'ball' | 'box' | 'worst_case' | 'ellipsoid'; ``objective`` the box objective
    ('uniform', 'logvolume'; None for other kinds); ``solve(mapset, reqs)`` returns the
    result object of :mod:`tolsynth.synth.results`.
    """

    kind: str
    solve: Solver
    objective: str | None = None
    label: str | None = None

    @property
    def name(self) -> str:
        """The result's key in summary.json (``label`` when given, e.g. ``tighten``)."""
        if self.label:
            return self.label
        return f"box_{self.objective}" if self.kind == "box" else self.kind

    @property
    def exact_on_all_epochs(self) -> bool:
        """Solved directly over every epoch (exact and cheap) instead of on the stride grid
        followed by :func:`certify_all_epochs`."""
        return self.kind == "worst_case"


def solve_box(mapset: MapSet, reqs: Reqs, problem: Problem, objective: str) -> BoxResult:
    """:func:`tolsynth.synth.solve.box` with the problem's [box] options (SI, by parameter name)."""
    from tolsynth.synth import solve

    b = problem.box
    assert b is not None
    kw: dict[str, Any] = {"objective": objective}
    if b.shape:
        kw["shape"] = si_vector(mapset.model, b.shape, 1.0)
    for key in ("caps", "floors", "fixed", "weights"):
        if getattr(b, key):
            kw[key] = dict(getattr(b, key))
    if b.groups:
        kw["groups"] = [list(g) for g in b.groups]
    return solve.box(mapset, reqs, **kw)


def _ball_task(problem: Problem) -> Task:
    from tolsynth.synth import solve

    return Task("ball", lambda ms, rq: solve.ball(ms, rq, cross_check=problem.ball_cross_check))


def _box_task(problem: Problem, objective: str) -> Task:
    return Task("box", lambda ms, rq: solve_box(ms, rq, problem, objective), objective)


def _worst_case_task(problem: Problem) -> Task:
    from tolsynth.synth import solve

    assert problem.worst_case is not None
    spec = si_vector(problem.error_model(), problem.worst_case.spec)
    return Task("worst_case", lambda ms, rq: solve.worst_case(ms, rq, spec))


def _tighten_task(problem: Problem) -> Task:
    """[tighten]: the largest log-volume box with caps = spec (:func:`tolsynth.synth.
    tighten.tighten`); a box for certification and the nonlinear check, key ``tighten``."""
    from tolsynth.synth.tighten import tighten

    t = problem.tighten
    assert t is not None
    spec = dict(t.spec)
    kw: dict[str, Any] = {"keep": list(t.keep), "weights": dict(t.weights) or None,
                          "groups": [list(g) for g in t.groups] or None}
    return Task("box", lambda ms, rq: tighten(ms, rq, spec, **kw), "tighten", label="tighten")


def _ellipsoid_task() -> Task:
    from tolsynth.synth import solve

    return Task("ellipsoid", lambda ms, rq: solve.ellipsoid(ms, rq))


def plan_tasks(problem: Problem) -> list[Task]:
    """The tasks of a problem in solving order: ball, boxes (one per objective, in the
    order of ``[box] objective``), worst case, tighten, ellipsoid."""
    tasks: list[Task] = []
    if problem.ball:
        tasks.append(_ball_task(problem))
    if problem.box is not None:
        tasks += [_box_task(problem, o) for o in problem.box.objectives]
    if problem.worst_case is not None:
        tasks.append(_worst_case_task(problem))
    if problem.tighten is not None:
        tasks.append(_tighten_task(problem))
    if problem.ellipsoid:
        tasks.append(_ellipsoid_task())
    return tasks


def all_epoch_violation(result: Any, mapset_all: MapSet, reqs_all: list) -> float:
    """Exact max over EVERY epoch (no stride) of error/tolerance − 1 for a solved result.

    Parameters
    ----------
    result
        A ball, box or ellipsoid result (:mod:`tolsynth.synth.results`).
    mapset_all
        The map set of every epoch up to the horizon.
    reqs_all
        The requirements without stride.

    Returns
    -------
    float
        The largest relative violation (≤ 0: the tolerance holds everywhere); 0 for other
        kinds of result.
    """
    from tolsynth.synth.geometry import ellipsoid_ratio
    from tolsynth.synth.requirements import build_rows

    rows = build_rows(mapset_all, reqs_all)
    kind = getattr(result, "kind", "")
    if kind == "ball":
        s1, _ = rows.sigma()
        return float(s1.max() * result.radius - 1.0)
    if kind == "box":
        return float(rows.box_ratio(np.asarray(result.halfwidth_kappa))[0].max() - 1.0)
    if kind == "ellipsoid":
        return float(np.sqrt(ellipsoid_ratio(rows, result.shape_kappa).max()) - 1.0)
    return 0.0


def certify_all_epochs(result: Any, resolve: Solver, mapset_all: MapSet, reqs_all: list
                       ) -> tuple[Any, dict]:
    """Check a result solved on the stride grid against every epoch of every trajectory;
    if any epoch between the grid points violates the tolerance, solve again on all epochs
    with ``resolve``. The public :func:`tolsynth.synth.certify.certify`; the certificate
    records the epochs it covers.

    Parameters
    ----------
    result
        A result solved on the stride grid.
    resolve
        ``resolve(mapset, reqs)`` solves the same task again (on every epoch).
    mapset_all
        The map set of every epoch up to the horizon.
    reqs_all
        The requirements without stride.

    Returns
    -------
    result : Any
        The result, or the new one solved on every epoch.
    record : dict
        ``epochs``, ``max_violation``, ``resolved``, ``guaranteed``,
        ``max_violation_before`` (summary.json ``all_epochs_check``).
    """
    from tolsynth.synth.certify import certify

    return certify(result, mapset_all, reqs_all, resolve)

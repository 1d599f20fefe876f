"""Certification of a result over every epoch (public solve API).

A result solved on a stride grid (``MapSet.stack(maps, horizon, stride_s)`` or a
requirement's ``stride_s``) is guaranteed only on that grid: its certificate says so
(``Certificate.stride_s``, ``epochs_covered``, ``coverage``). :func:`certify` checks it
exactly against every epoch up to the horizon and, when an epoch between grid points
violates the tolerance, solves it again on all epochs (constraint generation keeps that
cheap), so that the returned result is guaranteed over all of them::

    ms10 = MapSet.stack(maps, 3600.0, stride_s=10.0)
    res = solve.box(ms10, CircularTolerance(2000.0, 3600.0))
    res, record = certify(res, MapSet.stack(maps, 3600.0), CircularTolerance(2000.0, 3600.0))
    assert res.certificate.guaranteed and res.certificate.stride_s is None

"Guaranteed" has one meaning everywhere (:data:`GUARANTEE_TOL`, :mod:`tolsynth.synth.checks`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from tolsynth.synth import solve
from tolsynth.synth.checks import GUARANTEE_TOL, coverage, is_guaranteed, max_violation
from tolsynth.synth.requirements import build_rows
from tolsynth.synth.results import (
    BallResult,
    BoxResult,
    EllipsoidResult,
    SolverResult,
    WorstCaseResult,
)

if TYPE_CHECKING:
    from tolsynth.core.maps import MapSet
    from tolsynth.synth.requirements import Reqs

__all__ = ["GUARANTEE_TOL", "certify", "default_resolver"]

#: resolve(mapset_all, reqs_all) -> a new result of the same problem on those epochs.
Resolver = Callable[["MapSet", "Reqs"], Any]

_BOX_OPTIONS = ("shape", "caps", "floors", "groups", "fixed", "weights", "default_cap_factor",
                "validity_caps", "tol", "max_rounds", "batch", "patterns_per_row",
                "initial_rows", "cross_check")


def default_resolver(result: SolverResult) -> Resolver:
    """The solver call that produced ``result`` (its type and stored options), as a function
    of the maps and requirements to solve it on.

    Parameters
    ----------
    result : BallResult | BoxResult | EllipsoidResult | WorstCaseResult
        A result of :mod:`tolsynth.synth.solve` or :func:`tolsynth.synth.tighten.tighten`.

    Returns
    -------
    callable
        ``resolve(mapset, reqs)`` → a new result of the same problem on those maps.

    Raises
    ------
    TypeError
        Another kind of result.
    """
    opts = dict(result.options)
    if isinstance(result, BallResult):
        kw = {k: opts[k] for k in ("cross_check", "tol", "max_rounds") if k in opts}
        return lambda ms, rq: solve.ball(ms, rq, **kw)
    if isinstance(result, BoxResult) and "tighten" in opts:
        from tolsynth.synth.tighten import tighten

        t = dict(opts["tighten"])
        spec = t.pop("spec")
        return lambda ms, rq: tighten(ms, rq, np.asarray(spec), **t)
    if isinstance(result, BoxResult):
        kw = {k: opts[k] for k in _BOX_OPTIONS if k in opts}
        return lambda ms, rq: solve.box(ms, rq, result.objective, **kw)
    if isinstance(result, EllipsoidResult):
        kw = {k: opts[k] for k in ("tol", "validity_caps") if k in opts}
        return lambda ms, rq: solve.ellipsoid(ms, rq, **kw)
    if isinstance(result, WorstCaseResult):
        return _worst_case_resolver(result)
    raise TypeError(f"cannot certify a {type(result).__name__}")


def _worst_case_resolver(result: WorstCaseResult) -> Resolver:
    scale = result.mapset.model.scale
    if result.spec_kind == "box":
        spec: Any = np.asarray(result.spec_kappa, float) / scale
    elif result.spec_kind == "ball":
        spec = float(result.options.get("radius", np.linalg.norm(result.combination_kappa)))
    else:
        spec = np.asarray(result.combination_kappa, float) / scale
    kw = {k: result.options[k] for k in ("grid", "grid_tol", "max_grid_rows")
          if k in result.options}
    linear = result.options.get("linear_limits")
    return lambda ms, rq: solve.worst_case(ms, rq, spec, kind=result.spec_kind, linear=linear,
                                           **kw)


def _needs_resolve(result, violation: float) -> bool:
    """Stride answer not valid on every epoch: a solved set violates the tolerance between
    grid points, or a worst case is worse there than on the grid."""
    if isinstance(result, WorstCaseResult):
        return violation + 1.0 > result.max_ratio * (1.0 + GUARANTEE_TOL)
    return violation > GUARANTEE_TOL


def certify(result: SolverResult, mapset_all: MapSet, reqs_all: Reqs, resolve: Resolver | None = None
            ) -> tuple[Any, dict]:
    """Certify a solver result over every epoch; re-solve on all epochs if needed.

    Parameters
    ----------
    result : BallResult, BoxResult, EllipsoidResult or WorstCaseResult
        A result of :mod:`tolsynth.synth.solve`, typically solved on a stride grid.
    mapset_all : MapSet
        The maps at every epoch to certify (E epochs, e.g. ``MapSet.stack(maps, horizon)``).
    reqs_all : Requirement or sequence of Requirement
        The requirements without a stride (every epoch up to the horizon).
    resolve : callable (MapSet, Reqs) -> result, optional
        How to solve the problem again on all epochs; default :func:`default_resolver`
        (the same solver with the result's options).

    Returns
    -------
    result
        ``result`` itself if it holds at every epoch, else the re-solved result; its
        certificate is updated in place: ``max_violation`` (≥ the all-epoch value),
        ``guaranteed`` (only if the all-epoch check passes), ``epochs_covered``,
        ``stride_s`` = None, ``coverage``.
    record : dict
        ``epochs`` (E), ``max_violation`` (all epochs, relative: error/tolerance − 1),
        ``resolved`` (bool), ``max_violation_before`` (if re-solved: the first answer's),
        ``guaranteed`` (bool).
    """
    rows = build_rows(mapset_all, reqs_all)
    viol = max_violation(result, rows)
    record: dict = {"epochs": len(mapset_all), "max_violation": viol, "resolved": False}
    if _needs_resolve(result, viol):
        result = (resolve or default_resolver(result))(mapset_all, reqs_all)
        record["max_violation_before"] = viol
        record["max_violation"] = viol = max_violation(result, rows)
        record["resolved"] = True
    cert = result.certificate
    cert.max_violation = max(cert.max_violation, viol)
    cert.n_epochs = max(cert.n_epochs, len(mapset_all))
    cert.guaranteed = bool(cert.guaranteed and is_guaranteed(viol))
    cert.epochs_covered, cert.coverage = coverage(rows, None)
    cert.stride_s = None
    record["guaranteed"] = cert.guaranteed
    return result, record

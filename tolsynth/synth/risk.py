"""Out-of-sample risk of a result: how likely a *new* flight of the same kind violates it.

A result is certified on the N flights of the problem. Flights are one random constraint
each (all their epochs): a ball, a box, a tightened spec or an ellipsoid solved on them is
the solution of a *scenario program*, and the theorems of :mod:`tolsynth.synth.scenario`
bound, with confidence 1 − β, the probability ε that the next flight violates it. This
module turns results into those certificates:

- **per-flight ratios** (:func:`flight_ratios`): the exact max over every epoch of each
  flight of error/tolerance (the one ratio of :mod:`tolsynth.synth.checks`);
- **support flights** (:func:`count_support`): the *binding* flights (ratio ≥ 1 −
  :data:`BINDING_RTOL`) are a compression set of any convex scenario program with a unique
  solution (the non-binding flights can be removed without changing it). With
  ``support = "exact"`` each binding flight is removed in turn and the result re-solved;
  the flights whose removal changes the objective by more than :data:`CHANGE_RTOL` are the
  support flights, and when the result solved on them alone is the same (a verified
  compression set) their number k is used. A one-dimensional decision (the ball radius,
  the uniform box scale) has k = 1 exactly: the flight of the smallest margin alone gives
  it. Otherwise k is the number of binding flights (an upper bound; ε grows with k, so
  this is safe);
- **ε** from Garatti & Campi 2022 ("risk and complexity"), valid without the
  non-degeneracy assumption given a compression set of size k; the wait-and-judge value
  (Campi & Garatti 2018, which assumes non-degeneracy) and the a-priori value from the
  number of decision variables d (Campi & Garatti 2008) are recorded beside it;
- a **fixed spec** (the worst case of a spec sheet) is not a solution of the flights: its
  violation probability is bounded by the one-sided Clopper–Pearson bound from the number
  of violating flights v of N;
- **discarding** (:func:`discard_flights`): the q flights whose removal enlarges a result
  most are removed greedily; the result on the rest violates them (checked) and its ε is
  the sampling-and-discarding bound (Campi & Garatti 2011) with d decision variables.

Assumption of every certificate: the flights are independent draws of one distribution
(a mission profile; for recorded flights: the flights to come are drawn like the recorded
ones). The statement says so.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tolsynth.synth import scenario
from tolsynth.synth.checks import GUARANTEE_TOL
from tolsynth.synth.flightratios import BINDING_RTOL, FlightRatios, flight_ratios, group_max
from tolsynth.synth.riskplan import RISK_NS, epsilon_at, epsilon_table, flights_for

__all__ = ["FlightRatios", "SupportCount", "flight_ratios", "count_support",
           "decision_dimension", "objective_of", "scenario_certificate", "spec_certificate",
           "binding_certificate", "group_max",
           "discard_flights", "statement", "epsilon_table", "epsilon_at", "flights_for", "BINDING_RTOL", "CHANGE_RTOL",
           "RISK_NS"]

#: A removal that changes the objective (:func:`objective_of`, a mean log: relative) by
#: more than this makes the flight a support flight; the solvers' optimality gaps are
#: ~1e-10 and their objectives repeat to ~1e-8 on the same constraints.
CHANGE_RTOL = 1e-6
#: Most re-solves spent on the exact support count of one result (beyond: the bound).
MAX_RESOLVES = 40

#: Resolve a result on the flights of a boolean mask (F,) → the result (same kind).
Resolver = Callable[[np.ndarray], Any]


def decision_dimension(result: Any) -> int:
    """d, the number of decision variables of the program that gave ``result``: 1 for the
    ball radius and the uniform box scale, the free half-widths (tied groups count once,
    fixed values none) of a log-volume box or a tightening, m(m+1)/2 for an ellipsoid.

    Parameters
    ----------
    result : BallResult | BoxResult | EllipsoidResult
        A result solved on the flights.

    Returns
    -------
    int
        d ≥ 1.

    Raises
    ------
    TypeError
        Another kind of result (e.g. a worst case: a fixed spec decides nothing).
    """
    kind = getattr(result, "kind", "")
    m = result.mapset.model.m
    if kind == "ball":
        return 1
    if kind == "ellipsoid":
        return m * (m + 1) // 2
    if kind == "box":
        if result.objective == "uniform" or result.scale_t is not None:
            return 1
        opts = result.options or {}
        names = list(result.mapset.model.names)
        fixed = set((opts.get("fixed") or {}).keys())
        free = {n for n in names if n not in fixed}
        d = len(free)
        for g in opts.get("groups") or ():
            members = [n for n in g if n in free]
            d -= max(len(members) - 1, 0)
        return max(d, 1)
    raise TypeError(f"no decision dimension for a {type(result).__name__}")


def decision_vector(result: Any) -> np.ndarray:
    """The decision of a result as a vector that does not depend on which flights it was
    solved on: (r,) of the ball, the half-widths h (m,) of a box, X (m·m,) of an ellipsoid
    (κ-space). The solvers' own objective values are normalised by the flights (default
    caps, reference scales) and are not compared across flight sets."""
    kind = getattr(result, "kind", "")
    if kind == "ball":
        return np.array([float(result.radius)])
    if kind == "box":
        return np.asarray(result.halfwidth_kappa, float)
    if kind == "ellipsoid":
        return np.asarray(result.shape_kappa, float).ravel()
    raise TypeError(f"no decision vector for a {type(result).__name__}")


def objective_of(result: Any) -> float:
    """How large a result is, comparably across flight sets (the solvers' own objective
    values are normalised by the flights): log of the ball radius; the weighted mean log
    half-width Σ w_j log h_j / Σ w_j of a box over its non-zero half-widths (the
    log-volume objective, weights of ``options['weights']``, default 1); the mean log
    semi-axis log det X / 2m of an ellipsoid.

    Parameters
    ----------
    result : BallResult | BoxResult | EllipsoidResult
        A result solved on the flights.

    Returns
    -------
    float
        The mean log size (−inf for an empty box or a singular ellipsoid).
    """
    kind = getattr(result, "kind", "")
    if kind == "ellipsoid":
        sign, logdet = np.linalg.slogdet(np.asarray(result.shape_kappa, float))
        return float(logdet / (2 * result.shape_kappa.shape[0])) if sign > 0 else -np.inf
    v = decision_vector(result)
    w = np.ones(len(v))
    if kind == "box":
        weights = (result.options or {}).get("weights")
        if isinstance(weights, dict):
            w = np.array([float(weights.get(n, 1.0)) for n in result.mapset.model.names])
        elif weights is not None and np.size(weights) == len(v):
            w = np.asarray(weights, float)
    keep = v > 0
    if not keep.any():
        return -np.inf
    return float(np.sum(w[keep] * np.log(v[keep])) / np.sum(w[keep]))


@dataclass
class SupportCount:
    """The support flights of a result (:func:`count_support`).

    Attributes
    ----------
    k : int
        The size of the compression set used for ε.
    method : str
        How it was found (one sentence).
    binding, support : list of str
        Names of the binding flights and of the support flights.
    resolves : int
        The re-solves spent.
    verified : bool
        Whether the counted flights alone were checked to reproduce the result.
    exact : bool
        Whether k is the exact support count (else an upper bound).
    """

    k: int
    method: str
    binding: list[str] = field(default_factory=list)
    support: list[str] = field(default_factory=list)
    resolves: int = 0
    verified: bool = False
    exact: bool = False


def _changed(base: Any, new: Any) -> bool:
    """True when the result ``new`` (solved on other flights) is larger or smaller than
    ``base`` by more than :data:`CHANGE_RTOL` in :func:`objective_of` (a log: relative)."""
    return bool(abs(objective_of(new) - objective_of(base)) > CHANGE_RTOL)


def count_support(result: Any, ratios: FlightRatios, resolve: Resolver | None = None,
                  mode: str = "exact") -> SupportCount:
    """Support flights of ``result`` (module docstring).

    Parameters
    ----------
    result : BallResult | BoxResult | EllipsoidResult
        A result solved on the flights.
    ratios : FlightRatios
        Its per-flight ratios (:func:`flight_ratios`).
    resolve : callable, optional
        ``resolve(mask)`` solves the same problem on the flights of ``mask`` (F,) bool.
        None: the binding flights are counted (an upper bound).
    mode : str
        'exact' (re-solve, at most :data:`MAX_RESOLVES` times) or 'bound' (count the
        binding flights).

    Returns
    -------
    SupportCount
        k, how it was found and the flights involved.
    """
    bind = ratios.binding()
    names = [ratios.names[i] for i in bind]
    if len(bind) == 0:                     # nothing binds: a bounded result without flights
        return SupportCount(0, "exact (no flight binds)", [], [], 0, True, True)
    if decision_dimension(result) == 1:
        first = [names[int(np.argmax(ratios.ratio[bind]))]]
        return SupportCount(1, "exact (one-dimensional decision: the flight of the smallest "
                               "margin alone gives it)", names, first, 0, True, True)
    bound = SupportCount(len(bind), "upper bound (binding flights)", names, names)
    if mode != "exact" or resolve is None or len(bind) + 1 > MAX_RESOLVES:
        if mode == "exact" and resolve is not None:
            bound.method += f" (more than {MAX_RESOLVES} re-solves needed)"
        return bound
    everyone = np.ones(ratios.n, bool)
    support: list[int] = []
    for i in bind:
        mask = everyone.copy()
        mask[i] = False
        if _changed(result, resolve(mask)):
            support.append(int(i))
    out = SupportCount(len(bind), "upper bound (binding flights)", names,
                       [ratios.names[i] for i in support], len(bind))
    for members, how in ((support, "exact (re-solved without each binding flight; the "
                                   "support flights alone give the result)"),
                         (list(bind), "binding flights (they alone give the result; a "
                                      "binding flight whose removal leaves the result "
                                      "unchanged is still counted)")):
        if not members or (members is not support and len(members) == len(support)):
            continue
        alone = np.zeros(ratios.n, bool)
        alone[members] = True
        out.resolves += 1
        if not _changed(result, resolve(alone)):
            out.k, out.verified = len(members), True
            out.exact, out.method = members is support, how
            return out
    out.k = ratios.n
    out.method = ("no compression set found: neither the support nor the binding flights "
                  "alone give the result (it depends on the flights beyond their "
                  "constraints, e.g. through default caps); every flight counted")
    return out


def statement(epsilon: float, beta: float, recorded: bool, what: str = "holds") -> str:
    """One sentence: the share of flights the result holds for, the confidence, the
    assumption.

    Parameters
    ----------
    epsilon, beta : float
        The certificate's ε and β.
    recorded : bool
        The flights are recorded ones (else drawn from a mission profile).
    what : str
        The verb phrase of the sentence.

    Returns
    -------
    str
        E.g. "holds for at least 95.00 % of flights of this kind, with confidence 1 − 1e-06;
        assumes independent flights of one profile".
    """
    share = 100.0 * (1.0 - epsilon)
    digits = 2 if share < 99.99 else 4
    kind = ("assumes the flights to come are independent draws like the recorded ones"
            if recorded else "assumes independent flights of one profile")
    return (f"{what} for at least {share:.{digits}f} % of flights of this kind, with "
            f"confidence 1 − {beta:.3g}; {kind}")


def scenario_certificate(result: Any, ratios: FlightRatios, support: SupportCount,
                         beta: float, recorded: bool) -> dict[str, Any]:
    """summary.json ``risk.<result>`` of a result solved on the flights.

    ε is the a-priori bound for a one-dimensional decision, the risk-and-complexity bound
    at k support flights otherwise (the method is chosen by d alone, before the flights).

    Parameters
    ----------
    result : BallResult | BoxResult | EllipsoidResult
        A result solved on the flights.
    ratios : FlightRatios
        Its per-flight ratios.
    support : SupportCount
        Its support flights (:func:`count_support`).
    beta : float
        Confidence parameter in (0, 1).
    recorded : bool
        The flights are recorded ones (worded in the statement).

    Returns
    -------
    dict
        The ``risk.<result>`` entry (flights, support_flights, epsilon, method, statement …).
    """
    n, k, d = ratios.n, support.k, decision_dimension(result)
    # chosen before the flights are seen (by d alone, so the confidence stays 1 − β): a
    # one-dimensional decision is fully supported and its a-priori bound is exact
    method = "a_priori" if d == 1 else "risk_and_complexity"
    eps = scenario.epsilon(method, n, beta, k=k, d=d)
    return {"flights": n, "support_flights": k, "support_method": support.method,
            "binding_flights": len(support.binding), "support_flight_names": support.support,
            "violating_flights": int(len(ratios.violating())), "beta": beta,
            "epsilon": eps, "method": method,
            "epsilon_risk_and_complexity": scenario.risk_complexity_epsilon(n, k, beta),
            "epsilon_wait_and_judge": scenario.wait_and_judge_epsilon(n, k, beta),
            "decision_variables": d,
            "epsilon_a_priori": scenario.a_priori_epsilon(n, d, beta),
            "resolves": support.resolves,
            "statement": statement(eps, beta, recorded)}


def binding_certificate(ratios: FlightRatios, d: int, beta: float, recorded: bool,
                        what: str) -> dict[str, Any]:
    """summary.json ``risk.<result>`` of a result whose support flights are bounded by its
    binding flights (a compression set of a convex program with a unique solution: the
    non-binding flights can be removed without changing it); no re-solves.

    Parameters
    ----------
    ratios : FlightRatios
        The result's per-flight ratios.
    d : int
        Its number of decision variables.
    beta : float
        Confidence parameter in (0, 1).
    recorded : bool
        The flights are recorded ones (worded in the statement).
    what : str
        Name of the result in ``support_method``.

    Returns
    -------
    dict
        The ``risk.<result>`` entry (risk-and-complexity ε at k = binding flights).
    """
    n, bind = ratios.n, ratios.binding()
    k = int(len(bind))
    eps = scenario.risk_complexity_epsilon(n, k, beta)
    return {"flights": n, "support_flights": k,
            "support_method": f"upper bound (binding flights of the {what})",
            "binding_flights": k, "support_flight_names": [ratios.names[i] for i in bind],
            "violating_flights": int(len(ratios.violating())), "beta": beta, "epsilon": eps,
            "method": "risk_and_complexity",
            "epsilon_wait_and_judge": scenario.wait_and_judge_epsilon(n, k, beta),
            "decision_variables": d, "epsilon_a_priori": scenario.a_priori_epsilon(n, d, beta),
            "resolves": 0, "statement": statement(eps, beta, recorded)}


def spec_certificate(ratios: FlightRatios, beta: float, recorded: bool,
                     max_error_m: float | None = None) -> dict[str, Any]:
    """summary.json ``risk.worst_case`` of a fixed spec: v violating flights of N bound the
    probability that a new flight exceeds the tolerance (Clopper–Pearson); the spec's worst
    error over the N flights is a one-dimensional scenario decision (k = 1).

    Parameters
    ----------
    ratios : FlightRatios
        The spec's per-flight ratios.
    beta : float
        Confidence parameter in (0, 1).
    recorded : bool
        The flights are recorded ones (worded in the statement).
    max_error_m : float, optional
        The spec's worst position error over the flights, in m: adds ``epsilon_max_error``
        and ``max_error_statement``.

    Returns
    -------
    dict
        The ``risk.worst_case`` entry (method 'binomial').
    """
    n = ratios.n
    v = int(len(ratios.violating()))
    eps = scenario.binomial_upper(n, v, beta)
    meets = v == 0
    what = "stays in tolerance" if meets else "stays in tolerance (it fails on some flights)"
    out = {"flights": n, "support_flights": 0, "support_method": "fixed decision (a spec "
           "given before the flights)", "violating_flights": v, "beta": beta, "epsilon": eps,
           "method": "binomial", "rate_lower": scenario.binomial_lower(n, v, beta),
           "statement": statement(eps, beta, recorded, what)}
    if max_error_m is not None:
        e1 = scenario.risk_complexity_epsilon(n, 1, beta)
        out["epsilon_max_error"] = e1
        out["max_error_statement"] = (
            f"a new flight's worst error stays below {max_error_m:.1f} m (the largest of "
            f"the {n} flights) with probability at least {100 * (1 - e1):.2f} %")
    return out


@dataclass
class Discarded:
    """A result with q flights removed (sampling and discarding): the result, the removed
    flights, its ``risk`` record and its per-flight ratios (every flight)."""

    result: Any
    flights: list[str]
    certificate: dict[str, Any]
    ratios: FlightRatios


def discard_flights(result: Any, ratios_of: Callable[[Any], FlightRatios],
                    resolve: Resolver, q: int, beta: float, recorded: bool) -> Discarded:
    """Remove, q times, the binding flight whose removal enlarges the result most (one
    re-solve per binding flight; a one-dimensional result removes the flight of the
    smallest margin); the result on the rest is certified on it and must violate every
    removed flight (else fewer were discarded: those it satisfies are put back).

    Parameters
    ----------
    result : BallResult | BoxResult | EllipsoidResult
        A result solved on every flight.
    ratios_of : callable
        A result → its :class:`FlightRatios` over every flight.
    resolve : callable
        ``resolve(mask)`` solves the same problem on the flights of ``mask`` (F,) bool.
    q : int
        Flights to discard, ≥ 0.
    beta : float
        Confidence parameter in (0, 1).
    recorded : bool
        The flights are recorded ones (worded in the statement).

    Returns
    -------
    Discarded
        The enlarged result, the removed flights and its ``risk`` record with ε from the
        sampling-and-discarding bound (Campi & Garatti 2011, d decision variables).
    """
    cur = result
    keep = np.ones(ratios_of(result).n, bool)
    removed: list[int] = []
    one_d = decision_dimension(result) == 1
    for _ in range(int(q)):
        fr = ratios_of(cur)
        bind = [i for i in fr.binding() if keep[i]]
        if not bind:
            break
        if one_d:
            best = int(bind[int(np.argmax(fr.ratio[bind]))])
            mask = keep.copy()
            mask[best] = False
            cand = resolve(mask)
        else:
            best, cand, val = -1, None, -np.inf
            for i in bind:
                mask = keep.copy()
                mask[i] = False
                r = resolve(mask)
                if objective_of(r) > val:
                    best, cand, val = int(i), r, objective_of(r)
        keep[best] = False
        removed.append(best)
        cur = cand
    fr = ratios_of(cur)
    violated = [i for i in removed if fr.ratio[i] > 1.0 + GUARANTEE_TOL]
    n, d = fr.n, decision_dimension(result)
    qv = len(violated)
    eps = scenario.discarding_epsilon(n, d, qv, beta)
    cert = {"flights": n, "discarded": qv, "discarded_flights": [fr.names[i] for i in violated],
            "support_flights": None, "support_method": "a priori (d decision variables)",
            "violating_flights": qv, "beta": beta, "epsilon": eps, "method": "discarding",
            "decision_variables": d, "objective": objective_of(cur),
            "objective_without_discarding": objective_of(result),
            "statement": statement(eps, beta, recorded) + f"; {qv} of {n} flights discarded"}
    return Discarded(cur, cert["discarded_flights"], cert, fr)



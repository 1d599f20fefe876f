"""``tolsynth plan PROBLEM.toml --epsilon E [--beta B]``: how many flights a target risk
ε needs, per result.

Two answers per result:

- **a priori**, from the number of decision variables d alone (Campi & Garatti 2008):
  the N with Σ_{i<d} C(N,i) ε^i (1−ε)^{N−i} ≤ β — valid before any flight is flown;
- **expected**, from the support flights k of a *pilot* solve of the problem as given
  (Garatti & Campi 2022 at that k): the N at which the certificate would reach ε if
  more flights of the same kind had the same number of support flights (k usually stays
  at 1–3 as N grows: it is bounded by d and reflects the geometry, not N).

A fixed spec (the worst case) is a binomial question: with no violating flight the
Clopper–Pearson bound reaches ε at N = ⌈ln β / ln(1 − ε)⌉; a spec that fails on a share
p ≥ ε of the pilot flights never reaches it.
"""

from __future__ import annotations

import tempfile
from dataclasses import replace
from typing import Any

from tolsynth.app.problem import Problem, RiskSpec
from tolsynth.errors import InputError
from tolsynth.synth import risk as rk
from tolsynth.synth import scenario

__all__ = ["plan", "format_plan"]


def plan(problem: Problem, epsilon: float, beta: float | None = None,
         quiet: bool = True) -> dict[str, Any]:
    """Flights needed for ε per result (module docstring), from a pilot solve.

    The pilot is ``problem`` solved with ``[risk]`` (no plots, report or INS verification,
    in a temporary directory: nothing is written).

    Parameters
    ----------
    problem
        The problem as given (its flights are the pilot flights).
    epsilon
        Target risk ε, in (0, 1).
    beta
        Confidence parameter β in (0, 1); None: the problem's ``[risk] beta`` or 1e-6.
    quiet
        No progress output on stderr.

    Returns
    -------
    dict
        ``epsilon``, ``beta``, ``pilot_flights`` and ``results`` {result: {``method``,
        ``decision_variables``, ``flights_a_priori``, ``pilot_flights``,
        ``pilot_epsilon``, ``flights_expected`` (None: never), and
        ``pilot_support_flights`` or, for a fixed spec, ``pilot_violating_flights``}}.

    Raises
    ------
    InputError
        ``epsilon`` or ``beta`` outside (0, 1); the problem's own input errors.
    """
    from tolsynth.app import pipeline

    if not 0.0 < epsilon < 1.0:
        raise InputError(f"plan: --epsilon must be in (0, 1), got {epsilon:g}")
    b = beta if beta is not None else (problem.risk.beta if problem.risk else 1e-6)
    if not 0.0 < b < 1.0:
        raise InputError(f"plan: --beta must be in (0, 1), got {b:g}")
    risk = RiskSpec(beta=b, support=problem.risk.support if problem.risk else "exact")
    pilot = replace(problem, risk=risk)
    with tempfile.TemporaryDirectory(prefix="tolsynth-plan-") as tmp:
        summary = pipeline.run(pilot, f"{tmp}/pilot", quiet=quiet, plots=False,
                               report=False, verify=False)
    n0 = int(summary["problem"]["n_trajectories"])
    rows: dict[str, Any] = {}
    for name, c in summary["risk"].items():
        if not isinstance(c, dict) or "epsilon" not in c:
            continue
        binomial = c["method"] == "binomial"
        d = 0 if binomial else int(c["decision_variables"])
        rows[name] = {"method": c["method"], "decision_variables": d,
                      "flights_a_priori": scenario.flights_needed(
                          epsilon, b, method="binomial", k=0) if binomial else
                      scenario.flights_needed(epsilon, b, method="a_priori", d=d),
                      "pilot_flights": n0, "pilot_epsilon": c["epsilon"],
                      "flights_expected": rk.flights_for(c, epsilon)}
        rows[name]["pilot_violating_flights" if binomial else "pilot_support_flights"] = (
            int(c["violating_flights"] if binomial else c["support_flights"]))
    return {"epsilon": epsilon, "beta": b, "pilot_flights": n0, "results": rows}


def format_plan(rep: dict[str, Any]) -> str:
    """The console table of a plan.

    Parameters
    ----------
    rep
        The dict :func:`plan` returns.

    Returns
    -------
    str
        A heading, one line per result and a legend (no trailing newline).
    """
    lines = [f"flights needed for ε ≤ {rep['epsilon']:g} at confidence 1 − {rep['beta']:.3g} "
             f"(pilot: {rep['pilot_flights']} flights)",
             f"  {'result':16s} {'d':>5s} {'a priori':>10s} {'pilot k/v':>10s} "
             f"{'pilot ε':>9s} {'expected':>10s}"]
    for name, r in rep["results"].items():
        kv = r.get("pilot_support_flights", r.get("pilot_violating_flights"))
        exp = r["flights_expected"]
        lines.append(f"  {name:16s} {r['decision_variables']:5d} {r['flights_a_priori']:10d} "
                     f"{kv:10d} {r['pilot_epsilon']:9.3g} "
                     f"{exp if exp is not None else 'never':>10}")
    lines.append("  a priori: from d alone (any outcome); expected: at the pilot's support "
                 "flights k (or violating share v/N for a fixed spec)")
    return "\n".join(lines)

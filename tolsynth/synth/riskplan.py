"""What more flights would buy: ε of a risk certificate at other numbers of flights.

Each ``risk.<result>`` entry of summary.json (:mod:`tolsynth.synth.risk`) names its theorem
(``method``); here ε is re-evaluated at n flights with the support flights (or, for a fixed
spec, the violating share) held at their present value, and inverted for the flights a
target ε needs.
"""

from __future__ import annotations

from typing import Any

from tolsynth.synth import scenario

__all__ = ["RISK_NS", "epsilon_at", "flights_for", "epsilon_table"]

#: Flight counts of the "what more flights would buy" table (:func:`epsilon_table`).
RISK_NS = (12, 30, 100, 300, 1000, 3000, 10000, 30000, 100000)


def epsilon_at(cert: dict[str, Any], n: int) -> float:
    """ε of a certificate's theorem at n flights, the support flights (or, for a fixed
    spec, the violating share) held at their present value.

    Parameters
    ----------
    cert : dict
        A ``risk.<result>`` entry.
    n : int
        Number of flights, ≥ 1.

    Returns
    -------
    float
        ε in [0, 1] (1 when the support flights exceed n).
    """
    beta, n0, method = float(cert["beta"]), int(cert["flights"]), cert["method"]
    if method == "binomial":
        v = int(round(int(cert["violating_flights"]) * n / max(n0, 1)))
        return scenario.binomial_upper(n, min(v, n), beta)
    if method == "discarding":
        return scenario.discarding_epsilon(n, int(cert["decision_variables"]),
                                           int(cert["discarded"]), beta)
    k = int(cert.get("support_flights") or 0)
    if k > n:
        return 1.0
    return scenario.epsilon(method, n, beta, k=k, d=int(cert.get("decision_variables") or 1))


def flights_for(cert: dict[str, Any], epsilon: float) -> int | None:
    """Flights the certificate's theorem needs for ``epsilon`` at its present support
    flights.

    Parameters
    ----------
    cert : dict
        A ``risk.<result>`` entry.
    epsilon : float
        The ε wanted, in (0, 1).

    Returns
    -------
    int or None
        Number of flights; None for a spec failing on a share ≥ ε.
    """
    beta, method = float(cert["beta"]), cert["method"]
    if method == "binomial":
        share = int(cert["violating_flights"]) / max(int(cert["flights"]), 1)
        if share >= epsilon:
            return None
        if share == 0:
            return scenario.flights_needed(epsilon, beta, method="binomial", k=0)
        n = 16
        while epsilon_at(cert, n) > epsilon and n < 10**8:
            n = int(n * 1.25) + 1
        return n
    if method == "a_priori":
        return scenario.flights_needed(epsilon, beta, method="a_priori",
                                       d=int(cert["decision_variables"]))
    return scenario.flights_needed(epsilon, beta, method="risk_and_complexity",
                                   k=int(cert.get("support_flights") or 0))


def epsilon_table(risk: dict[str, Any], ns: tuple[int, ...] = RISK_NS) -> list[dict]:
    """Rows {result, method, support_flights, flights, epsilon, N=…: ε} of ε against the
    number of flights at the present support count (violating share for a spec): what
    more flights would buy.

    Parameters
    ----------
    risk : dict
        summary.json ``risk``: {result: ``risk.<result>`` entry} (other values skipped).
    ns : tuple of int
        The flight counts of the columns.

    Returns
    -------
    list of dict
        One row per certificate.
    """
    rows = []
    for name, v in risk.items():
        if not isinstance(v, dict) or "epsilon" not in v:
            continue
        row: dict[str, Any] = {"result": name, "method": v["method"],
                               "support_flights": v.get("support_flights"),
                               "flights": int(v["flights"]), "epsilon": v["epsilon"]}
        row.update({f"N={n}": epsilon_at(v, n) for n in ns})
        rows.append(row)
    return rows

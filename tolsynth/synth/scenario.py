r"""Out-of-sample risk of a tolerance solved on N flights (scenario theory).

Setting
-------
A flight δ (all its epochs) is one random convex constraint x ∈ X_δ on the decision
x ∈ ℝ^d (the tolerance parameters). The flights δ_1 … δ_N are drawn **i.i.d.** from an
unknown distribution P (nothing else about P is assumed or used). The scenario program

    x* = argmin c(x)  subject to  x ∈ X_{δ_i}, i = 1 … N,   c convex, X_δ closed convex,

is assumed feasible and to have a **unique** solution for every N and every sample
(ties broken by a fixed rule, e.g. the lexicographically smallest minimiser). The risk
(violation probability) of x is

    V(x) = P{δ : x ∉ X_δ}       (the probability that a new flight violates x).

Each bound below gives an ε with  P^N{V(x*) > ε} ≤ β : with confidence 1 − β over the
draw of the N flights, a new flight violates the tolerance with probability at most ε.
β may be as small as 1e-12 (the certificate then fails only with probability 1e-12).

Theorems
--------
**a priori** — Campi & Garatti (2008), "The exact feasibility of randomized solutions of
uncertain convex programs", SIAM J. Optim. 19(3):1211–1230, Theorem 1. Convexity,
existence and uniqueness:

    P^N{V(x*) > ε} ≤ Σ_{i=0}^{d−1} C(N, i) ε^i (1 − ε)^{N−i}   (= P{Bin(N, ε) ≤ d − 1}),

with equality for "fully-supported" problems, so ε is the smallest value making the right
side ≤ β (ε = 1 when N < d). Only d (the number of decision variables) enters.

**wait-and-judge** — Campi & Garatti (2018), "Wait-and-judge scenario optimization",
Math. Program. 167:155–189, Theorem 1. Convexity, existence and uniqueness, and
**non-degeneracy** (with probability one the program restricted to its support
constraints has the same solution as the full program). With s* the number of support
constraints (constraints whose removal changes x*):

    P^N{V(x*) > ε(s*)} ≤ β,   ε(k) = 1 − t(k),  ε(N) = 1,

t(k) the unique root in (0, 1) of  β/(N+1) Σ_{i=k}^{N} C(i, k) t^{i−k} − C(N, k) t^{N−k} = 0.

**risk-and-complexity** — Garatti & Campi (2022), "Risk and complexity in scenario
optimization", Math. Program. 191:243–279 (upper bound). Valid **without non-degeneracy**:
k is the cardinality of a compression (support) set — a sub-sample, selected from the
flights by a fixed rule, on which the program returns the same x* (consistency: x* from
the compression set satisfies all N flights). Then P^N{V(x*) > ε̄(k*)} ≤ β with

    ε̄(k) = 1 − t(k),  ε̄(N) = 1,
    t(k) the unique root in (0, 1) of  β/N Σ_{m=k}^{N−1} C(m, k) t^{m−k} − C(N, k) t^{N−k} = 0.

The same paper's two-sided result (non-degenerate problems) gives, with confidence 1 − β,
ε_(k) ≤ V(x*) ≤ ε̄₂(k), where t_(k) < t̄(k) are the two roots in (0, ∞) of

    β/(2N) Σ_{m=k}^{N−1} C(m, k) t^{m−k} + β/(6N) Σ_{m=N+1}^{4N} C(m, k) t^{m−k} − C(N, k) t^{N−k} = 0

and ε_(k) = max{0, 1 − t̄(k)} (:func:`risk_complexity_lower`). Both polynomials are the ones
of the MATLAB routine printed in the paper's appendix. Algebra (below) gives
ε̄(k) ≤ ε_wait-and-judge(k) for every (N, k, β): the newer bound is never looser.

**sampling-and-discarding** — Campi & Garatti (2011), "A sampling-and-discarding approach
to chance-constrained optimization: feasibility and optimality", J. Optim. Theory Appl.
148:257–280, Theorem 2.1. Convexity, existence and uniqueness; q of the N flights are
removed by any rule such that the final solution violates every removed flight:

    P^N{V(x*) > ε} ≤ C(q+d−1, q) Σ_{i=0}^{q+d−1} C(N, i) ε^i (1 − ε)^{N−i};

ε is the smallest value making the right side ≤ β. With q = 0 it is the a priori bound.

**binomial** — Clopper & Pearson (1934), Biometrika 26:404–413. Not a scenario bound:
a fixed x checked on n further i.i.d. flights (not used to compute x) of which v violate
it. The one-sided upper bound p̄ with P{Bin(n, p̄) ≤ v} = β gives P{V(x) > p̄} ≤ β.

Numerics
--------
The binomial tails are regularised incomplete beta functions,
P{Bin(n, p) ≤ v} = 1 − I_p(v+1, n−v), so the a priori, discarding and Clopper–Pearson ε
are beta quantiles (:func:`scipy.special.betainccinv`, :func:`scipy.special.betaincinv`)
with no root finding. The two polynomial equations are turned into binomial tails too:
with ε = 1 − t, Σ_{i=k}^{M−1} C(i, k) t^{i−k} ε^{k+1} is the probability that the (k+1)-th
success of Bernoulli(ε) trials comes by trial M, i.e. P{Bin(M, ε) ≥ k+1}. Hence

    wait-and-judge:       β P{Bin(N+1, ε) ≥ k+1} = (N+1) C(N, k) ε^{k+1} (1−ε)^{N−k},
    risk-and-complexity:  β P{Bin(N,   ε) ≥ k+1} =  N    C(N, k) ε^{k+1} (1−ε)^{N−k},

each solved in logs for logit ε with :func:`scipy.optimize.brentq` (O(1) work per
evaluation, so N up to 10⁷ costs microseconds). Both sides share Σ_{m<N}: wait-and-judge
is β S = (N+1−β) C(N,k) t^{N−k} against β S = N C(N,k) t^{N−k}, whence ε̄ ≤ ε_wj. The
two-sided lower bound may have its root at t > 1, outside the probability picture: it is
solved by Newton's method on the convex log-sum-exp of its 4N terms in u = ln t (O(N) per
evaluation, about 3 s at N = 10⁶).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from numbers import Integral

import numpy as np
from scipy.optimize import brentq
from scipy.special import betainc, betainccinv, betaincinv, expit, gammaln, log_expit

METHODS: dict[str, str] = {
    "a_priori": "Campi & Garatti 2008 (SIAM J. Optim. 19): d decision variables; convex, "
                "i.i.d. flights, unique solution",
    "wait_and_judge": "Campi & Garatti 2018 (Math. Program. 167): k support constraints; convex, "
                      "i.i.d., unique solution, non-degenerate",
    "risk_and_complexity": "Garatti & Campi 2022 (Math. Program. 191): k = size of a compression "
                           "set; convex, i.i.d., unique solution, no non-degeneracy needed",
    "discarding": "Campi & Garatti 2011 (JOTA 148): d variables, q flights removed and violated "
                  "by the solution; convex, i.i.d., unique solution",
    "binomial": "Clopper & Pearson 1934: k violations among n independent validation flights "
                "of a fixed solution",
}

_LOG_FLOOR = -1.0e3  # stands for log 0 (an underflowed tail): any value < log(β/(k+1)) works


def _integer(name: str, value: object, lo: int, hi: int | None = None) -> int:
    """``value`` as an int in [lo, hi], else ValueError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, Integral):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    value = int(value)
    if value < lo or (hi is not None and value > hi):
        upper = "" if hi is None else f" and ≤ {hi}"
        raise ValueError(f"{name} must be ≥ {lo}{upper}, got {value}")
    return value


def _probability(name: str, value: object) -> float:
    """``value`` as a float strictly inside (0, 1), else ValueError naming ``name``."""
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number in (0, 1), got {value!r}") from None
    if not 0.0 < number < 1.0:
        raise ValueError(f"{name} must be in (0, 1), got {value!r}")
    return number


def _log_comb(n: int | np.ndarray, k: int | np.ndarray) -> float | np.ndarray:
    """ln C(n, k) via ln Γ."""
    return gammaln(np.add(n, 1)) - gammaln(np.add(k, 1)) - gammaln(np.subtract(n, k) + 1)


# --------------------------------------------------------------------------- binomial tails
def _cp_upper(n: int, v: int, beta: float) -> float:
    """p with P{Bin(n, p) ≤ v} = β (no argument checks; β may be below 1e-300 → 0 handled)."""
    if v >= n:
        return 1.0
    if v == 0:
        return float(-math.expm1(math.log(beta) / n))
    # P{Bin(n,p) ≤ v} = 1 − I_p(v+1, n−v): betainccinv solves 1 − I_p = β without forming 1 − β.
    return float(betainccinv(v + 1, n - v, beta))


def binomial_upper(n: int, v: int, beta: float) -> float:
    """One-sided Clopper–Pearson upper bound on a probability from v events in n trials.

    Parameters
    ----------
    n : int
        Number of independent trials (validation flights), ≥ 1.
    v : int
        Number of events observed (violating flights), 0 ≤ v ≤ n.
    beta : float
        Confidence parameter in (0, 1).

    Returns
    -------
    float
        p̄ with P{Bin(n, p̄) ≤ v} = β (1 − β^{1/n} for v = 0, 1 for v = n), so that
        P{p > p̄} ≤ β whatever the true p.
    """
    n = _integer("n", n, 1)
    v = _integer("v", v, 0, n)
    return _cp_upper(n, v, _probability("beta", beta))


def binomial_lower(n: int, v: int, beta: float) -> float:
    """One-sided Clopper–Pearson lower bound: p with P{Bin(n, p) ≥ v} = β (0 for v = 0).

    Parameters
    ----------
    n : int
        Number of independent trials (validation flights), ≥ 1.
    v : int
        Number of events observed (violating flights), 0 ≤ v ≤ n.
    beta : float
        Confidence parameter in (0, 1).

    Returns
    -------
    float
        p_ with P{Bin(n, p_) ≥ v} = β (0 for v = 0, β^{1/n} for v = n), so that
        P{p < p_} ≤ β whatever the true p.

    Raises
    ------
    ValueError
        n, v or beta out of range.
    """
    n = _integer("n", n, 1)
    v = _integer("v", v, 0, n)
    beta = _probability("beta", beta)
    if v == 0:
        return 0.0
    if v == n:
        return float(math.exp(math.log(beta) / n))
    # P{Bin(n,p) ≥ v} = I_p(v, n−v+1)
    return float(betaincinv(v, n - v + 1, beta))


# --------------------------------------------------------------------------- scenario bounds
def a_priori_epsilon(n: int, d: int, beta: float) -> float:
    """Campi–Garatti (2008) ε: smallest ε with P{Bin(n, ε) ≤ d − 1} ≤ β.

    Parameters
    ----------
    n : int
        Number of flights N ≥ 1.
    d : int
        Number of decision variables, ≥ 1.
    beta : float
        Confidence parameter in (0, 1).

    Returns
    -------
    float
        ε in (0, 1]; 1 when n < d.
    """
    n = _integer("n", n, 1)
    d = _integer("d", d, 1)
    return _cp_upper(n, d - 1, _probability("beta", beta))


def discarding_epsilon(n: int, d: int, q: int, beta: float) -> float:
    """Campi–Garatti (2011) ε after discarding q flights (all violated by the solution).

    Smallest ε with C(q+d−1, q) P{Bin(n, ε) ≤ q+d−1} ≤ β, i.e. the a priori bound at
    v = q + d − 1 and β / C(q+d−1, q). Returns 1 when q + d − 1 ≥ n or when that β
    underflows (a vacuous certificate, never a wrong one).

    Parameters
    ----------
    n : int
        Number of flights N ≥ 1.
    d : int
        Number of decision variables, ≥ 1.
    q : int
        Number of discarded flights, 0 ≤ q < n.
    beta : float
        Confidence parameter in (0, 1).

    Returns
    -------
    float
        ε in (0, 1].
    """
    n = _integer("n", n, 1)
    d = _integer("d", d, 1)
    q = _integer("q", q, 0, n - 1)
    beta = _probability("beta", beta)
    v = q + d - 1
    if v >= n:
        return 1.0
    try:
        beta_each = beta / math.comb(v, q)  # exact integer coefficient; β itself when q = 0
    except OverflowError:
        return 1.0
    return 1.0 if beta_each < 1e-300 else _cp_upper(n, v, beta_each)


def _tail_root(n: int, k: int, beta: float, trials: int, factor: float) -> float:
    """ε in (0, 1) solving β P{Bin(trials, ε) ≥ k+1} = factor C(n, k) ε^{k+1} (1−ε)^{n−k}.

    G(x) = ln(lhs / rhs) at ε = expit(x) increases from ln of a value < 1 (x → −∞) to +∞
    (x → +∞); the bracket is grown from x at ε = (k+1)/(n+2) in doubling steps.
    """
    log_beta = math.log(beta)
    log_rhs0 = math.log(factor) + float(_log_comb(n, k))

    def g(x: float) -> float:
        tail = float(betainc(k + 1, trials - k, expit(x)))
        log_lhs = log_beta + (math.log(tail) if tail > 0.0 else _LOG_FLOOR)
        return log_lhs - (log_rhs0 + (k + 1) * float(log_expit(x)) + (n - k) * float(log_expit(-x)))

    x0 = math.log((k + 1) / (n + 1 - k))  # logit of (k+1)/(n+2)
    lo, hi, step = x0, x0, 1.0
    if g(x0) < 0.0:
        while g(hi) < 0.0:
            lo, hi, step = hi, hi + step, 2.0 * step
    else:
        while g(lo) >= 0.0:
            hi, lo, step = lo, lo - step, 2.0 * step
    x_root = brentq(g, lo, hi, xtol=1e-13, rtol=4.0 * np.finfo(float).eps, maxiter=500)
    return float(expit(x_root))


def wait_and_judge_epsilon(n: int, k: int, beta: float) -> float:
    """Campi–Garatti (2018) ε(k) for a non-degenerate problem with k support constraints.

    Parameters
    ----------
    n : int
        Number of flights N ≥ 1.
    k : int
        Number of support constraints, 0 ≤ k ≤ n.
    beta : float
        Confidence parameter in (0, 1).

    Returns
    -------
    float
        ε(k) = 1 − t(k), t(k) the root in (0, 1) of
        β/(N+1) Σ_{i=k}^{N} C(i,k) t^{i−k} = C(N,k) t^{N−k}; ε(N) = 1.
    """
    n = _integer("n", n, 1)
    k = _integer("k", k, 0, n)
    beta = _probability("beta", beta)
    if k == n:
        return 1.0
    return _tail_root(n, k, beta, trials=n + 1, factor=n + 1.0)


def risk_complexity_epsilon(n: int, k: int, beta: float) -> float:
    """Garatti–Campi (2022) upper bound ε̄(k), k = size of a compression (support) set.

    Valid without non-degeneracy.

    Parameters
    ----------
    n : int
        Number of flights N ≥ 1.
    k : int
        Size of the compression set, 0 ≤ k ≤ n.
    beta : float
        Confidence parameter in (0, 1).

    Returns
    -------
    float
        ε̄(k) = 1 − t(k), t(k) the root in (0, 1) of β/N Σ_{m=k}^{N−1} C(m,k) t^{m−k} =
        C(N,k) t^{N−k}; ε̄(N) = 1.
    """
    n = _integer("n", n, 1)
    k = _integer("k", k, 0, n)
    beta = _probability("beta", beta)
    if k == n:
        return 1.0
    return _tail_root(n, k, beta, trials=n, factor=float(n))


def _two_sided_terms(n: int, k: int, beta: float) -> tuple[np.ndarray, np.ndarray]:
    """Log-coefficients a_m and exponents m − N of the two-sided polynomial divided by
    C(N,k) t^{N−k}: the equation is logsumexp(a_m + (m−N) u) = 0 with u = ln t."""
    m = np.concatenate([np.arange(k, n), np.arange(n + 1, 4 * n + 1)])
    weight = np.where(m < n, math.log(beta / (2.0 * n)), math.log(beta / (6.0 * n)))
    return weight + _log_comb(m, k) - float(_log_comb(n, k)), (m - n).astype(float)


def risk_complexity_lower(n: int, k: int, beta: float) -> float:
    """Garatti–Campi (2022) two-sided lower bound ε_(k) (non-degenerate problems).

    ε_(k) = max{0, 1 − t̄(k)}, t̄(k) the larger root in (0, ∞) of the two-sided polynomial
    (module docstring); P^N{V(x*) < ε_(k*)} ≤ β. O(N) work per evaluation (4N terms).

    f(u) = ln(Σ_m e^{a_m + (m−N)u}) is convex in u = ln t, so Newton's method started at
    u = 0 (right of the larger root when f(0) ≥ 0 and f'(0) > 0) decreases monotonically to
    it: every iterate gives t ≥ t̄, i.e. a lower bound no larger than ε_(k).

    Parameters
    ----------
    n : int
        Number of flights N ≥ 1.
    k : int
        Number of support constraints, 0 ≤ k ≤ n.
    beta : float
        Confidence parameter in (0, 1).

    Returns
    -------
    float
        ε_(k) in [0, 1); 0 where the polynomial is already negative at t = 1 (the usual
        case for k ≪ N).
    """
    n = _integer("n", n, 1)
    k = _integer("k", k, 0, n)
    beta = _probability("beta", beta)
    coef, power = _two_sided_terms(n, k, beta)

    def value_and_slope(u: float) -> tuple[float, float]:
        a = coef + power * u
        top = a.max()
        w = np.exp(a - top)
        total = w.sum()
        return float(top + math.log(total)), float(np.dot(w, power) / total)

    u = 0.0
    value, slope = value_and_slope(u)
    if value < 0.0 or slope <= 0.0:
        return 0.0  # t̄ ≥ 1
    for _ in range(200):
        step = value / slope
        u -= step
        value, slope = value_and_slope(u)
        if slope <= 0.0:
            return 0.0  # passed the minimum: no pair of real roots, only the trivial bound
        if value <= 0.0 or step <= 1e-15 * max(1.0, abs(u)):
            break
    return max(0.0, float(-math.expm1(u)))


# --------------------------------------------------------------------------- dispatch
def _required(method: str, name: str, value: int | None) -> int:
    if value is None:
        raise ValueError(f"method {method!r} needs {name}")
    return value


def epsilon(method: str, n: int, beta: float, *, k: int | None = None, d: int | None = None,
            q: int = 0) -> float:
    """ε of the named bound (a key of :data:`METHODS`) for n flights at confidence 1 − β.

    Parameters
    ----------
    method : str
        'a_priori' (uses d), 'wait_and_judge' or 'risk_and_complexity' (use k, the support
        or compression-set size), 'discarding' (uses d and q) or 'binomial' (uses k as the
        number of violations v among n validation flights).
    n : int
        Number of flights N ≥ 1.
    beta : float
        Confidence parameter in (0, 1).
    k, d : int, optional
        Support (or violation) count and number of decision variables, as the method needs.
    q : int
        Number of discarded flights (``discarding``).

    Returns
    -------
    float
        ε in [0, 1]: with confidence 1 − β a new flight violates the result with
        probability at most ε.

    Raises
    ------
    ValueError
        An unknown method, a count it needs missing, or an argument out of range.
    """
    if method == "a_priori":
        return a_priori_epsilon(n, _required(method, "d", d), beta)
    if method == "wait_and_judge":
        return wait_and_judge_epsilon(n, _required(method, "k", k), beta)
    if method == "risk_and_complexity":
        return risk_complexity_epsilon(n, _required(method, "k", k), beta)
    if method == "discarding":
        return discarding_epsilon(n, _required(method, "d", d), q, beta)
    if method == "binomial":
        return binomial_upper(n, _required(method, "k", k), beta)
    raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")


def _smallest_n(method: str, k: int | None, d: int | None, q: int) -> int:
    """Smallest N the method accepts with these k, q."""
    if method in ("wait_and_judge", "risk_and_complexity", "binomial"):
        return max(1, _integer("k", k, 0) if k is not None else 1)
    if method == "discarding":
        return _integer("q", q, 0) + 1
    return 1


def flights_needed(epsilon_target: float, beta: float, *, method: str, k: int | None = None,
                   d: int | None = None, q: int = 0, n_max: int = 10**7) -> int:
    """Smallest number of flights N with ε(N) ≤ ``epsilon_target`` (k, d, q held fixed).

    ε(N) is non-increasing in N: an exponential search brackets N, bisection finds it.

    Parameters
    ----------
    epsilon_target : float
        The ε wanted, in (0, 1).
    beta : float
        Confidence parameter in (0, 1).
    method : str
        A key of :data:`METHODS` (as :func:`epsilon`).
    k, d : int, optional
        Support (or violation) count and number of decision variables, as the method needs.
    q : int
        Number of discarded flights (``discarding``).
    n_max : int
        Largest N searched.

    Returns
    -------
    int
        The smallest N ≤ n_max with ε(N) ≤ ``epsilon_target``.

    Raises
    ------
    ValueError
        ε(n_max) still above the target, an unknown method or an argument out of range.
    """
    target = _probability("epsilon_target", epsilon_target)
    n_max = _integer("n_max", n_max, 1)
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")

    def eps_at(n: int) -> float:
        return epsilon(method, n, beta, k=k, d=d, q=q)

    lo = _smallest_n(method, k, d, q)
    if lo > n_max:
        raise ValueError(f"n_max = {n_max} is below the smallest usable N = {lo}")
    if eps_at(lo) <= target:
        return lo
    hi = lo
    while eps_at(hi) > target:  # invariant: eps_at(lo) > target
        if hi == n_max:
            raise ValueError(f"epsilon_target = {target:g} not reached with n_max = {n_max} "
                             f"flights ({method}: ε = {eps_at(n_max):.3g})")
        lo, hi = hi, min(2 * hi, n_max)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (lo, mid) if eps_at(mid) <= target else (mid, hi)
    return hi


def epsilon_curve(ns: Sequence[int], beta: float, *, method: str, k: int | None = None,
                  d: int | None = None, q: int = 0) -> np.ndarray:
    """ε(N) for every N in ``ns`` (k, d, q held fixed).

    Parameters
    ----------
    ns : sequence of int
        Numbers of flights.
    beta : float
        Confidence parameter in (0, 1).
    method : str
        A key of :data:`METHODS` (as :func:`epsilon`).
    k, d : int, optional
        Support (or violation) count and number of decision variables, as the method needs.
    q : int
        Number of discarded flights (``discarding``).

    Returns
    -------
    ndarray, shape (len(ns),)
        ε at each N, in the order of ``ns``.
    """
    bound: Callable[[int], float] = lambda n: epsilon(method, n, beta, k=k, d=d, q=q)  # noqa: E731
    return np.array([bound(int(n)) for n in np.asarray(ns).ravel()], dtype=float)

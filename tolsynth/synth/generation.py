"""Constraint generation: Clarabel with primal and dual objectives, cuts, row selection and
the one generation loop shared by the ball's cross-check, the box and the ellipsoid.

All problems live in κ-space (κ = D z, paper 3.1) on the normalised rows of
:mod:`tolsynth.synth.requirements` (``||G_k κ|| ≤ 1``; G_k = N_k/ρ*_k for the circular position
tolerance). Solver variables are additionally rescaled so that the numbers are O(1):
column j is scaled by its single-parameter limit c_j = 1/max_k ||G_k e_j|| (the largest
|κ_j| allowed with all other errors zero), so every free box variable lies in [0, 1].

Big problems are solved by *constraint generation*: a reduced conic problem on the most
binding epochs (its optimum is an upper bound — a relaxation), an exact NumPy check over
ALL epochs (zonotope vertex formula, :mod:`tolsynth.synth.zonotope`), the most violated rows are
added, repeat until the max relative violation ≤ ``tol`` (1e-7, :func:`generate`). The
reported solution is then scaled down to be exactly feasible (a lower bound) and is
certified by the full check of :mod:`tolsynth.synth.checks` (one threshold,
``GUARANTEE_TOL``). One CVXPY problem with all 10⁵ … 10⁷ cones is never built (Clarabel
fails on 7.5e4 here).

Clarabel is called through ``problem.get_problem_data`` / ``solve_via_data`` so that its
primal and dual objectives (and hence the duality gap) are reported.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import cvxpy as cp
import numpy as np

from tolsynth.errors import (
    InaccurateError,
    InfeasibleError,
    SolverError,
    UnboundedError,
)
from tolsynth.synth import checks, zonotope
from tolsynth.synth.checks import GUARANTEE_TOL
from tolsynth.synth.requirements import Rows

if TYPE_CHECKING:
    from tolsynth.core.maps import MapSet
    from tolsynth.synth.requirements import Reqs



#: Relative violation at which constraint generation stops (the reduced problem's solution
#: is then scaled down to be exactly feasible and certified by :mod:`tolsynth.synth.checks`).
GENERATION_TOL = 1e-7
#: The certification threshold (alias of :data:`tolsynth.synth.checks.GUARANTEE_TOL`).
TOL = GUARANTEE_TOL


# ----------------------------------------------------------------------------------------
# Clarabel with primal and dual objectives
# ----------------------------------------------------------------------------------------
@dataclass
class SolveInfo:
    """What Clarabel reported on one conic problem (:func:`solve_clarabel`).

    Attributes
    ----------
    status : str
        'optimal', or 'inaccurate (<Clarabel status>)'.
    primal, dual : float or None
        Primal and dual objective values of the conic (minimisation) form, the dual from
        ``solve_via_data`` (None when not finite).
    iterations : int
        Interior-point iterations.
    solve_time : float
        Clarabel's solve time, in s.
    """

    status: str
    primal: float | None
    dual: float | None
    iterations: int
    solve_time: float

    @property
    def duality_gap(self) -> float | None:
        """|primal − dual| / max(1, |primal|) (None when either is unknown)."""
        if self.primal is None or self.dual is None:
            return None
        return abs(self.primal - self.dual) / max(1.0, abs(self.primal))


def solve_clarabel(problem: cp.Problem, what: str = "problem", **opts) -> SolveInfo:
    """Solve with Clarabel via get_problem_data/solve_via_data; raise typed errors on failure.

    Parameters
    ----------
    problem : cvxpy.Problem
        The (reduced) conic problem; its variables get the solution.
    what : str
        Name of the problem in error messages.
    **opts
        Clarabel settings overriding the defaults (gaps and feasibility 1e-10, 300 iterations).

    Returns
    -------
    SolveInfo
        Status, Clarabel's primal and dual objectives of the conic (minimisation) form,
        iterations and solve time [s].

    Raises
    ------
    InfeasibleError, UnboundedError, InaccurateError, SolverError
    """
    settings = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10,
                "max_iter": 300}
    settings.update(opts)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")          # geo_mean's exact SOC approximation notice
        data, chain, inv = problem.get_problem_data(cp.CLARABEL)
    for d in inv:
        if hasattr(d, "solver_options") and d.solver_options is None:
            d.solver_options = {}
    try:
        sol = chain.solve_via_data(problem, data, False, False, settings)
    except Exception as exc:  # pragma: no cover - solver crash
        raise SolverError(f"{what}: Clarabel failed: {exc}") from None
    st = str(sol.status)
    if st in ("PrimalInfeasible", "AlmostPrimalInfeasible"):
        raise InfeasibleError(f"{what}: the requirement cannot be met (solver: {st})")
    if st in ("DualInfeasible", "AlmostDualInfeasible"):
        raise UnboundedError(f"{what}: unbounded (solver: {st}); add caps")
    if sol.x is None or sol.z is None or st not in ("Solved", "AlmostSolved",
                                                    "InsufficientProgress", "MaxIterations",
                                                    "MaxTime"):
        raise InaccurateError(f"{what}: solver stopped with status {st}")
    for d in inv:
        if hasattr(d, "solver_options"):
            d.solver_options = {"accept_unknown": True}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        problem.unpack_results(sol, chain, inv)
    if problem.status not in ("optimal", "optimal_inaccurate"):
        raise InaccurateError(f"{what}: solver stopped with status {st}")
    primal = float(sol.obj_val) if np.isfinite(sol.obj_val) else None
    dual = float(sol.obj_val_dual) if np.isfinite(sol.obj_val_dual) else None
    status = "optimal" if st == "Solved" else f"inaccurate ({st})"
    return SolveInfo(status, primal, dual, int(sol.iterations), float(sol.solve_time))


# ----------------------------------------------------------------------------------------
# Cuts and row selection
# ----------------------------------------------------------------------------------------
def _row_patterns(rows: Rows, idx: np.ndarray, h: np.ndarray, per_row: int
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Top ``per_row`` sign patterns (by vertex norm at h) of rows idx → (row ids, patterns)."""
    G = rows.G[idx]
    s = zonotope.sign_patterns(G)                                      # (n, m, m)
    y = np.einsum("nkj,nrj->nkr", s.astype(float), G * h[None, None, :])
    nrm = np.einsum("nkr,nkr->nk", y, y)
    p = min(per_row, s.shape[1])
    top = np.argsort(-nrm, axis=1)[:, :p]
    rid = np.repeat(idx, p)
    pats = s[np.arange(len(idx))[:, None], top].reshape(-1, rows.m)
    return rid, pats


class _Cuts:
    """Cuts of the reduced box problem: (row, sign pattern) pairs for 2-row blocks
    (deduplicated up to sign) and whole 1-row (linear) blocks."""

    def __init__(self, m: int) -> None:
        self.rid = np.zeros(0, np.int64)
        self.pat = np.zeros((0, m), np.int8)
        self.linear_rows: list[int] = []
        self._seen: set[bytes] = set()

    def add(self, rid: np.ndarray, pat: np.ndarray) -> int:
        """Add (row, pattern) pairs not present yet (either sign); returns how many."""
        keep = []
        for k, (r, p) in enumerate(zip(rid, pat, strict=True)):
            key = int(r).to_bytes(8, "little") + p.tobytes()
            key_neg = int(r).to_bytes(8, "little") + (-p).tobytes()
            if key in self._seen or key_neg in self._seen:
                continue
            self._seen.add(key)
            keep.append(k)
        if keep:
            self.rid = np.concatenate([self.rid, rid[keep]])
            self.pat = np.concatenate([self.pat, pat[keep].astype(np.int8)])
        return len(keep)

    def add_violated(self, rows: Rows, bad: np.ndarray, verts: np.ndarray, h: np.ndarray,
                     patterns_per_row: int) -> int:
        """Add the violated rows ``bad``: each 2-row block's maximising pattern (from the
        exact check's vertices ``verts`` (K, m)) and its next best ones at h (m,); each
        1-row block whole. Returns the number of new cuts."""
        nonlinear = bad[~rows.linear[bad]]
        added = 0
        if len(nonlinear):
            added += self.add(nonlinear, np.where(verts[nonlinear] < 0, -1, 1).astype(np.int8))
            added += self.add(*_row_patterns(rows, nonlinear, h, patterns_per_row))
        known = set(self.linear_rows)
        new_linear = [int(k) for k in bad[rows.linear[bad]] if int(k) not in known]
        self.linear_rows += new_linear
        return added + len(new_linear)

    def constraints(self, rows: Rows, h) -> list:
        """CVXPY constraints of the cuts for the half-widths h (expression (m,)): one
        vectorised SOC ||G_k diag(s) h|| ≤ 1 (first) and Σ_j |g_kj| h_j ≤ 1."""
        cons = []
        if len(self.rid):
            Gc = rows.G[self.rid] * self.pat[:, None, :].astype(float)      # (n, 2, m)
            cons.append(cp.SOC(np.ones(len(Gc)), _cone_pair(Gc, h), axis=0))
        if self.linear_rows:
            cons.append(np.abs(rows.G[np.array(self.linear_rows), 0, :]) @ h <= 1.0)
        return cons


def _pick(rows: Rows, mapset: MapSet, score: np.ndarray, cand: np.ndarray, n: int) -> np.ndarray:
    """Up to n rows of ``cand`` with the largest score, preferring local maxima in time.

    Neighbouring epochs of one trajectory are nearly identical constraints; taking local
    maxima (per block and trajectory) keeps the reduced problem small and diverse.
    """
    if len(cand) == 0:
        return cand
    tr = np.asarray(mapset.traj)[rows.epoch]
    same_prev = np.r_[False, (rows.block[1:] == rows.block[:-1]) & (tr[1:] == tr[:-1])]
    same_next = np.r_[same_prev[1:], False]
    prev = np.r_[-np.inf, score[:-1]]
    nxt = np.r_[score[1:], -np.inf]
    peak = (~same_prev | (score >= prev)) & (~same_next | (score >= nxt))
    c_peak = cand[peak[cand]]
    c_rest = cand[~peak[cand]]
    out = c_peak[np.argsort(-score[c_peak])][:n]
    if len(out) < n and len(c_rest):
        out = np.r_[out, c_rest[np.argsort(-score[c_rest])][:n - len(out)]]
    return out


def _where(rows: Rows, mapset: MapSet, k: int) -> tuple[str, float, int]:
    e = int(rows.epoch[k])
    return str(mapset.names[int(mapset.traj[e])]), float(mapset.t[e]), e


# ----------------------------------------------------------------------------------------
# One constraint-generation loop (ball cross-check, box, ellipsoid)
# ----------------------------------------------------------------------------------------
@dataclass
class Generation:
    """Outcome of :func:`generate`.

    Attributes
    ----------
    rounds : int
        Rounds run.
    info : SolveInfo or None
        The last round's solver info (None when no round ran).
    history : list of float
        The max relative violation of each round (exact check over all rows).
    round_s : float
        The time spent in the rounds, in s.
    """

    rounds: int
    info: SolveInfo | None
    history: list[float]
    round_s: float


def generate(solve_round: Callable[[], tuple[SolveInfo, np.ndarray]],
             add_violated: Callable[[np.ndarray, np.ndarray], int], *, tol: float,
             max_rounds: int) -> Generation:
    """Constraint generation: solve the reduced problem, check every row
    exactly, add the violated ones, repeat.

    Parameters
    ----------
    solve_round : callable () -> (SolveInfo, ndarray of shape (K,))
        Builds and solves the reduced problem on the current rows and returns the exact
        per-row ratio (K,) (≤ 1 where the row holds) of its solution over ALL K rows.
    add_violated : callable (bad (n,) int, violation (K,)) -> int
        Adds (some of) the violated rows ``bad`` (n,) to the reduced problem, given the
        violations (K,) of every row; returns how many
        constraints it added (0 stops the loop: nothing left to add).
    tol : float
        Stop when max(ratio − 1) ≤ tol (relative violation).
    max_rounds : int
        Upper limit of rounds.

    Returns
    -------
    Generation
        Rounds run, the last solver info and each round's max violation.
    """
    history: list[float] = []
    info, round_s, rounds = None, 0.0, 0
    for rounds in range(1, max_rounds + 1):  # noqa: B007 (rounds reported)
        started = time.perf_counter()
        info, ratio = solve_round()
        round_s += time.perf_counter() - started
        violation = ratio - 1.0
        history.append(float(violation.max()))
        bad = np.flatnonzero(violation > tol)
        if len(bad) == 0 or add_violated(bad, violation) == 0:
            break
    return Generation(rounds, info, history, round_s)


def _new_rows(bad: np.ndarray, active: np.ndarray) -> np.ndarray:
    return bad[~np.isin(bad, active)]


def _coverage(rows: Rows, mapset: MapSet, req: Reqs) -> dict:
    """Certificate fields saying which epochs the exact check covered."""
    stride = checks.grid_stride(mapset, req)
    n, text = checks.coverage(rows, stride)
    return {"epochs_covered": n, "stride_s": stride, "coverage": text}


def _cone_pair(G: np.ndarray, x) -> cp.Expression:
    """(2, n) stack of the two rows of G (n, 2, m) applied to the expression x (m,)."""
    return cp.vstack([G[:, 0, :] @ x, G[:, 1, :] @ x])

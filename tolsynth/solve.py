"""Guaranteed-set solvers: ball, box, worst case, ellipsoid (NOTES §4), with certificates.

All problems live in κ-space (κ = D z, paper 3.1) on the normalised rows of
:mod:`tolsynth.requirements` (``||G_k κ|| ≤ 1``; G_k = N_k/ρ*_k for the circular position
tolerance). Solver variables are additionally rescaled so that the numbers are O(1):
column j is scaled by its single-parameter limit c_j = 1/max_k ||G_k e_j|| (the largest
|κ_j| allowed with all other errors zero), so every free box variable lies in [0, 1].

Big problems are solved by *constraint generation*: a reduced conic problem on the most
binding epochs (its optimum is an upper bound — a relaxation), an exact NumPy check over
ALL epochs (zonotope vertex formula, :mod:`tolsynth.zonotope`), the most violated rows are
added, repeat until the max relative violation ≤ ``tol`` (1e-7). The reported solution is
then scaled down to be exactly feasible (a lower bound) and is certified by the full check.
One CVXPY problem with all 10⁵ … 10⁷ cones is never built (Clarabel fails on 7.5e4 here).

Clarabel is called through ``problem.get_problem_data`` / ``solve_via_data`` so that its
primal and dual objectives (and hence the duality gap) are reported.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import cvxpy as cp
import numpy as np
import pandas as pd

from . import units, zonotope
from .errors import InaccurateError, InfeasibleError, InputError, SolverError, UnboundedError
from .requirements import Rows, build_rows
from .results import BallResult, BoxResult, Certificate, EllipsoidResult, WorstCaseResult

if TYPE_CHECKING:
    from .maps import MapSet
    from .requirements import Reqs


TOL = 1e-7


#: Per-parameter values: {parameter or group name: SI value or "value unit"} or an (m,)
#: SI array.
Spec = Mapping[str, float | str] | np.ndarray | Sequence[float]


# ----------------------------------------------------------------------------------------
# Clarabel with primal and dual objectives
# ----------------------------------------------------------------------------------------
@dataclass
class SolveInfo:
    status: str
    primal: float | None
    dual: float | None
    iterations: int
    solve_time: float

    @property
    def duality_gap(self) -> float | None:
        if self.primal is None or self.dual is None:
            return None
        return abs(self.primal - self.dual) / max(1.0, abs(self.primal))


def solve_clarabel(problem: cp.Problem, what: str = "problem", **opts) -> SolveInfo:
    """Solve with Clarabel via get_problem_data/solve_via_data; raise typed errors on failure.

    Returns Clarabel's primal and dual objectives of the conic (minimisation) form.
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
# Cones of "box |κ| ≤ h inside ||G κ|| ≤ 1"
# ----------------------------------------------------------------------------------------
def box_cones(rows: Rows, h) -> list:
    """Exact CVXPY constraints for a box |κ| ≤ h (expression (m,)) on all given rows.

    Non-linear rows: ||G_k diag(s_kp) h|| ≤ 1 for the m sign patterns (one vectorised SOC);
    linear rows: Σ_j |g_kj| h_j ≤ 1.
    """
    cons = []
    lin = rows.linear
    if (~lin).any():
        G = rows.G[~lin]
        s = zonotope.sign_patterns(G).astype(float)                  # (K, m, m)
        M = (G[:, None, :, :] * s[:, :, None, :]).reshape(-1, 2, rows.m)
        M = np.unique(M, axis=0)
        cons.append(cp.SOC(np.ones(len(M)), cp.vstack([M[:, 0, :] @ h, M[:, 1, :] @ h]), axis=0))
    if lin.any():
        cons.append(np.abs(rows.G[lin, 0, :]) @ h <= 1.0)
    return cons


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
    """Set of (row, sign pattern) cuts of the reduced problem (deduplicated)."""

    def __init__(self, m: int) -> None:
        self.rid = np.zeros(0, np.int64)
        self.pat = np.zeros((0, m), np.int8)
        self._seen: set[bytes] = set()

    def add(self, rid: np.ndarray, pat: np.ndarray) -> int:
        n = 0
        keep = []
        for k, (r, p) in enumerate(zip(rid, pat, strict=True)):
            key = int(r).to_bytes(8, "little") + p.tobytes()
            key2 = int(r).to_bytes(8, "little") + (-p).tobytes()
            if key in self._seen or key2 in self._seen:
                continue
            self._seen.add(key)
            keep.append(k)
            n += 1
        if keep:
            self.rid = np.concatenate([self.rid, rid[keep]])
            self.pat = np.concatenate([self.pat, pat[keep].astype(np.int8)])
        return n


def _column_limits(G: np.ndarray) -> np.ndarray:
    """Single-parameter limits c_j = 1/max_k ||G_k e_j|| (inf for parameters with no effect)."""
    cn = np.sqrt(np.max(np.einsum("krj,krj->kj", G, G), axis=0))
    with np.errstate(divide="ignore"):
        return np.where(cn > 0, 1.0 / np.where(cn > 0, cn, 1.0), np.inf)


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
# Ball
# ----------------------------------------------------------------------------------------
def ball(mapset: MapSet, req: Reqs, *, cross_check: bool = True, tol: float = TOL,
         max_rounds: int = 30) -> BallResult:
    """Largest ball ||κ|| ≤ r in the guaranteed set: r = 1/max_k σ₁(G_k) (= ρ*/max σ₁(N_i)).

    Tangent point κ* = r v₁ at the maximising epoch; sign fixed so that the component of
    largest magnitude is positive. ``per_trajectory``: radius, time and epoch of each
    trajectory's own binding epoch (paper Table 2). The cross-check maximises r with a free
    centre c (||G_k c|| + r σ₁(G_k) ≤ 1) by constraint generation.
    """
    t0 = time.perf_counter()
    rows = build_rows(mapset, req)
    s1, v1 = rows.sigma()
    if not np.any(s1 > 0):
        raise UnboundedError("ball: the errors never influence the constrained quantities "
                             "(all maps are zero): the radius is unbounded")
    k = int(np.argmax(s1))
    r = 1.0 / s1[k]
    v = v1[k]
    j = int(np.argmax(np.abs(v)))
    if v[j] < 0:
        v = -v
    tangent = r * v
    traj, tsec, ep = _where(rows, mapset, k)
    per = {}
    rt = np.asarray(mapset.traj)[rows.epoch]
    for ti, name in enumerate(mapset.names):
        sel = np.flatnonzero(rt == ti)
        if len(sel) == 0:
            continue
        kk = sel[int(np.argmax(s1[sel]))]
        per[str(name)] = {"radius": float(1.0 / s1[kk]) if s1[kk] > 0 else float("inf"),
                          "time_s": float(mapset.t[rows.epoch[kk]]),
                          "epoch": int(rows.epoch[kk])}
    t1 = time.perf_counter()
    r_cvx = None
    info = None
    rounds = 0
    active = np.zeros(0, np.int64)
    if cross_check:
        Gs = rows.G * r                       # scaled: max σ₁ = 1, variables O(1)
        ss = s1 * r
        active = np.argsort(-ss)[:min(20, rows.K)]
        for rounds in range(1, max_rounds + 1):  # noqa: B007
            c = cp.Variable(rows.m)
            rr = cp.Variable(nonneg=True)
            Ga = Gs[active]
            X = cp.vstack([Ga[:, 0, :] @ c, Ga[:, 1, :] @ c])
            prob = cp.Problem(cp.Maximize(rr), [cp.SOC(1.0 - rr * ss[active], X, axis=0)])
            info = solve_clarabel(prob, "ball cross-check")
            cv, rv = np.asarray(c.value), float(rr.value)
            lhs = np.linalg.norm(Gs @ cv, axis=1) + rv * ss
            viol = lhs - 1.0
            bad = np.flatnonzero(viol > tol)
            bad = bad[~np.isin(bad, active)]
            if len(bad) == 0:
                break
            active = np.union1d(active, bad[np.argsort(-viol[bad])][:200])
        r_cvx = rv * r
    t2 = time.perf_counter()
    cert = Certificate(
        status="closed form" + (f"; cross-check {info.status}" if info else ""),
        primal_objective=info.primal if info else None,
        dual_objective=info.dual if info else None,
        duality_gap=info.duality_gap if info else None,
        gap=abs(r_cvx - r) / r if r_cvx is not None else 0.0,
        max_violation=float(np.max(s1) * r - 1.0), rounds=rounds,
        active_epochs=len(np.unique(rows.epoch[active])), active_cones=len(active),
        n_epochs=rows.K, guaranteed=True,
        timings={"closed_form_s": t1 - t0, "cross_check_s": t2 - t1})
    return BallResult(radius=float(r), radius_cvx=r_cvx,
                      radius_difference=(r_cvx - r) if r_cvx is not None else None,
                      tangent_kappa=tangent, trajectory=traj, time_s=tsec, epoch=ep,
                      per_trajectory=per, certificate=cert, mapset=mapset, requirement=req,
                      options={"cross_check": cross_check, "tol": tol})


# ----------------------------------------------------------------------------------------
# Box
# ----------------------------------------------------------------------------------------
def _si_map(mapset: MapSet, spec, what: str, *, allow_groups: bool = True) -> dict[int, float]:
    """{name or group: SI value or 'value unit'} → {index: SI value}."""
    model = mapset.model
    out: dict[int, float] = {}
    if spec is None:
        return out
    if isinstance(spec, dict):
        for key, val in spec.items():
            idx = model.group_members(key) if allow_groups else [model.index(key)]
            for i in idx:
                p = model.params[i]
                v = units.parse_quantity(val, p.dimension, where=f"{what} '{key}'")
                if not np.isfinite(v) or v < 0:
                    raise InputError(f"{what} '{key}': value must be finite and ≥ 0, got {val}")
                out[i] = abs(v)
        return out
    arr = np.asarray(spec, float)
    if arr.shape != (model.m,):
        raise InputError(f"{what}: expected {model.m} SI values (one per parameter), got "
                         f"shape {arr.shape}")
    return {i: abs(float(v)) for i, v in enumerate(arr)}


def _check_rows(rows: Rows, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return rows.box_ratio(h)


def box(mapset: MapSet, req: Reqs, objective: str = "uniform", shape: Spec | None = None,
        caps: Spec | None = None, floors: Spec | None = None,
        groups: Sequence[str | Sequence[str]] | None = None, fixed: Spec | None = None,
        weights: Spec | None = None, *, default_cap_factor: float | None = 10.0,
        validity_caps: bool = True,
        tol: float = TOL, max_rounds: int = 60, batch: int = 200, patterns_per_row: int = 4,
        initial_rows: int = 64, cross_check: bool = True) -> BoxResult:
    """Largest axis-aligned box |κ_j| ≤ h_j inside the guaranteed set (exact).

    ``objective``: 'uniform' — h = t w with w = ``shape`` (SI dict name/group → value, or (m,)
    SI array; default equal dimensionless half-widths = the paper's cube); closed form
    t = 1/max_k max_{box(w)} ||G_k κ||, also solved by CVXPY as cross-check. 'logvolume' —
    maximise Σ w_j log h_j (``weights``, default 1) via cp.geo_mean.
    ``caps``/``floors``: {name or group: SI value}; ``groups``: list of group/parameter-name
    lists whose members share one SI half-width (e.g. ['nu0']); ``fixed``: {name: SI value}
    known parameters, |z_j| = value enters the constraints but is not optimised.
    Default caps (logvolume only; ``default_cap_factor`` None disables): each parameter
    ≤ factor × the uniform-cube half-width (κ), so that parameters that barely matter do
    not get absurd tolerances; user caps override them per parameter.
    ``validity_caps`` (default): no half-width beyond the linear model's validity limit
    (:meth:`tolsynth.errormodel.ErrorModel.validity_caps`), whatever the other caps say.
    """
    t0 = time.perf_counter()
    if objective not in ("uniform", "logvolume"):
        raise InputError(f"box: unknown objective '{objective}' (use 'uniform' or 'logvolume')")
    model = mapset.model
    m, D = model.m, model.scale
    rows = build_rows(mapset, req)
    nz = np.flatnonzero(np.any(rows.G != 0, axis=(1, 2)))
    climit = _column_limits(rows.G)                      # κ units, inf if no influence
    fixed_si = _si_map(mapset, fixed, "box fixed")
    h0 = np.zeros(m)
    for i, v in fixed_si.items():
        h0[i] = v * D[i]
    free = np.array([i not in fixed_si for i in range(m)])
    if not free.any():
        raise InputError("box: every parameter is fixed, nothing to optimise")
    # fixed values alone
    if fixed_si:
        rr, _ = _check_rows(rows, h0)
        if rr.max() > 1.0 + tol:
            k = int(np.argmax(rr))
            tr, ts, _ = _where(rows, mapset, k)
            raise InfeasibleError(f"box: the fixed values alone already violate the tolerance "
                                  f"({rr[k]:.4g} × tolerance on '{tr}' at t = {ts:g} s)")
    # variables: one per free parameter or tied group
    var_of = -np.ones(m, np.int64)
    members: list[list[int]] = []
    for g in groups or []:
        names = [g] if isinstance(g, str) else list(g)
        idx = sorted({i for nm in names for i in model.group_members(nm)})
        idx = [i for i in idx if free[i]]
        if any(var_of[i] >= 0 for i in idx):
            raise InputError(f"box groups: parameter listed in two tied groups ({names})")
        if len(idx) > 1 and len({model.params[i].dimension for i in idx}) > 1:
            raise InputError(f"box groups: tied group {names} mixes physical dimensions")
        if idx:
            for i in idx:
                var_of[i] = len(members)
            members.append(idx)
    for i in range(m):
        if free[i] and var_of[i] < 0:
            var_of[i] = len(members)
            members.append([i])
    # uniform reference shape (κ)
    if shape is None:
        w = np.ones(m)
    else:
        ssi = _si_map(mapset, shape, "box shape")
        w = np.array([ssi.get(i, 0.0) * D[i] for i in range(m)])
        if not np.any(w > 0):
            raise InputError("box shape: all reference half-widths are zero")
    w = np.where(free, w, 0.0)
    wr, _ = _check_rows(rows, w)
    if wr.max() <= 0:
        if objective == "uniform":
            raise UnboundedError("box: the shape's parameters never influence the constrained "
                                 "error, the uniform scale is unbounded")
    t_cube = None
    cube_r = wr if shape is None else _check_rows(rows, np.where(free, 1.0, 0.0))[0]
    t_cube = 1.0 / cube_r.max() if cube_r.max() > 0 else np.inf
    # caps and floors (κ)
    cap = np.full(m, np.inf)
    if objective == "logvolume" and default_cap_factor is not None and np.isfinite(t_cube):
        cap[:] = default_cap_factor * t_cube
    for i, v in _si_map(mapset, caps, "box caps").items():
        cap[i] = v * D[i]
    vcaps = model.validity_caps() * D if validity_caps else np.full(m, np.inf)
    user_cap = cap.copy()
    cap = np.minimum(cap, vcaps)
    floor = np.zeros(m)
    for i, v in _si_map(mapset, floors, "box floors").items():
        floor[i] = v * D[i]
    if np.any(floor > cap):
        i = int(np.argmax(floor > cap))
        why = ("the linear model's validity limit" if vcaps[i] < user_cap[i] else
               "default cap = factor × uniform cube" if caps is None or
               model.names[i] not in caps else "")
        raise InfeasibleError(f"box: floor of '{model.names[i]}' ({floor[i] / D[i]:.4g} SI) "
                              f"exceeds its cap ({cap[i] / D[i]:.4g} SI"
                              + (f"; {why}" if why else "") + ")")
    if floors:
        rr, _ = _check_rows(rows, np.where(free, floor, 0.0) + h0)
        if rr.max() > 1.0 + tol:
            k = int(np.argmax(rr))
            tr, ts, _ = _where(rows, mapset, k)
            raise InfeasibleError(f"box: the floors (with fixed values) already violate the "
                                  f"tolerance ({rr[k]:.4g} × tolerance on '{tr}' at t = {ts:g} s)")

    # affine map h = T y + h0 ; per-variable scaling so y = O(1)
    if objective == "uniform":
        T = w[:, None].copy()
        sig = np.array([1.0 / wr.max() if wr.max() > 0 else 1.0])
        T = T * sig
        vcap = np.array([np.min(np.where(w > 0, cap / np.where(w > 0, T[:, 0], 1), np.inf))])
        vfloor = np.array([np.max(np.where(w > 0, floor / np.where(w > 0, T[:, 0], 1), 0.0))])
        vweight = np.ones(1)
        lim = np.array([np.min(np.where(w > 0, climit / np.where(w > 0, T[:, 0], 1), np.inf))])
    else:
        nv = len(members)
        T = np.zeros((m, nv))
        vcap, vfloor, vweight, lim = (np.zeros(nv) for _ in range(4))
        wts = np.ones(m) if weights is None else np.zeros(m)
        if weights is not None:
            if isinstance(weights, dict):
                for key, val in weights.items():
                    for i in model.group_members(key):
                        wts[i] = float(val)
            else:
                wts = np.asarray(weights, float)
                if wts.shape != (m,):
                    raise InputError(f"box weights: expected {m} values, got {wts.shape}")
            if np.any(wts < 0):
                raise InputError("box weights must be ≥ 0")
        for v, idx in enumerate(members):
            Dm = D[idx]
            sc = np.min(np.where(np.isfinite(climit[idx]), climit[idx] / Dm, np.inf))
            if not np.isfinite(sc):
                capv = np.min(cap[idx] / Dm)
                if not np.isfinite(capv):
                    raise UnboundedError(f"box: parameter '{model.names[idx[0]]}' never "
                                         f"influences the constrained error and has no cap")
                sc = capv
            T[idx, v] = Dm * sc
            vcap[v] = np.min(cap[idx] / T[idx, v])
            vfloor[v] = np.max(floor[idx] / T[idx, v])
            vweight[v] = wts[idx].sum()
            lim[v] = np.min(climit[idx] / T[idx, v])          # single-parameter limit (≥ y)
        if not np.any(vweight > 0):
            raise InputError("box: all log-volume weights are zero")
    nv = T.shape[1]
    ub = np.minimum(vcap, lim)            # both implied by the full problem → valid relaxation
    active_v = np.isfinite(lim)           # variables that enter any constraint
    # closed form for uniform without fixed values
    closed = None
    if objective == "uniform" and not fixed_si:
        closed = float(min(1.0, vcap[0])) * sig[0]
    if closed is not None and np.any(closed * w < floor * (1 - 1e-12)):
        i = int(np.argmax(floor - closed * w))
        raise InfeasibleError(f"box: the uniform box cannot reach the floor of "
                              f"'{model.names[i]}' ({floor[i] / D[i]:.4g} SI)")
    if closed is not None and not cross_check:            # closed form only, exact check
        h_c = closed * w + h0
        rc, _ = _check_rows(rows, h_c)
        kc = int(np.argmax(rc))
        tr, tsec, _ = _where(rows, mapset, kc)
        mv = float(rc.max() - 1.0)
        cert = Certificate(status="closed form", gap=0.0, max_violation=mv, rounds=0,
                           n_epochs=rows.K, guaranteed=bool(mv <= 1e-12),
                           timings={"total_s": time.perf_counter() - t0})
        return BoxResult(halfwidth_kappa=h_c, upper_kappa=h_c, objective=objective,
                         objective_value=closed, objective_upper=closed,
                         uniform_closed_form=closed, scale_t=closed, certificate=cert,
                         worst_trajectory=tr, worst_time_s=tsec, mapset=mapset,
                         requirement=req, options={"shape": shape, "caps": caps, "tol": tol,
                                                   "t_cube": float(t_cube)})
    # ---- constraint generation ---------------------------------------------------------
    y_guess = np.minimum(np.where(np.isfinite(ub), ub, 1.0), 1.0)
    if objective == "logvolume":
        y_guess = np.minimum(np.full(nv, 1.0), ub) * 0.0 + np.minimum(
            ub, (t_cube if np.isfinite(t_cube) else 1.0) / np.max(T, axis=0))
    h_guess = T @ y_guess + h0
    if objective == "uniform" and not fixed_si:
        r_all = wr * (sig[0] * y_guess[0])          # homogeneous: no second full check
    else:
        r_all, _ = _check_rows(rows, h_guess)
    cuts = _Cuts(m)
    lin_cut = []
    init = _pick(rows, mapset, r_all, nz, initial_rows)
    nl = init[~rows.linear[init]]
    if len(nl):
        cuts.add(*_row_patterns(rows, nl, h_guess, patterns_per_row))
    lin_cut = list(init[rows.linear[init]])
    history = []
    info = None
    y_val = None
    t_solve = 0.0
    for rnd in range(1, max_rounds + 1):  # noqa: B007 (rounds reported)
        y = cp.Variable(nv, nonneg=True)
        hexpr = T @ y + h0
        cons = []
        if len(cuts.rid):
            Gc = rows.G[cuts.rid] * cuts.pat[:, None, :].astype(float)      # (n, 2, m)
            cons.append(cp.SOC(np.ones(len(Gc)),
                               cp.vstack([Gc[:, 0, :] @ hexpr, Gc[:, 1, :] @ hexpr]), axis=0))
        if lin_cut:
            cons.append(np.abs(rows.G[np.array(lin_cut), 0, :]) @ hexpr <= 1.0)
        fin = np.isfinite(ub)
        if fin.any():
            cons.append(y[fin] <= ub[fin])
        if np.any(vfloor > 0):
            cons.append(y >= vfloor)
        if objective == "uniform":
            obj = cp.Maximize(y[0])
        else:
            pw = vweight[active_v & (vweight > 0)]
            obj = cp.Maximize(cp.geo_mean(y[np.flatnonzero(active_v & (vweight > 0))],
                                          p=list(pw / pw.sum())))
        prob = cp.Problem(obj, cons)
        ts = time.perf_counter()
        info = solve_clarabel(prob, f"box ({objective})")
        t_solve += time.perf_counter() - ts
        y_val = np.maximum(np.asarray(y.value, float), 0.0)
        y_val[~active_v] = ub[~active_v]      # no influence: at the cap (not in objective)
        h_up = T @ y_val + h0
        ratio, verts = _check_rows(rows, h_up)
        viol = ratio - 1.0
        history.append(float(viol.max()))
        bad = np.flatnonzero(viol > tol)
        if len(bad) == 0:
            break
        bad = _pick(rows, mapset, viol, bad, batch)
        nlb = bad[~rows.linear[bad]]
        added = 0
        if len(nlb):
            # the maximising pattern of each violated row + its next best ones
            added += cuts.add(nlb, np.where(verts[nlb] < 0, -1, 1).astype(np.int8))
            added += cuts.add(*_row_patterns(rows, nlb, h_up, patterns_per_row))
        lb_ = [int(k) for k in bad[rows.linear[bad]] if int(k) not in set(lin_cut)]
        lin_cut += lb_
        added += len(lb_)
        if added == 0:
            break
    t1 = time.perf_counter()
    # ---- exact feasible lower bound ------------------------------------------------------
    y_up = y_val.copy()                   # ratio: full exact check of the last round
    if not fixed_si:
        alpha = 1.0 / max(1.0, float(ratio.max()))
    else:
        sel = np.flatnonzero(ratio > 1.0)
        lo, hi = 0.0, 1.0
        if len(sel):
            sub = rows.take(sel)
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                if sub.box_ratio(T @ (mid * y_up) + h0)[0].max() <= 1.0:
                    lo = mid
                else:
                    hi = mid
            alpha = lo
        else:
            alpha = 1.0
    y_low = np.where(active_v, alpha * y_up, y_up)
    h_low = T @ y_low + h0
    ratio_low, verts_low = _check_rows(rows, h_low)
    maxviol = float(ratio_low.max() - 1.0)
    kmax = int(np.argmax(ratio_low))
    guaranteed = bool(maxviol <= 1e-12)

    def objval(yv: np.ndarray) -> float:
        if objective == "uniform":
            return float(yv[0] * sig[0])
        a = active_v & (vweight > 0)
        return float(np.exp(np.sum(vweight[a] * np.log(np.maximum(yv[a], 1e-300)))
                            / vweight[a].sum()))

    up, lowv = objval(y_up), objval(y_low)
    if info.dual is not None:       # Clarabel's dual bound of the relaxation (minimise −obj)
        up = max(up, -info.dual * (float(sig[0]) if objective == "uniform" else 1.0))
    gap = (up - lowv) / abs(up) if up != 0 else 0.0
    # binding cones with duals
    binding = None
    if len(cuts.rid) and prob.constraints and isinstance(prob.constraints[0], cp.SOC):
        dv = prob.constraints[0].dual_value
        lam = np.asarray(dv[0] if isinstance(dv, list | tuple) else dv, float).ravel()
        ep = rows.epoch[cuts.rid]
        binding = pd.DataFrame({"row": cuts.rid, "epoch": ep,
                                "trajectory": [mapset.names[int(mapset.traj[e])] for e in ep],
                                "time_s": np.asarray(mapset.t)[ep], "dual": lam[:len(ep)],
                                "block": [rows.labels[b] for b in rows.block[cuts.rid]]})
        binding = binding.sort_values("dual", ascending=False).reset_index(drop=True)
    tr, tsec, _ = _where(rows, mapset, kmax)
    n_act = len(np.unique(rows.epoch[np.concatenate([cuts.rid, np.array(lin_cut, np.int64)])]))
    cert = Certificate(
        status=info.status, primal_objective=info.primal, dual_objective=info.dual,
        duality_gap=info.duality_gap, gap=float(gap), max_violation=maxviol, rounds=rnd,
        active_epochs=n_act, active_cones=len(cuts.rid) + len(lin_cut), n_epochs=rows.K,
        guaranteed=guaranteed,
        timings={"total_s": time.perf_counter() - t0, "solver_s": t_solve,
                 "generation_s": t1 - t0 - t_solve})
    scale_t = lowv if objective == "uniform" else None
    return BoxResult(
        halfwidth_kappa=h_low, upper_kappa=T @ y_up + h0, objective=objective,
        objective_value=lowv, objective_upper=up, uniform_closed_form=closed, scale_t=scale_t,
        certificate=cert, binding=binding, worst_trajectory=tr, worst_time_s=tsec,
        mapset=mapset, requirement=req,
        options={"shape": shape, "caps": caps, "floors": floors, "groups": groups,
                 "fixed": fixed, "weights": weights, "default_cap_factor": default_cap_factor,
                 "tol": tol, "violation_history": history, "t_cube": float(t_cube),
                 "cap_kappa": cap.tolist()})


def uniform_box_closed_form(mapset: MapSet, req: Reqs,
                            shape_kappa: np.ndarray | None = None) -> float:
    """t = 1 / max_k max_{|κ|≤w} ||G_k κ|| for h = t w (w in κ; default the cube w = 1)."""
    rows = build_rows(mapset, req)
    w = np.ones(rows.m) if shape_kappa is None else np.asarray(shape_kappa, float)
    r, _ = rows.box_ratio(w)
    if r.max() <= 0:
        raise UnboundedError("box: the shape never influences the constrained error")
    return float(1.0 / r.max())


# ----------------------------------------------------------------------------------------
# Worst case
# ----------------------------------------------------------------------------------------
def _position_curves(mapset: MapSet, rows: Rows, k: int, kappa: np.ndarray, spec_kind: str,
                     spec_kappa, radius) -> dict:
    e = int(rows.epoch[k])
    ti = int(mapset.traj[e])
    sel = np.flatnonzero(np.asarray(mapset.traj) == ti)
    sel = sel[np.argsort(np.asarray(mapset.t)[sel])]
    D = mapset.model.scale
    F = np.asarray(mapset.F)[sel] / D[None, None, :]         # m per κ
    dr = F @ kappa
    if spec_kind == "box":
        env, _ = zonotope.max_norm_box(F, spec_kappa)
    elif spec_kind == "ball":
        env = np.linalg.norm(F, ord=2, axis=(1, 2)) * radius
    else:
        env = np.linalg.norm(dr, axis=1)
    blk = int(rows.block[k])
    in_blk = np.flatnonzero((rows.block == blk) & np.isin(rows.epoch, sel))
    order = np.argsort(np.asarray(mapset.t)[rows.epoch[in_blk]])
    in_blk = in_blk[order]
    return {"time_s": np.asarray(mapset.t)[sel], "error_m": np.linalg.norm(dr, axis=1),
            "error_axis1_m": dr[:, 0], "error_axis2_m": dr[:, 1], "envelope_m": env,
            "block_time_s": np.asarray(mapset.t)[rows.epoch[in_blk]],
            "tolerance": rows.tol[in_blk],
            "ratio": np.linalg.norm(rows.G[in_blk] @ kappa, axis=1)}


def worst_case(mapset: MapSet, req: Reqs, spec: Spec | float, *, kind: str | None = None,
               linear: tuple[np.ndarray, np.ndarray] | None = None,
               grid: int = 32, grid_tol: float = 1e-6, max_grid_rows: int = 50) -> WorstCaseResult:
    """Exact worst error over all epochs/trajectories of a spec.

    ``spec``: a box — dict {name or group: SI value or 'value unit'} (missing parameters = 0)
    or an (m,) SI array of half-widths; a ball — a float radius (κ-space, dimensionless);
    a point — dict/array with ``kind='point'``. Box: zonotope vertex formula; ball: r σ₁;
    point: direct. ``linear`` = (A, b): extra limits A z ≤ b (SI) on a box — no closed form:
    per epoch the support h(u) = max uᵀG_kκ over the set is computed by LP on a direction
    grid refined around the best; the outer polygon of the support lines bounds the true
    maximum from above (reported as ``bound_upper``; grid max ≤ true max ≤ bound_upper).
    """
    t0 = time.perf_counter()
    model = mapset.model
    D = model.scale
    rows = build_rows(mapset, req)
    if kind is None:
        kind = "ball" if np.isscalar(spec) and not isinstance(spec, str | dict) else "box"
    if kind not in ("box", "ball", "point"):
        raise InputError(f"worst case: unknown spec kind '{kind}' (box, ball, point)")
    spec_kappa = None
    radius = None
    bound_upper = None
    if kind == "ball":
        radius = float(spec)
        if not radius >= 0:
            raise InputError(f"worst case: ball radius must be ≥ 0, got {spec}")
        s1, v1 = rows.sigma()
        ratio = s1 * radius
        k = int(np.argmax(ratio))
        v = v1[k] if abs(v1[k]).max() == 0 or v1[k][np.argmax(abs(v1[k]))] > 0 else -v1[k]
        kappa = radius * v
    elif kind == "point":
        if isinstance(spec, dict):
            kappa = np.zeros(model.m)
            for key, val in spec.items():
                i = model.index(key)
                kappa[i] = units.parse_quantity(val, model.params[i].dimension,
                                                where=f"worst case point '{key}'") * D[i]
        else:
            z = np.asarray(spec, float)
            if z.shape != (model.m,):
                raise InputError(f"worst case: point must have {model.m} SI values, got "
                                 f"{z.shape}")
            kappa = z * D
        ratio = rows.point_ratio(kappa)
        k = int(np.argmax(ratio))
    else:
        hs = _si_map(mapset, spec, "worst case spec")
        spec_kappa = np.array([hs.get(i, 0.0) * D[i] for i in range(model.m)])
        ratio, verts = rows.box_ratio(spec_kappa)
        k = int(np.argmax(ratio))
        kappa = verts[k]
        if linear is not None:
            ratio_lin, kappa, bound_upper, k = _worst_box_linear(
                rows, spec_kappa, linear, D, ratio, grid, grid_tol, max_grid_rows)
            ratio = ratio_lin
    tr, tsec, ep = _where(rows, mapset, k)
    blk = int(rows.block[k])
    max_ratio = float(ratio[k])
    max_err = max_ratio * float(rows.tol[k])
    pos = np.flatnonzero(np.array([rows.units[b] == "m" for b in rows.block]))
    max_err_m = float(np.max(ratio[pos] * rows.tol[pos])) if len(pos) else float("nan")
    curves = _position_curves(mapset, rows, k, kappa, kind, spec_kappa, radius)
    cert = Certificate(status="exact" if bound_upper is None else "grid bound",
                       gap=0.0 if bound_upper is None else (bound_upper - max_ratio) / bound_upper,
                       max_violation=max_ratio - 1.0, rounds=1, active_epochs=1,
                       # guaranteed: the spec provably meets the requirement at every epoch
                       n_epochs=rows.K,
                       guaranteed=bool(bound_upper is None and max_ratio <= 1.0 + TOL),
                       timings={"total_s": time.perf_counter() - t0})
    return WorstCaseResult(spec_kind=kind, max_ratio=max_ratio, max_error=max_err,
                           error_unit=rows.units[blk], block=rows.labels[blk],
                           max_error_m=max_err_m, combination_kappa=np.asarray(kappa, float),
                           trajectory=tr, time_s=tsec, epoch=ep, curves=curves,
                           certificate=cert,
                           bound_upper=None if bound_upper is None
                           else bound_upper * float(rows.tol[k]),
                           spec_kappa=spec_kappa, mapset=mapset, requirement=req,
                           options={"kind": kind, "linear": linear is not None})


def _worst_box_linear(rows: Rows, h: np.ndarray, linear, D: np.ndarray, ratio_box: np.ndarray,
                      grid: int, grid_tol: float, max_rows: int):
    """Worst ratio over {|κ|≤h, A D⁻¹ κ ≤ b}: per-row LP support on a refined direction grid."""
    A, b = (np.asarray(x, float) for x in linear)
    A = np.atleast_2d(A)
    if A.shape[1] != len(D) or A.shape[0] != len(b):
        raise InputError(f"worst case linear limits: A must be (p, {len(D)}) and b (p,)")
    # scaled LP: κ = h ∘ x, |x| ≤ 1, rows of the limits normalised (numbers O(1))
    Ah = (A / D[None, :]) * h[None, :]
    nrm = np.linalg.norm(Ah, axis=1)
    nrm = np.where(nrm > 0, nrm, 1.0)
    x = cp.Variable(len(D))
    c = cp.Parameter(len(D))
    prob = cp.Problem(cp.Maximize(c @ x), [cp.abs(x) <= 1.0, (Ah / nrm[:, None]) @ x <= b / nrm])
    order = np.argsort(-ratio_box)
    best, best_k, best_x, best_ub = -1.0, int(order[0]), np.zeros(len(D)), 0.0
    for k in order[:max_rows]:
        if ratio_box[k] <= best:
            break                          # box bound without the limits cannot beat best
        G = rows.G[k]

        cs = max(float(np.abs(G).sum(axis=0) @ h), 1e-300)

        def support(th: float, G=G, cs=cs) -> tuple[float, np.ndarray]:
            u = np.array([np.cos(th), np.sin(th)])
            c.value = (G.T @ u) * h / cs
            try:
                prob.solve(solver=cp.CLARABEL)
            except cp.error.SolverError:
                raise InaccurateError("worst case: LP support failed") from None
            if prob.status not in ("optimal", "optimal_inaccurate"):
                raise InfeasibleError("worst case: the box with the linear limits is empty")
            kv = np.asarray(x.value, float) * h
            return float(prob.value) * cs, kv

        ths = list(np.linspace(0, 2 * np.pi, grid, endpoint=False))
        vals = [support(t) for t in ths]
        for _ in range(200):
            th = np.array(ths)
            hv = np.array([v[0] for v in vals])
            pts = np.array([G @ v[1] for v in vals])
            lower = float(np.max(np.linalg.norm(pts, axis=1)))
            # outer polygon: intersection of consecutive support lines
            o = np.argsort(th)
            th, hv = th[o], hv[o]
            th2, hv2 = np.roll(th, -1), np.roll(hv, -1)
            dth = np.mod(th2 - th, 2 * np.pi)
            det = np.sin(dth)
            px = (hv * np.sin(th2) - hv2 * np.sin(th)) / det
            py = (hv2 * np.cos(th) - hv * np.cos(th2)) / det
            vn = np.hypot(px, py)
            j = int(np.argmax(vn))
            upper = float(vn[j])
            if upper - lower <= grid_tol * upper or upper <= best:
                break
            new = th[j] + 0.5 * dth[j]
            ths.append(new)
            vals.append(support(new))
        jj = int(np.argmax([np.linalg.norm(G @ v[1]) for v in vals]))
        if lower > best:
            best, best_k, best_x = lower, int(k), vals[jj][1]
        best_ub = max(best_ub, upper)
    best_ub = max(best_ub, best)
    ratio = np.zeros_like(ratio_box)
    ratio[best_k] = best
    return ratio, best_x, best_ub, best_k


# ----------------------------------------------------------------------------------------
# Ellipsoid
# ----------------------------------------------------------------------------------------
def _ell_ratio(rows: Rows, X: np.ndarray) -> np.ndarray:
    """λ_max(G_k X G_kᵀ) per row = σ₁(G_k B)² (closed form of the 2×2 eigenvalue)."""
    P = np.einsum("kim,mn,kjn->kij", rows.G, X, rows.G)
    a, b, c = P[:, 0, 0], P[:, 0, 1], P[:, 1, 1]
    return 0.5 * (a + c) + np.sqrt(np.maximum(0.25 * (a - c) ** 2 + b * b, 0.0))


def ellipsoid(mapset: MapSet, req: Reqs, *, tol: float = 1e-6, max_rounds: int = 60,
              batch: int = 100, initial_rows: int = 64,
              validity_caps: bool = True) -> EllipsoidResult:
    """Max-volume centred ellipsoid {B u: ||u|| ≤ 1} inside the guaranteed set.

    With X = B Bᵀ ⪰ 0: σ₁(G_k B) ≤ 1 ⇔ P = G_k X G_kᵀ ⪯ I₂ ⇔ the 3-D cone
    2 − (P₁₁ + P₂₂) ≥ ||(P₁₁ − P₂₂, 2P₁₂)|| (linear in X); maximise log det X. Solved in
    columns scaled by the single-parameter limits; constraint generation + exact check.
    ``validity_caps`` (default): the ellipsoid's extent along every parameter axis,
    √X_jj, stays within the linear model's validity limit (linear constraints X_jj ≤ c_j²):
    without them its long axes reach combinations (nearly a rotation of the whole IMU) far
    outside the region where the linear maps describe the INS.
    """
    t0 = time.perf_counter()
    rows = build_rows(mapset, req)
    m = rows.m
    cl = _column_limits(rows.G)
    Gall = rows.G.reshape(-1, m)
    if not np.all(np.isfinite(cl)) or np.linalg.matrix_rank(Gall[np.any(Gall != 0, 1)]
                                                            if np.any(Gall != 0) else
                                                            np.zeros((1, m))) < m:
        bad = [mapset.model.names[i] for i in np.flatnonzero(~np.isfinite(cl))]
        raise UnboundedError("ellipsoid: the constraints leave a direction of κ unconstrained "
                             f"(no influence: {', '.join(bad) or 'a combination of parameters'})"
                             "; the volume is unbounded")
    ext_cap = (mapset.model.validity_caps() * mapset.model.scale / cl if validity_caps
               else np.full(m, np.inf))                      # √X_jj limits, scaled columns
    Gs = rows.G * cl[None, None, :]
    srows = Rows(Gs, rows.linear, rows.epoch, rows.block, rows.tol, rows.labels, rows.units,
                 rows.kinds)
    nz = np.flatnonzero(np.any(Gs != 0, axis=(1, 2)))
    s1, _ = srows.sigma()
    # initial rows: worst σ₁ (local maxima), each column's binding row, and the rows that
    # bind random directions (the ellipsoid is anisotropic)
    rng = np.random.default_rng(0)
    d = rng.normal(size=(m, 4 * m))
    d /= np.linalg.norm(d, axis=0)
    dn = np.linalg.norm(np.einsum("krm,md->krd", Gs, d), axis=1)        # (K, dirs)
    active = np.unique(np.r_[_pick(rows, mapset, s1, nz, initial_rows),
                             np.argmax(np.einsum("krj,krj->kj", Gs, Gs), axis=0),
                             np.argmax(dn, axis=0)])
    iu = np.triu_indices(m)
    mult = np.where(iu[0] == iu[1], 1.0, 2.0)
    info = None
    t_solve = 0.0
    history = []
    L = np.eye(m)              # preconditioner: X = L Y Lᵀ with L from the previous round
    for rnd in range(1, max_rounds + 1):  # noqa: B007
        X = cp.Variable((m, m), PSD=True)      # this is Y in the preconditioned coordinates
        Ga = Gs[active] @ L
        g1, g2 = Ga[:, 0, :], Ga[:, 1, :]
        Q11 = g1[:, iu[0]] * g1[:, iu[1]] * mult
        Q22 = g2[:, iu[0]] * g2[:, iu[1]] * mult
        Q12 = 0.5 * (g1[:, iu[0]] * g2[:, iu[1]] + g2[:, iu[0]] * g1[:, iu[1]]) * mult
        xv = X[iu]
        p11, p22, p12 = Q11 @ xv, Q22 @ xv, Q12 @ xv
        cons = [cp.SOC(2.0 - p11 - p22, cp.vstack([p11 - p22, 2.0 * p12]), axis=0)]
        # det(X)^{1/m} via the lower-triangular certificate (Ben-Tal & Nemirovski):
        # [[X, Z], [Zᵀ, Diag(Z)]] ⪰ 0, Z lower triangular, maximise geo_mean(diag Z)
        # (second-order cones instead of exponential cones: more robust in Clarabel).
        Z = cp.Variable((m, m))
        cons += [cp.bmat([[X, Z], [Z.T, cp.diag(cp.diag(Z))]]) >> 0,
                 Z[np.triu_indices(m, 1)] == 0]
        capped = np.flatnonzero(np.isfinite(ext_cap))
        if capped.size:               # (L Y Lᵀ)_jj ≤ cap_j²
            Lc = L[capped]
            cons.append(cp.sum(cp.multiply(Lc @ X, Lc), axis=1) <= ext_cap[capped] ** 2)
        prob = cp.Problem(cp.Maximize(cp.geo_mean(cp.diag(Z))), cons)
        ts = time.perf_counter()
        info = solve_clarabel(prob, "ellipsoid", tol_gap_abs=1e-9, tol_gap_rel=1e-9,
                              tol_feas=1e-9)
        t_solve += time.perf_counter() - ts
        Yv = np.asarray(X.value, float)
        Xv = L @ (0.5 * (Yv + Yv.T)) @ L.T
        Xv = 0.5 * (Xv + Xv.T)
        r = _ell_ratio(srows, Xv)
        history.append(float(r.max() - 1.0))
        bad = np.flatnonzero(r - 1.0 > tol)
        bad = bad[~np.isin(bad, active)]
        if len(bad) == 0:
            break
        active = np.union1d(active, _pick(rows, mapset, r, bad, batch))
        wv, Uv = np.linalg.eigh(Xv)
        L = Uv * np.sqrt(np.maximum(wv, 1e-12 * wv.max()))
    w, U = np.linalg.eigh(Xv)
    w = np.maximum(w, 0.0)
    Xv = (U * w) @ U.T
    r = _ell_ratio(srows, Xv)
    lam = float(r.max())
    X_low = Xv / max(1.0, lam)
    gm_sol = float(np.exp(0.5 * np.sum(np.log(np.maximum(w, 1e-300))) / m))
    gm_low = gm_sol / np.sqrt(max(1.0, lam))
    # the reduced problem is a relaxation; its dual objective bounds det(Y)^{1/m} from above
    # (det X = det(L)² det Y for the last round's preconditioner L)
    ldet = float(2.0 * np.sum(np.log(np.abs(np.diag(np.linalg.qr(L)[1])))) / m)
    gm_up = max(gm_sol, float(np.sqrt(max(-info.dual, 0.0) * np.exp(ldet)))) \
        if info.dual is not None else gm_sol
    # back to κ: X_κ = C X C, C = diag(c)
    Xk = X_low * cl[:, None] * cl[None, :]
    lam_k = float(_ell_ratio(rows, Xk).max())      # re-check in κ (rounding of the rescaling)
    if validity_caps:       # the caps exactly (solver accuracy)
        kcap = mapset.model.validity_caps() * mapset.model.scale
        lam_k = max(lam_k, float(np.max(np.diag(Xk) / kcap**2)))
    if lam_k > 1.0:
        Xk = Xk / lam_k
        gm_low /= np.sqrt(lam_k)
    wk, Uk = np.linalg.eigh(Xk)
    sa = np.sqrt(np.maximum(wk, 0.0))
    maxviol = float(np.sqrt(_ell_ratio(rows, Xk).max()) - 1.0)
    gscale = float(np.exp(np.mean(np.log(cl))))
    cert = Certificate(status=info.status, primal_objective=info.primal,
                       dual_objective=info.dual, duality_gap=info.duality_gap,
                       gap=float((gm_up - gm_low) / gm_up), max_violation=maxviol, rounds=rnd,
                       active_epochs=len(np.unique(rows.epoch[active])),
                       active_cones=len(active), n_epochs=rows.K,
                       guaranteed=bool(maxviol <= 1e-9),
                       timings={"total_s": time.perf_counter() - t0, "solver_s": t_solve})
    return EllipsoidResult(shape_kappa=Xk, semi_axes=sa[::-1], axes=Uk[:, ::-1],
                           geo_mean_radius=float(np.exp(np.mean(np.log(np.maximum(sa, 1e-300))))),
                           geo_mean_upper=gm_up * gscale, certificate=cert, mapset=mapset,
                           requirement=req, options={"tol": tol, "violation_history": history,
                                                     "validity_caps": validity_caps})


# ----------------------------------------------------------------------------------------
# Geometry tools
# ----------------------------------------------------------------------------------------
@dataclass
class EpochSVD:
    """Per-row SVD of G_k (or N_i): σ (K, 2) descending, V (K, 2, m) right singular vectors.

    The cylinder {κ: ||G_k κ|| ≤ 1} has semi-axes 1/σ₁, 1/σ₂ along v₁, v₂ and is unbounded
    along the (m−2)-dimensional null space (:meth:`null_space`).
    """

    sigma: np.ndarray
    V: np.ndarray
    epoch: np.ndarray
    t: np.ndarray
    traj: np.ndarray

    def null_space(self, k: int) -> np.ndarray:
        """Orthonormal basis (m, m − rank) of the cylinder axis of row k."""
        v = self.V[k][self.sigma[k] > 1e-14 * max(self.sigma[k, 0], 1e-300)]
        if len(v) == 0:
            return np.eye(self.V.shape[2])
        _, _, vt = np.linalg.svd(v, full_matrices=True)
        return vt[len(v):].T


def epoch_svd(mapset: MapSet, req: Reqs | None = None) -> EpochSVD:
    """σ₁, σ₂, v₁, v₂ of N_i (req None: all epochs) or of the requirement's rows G_k."""
    if req is None:
        G = np.asarray(mapset.N)
        ep = np.arange(len(G))
    else:
        rows = build_rows(mapset, req)
        G, ep = rows.G, rows.epoch
    _, s, vt = np.linalg.svd(G, full_matrices=False)
    return EpochSVD(s, vt, ep, np.asarray(mapset.t)[ep], np.asarray(mapset.traj)[ep])


def section_2d(G: np.ndarray, i: int, j: int, n_angles: int = 361, chunk: int = 4096
               ) -> np.ndarray:
    """Boundary (n_angles, 2) of the exact section of {κ : ||G_k κ|| ≤ 1 ∀k} by the
    (κ_i, κ_j) plane through 0; ±inf along directions no row constrains."""
    ang = np.linspace(0.0, 2.0 * np.pi, n_angles)
    d = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    nr = np.zeros(n_angles)
    for a in range(0, G.shape[0], chunk):
        gij = G[a:a + chunk][:, :, [i, j]]
        nr = np.maximum(nr, np.linalg.norm(np.einsum("krc,ac->akr", gij, d), axis=2).max(1))
    rad = np.where(nr > 0, 1.0 / np.where(nr > 0, nr, 1.0), np.inf)
    return d * rad[:, None]


def sample_set(mapset: MapSet, req: Reqs, n: int, rng: np.random.Generator,
               box: np.ndarray | None = None, *, pairs: list[tuple[int, int]] | None = None,
               chunk: int = 256) -> dict:
    """Monte-Carlo membership of the guaranteed set (paper Fig. 2).

    Samples κ uniformly in the box |κ_j| ≤ box_j (κ; default the single-parameter limits),
    returns ``samples`` (n, m), ``inside`` (n,) bool (exact: max_k ||G_k κ|| ≤ 1) and
    ``ratio`` (n,); ``projections`` {(i, j): (points (n_in, 2))} of the inside samples for the
    given parameter pairs (default (0, 1)) and ``sections`` {(i, j): boundary (n_angles, 2)}
    of the exact 2-D section through 0 in the (κ_i, κ_j) plane.
    """
    rows = build_rows(mapset, req)
    m = rows.m
    if box is None:
        box = _column_limits(rows.G)
        if not np.all(np.isfinite(box)):
            raise UnboundedError("sample_set: some parameter has no influence; give box=")
    box = np.asarray(box, float)
    X = rng.uniform(-1.0, 1.0, size=(n, m)) * box
    nzr = np.flatnonzero(np.any(rows.G != 0, axis=(1, 2)))
    Gf = rows.G[nzr].reshape(-1, m)                               # (2K, m)
    chunk = max(1, min(chunk, int(4e6 // max(len(Gf), 1))))       # bounded memory
    ratio = np.empty(n)
    for a in range(0, n, chunk):
        Y = (X[a:a + chunk] @ Gf.T).reshape(-1, len(nzr), 2)
        ratio[a:a + chunk] = np.sqrt(np.max(np.einsum("nkr,nkr->nk", Y, Y), axis=1))
    inside = ratio <= 1.0
    pairs = pairs or [(0, 1)]
    proj = {p: X[inside][:, list(p)] for p in pairs}
    sections = {(i, j): section_2d(rows.G[nzr], i, j, 181) for (i, j) in pairs}
    return {"samples": X, "inside": inside, "ratio": ratio, "projections": proj,
            "sections": sections, "box": box}


def ranking(mapset: MapSet, req: Reqs | None = None, box_result: BoxResult | None = None
            ) -> pd.DataFrame:
    """Most significant error sources.

    ``svd_score`` = max_k σ₁(G_k)|v₁,kj| / max_k σ₁ (weight of parameter j in the worst
    directions); ``single_limit_dimensionless`` = 1/max_k ||G_k e_j|| (how large κ_j may be
    alone); with a box result, ``box_share`` = the parameter's share of the worst vertex
    ||Σ_j s_j h_j G_k e_j|| at the binding rows weighted by their dual values.
    Sorted by svd_score (descending).
    """
    if req is None:
        req = box_result.requirement if box_result is not None else None
    if req is None:
        raise InputError("ranking: give a requirement or a box result")
    rows = build_rows(mapset, req)
    s1, v1 = rows.sigma()
    score = np.max(s1[:, None] * np.abs(v1), axis=0) / max(float(s1.max()), 1e-300)
    cl = _column_limits(rows.G)
    model = mapset.model
    df = pd.DataFrame({"parameter": list(model.names),
                       "group": [p.group for p in model.params],
                       "svd_score": score, "single_limit_dimensionless": cl,
                       "single_limit_si": cl / model.scale,
                       "nav_unit": [p.display_unit for p in model.params],
                       "single_limit_nav": [p.to_display(v) for p, v in
                                            zip(model.params, cl / model.scale, strict=True)]})
    if box_result is not None and box_result.binding is not None:
        b = box_result.binding
        b = b[b["dual"] > 1e-9 * max(b["dual"].max(), 1e-300)]
        h = box_result.halfwidth_kappa
        share = np.zeros(model.m)
        for rid, lam in zip(b["row"].to_numpy(), b["dual"].to_numpy(), strict=True):
            _, vert = rows.take(np.array([rid])).box_ratio(h)
            y = rows.G[rid] @ vert[0]
            ny = np.linalg.norm(y)
            if ny > 0:
                share += lam * np.abs((y / ny) @ (rows.G[rid] * vert[0][None, :]))
        if share.sum() > 0:
            share /= share.sum()
        df["box_share"] = share
    return df.sort_values("svd_score", ascending=False).reset_index(drop=True)

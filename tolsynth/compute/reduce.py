"""Reductions of one chunk of flights (pure functions; what travels between processes).

A *probe* is a quantity whose exact ratio error/tolerance is evaluated on every row
``||G_k κ|| ≤ 1`` of a chunk (:mod:`tolsynth.synth.checks`):

* ``("sigma", None)`` — σ₁(G_k); ``("ball", r)`` — r σ₁(G_k), the ball of radius r;
* ``("box", h)`` — max over the box |κ| ≤ h (m,) of ||G_k κ|| (zonotope vertex formula);
* ``("ellipsoid", X)`` — σ₁(G_k B), X = B Bᵀ (m, m);
* ``("point", κ)`` — ||G_k κ||.

:func:`scan` (once per solve) gives per-flight summaries and *candidate epochs* — the
epochs a solver on a small subset needs to reproduce the exact answer: every flight's
largest σ₁ and largest probe ratios (local maxima in time), the largest single-parameter
row norms, and rows that complete their span (:func:`span_rows`: the candidates of a chunk
constrain every direction of κ its rows constrain, so the union over chunks spans what all
rows span and a first solve on it is bounded whenever the in-memory one is); :func:`check` (once per certification round) the exact max of each probe over
the chunk and its most violated rows. Epochs travel as :class:`EpochMaps` (the maps at
those epochs only: a few kB per flight).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tolsynth.compute.bounds import BlockBounds, block_bounds, probe_ratio, pruned_ratio
from tolsynth.compute.noisereduce import NoisePart
from tolsynth.compute.source import Chunk
from tolsynth.synth.requirements import Rows

__all__ = ["Probe", "EpochMaps", "ScanPart", "CheckPart", "probe_ratio", "scan", "check",
           "flight_maxima", "join_flights", "same_probe", "tops_of",
           "span_rows", "SPAN_RTOL", "scaled_bound", "rest_bound", "NEAR_MARGIN",
           "NEAR_MAX"]

#: (kind, value): see the module docstring.
Probe = tuple[str, "np.ndarray | None"]


@dataclass
class EpochMaps:
    """Maps at some epochs: ``flight`` (n,) global flight index, ``t`` (n,) s, ``F``/``V``
    (n, 2, m), ``A`` (n, 3, m) (NaN when the maps kept positions only); ``sigma`` (n, n_kinds) the
    random part's σ of every kind there (columns
    :attr:`~tolsynth.compute.source.FlightSource.noise_kinds`, the position's
    σ_i = √λ_max(P_i) [m] first; None without [noise])."""

    flight: np.ndarray
    t: np.ndarray
    F: np.ndarray
    V: np.ndarray
    A: np.ndarray
    sigma: np.ndarray | None = None

    @classmethod
    def empty(cls, m: int) -> EpochMaps:
        """No epoch, m parameters."""
        z = np.zeros((0, 2, m))
        return cls(np.zeros(0, np.int64), np.zeros(0), z, z.copy(), np.zeros((0, 3, m)))

    @classmethod
    def take(cls, chunk: Chunk, epochs: np.ndarray) -> EpochMaps:
        """The chunk's maps at its epochs ``epochs`` (indices into ``chunk.mapset``)."""
        e = np.unique(np.asarray(epochs, np.int64))
        ms = chunk.mapset
        sigma = None if chunk.noise_sigma is None else np.asarray(chunk.noise_sigma)[e]
        return cls(chunk.flights[np.asarray(ms.traj)[e]], np.asarray(ms.t)[e],
                   np.asarray(ms.F)[e], np.asarray(ms.V)[e], np.asarray(ms.A)[e], sigma)

    def __len__(self) -> int:
        return int(self.t.shape[0])


@dataclass
class ScanPart:
    """:func:`scan` of one chunk: per flight (``flights`` (c,) global indices) the epochs up
    to the horizon ``n_epochs``, on the stride grid ``n_stride``, the largest σ₁ ``s1_max``;
    ``probe_max`` (n_probes, c) each probe's largest ratio per flight; ``candidates`` the
    maps at the candidate epochs; with [noise] ``noise`` the chunk's
    :class:`~tolsynth.compute.noisereduce.NoisePart` and ``noise_epochs`` the maps at its
    epochs; ``screen`` its :class:`~tolsynth.compute.screen.Screen` when a later check is
    to be screened (the engine keeps it)."""

    flights: np.ndarray
    names: list[str]
    n_epochs: np.ndarray
    n_stride: np.ndarray
    s1_max: np.ndarray
    probe_max: np.ndarray
    candidates: EpochMaps
    n_rows: int
    nbytes: int
    noise: NoisePart | None = None
    noise_epochs: EpochMaps | None = None
    screen: Any = None


@dataclass
class CheckPart:
    """:func:`check` of one chunk: per probe the max ratio ``max_ratio`` (n_probes,), where
    (``arg_flight``, ``arg_t``), the number of rows above 1 + tol ``n_violated`` (counted
    exactly when rows above it are asked for, top > 0; else among the rows evaluated);
    ``epochs`` the maps at the argmax epochs, the most violated ones and the near ones;
    ``n_rows`` rows checked. For box and ball probes, ``near`` (flight, t) of the epochs
    whose ratio exceeds 1/(1 + near margin) (at most ``near_max``, the largest) and
    ``rest_max`` (n_probes,) an upper bound of the ratio on every other row of the chunk
    (−inf: none; NaN: not a box or ball probe), ``rest_col`` per probe an upper bound of
    the single-parameter row norms max_k ||G_k e_j|| (m,) over those rows — what certifies
    a slightly larger box without another pass (:func:`rest_bound`). ``flights``: when
    asked for, :func:`flight_maxima` of the same probes (flights, ratio (P, c), time_s
    (P, c)) from the same pass."""

    max_ratio: np.ndarray
    arg_flight: np.ndarray
    arg_t: np.ndarray
    n_violated: np.ndarray
    top: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=list)
    epochs: EpochMaps | None = None
    n_rows: int = 0
    near: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)
    rest_max: np.ndarray | None = None
    rest_col: list[np.ndarray] = field(default_factory=list)
    flights: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None


def same_probe(a: Probe, b: Probe) -> bool:
    """True when two probes (kind, value) are the same quantity, bit for bit."""
    if a[0] != b[0] or (a[1] is None) != (b[1] is None):
        return False
    return a[1] is None or np.array_equal(np.asarray(a[1]), np.asarray(b[1]))


def tops_of(top: int | Sequence[int], n: int) -> list[int]:
    """``top`` of a check (one count, or one per probe) as one count per probe of n."""
    return [int(top)] * n if np.isscalar(top) else [int(x) for x in top]


def chunk_bounds(chunk: Chunk) -> BlockBounds:
    """The chunk's block bounds (made here for a chunk built without them)."""
    if chunk.bounds is not None:
        return chunk.bounds
    return block_bounds(chunk.rows, chunk.row_flight, chunk.s1)


def _peaks(rows: Rows, row_flight: np.ndarray, score: np.ndarray) -> np.ndarray:
    """Rows that are local maxima in time of ``score`` within their block and flight."""
    same_prev = np.r_[False, (rows.block[1:] == rows.block[:-1])
                      & (row_flight[1:] == row_flight[:-1])]
    same_next = np.r_[same_prev[1:], False]
    prev = np.r_[-np.inf, score[:-1]]
    nxt = np.r_[score[1:], -np.inf]
    return (~same_prev | (score >= prev)) & (~same_next | (score >= nxt))


def _top_per_flight(row_flight: np.ndarray, score: np.ndarray, cand: np.ndarray, n: int
                    ) -> np.ndarray:
    """Up to n rows of ``cand`` per flight with the largest score (ties: earliest row)."""
    if len(cand) == 0 or n <= 0:
        return cand[:0]
    order = cand[np.lexsort((cand, -score[cand], row_flight[cand]))]
    fl = row_flight[order]
    start = np.r_[0, np.flatnonzero(fl[1:] != fl[:-1]) + 1]
    rank = np.arange(len(order)) - np.repeat(start, np.diff(np.r_[start, len(order)]))
    return order[rank < n]


def _flight_max(row_flight: np.ndarray, flights: np.ndarray, score: np.ndarray) -> np.ndarray:
    pos = np.searchsorted(flights, row_flight)
    out = np.full(len(flights), -np.inf)
    np.maximum.at(out, pos, score)
    return out


#: Relative size (in columns scaled to a largest row norm of 1) below which the part of a
#: row outside the span of the chosen rows counts as spanned (:func:`span_rows`).
SPAN_RTOL = 1e-9


def _extend_basis(Q: np.ndarray, vectors: np.ndarray, rtol: float) -> np.ndarray:
    """Q (q, m) orthonormal rows, extended by the parts of ``vectors`` outside their span
    (Gram–Schmidt, twice for round-off) that are larger than ``rtol``."""
    for v in vectors:
        v = v - Q.T @ (Q @ v)
        v = v - Q.T @ (Q @ v)
        nv = float(np.linalg.norm(v))
        if nv > rtol and Q.shape[0] < Q.shape[1]:
            Q = np.vstack([Q, v / nv])
    return Q


def _residuals(R: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """||(I − QᵀQ) R_k||_F per row k of R (K, r, m)."""
    E = R - (R @ Q.T) @ Q
    return np.sqrt(np.einsum("krj,krj->k", E, E))


def span_rows(G: np.ndarray, have: np.ndarray, rtol: float = SPAN_RTOL,
              pool_step: int = 16, col: np.ndarray | None = None) -> np.ndarray:
    """Rows (indices into G (K, r, m)) to add to ``have`` so that the chosen rows span what
    all K rows span.

    Greedy: columns are scaled by their single-parameter limits c_j = 1/max_k ||G_k e_j||
    (so no parameter's units decide); the row whose part outside the span of the chosen
    rows, ||(I − QᵀQ) G_k||_F, is largest joins them (Q: an orthonormal basis of the
    chosen rows, grown by Gram–Schmidt), first among every ``pool_step``-th row, then among
    all rows, until every row's part is at most ``rtol``. At most m rows are added; when
    the K rows themselves leave a direction of κ free, so do the chosen ones (a solver on
    them then refuses as a solver on all rows would).

    Parameters
    ----------
    G : ndarray (K, r, m)
        Normalised rows ||G_k κ|| ≤ 1.
    have : ndarray of int
        Rows already chosen.
    rtol : float
        Relative residual counted as spanned.
    pool_step : int
        Stride of the first, cheap pass.
    col : ndarray (K, m), optional
        ||G_k e_j||² of every row, if already computed.

    Returns
    -------
    ndarray of int
        The added rows, in the order chosen (empty when ``have`` spans already).
    """
    K, r, m = G.shape
    if K == 0:
        return np.zeros(0, np.int64)
    col = np.einsum("krj,krj->kj", G, G) if col is None else col
    cn = np.sqrt(np.max(col, axis=0))
    cn = np.where(cn > 0, cn, 1.0)
    have = np.unique(np.asarray(have, np.int64))
    Q = _extend_basis(np.zeros((0, m)), (G[have] / cn).reshape(-1, m), rtol)
    added: list[int] = []
    if Q.shape[0] == m:                     # spans R^m already: nothing can be added
        return np.asarray(added, np.int64)
    R = G / cn                                                 # scaled columns
    for pool in (np.arange(0, K, max(1, int(pool_step))), np.arange(K)):
        while Q.shape[0] < m:
            res = _residuals(R[pool], Q)
            i = int(np.argmax(res))
            if res[i] <= rtol:
                break
            q = Q.shape[0]
            Q = _extend_basis(Q, R[pool[i]], rtol)
            if Q.shape[0] == q:                  # nothing left above rtol (round-off)
                break
            added.append(int(pool[i]))
    return np.asarray(added, np.int64)


def scan(chunk: Chunk, probes: Sequence[Probe], per_flight: int = 4, all_epochs: bool = False,
         stride_counts: np.ndarray | None = None) -> ScanPart:
    """Per-flight summaries and candidate epochs of a chunk (module docstring).

    Parameters
    ----------
    chunk : Chunk
        Maps and rows of some flights.
    probes : sequence of Probe
        Quantities whose per-flight maxima (and top epochs) are wanted, besides σ₁.
    per_flight : int
        Candidate epochs per flight and score (local maxima in time, largest first).
    all_epochs : bool
        Return every epoch as a candidate (small problems: the subset is everything).
    stride_counts : ndarray, optional
        Epochs per flight on the stride grid (:meth:`FlightSource.stride_counts`).
    """
    rows, rf, fl = chunk.rows, chunk.row_flight, chunk.flights
    s1 = rows.sigma_max() if chunk.s1 is None else np.asarray(chunk.s1)
    bb = chunk_bounds(chunk)            # per-flight maxima exact, most blocks skipped
    ratios = [pruned_ratio(rows, bb, p, group=rf[bb.start[:-1]]) for p in probes]
    if all_epochs:
        epochs = np.arange(len(chunk.mapset))
    else:
        picked = []
        for score in [s1, *ratios]:
            cand = np.flatnonzero(_peaks(rows, rf, score) & (score > 0))
            picked.append(rows.epoch[_top_per_flight(rf, score, cand, per_flight)])
        col = np.einsum("krj,krj->kj", rows.G, rows.G)       # ||G_k e_j||² (K, m)
        picked.append(rows.epoch[np.argmax(col, axis=0)])     # single-parameter limits
        # and rows until the candidates span every direction of κ the chunk's rows span
        # (else a first solve on them may leave a direction free: an unbounded ellipsoid)
        rix = np.flatnonzero(np.isin(rows.epoch, np.concatenate(picked)))
        picked.append(rows.epoch[span_rows(rows.G, rix, col=col)])
        epochs = np.concatenate(picked)
    ms = chunk.mapset
    n_ep = np.bincount(np.asarray(ms.traj), minlength=len(fl))
    probe_max = (np.stack([_flight_max(rf, fl, r) for r in ratios]) if ratios
                 else np.zeros((0, len(fl))))
    noise = chunk.noise
    return ScanPart(fl, list(ms.names), n_ep,
                    n_ep if stride_counts is None else np.asarray(stride_counts),
                    _flight_max(rf, fl, s1), probe_max, EpochMaps.take(chunk, epochs),
                    rows.K, chunk.nbytes, noise,
                    None if noise is None else EpochMaps.take(chunk, noise.epoch_index))


#: A box or ball re-solved after a check may grow by up to this factor (relative) and still
#: be certified from that check's near epochs and rest bound (:func:`scaled_bound`).
NEAR_MARGIN = 0.02
#: Near epochs kept per chunk and probe (the largest ratios; the others count in the bound).
NEAR_MAX = 256


def scaled_bound(old: Probe, new: Probe) -> float:
    """c with ratio_k(new) ≤ c · ratio_k(old) on every row (inf when there is none).

    A box |κ| ≤ h' lies inside the box c·h with c = max_j h'_j / h_j, and the box ratio
    (the largest vertex norm of the zonotope G_k·box) is monotone in the half-widths and
    homogeneous of degree 1; a ball's ratio r σ₁ is linear in r.
    """
    if old[0] != new[0] or old[0] not in ("box", "ball"):
        return np.inf
    if old[0] == "ball":
        return float(new[1]) / float(old[1]) if float(old[1]) > 0 else np.inf
    h, h2 = np.abs(np.asarray(old[1], float)), np.abs(np.asarray(new[1], float))
    if np.any((h == 0) & (h2 > 0)):
        return np.inf
    pos = h > 0
    return float(np.max(h2[pos] / h[pos])) if pos.any() else 0.0


def rest_bound(old: Probe, new: Probe, rest_max: float, rest_col: np.ndarray) -> float:
    """Upper bound of the ratio of ``new`` on rows where the ratio of ``old`` is at most
    ``rest_max`` and the single-parameter row norms at most ``rest_col`` (m,).

    The smaller of c · rest_max (:func:`scaled_bound`) and, for boxes, the Minkowski bound
    rest_max + Σ_j max(h'_j − h_j, 0) · rest_col_j (box(h') ⊆ box(h) + box(δ), and the
    ratio of the box δ on a row is at most Σ_j δ_j ||G_k e_j||). −inf when there is no such
    row; inf when nothing bounds it.
    """
    if rest_max == -np.inf:
        return -np.inf
    if np.isnan(rest_max):
        return np.inf
    c = scaled_bound(old, new)
    out = c * rest_max if np.isfinite(c) else np.inf
    if old[0] == new[0] == "box" and rest_col is not None and len(rest_col):
        d = np.maximum(np.abs(np.asarray(new[1], float)) - np.abs(np.asarray(old[1], float)),
                       0.0)
        out = min(out, rest_max + float(d @ np.asarray(rest_col, float)))
    return float(out)


def _near(rows: Rows, r: np.ndarray, bound: np.ndarray, margin: float, n_max: int,
          col: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
    """Epochs whose largest ratio exceeds 1/(1 + margin) (at most n_max, the largest), an
    upper bound of the ratio on every row at the other epochs (``bound`` (K,): an upper
    bound of each row's ratio where ``r`` is not exact) and an upper bound of their
    single-parameter row norms (m,) (``col``, one of every row)."""
    ep = rows.epoch
    rb = np.maximum(r, bound)
    worst = np.full(int(ep.max()) + 1 if len(ep) else 0, -np.inf)
    if len(ep) < 2 or np.all(ep[1:] > ep[:-1]):
        worst[ep] = rb                                   # one row per epoch (one block)
    else:
        np.maximum.at(worst, ep, rb)
    cand = np.flatnonzero(worst > 1.0 / (1.0 + margin))
    keep = cand[np.argsort(-worst[cand], kind="stable")][:n_max]
    if len(keep) == 0:
        return keep, float(rb.max()) if len(rb) else -np.inf, col
    rest = np.ones(len(worst), bool)
    rest[keep] = False
    rest = rest[ep]
    if not rest.any():
        return keep, -np.inf, np.zeros(rows.m)
    return keep, float(np.max(rb[rest])), col


def check(chunk: Chunk, probes: Sequence[Probe], top: int | Sequence[int] = 200,
          tol: float = 1e-9, near: float = NEAR_MARGIN, near_max: int = NEAR_MAX,
          flights: bool = False) -> CheckPart:
    """Exact max ratio of each probe over the chunk, where, and the most violated rows.

    Parameters
    ----------
    chunk : Chunk
    probes : sequence of Probe
    top : int or sequence of int (one per probe)
        Most violated rows (ratio > 1 + tol) kept per probe, preferring local maxima in time
        (neighbouring epochs are nearly the same constraint); 0: only the maximum (a worst
        case, where "violated" is not a question).
    tol : float
        Relative violation above which a row counts as violated.
    near, near_max : float, int
        Box and ball probes checked with top > 0: the epochs with a ratio above
        1/(1 + near) (at most near_max) and a bound on all other rows (:class:`CheckPart`).
    flights : bool
        Also every flight's exact maximum of every probe (:func:`flight_maxima`), so that
        a final check serves the per-flight ratios without another pass over the maps.
    """
    rows, rf = chunk.rows, chunk.row_flight
    n = len(probes)
    tops = tops_of(top, n)
    out = CheckPart(np.zeros(n), np.zeros(n, np.int64), np.zeros(n), np.zeros(n, np.int64),
                    n_rows=rows.K, rest_max=np.full(n, np.nan))
    epochs = []
    t = np.asarray(chunk.mapset.t)
    bb = chunk_bounds(chunk)
    col = None
    for i, p in enumerate(probes):
        top = tops[i]
        want_near = bool(top) and p[0] in ("box", "ball") and rows.K > 0
        floor = 1.0 / (1.0 + near) if want_near else 1.0 + tol if top else np.inf
        # exact where it matters, most blocks skipped
        r, exact = pruned_ratio(rows, bb, p, floor, with_evaluated=True)
        if want_near:
            bound = np.where(exact, 0.0, bb.row_bound(p))     # not evaluated: block bound
            if col is None:                                   # block majorants: no row read
                col = bb.column_bound()
            ne, out.rest_max[i], c = _near(rows, r, bound, near, near_max, col)
            out.rest_col.append(c)
            rf_ep = np.zeros(len(t), np.int64)
            rf_ep[rows.epoch] = rf
            out.near.append((rf_ep[ne], t[ne]))
            epochs.append(ne)
        else:
            out.near.append((np.zeros(0, np.int64), np.zeros(0)))
            out.rest_col.append(np.zeros(0))
        k = int(np.argmax(r))
        out.max_ratio[i], out.arg_flight[i] = r[k], rf[k]
        out.arg_t[i] = t[rows.epoch[k]]
        bad = np.flatnonzero(r > 1.0 + tol)
        out.n_violated[i] = len(bad)
        bad = bad if top else bad[:0]
        peak = bad[_peaks(rows, rf, r)[bad]]
        rest = bad[~_peaks(rows, rf, r)[bad]]
        sel = np.r_[peak[np.argsort(-r[peak], kind="stable")][:top],
                    rest[np.argsort(-r[rest], kind="stable")][:max(0, top - len(peak))]]
        sel = np.r_[k, sel].astype(np.int64)
        out.top.append((r[sel], rf[sel], t[rows.epoch[sel]]))
        epochs.append(rows.epoch[sel])
    out.epochs = EpochMaps.take(chunk, np.concatenate(epochs) if epochs else np.zeros(0, int))
    if flights:
        out.flights = flight_maxima(chunk, probes)
    return out


def join_flights(parts: Sequence[tuple], n: int, n_probes: int
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Per-chunk :func:`flight_maxima` (flights, ratio, time) → ratio, time (P, n) over all
    n flights (−inf and NaN for a flight in no part)."""
    ratio, time = np.full((n_probes, n), -np.inf), np.full((n_probes, n), np.nan)
    for fl, r, t in parts:
        ratio[:, fl], time[:, fl] = r, t
    return ratio, time


def flight_maxima(chunk: Chunk, probes: Sequence[Probe]
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact max ratio of each probe over every epoch of each flight of the chunk.

    The block bounds rule out blocks per flight (grouped pruning: every flight's maximum is
    exact, :func:`tolsynth.compute.bounds.pruned_ratio`). With random errors at a confidence
    level the rows are against R_i − r_i; a flight whose random part alone reaches R_i
    (:attr:`~tolsynth.compute.noisereduce.NoisePart.alone_max` ≥ 1) fails at that level
    whatever the constant errors: its ratio is +inf at the time of that maximum. (A chunk
    with such a flight keeps its rows against R itself, so the other flights of that chunk
    are exact only when the chunk holds one flight, as ``tolsynth validate`` makes them.)

    Returns
    -------
    flights : ndarray, shape (c,)
        Global flight indices of the chunk.
    ratio : ndarray, shape (P, c)
        Max error/tolerance per probe and flight (−inf for a flight without rows).
    time_s : ndarray, shape (P, c)
        Time of that maximum [s] (NaN without rows).
    """
    rows, rf = chunk.rows, np.asarray(chunk.row_flight)
    flights = np.asarray(chunk.flights)
    ratio = np.full((len(probes), len(flights)), -np.inf)
    time = np.full((len(probes), len(flights)), np.nan)
    if rows.K == 0:
        return flights, ratio, time
    t = np.asarray(chunk.mapset.t)[rows.epoch]
    bb = chunk_bounds(chunk)
    group = rf[bb.start[:-1]]
    order_f = np.argsort(flights)
    pos = order_f[np.searchsorted(flights[order_f], rf)]
    for i, p in enumerate(probes):
        r = pruned_ratio(rows, bb, p, group=group)
        order = np.lexsort((-r, pos))
        lead = order[np.r_[True, pos[order][1:] != pos[order][:-1]]]
        ratio[i, pos[lead]] = r[lead]
        time[i, pos[lead]] = t[lead]
    alone = None if chunk.noise is None else chunk.noise.alone_max
    if alone is not None:
        fails = np.asarray(alone) >= 1.0
        ratio[:, fails] = np.inf
        time[:, fails] = np.asarray(chunk.noise.alone_t)[fails]
    return flights, ratio, time

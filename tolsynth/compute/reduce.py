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
row norms; :func:`check` (once per certification round) the exact max of each probe over
the chunk and its most violated rows. Epochs travel as :class:`EpochMaps` (the maps at
those epochs only: a few kB per flight).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from tolsynth.compute.bounds import pruned_ratio
from tolsynth.compute.source import Chunk
from tolsynth.synth.requirements import Rows

__all__ = ["Probe", "EpochMaps", "ScanPart", "CheckPart", "probe_ratio", "scan", "check"]

#: (kind, value): see the module docstring.
Probe = tuple[str, "np.ndarray | None"]


@dataclass
class EpochMaps:
    """Maps at some epochs: ``flight`` (n,) global flight index, ``t`` (n,) s, ``F``/``V``
    (n, 2, m), ``A`` (n, 3, m) (NaN when the maps kept positions only)."""

    flight: np.ndarray
    t: np.ndarray
    F: np.ndarray
    V: np.ndarray
    A: np.ndarray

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
        return cls(chunk.flights[np.asarray(ms.traj)[e]], np.asarray(ms.t)[e],
                   np.asarray(ms.F)[e], np.asarray(ms.V)[e], np.asarray(ms.A)[e])

    def __len__(self) -> int:
        return int(self.t.shape[0])


@dataclass
class ScanPart:
    """:func:`scan` of one chunk: per flight (``flights`` (c,) global indices) the epochs up
    to the horizon ``n_epochs``, on the stride grid ``n_stride``, the largest σ₁ ``s1_max``;
    ``probe_max`` (n_probes, c) each probe's largest ratio per flight; ``candidates`` the
    maps at the candidate epochs."""

    flights: np.ndarray
    names: list[str]
    n_epochs: np.ndarray
    n_stride: np.ndarray
    s1_max: np.ndarray
    probe_max: np.ndarray
    candidates: EpochMaps
    n_rows: int
    nbytes: int


@dataclass
class CheckPart:
    """:func:`check` of one chunk: per probe the max ratio ``max_ratio`` (n_probes,), where
    (``arg_flight``, ``arg_t``), the number of rows above 1 + tol ``n_violated`` (counted
    exactly when rows above it are asked for, top > 0; else among the rows evaluated); ``epochs``
    the maps at the argmax epochs and the most violated ones; ``n_rows`` rows checked."""

    max_ratio: np.ndarray
    arg_flight: np.ndarray
    arg_t: np.ndarray
    n_violated: np.ndarray
    top: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=list)
    epochs: EpochMaps | None = None
    n_rows: int = 0


def probe_ratio(rows: Rows, probe: Probe) -> np.ndarray:
    """Exact ratio (K,) of a probe on every row (the formulas of :mod:`tolsynth.synth.checks`)."""
    kind, val = probe
    if kind == "sigma":
        return rows.sigma()[0]
    if kind == "ball":
        return rows.sigma()[0] * float(val)
    if kind == "box":
        return rows.box_ratio(np.asarray(val, float), with_vertex=False)[0]
    if kind == "ellipsoid":
        return rows.ellipsoid_ratio(np.asarray(val, float))
    if kind == "point":
        return rows.point_ratio(np.asarray(val, float))
    raise ValueError(f"unknown probe kind {kind!r}")


def _box_ratio_pruned(rows: Rows, h: np.ndarray, floor: float,
                      group: np.ndarray | None = None) -> np.ndarray:
    """Exact box ratio on the rows that can reach max(ratio) (per ``group`` of rows, e.g.
    per flight, if given) or ``floor``; 0 elsewhere.

    b_k = ||(|g_k1|·h, |g_k2|·h)|| bounds the zonotope's largest vertex norm from above and
    b_k/√2 from below (each component alone is attained), so a row with b_k below
    min(max_k b_k/√2, floor) can neither be the maximum nor exceed ``floor``: it is not
    evaluated (its true ratio is below every ratio that matters, so 0 keeps the order of
    the rows that do).
    """
    h = np.asarray(h, float)
    b = np.linalg.norm(np.abs(rows.G) @ h, axis=1)
    if group is None:
        need = np.flatnonzero(b >= min(float(b.max()) / np.sqrt(2.0), floor))
    else:                                     # the maximum of every group (flight) exact
        _, inv = np.unique(group, return_inverse=True)
        gmax = np.full(inv.max() + 1, -np.inf)
        np.maximum.at(gmax, inv, b)
        need = np.flatnonzero(b >= np.minimum(gmax[inv] / np.sqrt(2.0), floor))
    out = np.zeros(rows.K)
    if len(need):
        out[need] = rows.take(need).box_ratio(h, with_vertex=False)[0]
    return out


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
    s1 = rows.sigma()[0] if chunk.s1 is None else np.asarray(chunk.s1)
    linear = bool(rows.linear.any())
    ratios = [_box_ratio_pruned(rows, p[1], np.inf, rf) if p[0] == "box" and not linear
              else probe_ratio(rows, p) for p in probes]      # per-flight maxima exact
    if all_epochs:
        epochs = np.arange(len(chunk.mapset))
    else:
        picked = []
        for score in [s1, *ratios]:
            cand = np.flatnonzero(_peaks(rows, rf, score) & (score > 0))
            picked.append(rows.epoch[_top_per_flight(rf, score, cand, per_flight)])
        col = np.einsum("krj,krj->kj", rows.G, rows.G)
        picked.append(rows.epoch[np.argmax(col, axis=0)])     # single-parameter limits
        epochs = np.concatenate(picked)
    ms = chunk.mapset
    n_ep = np.bincount(np.asarray(ms.traj), minlength=len(fl))
    probe_max = (np.stack([_flight_max(rf, fl, r) for r in ratios]) if ratios
                 else np.zeros((0, len(fl))))
    return ScanPart(fl, list(ms.names), n_ep,
                    n_ep if stride_counts is None else np.asarray(stride_counts),
                    _flight_max(rf, fl, s1), probe_max, EpochMaps.take(chunk, epochs),
                    rows.K, chunk.nbytes)


def check(chunk: Chunk, probes: Sequence[Probe], top: int | Sequence[int] = 200,
          tol: float = 1e-9) -> CheckPart:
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
    """
    rows, rf = chunk.rows, chunk.row_flight
    n = len(probes)
    tops = [int(top)] * n if np.isscalar(top) else [int(x) for x in top]
    out = CheckPart(np.zeros(n), np.zeros(n, np.int64), np.zeros(n), np.zeros(n, np.int64),
                    n_rows=rows.K)
    epochs = []
    t = np.asarray(chunk.mapset.t)
    for i, p in enumerate(probes):
        top = tops[i]
        if chunk.bounds is not None:        # exact where it matters, most blocks skipped
            r = pruned_ratio(rows, chunk.bounds, p, 1.0 + tol if top else np.inf)
        elif p[0] == "box" and not rows.linear.any():
            r = _box_ratio_pruned(rows, p[1], 1.0 + tol if top else np.inf)
        else:
            r = probe_ratio(rows, p)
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
    return out

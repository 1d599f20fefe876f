"""Block bounds of a chunk's rows: exact probe ratios without touching most rows.

A chunk's rows ``||G_k κ|| ≤ 1`` are cut into *blocks* of at most :data:`BLOCK` consecutive
rows of one flight and one requirement block. Per block b the element-wise maximum
``Ĝ_b = max_k |G_k|`` (2, m) and the largest σ₁ are kept (≈ 5 bytes per row). Each gives an
upper bound of a probe's ratio on every row of the block:

* box |κ| ≤ h: max_{|κ|≤h} ||G_k κ|| ≤ ||(|g_k1|·h, |g_k2|·h)|| ≤ ||Ĝ_b h||;
* point κ: ||G_k κ|| ≤ the box bound with h = |κ|;
* ball of radius r, σ₁: r σ₁(G_k) ≤ r max_b σ₁ (attained: the block maximum is exact);
* ellipsoid X = B Bᵀ: σ₁(G_k B)² ≤ tr(G_k X G_kᵀ) ≤ Σ_r |g_kr| |X| |g_kr|ᵀ
  ≤ Σ_r ĝ_br |X| ĝ_brᵀ (element-wise majorants of non-negative quadratic forms).

:func:`pruned_ratio` evaluates the exact ratio only on the blocks whose bound reaches
``min(floor, M)``, M the exact maximum found so far (blocks in descending order of bound,
in two vectorised passes): every row that can exceed ``floor`` and the row of the exact
maximum are evaluated exactly, the others are reported as 0 (their true ratio is below
every ratio that matters). The result is therefore the same as evaluating every row, for
the maximum, its row and every row above ``floor``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tolsynth.synth.requirements import Rows

__all__ = ["BLOCK", "BlockBounds", "block_bounds", "pruned_ratio", "probe_ratio"]

#: Rows per block (at most; a block never spans two flights or two requirement blocks).
BLOCK = 64


@dataclass(frozen=True)
class BlockBounds:
    """``start`` (nb + 1,) first row of each block and K at the end; ``gabs`` (nb, 2, m)
    element-wise max |G_k| over the block; ``s1`` (nb,) largest σ₁(G_k) of the block."""

    start: np.ndarray
    gabs: np.ndarray
    s1: np.ndarray

    @property
    def n(self) -> int:
        """Number of blocks."""
        return int(self.s1.shape[0])

    @property
    def nbytes(self) -> int:
        """Bytes held."""
        return int(self.start.nbytes + self.gabs.nbytes + self.s1.nbytes)

    def rows_of(self, blocks: np.ndarray) -> np.ndarray:
        """Row indices (ascending) of the given blocks."""
        blocks = np.sort(np.asarray(blocks, np.int64))
        if len(blocks) == 0:
            return np.zeros(0, np.int64)
        a, b = self.start[blocks], self.start[blocks + 1]
        n = b - a
        offs = np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)
        return np.repeat(a, n) + offs

    def bound(self, probe: tuple[str, np.ndarray | None]) -> np.ndarray:
        """Upper bound (nb,) of the probe's ratio on every row of each block, inflated by
        the rounding of the exact formulas (m terms summed: 4m·eps), so that it is never
        below a computed ratio."""
        kind, val = probe
        if kind == "sigma":
            b = self.s1.copy()
        elif kind == "ball":
            b = self.s1 * float(val)
        elif kind in ("box", "point"):
            h = np.abs(np.asarray(val, float))
            b = np.linalg.norm(np.einsum("brm,m->br", self.gabs, h), axis=1)
        elif kind == "ellipsoid":
            Xa = np.abs(np.asarray(val, float))
            b = np.sqrt(np.maximum(np.einsum("brm,mn,brn->b", self.gabs, Xa, self.gabs), 0.0))
        else:
            raise ValueError(f"unknown probe kind {kind!r}")
        return b * (1.0 + 4.0 * self.gabs.shape[2] * np.finfo(float).eps)

    def column_bound(self, blocks: np.ndarray | None = None) -> np.ndarray:
        """Upper bound (m,) of the single-parameter row norms max_k ||G_k e_j|| over the rows
        of ``blocks`` (a mask (nb,); None: every block), from the block majorants alone."""
        g = self.gabs if blocks is None else self.gabs[blocks]
        if len(g) == 0:
            return np.zeros(self.gabs.shape[2])
        return np.sqrt(np.max(np.einsum("brj,brj->bj", g, g), axis=0))

    def row_bound(self, probe: tuple[str, np.ndarray | None]) -> np.ndarray:
        """:meth:`bound` repeated on every row of its block (K,)."""
        return np.repeat(self.bound(probe), np.diff(self.start))


def block_bounds(rows: Rows, row_flight: np.ndarray, s1: np.ndarray | None = None,
                 size: int = BLOCK) -> BlockBounds:
    """:class:`BlockBounds` of ``rows`` (``row_flight`` (K,) the flight of each row; ``s1``
    (K,) σ₁ of each row if already known)."""
    K = rows.K
    if s1 is None:
        s1 = rows.sigma_max()
    if K == 0:
        return BlockBounds(np.zeros(1, np.int64), np.zeros((0, 2, rows.m)), np.zeros(0))
    cut = np.r_[True, (row_flight[1:] != row_flight[:-1]) | (rows.block[1:] != rows.block[:-1])]
    run = np.cumsum(cut) - 1                                 # run of (flight, block)
    run_start = np.flatnonzero(cut)
    pos = np.arange(K) - run_start[run]                      # position within the run
    new = cut | (pos % size == 0)
    start = np.r_[np.flatnonzero(new), K].astype(np.int64)
    gabs = np.maximum.reduceat(np.abs(rows.G), start[:-1], axis=0)
    return BlockBounds(start, gabs, np.maximum.reduceat(s1, start[:-1]))


def probe_ratio(rows: Rows, probe: tuple[str, np.ndarray | None]) -> np.ndarray:
    """Exact ratio (K,) of a probe on every row (the formulas of :mod:`tolsynth.synth.checks`;
    here, below :mod:`tolsynth.compute.reduce`, which re-exports it: no import cycle)."""
    kind, val = probe
    if kind == "sigma":
        return rows.sigma_max()
    if kind == "ball":
        return rows.sigma_max() * float(val)
    if kind == "box":
        return rows.box_ratio(np.asarray(val, float), with_vertex=False)[0]
    if kind == "ellipsoid":
        return rows.ellipsoid_ratio(np.asarray(val, float))
    if kind == "point":
        return rows.point_ratio(np.asarray(val, float))
    raise ValueError(f"unknown probe kind {kind!r}")


def _exact(rows: Rows, idx: np.ndarray, probe: tuple[str, np.ndarray | None]) -> np.ndarray:
    """Exact ratio of a probe on the rows ``idx``."""
    return probe_ratio(rows.take(idx), probe) if len(idx) else np.zeros(0)


def pruned_ratio(rows: Rows, bounds: BlockBounds, probe: tuple[str, np.ndarray | None],
                 floor: float = np.inf, first: int = 4, group: np.ndarray | None = None,
                 with_evaluated: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Exact ratio (K,) of ``probe`` on every row that can be the maximum or exceed
    ``floor``; 0 on the rows the block bounds rule out (module docstring).

    ``first`` blocks of the largest bound are evaluated first for the running maximum.
    ``group`` (nb,) a group id per block (e.g. its flight): then the maximum of every group
    is exact (the block of each group's largest bound first, then every block of the group
    whose bound reaches the group's maximum so far or ``floor``). ``with_evaluated``: also
    the mask (K,) of the rows evaluated exactly.
    """
    out = np.zeros(rows.K)
    if rows.K == 0:
        return (out, np.zeros(0, bool)) if with_evaluated else out
    B = bounds.bound(probe)
    if group is None:
        order = np.argsort(-B, kind="stable")
        head, rest = order[:max(1, int(first))], order[max(1, int(first)):]
        idx = bounds.rows_of(head)
        out[idx] = _exact(rows, idx, probe)
        need = rest[B[rest] >= min(floor, float(out[idx].max()))]
    else:
        group = np.asarray(group)
        order = np.lexsort((-B, group))                   # by group, largest bound first
        g = group[order]
        lead = np.r_[True, g[1:] != g[:-1]]
        head, rest = np.sort(order[lead]), order[~lead]
        idx = bounds.rows_of(head)                        # ascending: block after block
        out[idx] = _exact(rows, idx, probe)
        n = bounds.start[head + 1] - bounds.start[head]
        head_max = np.maximum.reduceat(out[idx], np.r_[0, np.cumsum(n)[:-1]])
        _, inv = np.unique(group, return_inverse=True)
        best = np.full(inv.max() + 1, -np.inf)
        np.maximum.at(best, inv[head], head_max)
        need = rest[B[rest] >= np.minimum(floor, best[inv[rest]])]
    idx = bounds.rows_of(need)
    out[idx] = _exact(rows, idx, probe)
    if not with_evaluated:
        return out
    evaluated = np.zeros(bounds.n, bool)
    evaluated[head] = evaluated[need] = True
    return out, np.repeat(evaluated, np.diff(bounds.start))


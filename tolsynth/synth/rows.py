"""Normalised constraint rows ``||G_k κ|| ≤ 1`` in κ-space and their exact NumPy checks.

The rows every requirement of :mod:`tolsynth.synth.requirements` turns into (:class:`Rows`:
one dimensionless G_k (2, m) per kept epoch and block), the exact per-row ratios the solvers
and the certificates use, the single-parameter limits and the exact 2-D section of the
guaranteed set. Pure NumPy; nothing here knows a trajectory or a unit.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from tolsynth.synth import zonotope

__all__ = ["Rows", "largest_eigenvalue_2x2", "column_limits", "concat_rows", "section_2d"]


@dataclass(eq=False)
class Rows:
    """Normalised constraint rows ``||G[k] κ|| ≤ 1`` (κ-space).

    Attributes
    ----------
    G : ndarray, shape (K, 2, m)
        The dimensionless row matrices G_k = M_k D⁻¹ / R_k.
    linear : ndarray of bool, shape (K,)
        True for 1-row blocks (square tolerance axis, azimuth): the second row is zero.
    epoch : ndarray of int, shape (K,)
        Index of each row's epoch in the MapSet's epochs.
    block : ndarray of int, shape (K,)
        Index of each row's block in ``labels``, ``units`` and ``kinds``.
    tol : ndarray, shape (K,)
        The physical tolerance R_k of each row, in ``units[block]`` (m, m/s or rad).
    labels, units, kinds : list of str
        Per block: its name (e.g. 'position circular'), its tolerance's unit and the
        requirement kind that made it (e.g. 'circular').
    """

    G: np.ndarray
    linear: np.ndarray
    epoch: np.ndarray
    block: np.ndarray
    tol: np.ndarray
    labels: list[str] = field(default_factory=list)
    units: list[str] = field(default_factory=list)
    kinds: list[str] = field(default_factory=list)

    @property
    def K(self) -> int:
        """Number of constraint rows K."""
        return int(self.G.shape[0])

    @property
    def m(self) -> int:
        """Number of error parameters m."""
        return int(self.G.shape[2])

    def take(self, idx: np.ndarray) -> Rows:
        """The rows ``idx`` (same blocks, labels and units).

        Parameters
        ----------
        idx : ndarray, shape (k,)
            Row indices (k,) (int) or a boolean mask (K,).

        Returns
        -------
        Rows
            The selected rows (in the order of ``idx`` for indices).
        """
        return Rows(self.G[idx], self.linear[idx], self.epoch[idx], self.block[idx],
                    self.tol[idx], self.labels, self.units, self.kinds)

    # ---- exact checks -------------------------------------------------------------
    def box_ratio(self, h: np.ndarray, with_vertex: bool = True
                  ) -> tuple[np.ndarray, np.ndarray | None]:
        """Exact max over the box |κ| ≤ h of ||G_k κ|| per row, and the maximising vertex.

        Parameters
        ----------
        h : ndarray, shape (m,)
            Box half-widths (m,) in κ (dimensionless), ≥ 0.
        with_vertex : bool
            Also return the maximising vertices.

        Returns
        -------
        ratio : ndarray, shape (K,)
            Error/tolerance of the worst vertex of the box on each row.
        vertex : ndarray, shape (K, m), or None
            That vertex (entries ±h_j) per row; None when not ``with_vertex``.
        """
        vals = np.empty(self.K)
        verts = np.empty((self.K, self.m)) if with_vertex else None
        lin = self.linear
        if (~lin).any():
            sel = slice(None) if not lin.any() else ~lin      # no copy of G when all 2-D
            v, x = zonotope.max_norm_box(self.G[sel], h, with_vertex=with_vertex)
            vals[sel] = v
            if verts is not None:
                verts[sel] = x
        if lin.any():
            g = self.G[lin, 0, :]
            vals[lin] = np.abs(g) @ np.asarray(h, float)
            if verts is not None:
                verts[lin] = np.where(g < 0, -1.0, 1.0) * h
        return vals, verts

    def point_ratio(self, kappa: np.ndarray) -> np.ndarray:
        """Error/tolerance ||G_k κ|| of one point κ on every row.

        Parameters
        ----------
        kappa : ndarray, shape (m,)
            The point κ (m,), dimensionless.

        Returns
        -------
        ndarray, shape (K,)
            ||G_k κ|| per row (≤ 1 where the row holds).
        """
        return np.linalg.norm(self.G @ np.asarray(kappa, float), axis=1)

    def sigma_max(self) -> np.ndarray:
        """Largest singular value σ₁ of every G_k (closed form).

        The same numbers as :meth:`sigma` without the singular vectors: √λ₁ of the 2×2
        Gram matrix P = G Gᵀ.

        Returns
        -------
        ndarray, shape (K,)
            σ₁(G_k), dimensionless (1/σ₁ is the ball radius the row alone allows).
        """
        P = np.einsum("kim,kjm->kij", self.G, self.G)
        return np.sqrt(np.maximum(largest_eigenvalue_2x2(P), 0.0))

    def box_argmax(self, h: np.ndarray) -> tuple[int, float, np.ndarray]:
        """The row of the largest exact box ratio max_{|κ|≤h} ||G_k κ||, its value and its
        maximising vertex: the same answer as ``argmax`` of :meth:`box_ratio` over every
        row, with the zonotope evaluated only on the rows an exact bound cannot rule out.

        With a_r = Σ_j |G_krj| h_j (the largest |row r · κ| over the box, attained at a
        vertex): max(a_1, a_2) ≤ max_{|κ|≤h} ||G_k κ|| ≤ √(a_1² + a_2²); a row whose upper
        bound is below the largest lower bound (less a 1e-12 relative margin for round-off)
        cannot be the maximum. The zonotope of a 2-D row is evaluated row by row
        (row-independent arithmetic), in order, so the first maximising row is the one
        ``argmax`` finds. 1-row blocks (``linear``) take their value from a matrix-vector
        product whose last bit can depend on how many rows it sees: with any of them, every
        row is evaluated as :meth:`box_ratio` does.

        Parameters
        ----------
        h : ndarray, shape (m,)
            Box half-widths (m,) in κ (dimensionless), ≥ 0.

        Returns
        -------
        row : int
            Index of the first row of the largest ratio.
        ratio : float
            Its exact ratio max over the box of ||G_k κ||.
        vertex : ndarray, shape (m,)
            The maximising vertex of the box (entries ±h_j).
        """
        h = np.asarray(h, float)
        if self.linear.any():
            vals, verts = self.box_ratio(h)
            k = int(np.argmax(vals))
            return k, float(vals[k]), verts[k]
        a = np.abs(self.G) @ h                                      # (K, 2)
        lo, up = a.max(axis=1), np.sqrt(np.einsum("kr,kr->k", a, a))
        cand = np.flatnonzero(up >= lo.max() * (1.0 - 1e-12))
        vals, verts = self.take(cand).box_ratio(h)
        k = int(np.argmax(vals))
        return int(cand[k]), float(vals[k]), verts[k]

    def sigma(self) -> tuple[np.ndarray, np.ndarray]:
        """σ₁ (K,) and the first right singular vector v₁ (K, m) of every G_k (closed form).

        GᵀG has the same nonzero eigenvalues as the 2×2 Gram matrix P = G Gᵀ; with
        λ₁ its largest eigenvalue and w its eigenvector, v₁ = Gᵀw/σ₁.

        Returns
        -------
        sigma : ndarray, shape (K,)
            σ₁(G_k), dimensionless.
        v : ndarray, shape (K, m)
            Unit first right singular vectors (zero for a zero G_k).
        """
        G = self.G
        P = np.einsum("kim,kjm->kij", G, G)
        a, b, c = P[:, 0, 0], P[:, 0, 1], P[:, 1, 1]
        lam1 = np.maximum(largest_eigenvalue_2x2(P), 0.0)
        s1 = np.sqrt(lam1)
        # eigenvector of P for λ₁ (robust choice of the two formulas)
        w1 = np.stack([b, lam1 - a], axis=1)
        w2 = np.stack([lam1 - c, b], axis=1)
        use2 = np.linalg.norm(w2, axis=1) > np.linalg.norm(w1, axis=1)
        w = np.where(use2[:, None], w2, w1)
        nw = np.linalg.norm(w, axis=1)
        w = np.where(nw[:, None] > 0, w / np.where(nw > 0, nw, 1.0)[:, None], [1.0, 0.0])
        v = np.einsum("kim,ki->km", G, w)
        nv = np.linalg.norm(v, axis=1)
        v = np.where(nv[:, None] > 0, v / np.where(nv > 0, nv, 1.0)[:, None], 0.0)
        return s1, v

    def ellipsoid_eigenvalue(self, X: np.ndarray) -> np.ndarray:
        """λ_max(G_k X G_kᵀ) per row, = σ₁(G_k B)² for X = B Bᵀ.

        Parameters
        ----------
        X : ndarray, shape (m, m)
            Symmetric positive semidefinite shape matrix (m, m) of the ellipsoid
            {B u : ||u|| ≤ 1}.

        Returns
        -------
        ndarray, shape (K,)
            The squared error/tolerance of the ellipsoid's worst point on each row.
        """
        return largest_eigenvalue_2x2(np.einsum("kim,mn,kjn->kij", self.G, X, self.G))

    def ellipsoid_ratio(self, X: np.ndarray) -> np.ndarray:
        """Exact max over ||u|| ≤ 1 of ||G_k B u|| = σ₁(G_k B) per row, for X = B Bᵀ.

        Parameters
        ----------
        X : ndarray, shape (m, m)
            Symmetric positive semidefinite shape matrix (m, m) of the ellipsoid
            {B u : ||u|| ≤ 1}.

        Returns
        -------
        ndarray, shape (K,)
            The error/tolerance of the ellipsoid's worst point on each row.
        """
        return np.sqrt(np.maximum(self.ellipsoid_eigenvalue(X), 0.0))


def largest_eigenvalue_2x2(P: np.ndarray) -> np.ndarray:
    """Largest eigenvalue of symmetric 2×2 matrices (closed form).

    Parameters
    ----------
    P : ndarray, shape (K, 2, 2)
        Symmetric matrices (K, 2, 2); only ``P[:, 0, 0]``, ``P[:, 0, 1]`` and
        ``P[:, 1, 1]`` are read.

    Returns
    -------
    ndarray, shape (K,)
        λ_max of each matrix.
    """
    a, b, c = P[:, 0, 0], P[:, 0, 1], P[:, 1, 1]
    return 0.5 * (a + c) + np.sqrt(np.maximum(0.25 * (a - c) ** 2 + b * b, 0.0))


def column_limits(G: np.ndarray) -> np.ndarray:
    """Single-parameter limits c_j = 1/max_k ||G_k e_j|| of the rows.

    Parameters
    ----------
    G : ndarray, shape (K, 2, m)
        Dimensionless rows (K, 2, m), e.g. :attr:`Rows.G`.

    Returns
    -------
    ndarray, shape (m,)
        The largest |κ_j| allowed with every other error zero (inf for a parameter with no
        effect).
    """
    cn = np.sqrt(np.max(np.einsum("krj,krj->kj", G, G), axis=0))
    with np.errstate(divide="ignore"):
        return np.where(cn > 0, 1.0 / np.where(cn > 0, cn, 1.0), np.inf)


def concat_rows(parts: Sequence[Rows]) -> Rows:
    """The rows of several requirements stacked into one :class:`Rows` (blocks renumbered).

    Parameters
    ----------
    parts : sequence of Rows
        At least one; all with the same m.

    Returns
    -------
    Rows
        The rows of ``parts`` in order; ``block`` offset so that it indexes the
        concatenated ``labels``, ``units`` and ``kinds``.
    """
    labels, units, kinds, blocks = [], [], [], []
    for p in parts:
        blocks.append(p.block + len(labels))
        labels += p.labels
        units += p.units
        kinds += p.kinds
    return Rows(np.concatenate([p.G for p in parts]), np.concatenate([p.linear for p in parts]),
                np.concatenate([p.epoch for p in parts]), np.concatenate(blocks),
                np.concatenate([p.tol for p in parts]), labels, units, kinds)


def section_2d(G: np.ndarray, i: int, j: int, n_angles: int = 361, chunk: int = 4096
               ) -> np.ndarray:
    """Exact section of the row set {κ : ||G_k κ|| ≤ 1 ∀k} by the (κ_i, κ_j) plane through 0.

    Parameters
    ----------
    G : ndarray, shape (K, 2, m)
        Rows (K, 2, m), dimensionless, e.g. :attr:`Rows.G`.
    i, j : int
        Parameter indices spanning the plane.
    n_angles : int
        Directions on [0, 2π].
    chunk : int
        Rows evaluated at once (bounds the memory, not the result).

    Returns
    -------
    ndarray, shape (n_angles, 2)
        Boundary points (κ_i, κ_j); along a direction no row constrains, ±inf in its
        nonzero components and 0 in a zero one (e.g. (inf, 0) along +κ_i).
    """
    ang = np.linspace(0.0, 2.0 * np.pi, n_angles)
    d = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    nr = np.zeros(n_angles)
    for a in range(0, G.shape[0], chunk):
        gij = G[a:a + chunk][:, :, [i, j]]
        nr = np.maximum(nr, np.linalg.norm(np.einsum("krc,ac->akr", gij, d), axis=2).max(1))
    bounded = nr > 0
    unbounded = np.where(d == 0.0, 0.0, np.copysign(np.inf, d))   # no 0·inf
    return np.where(bounded[:, None], d / np.where(bounded, nr, 1.0)[:, None], unbounded)

"""Geometry of the guaranteed set Z = {κ : ||G_k κ|| ≤ 1 for every row k} in κ-space.

Numerics the pipeline, the plots and the report need on top of the solvers: the per-row
SVD of the cylinders (:func:`epoch_svd`), Monte-Carlo membership of Z (:func:`sample_set`;
API only, the figures use the exact sections of :mod:`tolsynth.synth.figdata`), the
ranking of the error sources, the ellipsoid check λ_max(G_k X G_kᵀ) per row, the linear
error curve of a combination and each parameter's share in an error. Everything here is
pure NumPy on arrays; nothing writes files.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from tolsynth.errors import InputError, UnboundedError
from tolsynth.synth.requirements import build_rows, section_2d
from tolsynth.synth.requirements import column_limits as _column_limits

if TYPE_CHECKING:
    from tolsynth.core.maps import Maps, MapSet
    from tolsynth.synth.requirements import Reqs, Rows
    from tolsynth.synth.results import BoxResult

__all__ = ["EpochSVD", "epoch_svd", "sample_set", "ranking", "ellipsoid_ratio",
           "linear_curve", "contributions"]


@dataclass
class EpochSVD:
    """Per-row SVD of G_k (or N_i).

    The cylinder {κ: ||G_k κ|| ≤ 1} has semi-axes 1/σ₁, 1/σ₂ along v₁, v₂ and is unbounded
    along the (m−2)-dimensional null space (:meth:`null_space`).

    Attributes
    ----------
    sigma : ndarray, shape (K, 2)
        Singular values, descending.
    V : ndarray, shape (K, 2, m)
        The right singular vectors v₁, v₂ (rows).
    epoch : ndarray of int, shape (K,)
        Each row's MapSet epoch.
    t : ndarray, shape (K,)
        Each row's time, in s.
    traj : ndarray of int, shape (K,)
        Each row's flight (index into ``mapset.names``).
    """

    sigma: np.ndarray
    V: np.ndarray
    epoch: np.ndarray
    t: np.ndarray
    traj: np.ndarray

    def null_space(self, k: int) -> np.ndarray:
        """Orthonormal basis of the cylinder axis (the null space of G_k) of row k.

        Parameters
        ----------
        k : int
            The row.

        Returns
        -------
        ndarray, shape (m, m − rank)
            Orthonormal columns (the identity for a zero row).
        """
        v = self.V[k][self.sigma[k] > 1e-14 * max(self.sigma[k, 0], 1e-300)]
        if len(v) == 0:
            return np.eye(self.V.shape[2])
        _, _, vt = np.linalg.svd(v, full_matrices=True)
        return vt[len(v):].T


def epoch_svd(mapset: MapSet, req: Reqs | None = None) -> EpochSVD:
    """σ₁, σ₂, v₁, v₂ of N_i (req None: all epochs) or of the requirement's rows G_k.

    Parameters
    ----------
    mapset : MapSet
        The stacked maps (E epochs, m parameters).
    req : Requirement or sequence of Requirement, optional
        None: the SVD of the normalised position maps N_i on every epoch (K = E).

    Returns
    -------
    EpochSVD
        σ (K, 2), V (K, 2, m) and each row's epoch, time and flight.
    """
    if req is None:
        G = np.asarray(mapset.N)
        ep = np.arange(len(G))
    else:
        rows = build_rows(mapset, req)
        G, ep = rows.G, rows.epoch
    _, s, vt = np.linalg.svd(G, full_matrices=False)
    return EpochSVD(s, vt, ep, np.asarray(mapset.t)[ep], np.asarray(mapset.traj)[ep])


def sample_set(mapset: MapSet, req: Reqs, n: int, rng: np.random.Generator,
               box: np.ndarray | None = None, *, pairs: list[tuple[int, int]] | None = None,
               chunk: int = 256) -> dict:
    """Monte-Carlo membership of the guaranteed set (paper Fig. 2).

    Parameters
    ----------
    mapset : MapSet
        The stacked maps (E epochs, m parameters).
    req : Requirement or sequence of Requirement
        The requirements defining the set.
    n : int
        Number of samples.
    rng : numpy.random.Generator
        The random source.
    box : ndarray, shape (m,), optional
        Half-widths (m,) in κ: κ is sampled uniformly in |κ_j| ≤ box_j; default the
        single-parameter limits.
    pairs : list of (int, int), optional
        Parameter pairs of the projections and sections (default [(0, 1)]).
    chunk : int
        Samples evaluated at once (bounds the memory, not the result).

    Returns
    -------
    dict
        ``samples`` (n, m), ``inside`` (n,) bool (exact: max_k ||G_k κ|| ≤ 1), ``ratio``
        (n,), ``projections`` {(i, j): points (n_in, 2)} of the inside samples,
        ``sections`` {(i, j): boundary (181, 2)} of the exact 2-D section through 0 in the
        (κ_i, κ_j) plane, and ``box`` (m,).

    Raises
    ------
    UnboundedError
        No ``box`` given and some parameter has no influence.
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

    Parameters
    ----------
    mapset : MapSet
        The stacked maps (E epochs, m parameters).
    req : Requirement or sequence of Requirement, optional
        The requirements (default: those of ``box_result``).
    box_result : BoxResult, optional
        Adds the ``box_share`` column.

    Returns
    -------
    pandas.DataFrame
        m rows sorted by ``svd_score`` (descending): ``parameter``, ``group``,
        ``svd_score``, ``single_limit_dimensionless``, ``single_limit_si`` (SI unit),
        ``nav_unit``, ``single_limit_nav`` and, with a box result, ``box_share``.

    Raises
    ------
    InputError
        Neither a requirement nor a box result.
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


def ellipsoid_ratio(rows: Rows, X: np.ndarray) -> np.ndarray:
    """λ_max(G_k X G_kᵀ) per row, shape (K,): the squared error/tolerance of the ellipsoid
    {B u : ||u|| ≤ 1}, X = B Bᵀ (m, m), on row k (the solvers' own exact check)."""
    return rows.ellipsoid_eigenvalue(np.asarray(X, float))


def linear_curve(maps: Maps, z_si: np.ndarray) -> np.ndarray:
    """Circular error [m] of the linear model ||F_i z|| at every epoch of ``maps``, shape (n,),
    for the combination ``z_si`` (m,) in SI units."""
    return np.linalg.norm(np.einsum("nim,m->ni", maps.F, z_si), axis=1)


def contributions(maps: Maps, k_epoch: int, z_si: np.ndarray) -> np.ndarray:
    """Signed share [m] of each parameter in the error F_i z along its direction, shape (m,),
    at epoch ``k_epoch`` of ``maps``; the shares sum to ||F_i z||."""
    cols = maps.F[k_epoch] * z_si[None, :]           # (2, m)
    e = cols.sum(axis=1)
    nrm = np.linalg.norm(e)
    return cols.T @ (e / nrm) if nrm > 0 else np.zeros(z_si.shape)

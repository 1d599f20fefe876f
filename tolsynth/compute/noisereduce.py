"""Random errors ([noise]) where a chunk's maps are made (pure functions, picklable parts).

A chunk of flights with a noise model keeps, besides its maps, the 1-σ radius
σ_i = √λ_max(P_i) [m] of the random position error at every epoch (8 bytes per epoch; the
covariance maps themselves, (n, 12, 2, 2) per flight, are dropped where they are made).
With ``[tolerance] confidence = p`` the chunk's requirement rows are reduced by
r_i = c_p σ_i exactly as :class:`tolsynth.synth.confidence.ConfidenceTolerance` reduces
them in memory (:func:`reduce_rows`), so every probe the engine evaluates is against
R_i − r_i; the epochs that travel (:class:`~tolsynth.compute.reduce.EpochMaps`) carry
their σ_i.

:func:`noise_part` gives what the client needs to answer the random part exactly over
every epoch of every flight without the covariances: per flight the largest σ and when;
per chunk the epochs where r_i/R_i (the random part alone), the bound max_z ||F_i z|| + r_i
of the worst-case spec, that bound against R_i, and the constant part against R_i − r_i
are largest (:func:`tolsynth.synth.confidence.random_alone` and
:func:`~tolsynth.synth.confidence.confidence_bound` on the union of these epochs over all
chunks give the in-memory answers, since each maximum is attained at one of them).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from tolsynth.synth.requirements import Rows

__all__ = ["NoisePart", "noise_sigma", "reduce_rows", "noise_part"]


@dataclass
class NoisePart:
    """The random part of one chunk.

    ``flights`` (c,) global flight indices; ``sigma_max`` (c,) the largest σ_i = √λ_max(P_i)
    per flight [m] and ``sigma_t`` (c,) its time [s]; ``alone_ratio`` max r_i / R_i over the
    chunk's position rows (NaN without a confidence level); ``reduced`` whether the chunk's
    rows are against R_i − r_i; ``epoch_index`` the indices into the chunk's map set of the
    epochs the exact answers need (module docstring; empty without a confidence level; the
    scan sends their maps, :attr:`tolsynth.compute.reduce.ScanPart.noise_epochs`).
    """

    flights: np.ndarray
    sigma_max: np.ndarray
    sigma_t: np.ndarray
    alone_ratio: float = float("nan")
    reduced: bool = False
    epoch_index: np.ndarray | None = None


def noise_sigma(cut: Sequence, noise: object, alignment: str, step: str | None,
                equations: str) -> list[np.ndarray]:
    """σ_i = √max(λ_max(P_i), 0) (n_k,) [m] of each flight of ``cut`` (the trajectories up to
    the horizon), the covariance maps made with the options of the constant-error maps
    (:func:`tolsynth.core.covariance.covariance_many`) and dropped."""
    from tolsynth.core.covariance import covariance_many

    covs = covariance_many(cut, noise, alignment, step, equations)
    return [np.sqrt(np.maximum(c.lambda_max(), 0.0)) for c in covs]


def reduce_rows(rows: Rows, r: np.ndarray) -> Rows:
    """Position rows against the reduced radius R_i − r_i (``r`` (K,) [m] per row), the same
    arithmetic as :meth:`tolsynth.synth.confidence.ConfidenceTolerance.rows` (every
    R_i − r_i > 0: the caller checks)."""
    reduced = rows.tol - r
    return Rows(rows.G * (rows.tol / reduced)[:, None, None], rows.linear, rows.epoch,
                rows.block, reduced, rows.labels, rows.units, rows.kinds)


def noise_part(rows: Rows, sigma: np.ndarray, epoch_flight: np.ndarray, t: np.ndarray,
               flights: np.ndarray, c_p: float | None, reduce: bool,
               spec_kappa: np.ndarray | None) -> tuple[Rows, NoisePart]:
    """The chunk's rows (reduced by r_i = c_p σ_i when ``c_p`` is given, ``reduce`` and the
    random part stays below R_i everywhere in the chunk) and its :class:`NoisePart`.

    Parameters
    ----------
    rows : Rows
        The chunk's rows against R_i (the base requirements, every epoch).
    sigma : ndarray, shape (n,)
        σ_i [m] at every epoch of the chunk's map set.
    epoch_flight : ndarray, shape (n,)
        Global flight index of every epoch.
    t : ndarray, shape (n,)
        Time of every epoch [s].
    flights : ndarray, shape (c,)
        The chunk's flights (global indices, sorted).
    c_p : float, optional
        Confidence factor √(−2 ln(1 − p)); None: no confidence level (rows unchanged).
    reduce : bool
        Reduce the rows (False: the client answers against R itself, the random part
        alone reaching R somewhere).
    spec_kappa : ndarray, shape (m,), optional
        Worst-case spec half-widths, κ-space (the epochs of its confidence bound).
    """
    pos = np.searchsorted(flights, epoch_flight)
    order = np.lexsort((-sigma, pos))
    lead = order[np.r_[True, pos[order][1:] != pos[order][:-1]]] if len(order) else order
    s_max, s_t = np.full(len(flights), -np.inf), np.full(len(flights), np.nan)
    s_max[pos[lead]], s_t[pos[lead]] = sigma[lead], t[lead]
    part = NoisePart(flights, s_max, s_t, epoch_index=np.zeros(0, np.int64))
    if c_p is None or rows.K == 0:
        return rows, part
    r = c_p * sigma[rows.epoch]
    R = np.asarray(rows.tol, float)
    q = r / R
    reduced = R - r
    picks = [int(np.argmax(q))]
    part.alone_ratio = float(q[picks[0]])
    if spec_kappa is not None:
        ratio, _ = rows.box_ratio(np.asarray(spec_kappa, float), with_vertex=False)
        const = ratio * R
        bound = const + r
        with np.errstate(divide="ignore", invalid="ignore"):
            const_ratio = np.where(reduced > 0, const / np.where(reduced > 0, reduced, 1.0),
                                   np.inf)
        picks += [int(np.argmax(bound)), int(np.argmax(bound / R)),
                  int(np.argmax(const_ratio))]
    part.epoch_index = np.unique(rows.epoch[np.array(picks)])
    if reduce and bool(np.all(reduced > 0.0)):
        part.reduced = True
        return reduce_rows(rows, r), part
    return rows, part

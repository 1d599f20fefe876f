"""Covariance maps P_i of the random sensor errors (model in :mod:`tolsynth.core.noise`).

The horizontal position covariance of the random part, propagated with the transitions
(M_k, Gd_k) of the constant-error maps (:mod:`tolsynth.core.maps`); the discretisation, the
decomposition P_i = Σ_j q_j P_ij and the treatment of ground self-alignment are described
in :mod:`tolsynth.core.noise`.

On request (``outputs``) the same recursion also gives the covariance of the other outputs
of the maps — velocity ΔV (2 × 2, m²/s²), tilts (α₁, α₂) (2 × 2, rad²) and azimuth β₃
(1 × 1, rad²) — as T X Tᵀ of the full 7-state covariance X with the rows T of the maps' own
output transform (:func:`tolsynth.core.maps._output_transform`, per epoch: model-frame axes;
for the paper's equations ΔV mixes in the position and azimuth states, for the complete
model β₃ mixes in the position). Only the blocks asked for are stored.
"""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from tolsynth.core import maps as mp
from tolsynth.core.errormodel import ErrorModel
from tolsynth.core.noise import COMPONENTS, NoiseModel, gm_average_moments
from tolsynth.core.trajectory import Trajectory
from tolsynth.errors import InputError

if TYPE_CHECKING:
    import pandas as pd

_BIAS_MODEL = ("df0_1", "df0_2", "df0_3", "nu0_1", "nu0_2", "nu0_3")   # channel order

#: Output kinds of :func:`covariance_many` and their rows of the maps' outputs
#: (Δr₁, Δr₂, ΔV₁, ΔV₂, α₁, α₂, β₃), SI units m, m/s, rad, rad.
OUTPUT_ROWS = {"position": (0, 1), "velocity": (2, 3), "tilt": (4, 5), "azimuth": (6,)}


@dataclass(eq=False)
class NoiseCovariance:
    """Horizontal position covariance of the random part along one trajectory.

    ``t`` (n,) s; ``parts`` (n, 12, 2, 2) P_ij per unit q_j [m² per unit of q_j], model-frame
    axes 1, 2; ``q`` (12,) the model's variance weights; ``P`` (n, 2, 2) = Σ_j q_j P_ij [m²].
    ``outputs`` {kind: (n, 12, d, d)} the parts of the other outputs asked for
    (:data:`OUTPUT_ROWS`: ``velocity`` d = 2 [m²/s²], ``tilt`` d = 2 [rad²], ``azimuth``
    d = 1 [rad²], per unit q_j, model-frame axes).
    """

    t: np.ndarray
    parts: np.ndarray
    noise: NoiseModel
    trajectory: str = "trajectory"
    outputs: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def q(self) -> np.ndarray:
        """Noise variances q_j (J,) of the sources, SI (the weights of the decomposition)."""
        return self.noise.q

    @property
    def P(self) -> np.ndarray:  # noqa: N802 - the paper's symbol
        """Horizontal position covariance P_i = Σ_j q_j P_ij (n, 2, 2) m², model-frame E/N."""
        return np.einsum("j,njab->nab", self.q, self.parts)

    def covariance(self, kind: str = "position", q: np.ndarray | None = None) -> np.ndarray:
        """Σ_j q_j P_ij (n, d, d) of one output kind (:data:`OUTPUT_ROWS`), SI units squared
        (for the variance weights ``q``, default the model's)."""
        w = self.q if q is None else np.asarray(q, float)
        return np.einsum("j,njab->nab", w, self._parts(kind))

    def _parts(self, kind: str) -> np.ndarray:
        if kind == "position":
            return self.parts
        if kind not in self.outputs:
            raise InputError(f"noise covariance of '{self.trajectory}': the {kind} covariance "
                             f"was not propagated (covariance_many outputs=)")
        return self.outputs[kind]

    def lambda_max(self, q: np.ndarray | None = None, kind: str = "position") -> np.ndarray:
        """λ_max(P_i) (n,) of one output kind (default the position, [m²]); the variance
        itself for the 1 × 1 azimuth block [rad²] (for the variance weights ``q``, default
        the model's)."""
        p = self.covariance(kind, q)
        if p.shape[-1] == 1:
            return p[:, 0, 0]
        a, b, c = p[:, 0, 0], p[:, 0, 1], p[:, 1, 1]
        return 0.5 * (a + c) + np.sqrt(np.maximum(0.25 * (a - c) ** 2 + b * b, 0.0))


def _transitions(kin: dict[str, np.ndarray], dt: np.ndarray, start: int, stop: int,
                 equations: str, step: str, omit: frozenset[str], bias: ErrorModel
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(M (L, K, 7, 7), Gd (L, K, 7, 6)) of intervals start … stop − 1: the maps' own step."""
    part = {key: val[start:stop + 1] for key, val in kin.items()}
    if step == "increments":
        return mp._discrete_increments(part, bias, dt[start:stop], omit)
    a, s = mp._matrices(part, equations, omit)
    channel, signal = mp._sensor_columns(bias, part["f_body"], part["omega_body"])
    return mp._discrete(a, s, channel, signal, dt[start:stop], step)


def covariance_many(trajs: Sequence[Trajectory], noise: NoiseModel, alignment: str = "ground",
                    step: str | None = None, equations: str = "complete", chunk: int = 256,
                    omit_terms: Sequence[str] = (), outputs: Sequence[str] = ("position",)
                    ) -> list[NoiseCovariance]:
    """Covariance maps P_ij (n, 12, 2, 2) of every trajectory (module docstring).

    The recursion runs once over epochs with all K trajectories and the 12 components
    stacked (padded to the longest flight: M = I, Gd = 0 there), with the transitions of
    the constant-error maps (same options ``alignment``, ``step``, ``equations``).

    Parameters
    ----------
    trajs : sequence of Trajectory
        The flights (ground alignment needs each to start at rest).
    noise : NoiseModel
        Only ``tau`` and ``alignment_s`` matter here: the parts are per unit q_j.
    alignment, step, equations, omit_terms
        As :func:`tolsynth.core.maps.compute_maps_many`.
    chunk : int
        Intervals whose transitions are built at once.
    outputs : sequence of str
        Output kinds of :data:`OUTPUT_ROWS` whose covariance is kept; the position always
        (``parts``), ``velocity``, ``tilt``, ``azimuth`` in :attr:`NoiseCovariance.outputs`
        (n, 12, d, d). Position only (the default) costs nothing more.

    Returns
    -------
    list of NoiseCovariance
        One per trajectory, model-frame axes.
    """
    equations, step, omit = mp._validate_options(alignment, step, equations, omit_terms)
    extra = _extra_kinds(outputs)
    bias = ErrorModel(_BIAS_MODEL)
    k_traj, n_j = len(trajs), len(COMPONENTS)
    ch, gm = noise.channels, noise.markov
    gm_idx = np.flatnonzero(gm)
    tau = noise.tau[gm_idx]
    kin, dt = mp._stacked_kinematics(trajs, equations)
    n_max = dt.shape[0] + 1
    x, cross = _initial_covariance(trajs, noise, bias, alignment, equations)
    out = np.empty((n_max, k_traj, 2, n_j, 2))                   # ENU (or model) positions
    out[0] = np.moveaxis(x[:, :, 0:2, 0:2], 1, 2)
    rec = _OutputRecorder(extra, kin, equations, n_max, x) if extra else None
    inv_dt = np.where(dt > 0, 1.0 / np.where(dt > 0, dt, 1.0), 0.0)     # (n − 1, K)
    phi_gm = np.exp(-dt[:, :, None] / tau[None, None, :])               # (n − 1, K, G)
    white = np.flatnonzero(~gm)
    # COMPONENTS: the 6 white ones first, then the 6 Gauss–Markov ones (slices, no gathers)
    assert np.array_equal(white, np.arange(6)) and np.array_equal(gm_idx, np.arange(6, 12))
    xs = np.ascontiguousarray(np.moveaxis(x, 2, 1).reshape(k_traj, 7, n_j * 7))  # [a, (j, c)]
    def build(start: int) -> tuple[np.ndarray, np.ndarray]:
        return _transitions(kin, dt, start, min(n_max - 1, start + chunk), equations, step,
                            omit, bias)

    starts = list(range(0, n_max - 1, chunk))
    pool = ThreadPoolExecutor(max_workers=2)       # the next chunks are built meanwhile
    pending = [pool.submit(build, st) for st in starts[:2]]
    for n_chunk, start in enumerate(starts):
        stop = min(n_max - 1, start + chunk)
        m_all, g_all = pending.pop(0).result()
        if n_chunk + 2 < len(starts):
            pending.append(pool.submit(build, starts[n_chunk + 2]))
        terms = _noise_terms(m_all, g_all[..., ch], inv_dt[start:stop], white, gm_idx)
        if rec is not None:
            rec.begin(start, stop)
        xs, cross = _propagate(xs, cross, m_all, terms, phi_gm, out, start, rec)
        if rec is not None:
            rec.end()
    pool.shutdown()
    return _to_model_frame(trajs, kin, out, noise, equations,
                           {} if rec is None else rec.blocks)


def _noise_terms(m_all: np.ndarray, g_all: np.ndarray, inv_dt: np.ndarray, white: np.ndarray,
                 gm_idx: np.ndarray) -> tuple[np.ndarray, ...]:
    """What one chunk of L intervals adds besides the state: Mᵀ (L, K, 7, 7), the
    Gauss–Markov channels' gᵀ (L, K, G, 7), (q/Δt) g gᵀ of the white channels
    (L, K, 7, W, 7) and σ² g gᵀ of the Gauss–Markov ones (L, K, 7, G, 7), per unit q_j.
    ``g_all`` (L, K, 7, 12) the noise channels' input columns, ``inv_dt`` (L, K) 1/Δt."""
    m_tr = np.ascontiguousarray(np.swapaxes(m_all, -1, -2))         # Mᵀ (L, K, 7, 7)
    g_t = np.ascontiguousarray(np.swapaxes(g_all, -1, -2))          # (L, K, 12, 7)
    gw, gwt = g_all[..., white], g_t[:, :, white]
    q_white = (inv_dt[:, :, None, None, None] * gw[..., None]
               * gwt[:, :, None])                                   # (L, K, 7, W, 7)
    gg, ggt = g_all[..., gm_idx], g_t[:, :, gm_idx]
    q_gm = gg[..., None] * ggt[:, :, None]                          # (L, K, 7, G, 7)
    return m_tr, ggt, q_white, q_gm


def _propagate(xs: np.ndarray, cross: np.ndarray, m_all: np.ndarray, terms: tuple,
               phi_gm: np.ndarray, out: np.ndarray, start: int, rec: _OutputRecorder | None
               ) -> tuple[np.ndarray, np.ndarray]:
    """The covariance recursion over one chunk of intervals start … start + L − 1:
    P ← M P Mᵀ + noise terms, the Gauss–Markov cross-covariances C ← Φ (M C + gᵀ); writes
    the position blocks into ``out`` (n, K, 2, J, 2) and hands every state to ``rec``.

    ``xs`` (K, 7, J·7) the per-component covariances [a, (j, c)], ``cross`` (K, G, 7),
    ``m_all`` (L, K, 7, 7), ``terms`` from :func:`_noise_terms`, ``phi_gm`` (n − 1, K, G).
    Returns the updated (xs, cross)."""
    m_tr, ggt, q_white, q_gm = terms
    k_traj, n_j = xs.shape[0], xs.shape[2] // 7
    sw, sg = slice(0, 6), slice(6, 12)
    for i in range(m_all.shape[0]):
        k = start + i
        m = m_all[i]
        y = m @ xs                                                  # M P   [a, (j, c)]
        y = y.reshape(k_traj, 7, n_j, 7).transpose(0, 3, 2, 1).reshape(k_traj, 7, n_j * 7)
        xs = m @ y                                                  # M (M P)ᵀ = M P Mᵀ
        x4 = xs.reshape(k_traj, 7, n_j, 7)                          # [a, j, c]
        x4[:, :, sw, :] += q_white[i]
        mc = cross @ m_tr[i]                                        # (M C)ᵀ (K, G, 7)
        cg = np.swapaxes(mc, 1, 2)[..., None] * ggt[i][:, None]     # M C gᵀ [a, g, c]
        cg += cg.transpose(0, 3, 2, 1)
        cg += q_gm[i]
        x4[:, :, sg, :] += cg
        cross = phi_gm[k][:, :, None] * (mc + ggt[i])
        out[k + 1] = x4[:, 0:2, :, 0:2]
        if rec is not None:
            rec.epoch(i, xs)
    return xs, cross


def _extra_kinds(outputs: Sequence[str]) -> tuple[str, ...]:
    """The output kinds of ``outputs`` besides the position, checked against
    :data:`OUTPUT_ROWS`, in its order."""
    if isinstance(outputs, str):
        outputs = (outputs,)
    bad = [k for k in outputs if k not in OUTPUT_ROWS]
    if bad:
        raise InputError(f"covariance: unknown output '{bad[0]}' (use one of: "
                         f"{', '.join(OUTPUT_ROWS)})")
    return tuple(k for k in OUTPUT_ROWS if k in outputs and k != "position")


def _initial_covariance(trajs: Sequence[Trajectory], noise: NoiseModel, bias: ErrorModel,
                        alignment: str, equations: str) -> tuple[np.ndarray, np.ndarray]:
    """The covariance X₀ (K, 12, 7, 7) per unit q_j at t = 0 and the cross-covariance
    (K, G, 7) of the Gauss–Markov states with the error state: zero without alignment;
    with ground alignment those of the alignment averages (:mod:`tolsynth.core.noise`)."""
    k_traj, n_j = len(trajs), len(COMPONENTS)
    ch, gm = noise.channels, noise.markov
    gm_idx = np.flatnonzero(gm)
    tau = noise.tau[gm_idx]
    # initial state per unit bias (K, 7, 6) and the alignment averages
    b0 = np.stack([mp.initial_state(t, bias, alignment, equations) for t in trajs])
    x = np.zeros((k_traj, n_j, 7, 7))
    cross = np.zeros((k_traj, len(gm_idx), 7))
    if alignment == "ground":
        dt0 = np.array([t.time[1] - t.time[0] for t in trajs])
        n_al = np.maximum(1, np.round(noise.alignment_s / dt0)).astype(int)
        col = b0[:, :, ch]                                          # (K, 7, 12)
        w_var = np.where(gm, 0.0, 1.0)[None, :] / (n_al * dt0)[:, None]      # q/T_a
        gvar = np.zeros((k_traj, len(gm_idx)))
        gcov = np.zeros((k_traj, len(gm_idx)))
        for k in range(k_traj):
            gvar[k], gcov[k] = gm_average_moments(np.exp(-dt0[k] / tau), int(n_al[k]))
        w_var[:, gm_idx] = gvar
        x = np.einsum("kj,kaj,kbj->kjab", w_var, col, col)
        cross = gcov[:, :, None] * np.moveaxis(col[:, :, gm_idx], 1, 2)
    return x, cross


class _OutputRecorder:
    """The covariance blocks T X Tᵀ of the output kinds ``kinds`` (besides the position)
    along the recursion: per epoch one product T_sel X (T_sel the kinds' rows of the maps'
    output transform, (K, d, 7)) into a chunk buffer; per chunk the product with T_selᵀ
    and the diagonal blocks kept in ``blocks`` {kind: (n, K, 12, d_k, d_k)}."""

    def __init__(self, kinds: tuple[str, ...], kin: dict[str, np.ndarray], equations: str,
                 n_max: int, x0: np.ndarray) -> None:
        self.kin, self.equations = kin, equations
        self.rows = [r for k in kinds for r in OUTPUT_ROWS[k]]
        sizes = np.cumsum([0] + [len(OUTPUT_ROWS[k]) for k in kinds])
        self.local = {k: slice(int(a), int(b)) for k, a, b in zip(kinds, sizes[:-1], sizes[1:],
                                                                  strict=True)}
        k_traj, n_j = x0.shape[:2]
        self.blocks = {k: np.empty((n_max, k_traj, n_j, s.stop - s.start, s.stop - s.start))
                       for k, s in self.local.items()}
        t0 = self._transform(0, 1)[0][:, None]                           # (K, 1, d, 7)
        self._keep(0, (t0 @ x0 @ np.swapaxes(t0, -1, -2))[None])          # (1, K, J, d, d)

    def _transform(self, lo: int, hi: int) -> np.ndarray:
        """T_sel (hi − lo, K, d, 7) of epochs lo … hi − 1."""
        part = {key: val[lo:hi] for key, val in self.kin.items()}
        return mp._output_transform(part, self.equations, 7)[..., self.rows, :]

    def _keep(self, lo: int, p: np.ndarray) -> None:
        """Store the diagonal blocks of p (L, K, J, d, d) at epochs lo … lo + L − 1."""
        for k, s in self.local.items():
            self.blocks[k][lo:lo + p.shape[0]] = p[..., s, s]

    def begin(self, start: int, stop: int) -> None:
        """A chunk of intervals start … stop − 1 (the epochs start + 1 … stop)."""
        self.lo = start + 1
        self.t = self._transform(start + 1, stop + 1)                    # (L, K, d, 7)
        k_traj, d = self.t.shape[1:3]
        n7 = self.blocks[next(iter(self.blocks))].shape[2] * 7
        self.tx = np.empty((stop - start, k_traj, d, n7))

    def epoch(self, i: int, xs: np.ndarray) -> None:
        """T_sel X of epoch lo + i from the recursion's X (K, 7, (j, c))."""
        np.matmul(self.t[i], xs, out=self.tx[i])

    def end(self) -> None:
        """(T_sel X) T_selᵀ of the chunk's epochs, the blocks kept."""
        n_l, k_traj, d, n7 = self.tx.shape
        tx = self.tx.reshape(n_l, k_traj, d * (n7 // 7), 7)
        p = (tx @ np.swapaxes(self.t, -1, -2)).reshape(n_l, k_traj, d, n7 // 7, d)
        self._keep(self.lo, np.moveaxis(p, 3, 2))                        # (L, K, J, d, d)


def _to_model_frame(trajs: Sequence[Trajectory], kin: dict[str, np.ndarray], out: np.ndarray,
                    noise: NoiseModel, equations: str,
                    blocks: dict[str, np.ndarray]) -> list[NoiseCovariance]:
    """ENU (or model) position covariances (n, K, 2, J, 2) → per-trajectory model-frame
    P_ij (n, J, 2, 2): P' = T P Tᵀ with the maps' output rotation T (2 × 2); the other
    outputs' blocks {kind: (n, K, J, d, d)} (already model frame) cut per trajectory."""
    n_max = out.shape[0]
    basis = np.broadcast_to(np.eye(2), (n_max, len(trajs), 2, 2)).copy()
    mp._to_outputs(basis, kin, equations)                               # T (n, K, 2, 2)
    tm = basis[:, :, None]                                              # (n, K, 1, 2, 2)
    p = np.moveaxis(out, 3, 2)                                          # (n, K, J, 2, 2)
    p = tm @ p @ np.swapaxes(tm, -1, -2)
    return [NoiseCovariance(t.time - t.time[0], np.ascontiguousarray(p[: t.n, k]), noise,
                            t.name, {kind: np.ascontiguousarray(b[: t.n, k])
                                     for kind, b in blocks.items()})
            for k, t in enumerate(trajs)]


def covariance_frame(covs: Sequence[NoiseCovariance]) -> pd.DataFrame:
    """The rows of ``noise_covariance.csv``: a DataFrame with columns ``trajectory``,
    ``time_s``, ``p_ee_m2``, ``p_en_m2``, ``p_nn_m2`` (model-frame axes 1 = E, 2 = N at t = 0)."""
    import pandas as pd

    frames = []
    for c in covs:
        p = c.P
        frames.append(pd.DataFrame({"trajectory": c.trajectory, "time_s": c.t,
                                    "p_ee_m2": p[:, 0, 0], "p_en_m2": p[:, 0, 1],
                                    "p_nn_m2": p[:, 1, 1]}))
    return pd.concat(frames, ignore_index=True)

"""The recursion of the maps over epochs, y_{i+1} = M_i y_i + Gd_i z (paper 2.2–2.4), with
all trajectories stacked: the kinematics packed per trajectory (:func:`_packed_kinematics`,
:func:`_stacked_kinematics`), the transitions of chunks of epochs built ahead in other threads
into reused buffers (:class:`_ChunkTransitions`), and the loop over epochs that writes each
epoch's outputs (:func:`_recursion`). Driven by :func:`tolsynth.core.maps.compute_maps_many`."""

from __future__ import annotations

import threading
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from tolsynth.core.errorequations import _kinematics, _matrices, _sensor_columns
from tolsynth.core.errormodel import ErrorModel
from tolsynth.core.mapoutputs import _apply_outputs, _output_transform
from tolsynth.core.trajectory import Trajectory
from tolsynth.core.transitions import (
    _discrete,
    _discrete_increments,
    _paper_transitions,
    _Workspace,
)


def _stacked_kinematics(trajs: Sequence[Trajectory], equations: str
                        ) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Kinematics of all trajectories, (n_max, K, ...), padded by repeating the last epoch;
    and the steps dt (n_max − 1, K), zero on padding (so M = I, Gd = 0 there).

    Each trajectory's kinematics are written into the stack as soon as they are computed
    (two threads) and then dropped, so the stack is never held twice; a chunk of epochs of
    it is a contiguous view (no copy per chunk of the recursion)."""
    return _pack_kinematics(trajs, equations, trajectory_major=False)


def _packed_kinematics(trajs: Sequence[Trajectory], equations: str, threads: int = 2
                       ) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Kinematics of all trajectories, trajectory-major (K, n_max, ...), padded by repeating
    the last epoch, and the steps dt (n_max − 1, K), zero on padding. Each trajectory's
    kinematics are copied into the pack (one contiguous block per key) as soon as they are
    computed (in ``threads`` threads; 0 or 1: in this one) and dropped;
    :func:`_epoch_chunk` turns epochs of it into the epoch-major arrays of a chunk."""
    return _pack_kinematics(trajs, equations, trajectory_major=True, threads=threads)


def _pack_kinematics(trajs: Sequence[Trajectory], equations: str, trajectory_major: bool,
                     threads: int = 2) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """:func:`_packed_kinematics` (``trajectory_major``) or :func:`_stacked_kinematics`."""
    n_max, K = max(t.n for t in trajs), len(trajs)
    dt = np.zeros((n_max - 1, K))
    for k, t in enumerate(trajs):
        dt[: t.n - 1, k] = np.diff(t.time)
    out: dict[str, np.ndarray] = {}
    lock = threading.Lock()

    def pack(k: int) -> None:
        kin = _kinematics(trajs[k], equations)
        with lock:
            if not out:
                for key, x in kin.items():
                    lead = (K, n_max) if trajectory_major else (n_max, K)
                    out[key] = np.empty(lead + x.shape[1:])
        for key, x in kin.items():
            arr, n = out[key], x.shape[0]
            view = arr[k] if trajectory_major else arr[:, k]
            view[:n] = x
            if n < n_max:
                view[n:] = x[-1]

    if threads <= 1:
        for k in range(K):
            pack(k)
    else:
        with ThreadPoolExecutor(max_workers=threads) as pool:
            list(pool.map(pack, range(K)))
    return out, dt


def _epoch_chunk(packed: dict[str, np.ndarray], lo: int, hi: int) -> dict[str, np.ndarray]:
    """Epochs lo … hi − 1 of :func:`_packed_kinematics`, epoch-major (hi − lo, K, ...) and
    contiguous: one transposing copy per key."""
    return {key: np.ascontiguousarray(np.swapaxes(val[:, lo:hi], 0, 1))
            for key, val in packed.items()}


def _plain_outputs(equations: str, rows: int) -> bool:
    """Whether the outputs are the first ``rows`` states themselves (no transform): the
    positions of the paper's equations."""
    return equations != "complete" and rows == 2


def _initial_outputs(y: np.ndarray, kin: dict[str, np.ndarray], equations: str, rows: int,
                     n_max: int) -> np.ndarray:
    """The array of outputs (n_max, K, rows, m) per epoch and trajectory, its first epoch
    written from the initial states y (K, 7, m) (the rest is left to :func:`_recursion`)."""
    states = np.empty((n_max,) + y.shape[:1] + (rows,) + y.shape[2:])
    if _plain_outputs(equations, rows):
        states[0] = y[:, :rows]
    else:
        _apply_outputs(_output_transform({key: val[:, 0] for key, val in kin.items()},
                                         equations, rows), y, equations, states[0])
    return states


@dataclass(eq=False)
class _ChunkTransitions:
    """Builds the transitions (M, Gd) and the output matrices T of a chunk of epochs of
    :func:`_packed_kinematics` ``kin`` with steps ``dt`` (n_max − 1, K), callable from
    builder threads. The chunks' (M, Gd) arrays are reused in turn: chunk j fills slot
    j mod ``n_slots`` — with ``n_slots`` = builder threads + 2 the chunk in the recursion,
    the ones being built and the previous one (whose last Gd row holds the state y the next
    chunk starts from) are always distinct slots."""

    kin: dict[str, np.ndarray]
    dt: np.ndarray
    model: ErrorModel
    step: str
    equations: str
    omit: frozenset[str]
    rows: int
    chunk: int
    n_slots: int
    work: _Workspace = field(default_factory=_Workspace)
    slots: list[tuple[np.ndarray, np.ndarray] | None] = field(init=False)

    def __post_init__(self) -> None:
        self.slots = [None] * self.n_slots

    def _buffers(self, j: int, length: int) -> tuple[np.ndarray, np.ndarray]:
        """The (M, Gd) arrays of chunk j, ``length`` epochs (views of slot j mod n_slots)."""
        n_max, k_traj = self.dt.shape[0] + 1, self.dt.shape[1]
        if self.slots[j % len(self.slots)] is None:
            lead = (min(self.chunk, n_max - 1), k_traj)
            self.slots[j % len(self.slots)] = (np.empty(lead + (7, 7)),
                                               np.empty(lead + (7, self.model.m)))
        buf_m, buf_g = self.slots[j % len(self.slots)]
        return buf_m[:length], buf_g[:length]

    def __call__(self, j: int, start: int) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """(M (L, K, 7, 7), Gd (L, K, 7, m), T (L, K, rows, 7) or None for plain outputs) of
        chunk j, the intervals start … start + L − 1."""
        stop = min(self.dt.shape[0], start + self.chunk)
        part = _epoch_chunk(self.kin, start, stop + 1)
        equations, dt = self.equations, self.dt[start:stop]
        out = None if _plain_outputs(equations, self.rows) else _output_transform(
            {key: val[1:] for key, val in part.items()}, equations, self.rows)
        bufs = self._buffers(j, stop - start)
        if self.step == "increments":
            return (*_discrete_increments(part, self.model, dt, self.omit, bufs, self.work),
                    out)
        if equations != "complete":
            return (*_paper_transitions(part, self.model, dt, self.step, equations, bufs,
                                        self.work), out)
        a, s = _matrices(part, equations, self.omit)
        channel, signal = _sensor_columns(self.model, part["f_body"], part["omega_body"])
        return (*_discrete(a, s, channel, signal, dt, self.step), out)


def _recursion(states: np.ndarray, y: np.ndarray, build: _ChunkTransitions, ahead: int,
               progress: bool = False) -> np.ndarray:
    """Runs y_{i+1} = M_i y_i + Gd_i from the initial states y (K, 7, m) over every epoch,
    writing the outputs of epochs 1 … into ``states`` (:func:`_initial_outputs`). The
    transitions of the next ``ahead`` chunks are built in other threads (NumPy releases the
    GIL in the array work) while this one runs over the current chunk (0: built in this
    thread, serially; the results do not depend on it)."""
    n_max, chunk, rows = states.shape[0], build.chunk, states.shape[2]
    buf = np.empty_like(y)
    bar = None
    if progress:
        from tolsynth.progress import progress as _progress
        bar = _progress(n_max - 1, "maps", unit="epochs")
    starts = list(range(0, n_max - 1, chunk))
    with ThreadPoolExecutor(max_workers=max(ahead, 1)) as pool:
        pending = [pool.submit(build, j, st) for j, st in enumerate(starts[:ahead])]
        for j, start in enumerate(starts):
            mc, gc, tc = pending.pop(0).result() if ahead else build(j, start)
            if ahead and j + ahead < len(starts):
                pending.append(pool.submit(build, j + ahead, starts[j + ahead]))
            # y_{i+1} = M_i y_i + Gd_i written over Gd_i: two NumPy calls per epoch, and
            # the chunk's states are y = gc afterwards (outputs taken in one batched call)
            for i in range(mc.shape[0]):
                np.matmul(mc[i], y, out=buf)
                y = np.add(buf, gc[i], out=gc[i])
            rows_out = states[start + 1:start + 1 + mc.shape[0]]
            if tc is None:
                rows_out[...] = gc[:, :, :rows]
            else:
                _apply_outputs(tc, gc, build.equations, rows_out)     # = _to_outputs(y)
            if bar is not None:
                bar.update(mc.shape[0])
    if bar is not None:
        bar.close()
    return states

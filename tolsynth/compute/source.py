"""Where the flights of a solve come from, and the maps of one chunk of them.

A :class:`FlightSource` is a small picklable description of a problem's flights (files or
a synthetic set), the error model, how the maps are made and the requirements over every
epoch. Any process that can read the files (a Dask worker on shared or object storage)
makes the maps of a chunk of flights from it (:meth:`FlightSource.chunk`) with the same
validation and the same one-line errors as a local run.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from tolsynth.core.errormodel import ErrorModel
from tolsynth.core.maps import Maps, MapSet, compute_maps_many, select_epochs
from tolsynth.core.trajectory import Trajectory
from tolsynth.core.trajset import FlightRef
from tolsynth.errors import ProblemError
from tolsynth.synth.requirements import Requirement, Rows, build_rows, concat_rows

if TYPE_CHECKING:
    from tolsynth.compute.bounds import BlockBounds
    from tolsynth.compute.noisereduce import NoisePart
    from tolsynth.core.noise import NoiseModel
    from tolsynth.sim.profiles import Profile

__all__ = ["FlightSource", "Chunk", "flight_names", "chunk_indices", "spill_dir"]


def flight_names(files: Sequence[str | Path]) -> tuple[str, ...]:
    """Names of trajectory files as :func:`tolsynth.app.inputs.load_flights` gives them: the
    stem, or ``stem_k`` for every file when two files share a stem."""
    from tolsynth.core.trajset import stem_names

    return stem_names(files)


def chunk_indices(n: int, size: int) -> list[np.ndarray]:
    """Flight indices 0 … n−1 cut into consecutive chunks of at most ``size``."""
    size = max(1, int(size))
    return [np.arange(a, min(n, a + size)) for a in range(0, n, size)]


def _stack(maps: list[Maps], horizon_s: float | None) -> MapSet:
    """:meth:`MapSet.stack` over every epoch up to the horizon; maps that kept positions
    only get V and A as read-only NaN views (no memory) instead of NaN arrays."""
    if all(mp.states.shape[1] == 7 for mp in maps):
        return MapSet.stack(maps, horizon_s)
    keep = [select_epochs(mp.t, horizon_s) for mp in maps]
    F = np.concatenate([mp.F[k] for mp, k in zip(maps, keep, strict=True)])
    m = maps[0].model.m
    return MapSet(np.concatenate([mp.t[k] for mp, k in zip(maps, keep, strict=True)]),
                  np.concatenate([np.full(int(k.sum()), j) for j, k in enumerate(keep)]),
                  F, np.broadcast_to(np.nan, (len(F), 2, m)),
                  np.broadcast_to(np.nan, (len(F), 3, m)), maps[0].model,
                  tuple(mp.trajectory for mp in maps), horizon_s, None)


@dataclass(eq=False)
class Chunk:
    """Maps of a chunk of flights over every epoch up to the horizon, and their rows.

    ``flights`` (c,) global flight indices; ``mapset`` the chunk's maps (``traj`` indexes
    ``flights``); ``rows`` the normalised rows of the requirements over every epoch;
    ``row_flight`` (K,) global flight index of each row; with random errors ([noise])
    ``noise_sigma`` (n, n_kinds) the random error's σ of every requirement kind
    (:attr:`FlightSource.noise_kinds`, the position's σ_i = √λ_max(P_i) [m] first) at every
    epoch of ``mapset`` and ``noise`` the chunk's
    :class:`~tolsynth.compute.noisereduce.NoisePart` (each row is then against
    R_i − r_i of its own kind at a confidence level, :mod:`tolsynth.compute.noisereduce`).
    ``reqs`` the requirements the rows were made of, when they can be made again from
    ``mapset`` alone (no [noise]): a spilled chunk then keeps only the maps in its file and
    makes the rows again where they are used (:attr:`rows`), the same bits as when it was
    made.
    """

    flights: np.ndarray
    mapset: MapSet
    #: The rows held (None: made again from ``mapset`` and ``reqs`` on use, :attr:`rows`).
    held_rows: Rows | None
    row_flight: np.ndarray
    #: σ₁(G_k) of every row (K,), and the block bounds of the rows (None: not made).
    s1: np.ndarray | None = None
    bounds: BlockBounds | None = None
    noise_sigma: np.ndarray | None = None
    noise: NoisePart | None = None
    reqs: tuple[Requirement, ...] = ()

    @property
    def rows(self) -> Rows:
        """The rows over every epoch: those held, else made again from the (mapped) maps —
        :func:`~tolsynth.synth.requirements.build_rows` without its cache, so nothing of
        them outlives the caller's use."""
        if self.held_rows is not None:
            return self.held_rows
        parts = [r.rows(self.mapset) for r in self.reqs]
        return parts[0] if len(parts) == 1 else concat_rows(parts)   # one: no copy

    @property
    def nbytes(self) -> int:
        """Bytes the chunk's maps and rows occupy where they are used (views of constants
        count 0; rows made again on use count as held)."""
        ms = self.mapset
        arrays = (ms.F, ms.V, ms.A)
        extra = 0 if self.noise_sigma is None else self.noise_sigma.nbytes
        extra += self._g_nbytes()
        return int(sum(a.nbytes for a in arrays if 0 not in a.strides)) + extra  # views: 0

    def _g_nbytes(self) -> int:
        """Bytes of the rows' G (K, 2, m), without making them."""
        if self.held_rows is not None:
            return int(self.held_rows.G.nbytes)
        return int(len(self.row_flight)) * 2 * int(self.mapset.model.m) * 8

    def _epoch_arrays(self) -> dict[str, np.ndarray | None]:
        """The per-epoch arrays of the chunk by name (what :meth:`spill` writes out; the
        rows only when they are held and cannot be made again from the maps)."""
        ms, r = self.mapset, self.held_rows
        out = {"t": ms.t, "traj": ms.traj, "F": ms.F, "V": ms.V, "A": ms.A,
               "row_flight": self.row_flight, "s1": self.s1, "sigma": self.noise_sigma}
        if r is not None and not self.reqs:
            out |= {"G": r.G, "linear": r.linear, "epoch": r.epoch, "block": r.block,
                    "tol": r.tol}
        return out

    @property
    def spill_bytes(self) -> int:
        """Bytes :meth:`spill` writes to the chunk's file (views of constants are not
        written)."""
        return int(sum(a.nbytes for a in self._epoch_arrays().values()
                       if a is not None and 0 not in a.strides))

    @property
    def resident_bytes(self) -> int:
        """Bytes held in memory (arrays mapped from a spill file count 0)."""
        held = sum(a.nbytes for a in self._epoch_arrays().values()
                   if a is not None and 0 not in a.strides and not isinstance(a, np.memmap))
        return int(held + (self.bounds.nbytes if self.bounds is not None else 0))

    @property
    def spilled(self) -> bool:
        """Whether the per-epoch arrays live in a mapped file (:meth:`spill`)."""
        return isinstance(self.mapset.t, np.memmap)

    def __reduce__(self) -> tuple:
        # a spilled chunk sent to another process (Dask moves data between workers) is
        # spilled again there, to that process's local disk, instead of held in its memory
        # (maps that kept positions only send no V, A: NaN views are made again there, not
        # pickled as full NaN arrays, 5 m doubles per epoch)
        ms = self.mapset
        views = 0 in ms.V.strides and 0 in ms.A.strides
        sent = replace(ms, V=None, A=None) if views else ms
        fields = (self.flights, sent, self.held_rows, self.row_flight, self.s1,
                  self.bounds, self.noise_sigma, self.noise, self.reqs)
        return _received, (self.spilled, views, *fields)

    def release(self) -> None:
        """Drop the pages of the mapped arrays from this process (they stay in the page cache
        and are read again when touched); nothing for a chunk in memory."""
        import mmap

        seen = set()
        for a in self._epoch_arrays().values():
            mm = getattr(a, "_mmap", None)
            if isinstance(a, np.memmap) and mm is not None and id(mm) not in seen:
                seen.add(id(mm))
                if hasattr(mm, "madvise"):
                    mm.madvise(mmap.MADV_DONTNEED)

    def spill(self, directory: str | Path) -> Chunk:
        """The same chunk with its per-epoch arrays in a file under ``directory``, mapped
        read-only (the page cache holds what the blocks in use touch; the file is unlinked
        at once where the OS allows it, so nothing is left behind even if the process dies).

        Only the block bounds, the flight indices and the labels stay in memory. Rows that
        can be made again from the maps (:attr:`reqs`) are not written: a position
        tolerance's rows G = F D⁻¹/R would double the file (they are made again, the same
        bits, by whatever reads the chunk).
        """
        ms, r = self.mapset, self.held_rows
        named = self._epoch_arrays()
        keep = {k: a for k, a in named.items() if a is not None and 0 not in a.strides}
        mapped = _spill_arrays(keep, Path(directory))
        get = {k: mapped.get(k, a) for k, a in named.items()}
        ms2 = replace(ms, t=get["t"], traj=get["traj"], F=get["F"], V=get["V"], A=get["A"])
        r2 = None
        if r is not None and not self.reqs:
            r2 = Rows(get["G"], get["linear"], get["epoch"], get["block"], get["tol"],
                      r.labels, r.units, r.kinds)
        return Chunk(self.flights, ms2, r2, get["row_flight"], get["s1"], self.bounds,
                     get["sigma"], self.noise, self.reqs)


def spill_dir() -> str:
    """Where this process spills chunks: a Dask worker's local directory, else the temp dir
    (a process that has not imported ``distributed`` is no worker: it is not imported here,
    which would cost a local run about a second)."""
    import sys
    import tempfile

    if "distributed" in sys.modules:
        try:
            from distributed import get_worker

            return get_worker().local_directory
        except ValueError:
            pass
    return tempfile.gettempdir()


def _received(spilled: bool, views: bool, flights: np.ndarray, mapset: MapSet,
              *fields: object) -> Chunk:
    """A chunk received from another process: V and A made again as NaN views when they
    were (``views``), spilled to this process's local disk when it was spilled there."""
    if views:
        n, m = len(mapset.F), mapset.model.m
        mapset = replace(mapset, V=np.broadcast_to(np.nan, (n, 2, m)),
                         A=np.broadcast_to(np.nan, (n, 3, m)))
    chunk = Chunk(flights, mapset, *fields)  # type: ignore[arg-type]
    return chunk.spill(spill_dir()) if spilled else chunk


def _spill_arrays(arrays: dict[str, np.ndarray], directory: Path) -> dict[str, np.ndarray]:
    """Write ``arrays`` into one new file under ``directory`` and map them back read-only."""
    import os
    import tempfile

    directory.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix="tolsynth-chunk-", suffix=".bin", dir=directory)
    layout, offset = {}, 0
    try:
        with os.fdopen(fd, "wb") as fh:
            for key, a in arrays.items():
                a = np.ascontiguousarray(a)
                layout[key] = (offset, a.dtype, a.shape)
                fh.write(a.tobytes(order="C"))
                offset += a.nbytes
                pad = (-offset) % 64                     # every array 64-byte aligned
                fh.write(b"\0" * pad)
                offset += pad
        # one mapping of the whole file (one entry in the process's map table, whatever the
        # number of arrays), every array a read-only view of it
        base = np.memmap(name, dtype=np.uint8, mode="r") if offset else None
        out = {key: (base[off:off + int(np.prod(shape)) * dt.itemsize].view(dt).reshape(shape)
                     if int(np.prod(shape)) else np.zeros(shape, dt))
               for key, (off, dt, shape) in layout.items()}
    finally:
        try:
            os.unlink(name)                 # the mapping keeps the data until it is closed
        except OSError:  # pragma: no cover - an open file cannot be removed: remove it at exit
            import atexit

            atexit.register(lambda: Path(name).unlink(missing_ok=True))
    return out


@dataclass(frozen=True)
class FlightSource:
    """The flights of a problem, the model and the requirements over every epoch.

    ``files`` absolute paths, one per flight (empty for a synthetic set ``synthetic`` =
    (seed, duration_s, dt_s) with ``count`` members, drawn from mission profile
    ``profile``, a :class:`tolsynth.sim.profiles.Profile` or None for ``default``);
    ``names`` one per flight; ``parameters``/``label`` the
    error model; ``alignment``/``step``/``equations`` how the maps are made; ``horizon_s``
    the horizon [s]; ``stride_s`` the problem's stride grid [s] (only counted);
    ``reqs`` the requirements without stride; ``outputs`` 'position' when the requirements
    constrain only positions (the maps then keep Δr only), else 'all'; ``problem`` the
    problem file named in error messages; ``flights`` one
    :class:`~tolsynth.core.trajset.FlightRef` per flight (a flight of a multi-flight
    Parquet file is read alone, its row groups only; empty: flight k is ``files[k]``);
    ``noise`` the random errors ([noise], None: none), ``confidence`` the level p of
    ``[tolerance] confidence`` (None: rows against R itself), ``reduce`` whether the rows
    are reduced by the random radius at that level (False when the random part alone
    reaches R somewhere), ``spec_kappa`` the worst-case spec half-widths in κ-space (the
    epochs of its bound at confidence p travel with the scan) — see
    :mod:`tolsynth.compute.noisereduce`; ``map_builders`` the threads that build the maps'
    transitions (``builders`` of :func:`~tolsynth.core.maps.compute_maps_many`; None: its
    default).
    """

    problem: str
    names: tuple[str, ...]
    parameters: tuple[str, ...]
    reqs: tuple[Requirement, ...]
    files: tuple[str, ...] = ()
    synthetic: tuple[int, float, float] | None = None
    label: str | None = None
    alignment: str = "ground"
    step: str | None = "increments"
    equations: str = "complete"
    horizon_s: float | None = None
    stride_s: float | None = None
    outputs: str = "all"
    profile: Profile | None = None
    flights: tuple[FlightRef, ...] = ()
    noise: NoiseModel | None = None
    confidence: float | None = None
    reduce: bool = True
    spec_kappa: tuple[float, ...] | None = None
    map_builders: int | None = None

    @property
    def n(self) -> int:
        """Number of flights."""
        return len(self.names)

    @property
    def noise_kinds(self) -> tuple[str, ...]:
        """The kinds whose random σ a chunk keeps per epoch (the columns of
        :attr:`Chunk.noise_sigma`): the position always (summary.json ``noise``), at a
        confidence level every requirement kind of :attr:`reqs` too (``velocity``,
        ``tilt``, ``azimuth``)."""
        if self.confidence is None:
            return ("position",)
        from tolsynth.synth.confidence import requirement_kinds

        return tuple(dict.fromkeys(("position", *requirement_kinds(list(self.reqs)))))

    def model(self) -> ErrorModel:
        """The error model (m parameters, paper order)."""
        return ErrorModel(self.parameters, label=self.label)

    def trajectory(self, k: int) -> Trajectory:
        """Flight k, read (or generated) and checked against the horizon as a local run does."""
        if self.synthetic is not None:
            from tolsynth.sim.flights import generate_member

            seed, duration, dt = self.synthetic
            traj = generate_member(int(seed), int(k), duration_s=float(duration), dt=float(dt),
                                   profile=self.profile or "default")
            src = None
        else:
            from tolsynth.core.trajset import read_flight

            ref = self.flights[k] if self.flights else FlightRef(self.files[k], self.names[k])
            traj = read_flight(ref)
            src = ref.label
        h = self.horizon_s
        if h is not None and traj.duration + 1e-6 < h:
            raise ProblemError(f"{self.problem}: [tolerance] horizon_s: {h:g} s is longer "
                               f"than the flight {src or traj.name} ({traj.duration:g} s)")
        return traj

    def cut(self, k: int) -> Trajectory:
        """Flight k up to the horizon."""
        t = self.trajectory(k)
        return t.until(self.horizon_s) if self.horizon_s is not None else t

    def maps(self, flights: Sequence[int], outputs: str | None = None) -> list[Maps]:
        """Maps of the given flights (up to the horizon), ``outputs`` default :attr:`outputs`."""
        cut = [self.cut(int(k)) for k in flights]
        return self._maps_of(cut, outputs)

    def _maps_of(self, cut: Sequence[Trajectory], outputs: str | None = None) -> list[Maps]:
        return compute_maps_many(cut, self.model(), self.alignment, self.step, self.equations,
                                 outputs=outputs or self.outputs, builders=self.map_builders)

    def noise_sigma(self, flights: Sequence[int]) -> list[np.ndarray]:
        """σ (n_k, len(:attr:`noise_kinds`)) of every kind at every epoch up to the horizon
        of the given flights (:func:`tolsynth.compute.noisereduce.noise_sigma`; requires
        :attr:`noise`)."""
        from tolsynth.compute.noisereduce import noise_sigma

        cut = [self.cut(int(k)) for k in flights]
        return noise_sigma(cut, self.noise, self.alignment, self.step, self.equations,
                           self.noise_kinds)

    def chunk(self, flights: Sequence[int]) -> Chunk:
        """Maps and rows of a chunk of flights over every epoch up to the horizon."""
        from tolsynth.compute.bounds import block_bounds
        from tolsynth.core.pagesize import _small_pages

        flights = np.asarray(flights, np.int64)
        cut = [self.cut(int(k)) for k in flights]
        maps = self._maps_of(cut)
        sigma = None
        if self.noise is not None:
            from tolsynth.compute.noisereduce import noise_sigma

            per = noise_sigma(cut, self.noise, self.alignment, self.step, self.equations,
                              self.noise_kinds)
            sigma = np.concatenate([s[select_epochs(mp.t, self.horizon_s)]
                                    for s, mp in zip(per, maps, strict=True)])
        del cut
        with _small_pages():              # fresh arrays written once: 4 KiB pages are cheaper
            ms = _stack(maps, self.horizon_s)
            del maps
            rows = build_rows(ms, list(self.reqs))
            part = None
            if sigma is not None:
                rows, part = self._noise_rows(ms, rows, sigma, flights)
            row_flight = flights[np.asarray(ms.traj)[rows.epoch]]
            s1 = rows.sigma_max()
            # without [noise] the rows are the requirements' of the maps alone: made again
            # from them where a spilled chunk is used (not written to its file)
            remake = self.reqs if part is None else ()
            return Chunk(flights, ms, rows, row_flight, s1, block_bounds(rows, row_flight, s1),
                         sigma, part, remake)

    def _noise_rows(self, ms: MapSet, rows: Rows, sigma: np.ndarray, flights: np.ndarray
                    ) -> tuple[Rows, NoisePart]:
        """The rows at the confidence level (each by its kind's radius) and the chunk's
        noise part (:func:`tolsynth.compute.noisereduce.noise_part`)."""
        from tolsynth.compute.noisereduce import noise_part

        spec = None if self.spec_kappa is None else np.asarray(self.spec_kappa, float)
        return noise_part(rows, ms, sigma, self.noise_kinds, flights, self.confidence,
                          self.reduce, spec)

    def stride_counts(self, mapset: MapSet) -> np.ndarray:
        """Epochs per flight of ``mapset`` on the stride grid (what a local run solves on)."""
        keep = select_epochs(mapset.t, self.horizon_s, self.stride_s)
        return np.bincount(np.asarray(mapset.traj)[keep], minlength=len(mapset.names))

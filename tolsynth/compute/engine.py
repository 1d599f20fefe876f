"""Engines that run the chunk reductions of :mod:`tolsynth.compute.reduce`.

Both engines run the same pure functions on the same chunks and return the parts in chunk
order, so a solve gives the same bits on either:

* :class:`LocalEngine` — in this process, one chunk after another; the chunk's maps are
  made, reduced and dropped (``persist=False``, memory bounded by one chunk) or kept for
  the next round (``persist=True``);
* :class:`DaskEngine` — chunks are tasks on a ``distributed`` cluster (an existing
  scheduler at ``tcp://host:port``, or a ``LocalCluster`` of ``workers`` processes started
  and closed here, its workers without Dask's statistical profiler, which samples every
  worker's stack every 10 ms: 11–12 % of the workers' CPU in a scan). With
  ``persist=True`` each chunk's maps are made once and stay on the worker that made them
  (a future held by this process); otherwise every round reads the flights and makes the
  maps again on the workers. Only reductions travel. A worker that
  dies loses its chunks; the scheduler makes them again elsewhere (lineage) and reruns the
  tasks (up to ``distributed.scheduler.allowed-failures``), so the answer stays exact and
  complete. An error raised on a worker (a flight that fails validation) is raised here
  with the same one-line message. ``dask``/``distributed`` are imported only here.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from tolsynth.compute.protocol import Engine
from tolsynth.compute.reduce import CheckPart, Probe, ScanPart, join_flights, tops_of
from tolsynth.compute.screen import Screen, screened_check, screens_wanted, take_screens
from tolsynth.compute.source import Chunk, FlightSource, chunk_indices
from tolsynth.compute.tasks import (
    _check_chunk,
    _check_fresh,
    _flights_chunk,
    _flights_fresh,
    _full_maps,
    _identity,
    _make_chunk,
    _scan_chunk,
    _scan_fresh,
)
from tolsynth.core.maps import Maps
from tolsynth.errors import EngineError

__all__ = ["Engine", "LocalEngine", "DaskEngine", "make_engine", "ENGINES"]

#: Engine names of ``[compute] engine``.
ENGINES = ("local", "dask")


# ----------------------------------------------------------------------------- local

class LocalEngine:
    """Chunks in this process, one after another (module docstring).

    Parameters
    ----------
    persist
        Keep each chunk's maps for the next round (else made again each round; memory
        bounded by one chunk).
    spill
        Keep them in a mapped file on the local disk (implies ``persist``).
    """

    name = "local"

    def __init__(self, persist: bool = False, spill: bool = False) -> None:
        self.persist, self.spill = bool(persist) or bool(spill), bool(spill)
        self.source: FlightSource | None = None
        self.chunks: list[np.ndarray] = []
        self._kept: dict[int, Chunk] = {}
        self._screens: list[Screen] | None = None
        self.rounds = 0

    def open(self, source: FlightSource, chunk_size: int) -> None:
        """Prepare the chunks of ``source`` (``chunk_size`` flights each).

        Parameters
        ----------
        source
            The flights, model and requirements to stream.
        chunk_size
            Flights per chunk (the last chunk may be smaller).
        """
        self.source, self.chunks = source, chunk_indices(source.n, chunk_size)
        self._kept.clear()
        self._screens = None

    def _each(self, fn: Callable[[Chunk], Any]) -> list[Any]:
        assert self.source is not None
        out = []
        for i, idx in enumerate(self.chunks):
            ch = self._kept.get(i) or _make_chunk(self.source, idx, self.spill)
            if self.persist:
                self._kept[i] = ch
            out.append(fn(ch))
        self.rounds += 1
        return out

    def scan(self, probes: Sequence[Probe], per_flight: int, all_epochs: bool
             ) -> list[ScanPart]:
        """:func:`tolsynth.compute.reduce.scan` of every chunk, in chunk order.

        Parameters
        ----------
        probes
            Quantities whose per-flight maxima and top epochs are wanted, besides σ₁.
        per_flight
            Candidate epochs per flight and score.
        all_epochs
            Return every epoch as a candidate (small problems).

        Returns
        -------
        list of ScanPart
            One per chunk, in chunk order.
        """
        src = self.source
        screened = screens_wanted(self.persist, src)
        parts = self._each(lambda ch: _scan_chunk(ch, src, probes, per_flight, all_epochs,
                                                  screened))
        self._screens = take_screens(parts) if screened else None
        return parts

    def check(self, probes: Sequence[Probe], top: int | Sequence[int], tol: float,
              flights: bool = False) -> list[CheckPart]:
        """:func:`tolsynth.compute.reduce.check` of every chunk, in chunk order.

        Parameters
        ----------
        probes
            The results' error/tolerance ratios to check.
        top
            Most violated rows (ratio > 1 + tol) kept per probe (or one count per probe);
            0: only the maximum.
        tol
            Relative violation above which a row counts as violated.
        flights
            Also every flight's exact maximum of every probe (``CheckPart.flights``), from
            the same pass.

        Returns
        -------
        list of CheckPart
            One per chunk, in chunk order.
        """
        if self._screens is not None:
            tops = tops_of(top, len(probes))

            def run(pairs: list) -> list[CheckPart]:
                self.rounds += 1
                return [_check_fresh(self.source, fl, probes, tops, tol, flights)
                        for _, fl in pairs]
            return screened_check(self._screens, probes, tops, tol, flights,
                                  self.source.model().m, run)
        return self._each(lambda ch: _check_chunk(ch, probes, top, tol, flights))

    def flight_max(self, probes: Sequence[Probe]) -> tuple[np.ndarray, np.ndarray]:
        """:func:`tolsynth.compute.reduce.flight_maxima` of every chunk: ratio and time
        (P, n_flights) of each probe's exact maximum per flight.

        Parameters
        ----------
        probes
            The P ratios to maximise.

        Returns
        -------
        ratio, time_s : np.ndarray
            Each shape (P, n_flights): the largest ratio (−inf for a flight without rows) and
            its time in s (NaN without rows).
        """
        assert self.source is not None
        parts = self._each(lambda ch: _flights_chunk(ch, probes))
        return join_flights(parts, self.source.n, len(probes))

    def maps(self, flights: Sequence[int]) -> list[Maps]:
        """Full maps (all outputs) of a few flights (for curves and figures).

        Parameters
        ----------
        flights
            Global flight indices.

        Returns
        -------
        list of Maps
            One per flight, in the order given, every output.
        """
        assert self.source is not None
        return _full_maps(self.source, flights)

    def info(self) -> dict:
        """What ran where (summary.json ``compute``).

        Returns
        -------
        dict
            ``engine``, ``persist``, ``chunks``, ``rounds``.
        """
        return {"engine": self.name, "persist": "disk" if self.spill else self.persist,
                "chunks": len(self.chunks), "rounds": self.rounds}

    def close(self) -> None:
        """Release the chunks and whatever the engine started."""
        self._kept.clear()


# ----------------------------------------------------------------------------- dask

class DaskEngine:
    """Chunks as tasks on a ``distributed`` cluster (module docstring).

    Parameters
    ----------
    scheduler : str, optional
        Address ``tcp://host:port`` of a running scheduler; None starts a LocalCluster.
    workers : int
        Worker processes of the LocalCluster (one thread each).
    persist : bool
        Keep each chunk's maps on its worker between rounds (else made again each round).
    spill : bool
        Keep them in a file on the worker's local disk, mapped (memory: the block bounds).
    timeout_s : float
        How long to try to reach the scheduler, in s, before a one-line
        :class:`EngineError` (and how long a cluster without workers is waited for).
    expected_bytes : float, optional
        Estimated bytes of every chunk's maps and rows, for ``persist = "auto"``.
    expected_spill_bytes : float, optional
        Estimated bytes of every chunk's file with ``persist = "disk"``, for ``"auto"``.
    """

    name = "dask"

    def __init__(self, scheduler: str | None = None, workers: int = 2,
                 persist: bool | str = True, timeout_s: float = 10.0, spill: bool = False,
                 expected_bytes: float | None = None,
                 expected_spill_bytes: float | None = None) -> None:
        self.scheduler, self.workers = scheduler, int(workers)
        self.auto = persist == "auto"
        self.persist, self.timeout_s = bool(persist) or bool(spill), float(timeout_s)
        self.spill = bool(spill)
        #: Estimated bytes of every chunk's maps and rows (for ``persist = "auto"``).
        self.expected_bytes = expected_bytes
        #: Estimated bytes of every chunk's file (for ``persist = "auto"``).
        self.expected_spill_bytes = expected_spill_bytes
        self.persist_choice: dict | None = None
        self.client: Any = None
        self.cluster: Any = None
        self._source: Any = None                    # the source as a cluster future
        self.source: FlightSource | None = None
        self.chunks: list[np.ndarray] = []
        self._futures: list[Any] = []
        self._screens: list[Screen] | None = None
        self.rounds = 0

    def _connect(self) -> None:
        from distributed import Client, LocalCluster

        if self.scheduler:
            try:
                self.client = Client(self.scheduler, timeout=f"{self.timeout_s}s",
                                     set_as_default=False)
            except (OSError, TimeoutError, ValueError) as exc:
                why = str(exc).split("\n")[0][:160] or type(exc).__name__
                raise EngineError(f"[compute] scheduler: cannot reach the Dask scheduler at "
                                  f"{self.scheduler} within {self.timeout_s:g} s ({why})"
                                  ) from None
            return
        import dask

        try:
            # the workers' statistical profiler (a stack sample every 10 ms) costs them
            # 11-12 % of their CPU in a scan; these workers are this run's alone
            with dask.config.set({"distributed.worker.profile.enabled": False}):
                self.cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1,
                                            processes=True, dashboard_address=":0",
                                            silence_logs=logging.ERROR)
            self.client = Client(self.cluster, set_as_default=False)
        except Exception as exc:  # noqa: BLE001 - any failure to start is one line
            self.close()
            raise EngineError(f"[compute] workers: cannot start a Dask LocalCluster of "
                              f"{self.workers} workers ({str(exc).splitlines()[0][:160]})"
                              ) from None

    def open(self, source: FlightSource, chunk_size: int) -> None:
        """Prepare the chunks of ``source`` (``chunk_size`` flights each).

        Parameters
        ----------
        source
            The flights, model and requirements to stream.
        chunk_size
            Flights per chunk (the last chunk may be smaller).
        """
        if self.client is None:
            self._connect()
        if self.auto:
            self._choose_persist()
        if self._futures:                 # opened again (another source): drop the old chunks
            self.client.cancel(self._futures)
        # a worker process per core: the maps' transitions are built in the task's thread
        source = replace(source, map_builders=0)
        self.source, self.chunks = source, chunk_indices(source.n, chunk_size)
        # one copy of the source (flight list, model, requirements) as a task of its own that
        # every chunk depends on — not one pickled copy per task in the scheduler (10 000
        # flights: ~2 GB) — and recomputable if the worker holding it dies
        self._source = self.client.submit(_identity, source, pure=False)
        self._n = source.n
        self._futures = []
        self._screens = None
        if self.persist:
            self._futures = [self.client.submit(_make_chunk, self._source, idx, self.spill,
                                                pure=False)
                             for idx in self.chunks]

    def _choose_persist(self) -> None:
        """``persist = "auto"``: where the chunks are kept
        (:func:`tolsynth.compute.persistchoice.choose_persist`)."""
        from tolsynth.compute.persistchoice import choose_persist

        self.persist, self.spill, self.persist_choice = choose_persist(
            self.client, self.expected_bytes, self.expected_spill_bytes)

    def _wait(self, futures: list[Any]) -> None:
        """Wait for ``futures``; a cluster without any worker for ``timeout_s`` is an
        :class:`EngineError` (never a hang)."""
        import time

        since = None                                  # when the cluster was seen empty
        last = 0.0
        while not all(f.done() for f in futures):
            time.sleep(0.05)
            now = time.monotonic()
            if now - last < 1.0:
                continue
            last = now
            if self.client.scheduler_info().get("workers"):
                since = None
            elif since is None:
                since = now
            elif now - since >= self.timeout_s:
                raise EngineError(f"dask: no worker at {self.scheduler or 'the cluster'} for "
                                  f"{self.timeout_s:g} s; the run was stopped, no result "
                                  "written")

    def _gather(self, futures: list[Any]) -> list[Any]:
        try:
            self._wait(futures)
            out = self.client.gather(futures)
        except Exception as exc:
            from distributed import KilledWorker

            if isinstance(exc, KilledWorker):
                raise EngineError(f"dask: a chunk of flights killed its worker repeatedly "
                                  f"({exc}); the run was stopped, no result written") from None
            raise
        self.rounds += 1
        return out

    def scan(self, probes: Sequence[Probe], per_flight: int, all_epochs: bool
             ) -> list[ScanPart]:
        """:func:`tolsynth.compute.reduce.scan` of every chunk, in chunk order.

        Parameters
        ----------
        probes
            Quantities whose per-flight maxima and top epochs are wanted, besides σ₁.
        per_flight
            Candidate epochs per flight and score.
        all_epochs
            Return every epoch as a candidate (small problems).

        Returns
        -------
        list of ScanPart
            One per chunk, in chunk order.
        """
        c, src = self.client, self._source
        screened = screens_wanted(self.persist, self.source)
        if self.persist:
            futs = [c.submit(_scan_chunk, f, src, probes, per_flight, all_epochs, pure=False)
                    for f in self._futures]
        else:
            futs = [c.submit(_scan_fresh, src, idx, probes, per_flight, all_epochs, screened,
                             pure=False) for idx in self.chunks]
        parts = self._gather(futs)
        self._screens = take_screens(parts) if screened else None
        return parts

    def check(self, probes: Sequence[Probe], top: int | Sequence[int], tol: float,
              flights: bool = False) -> list[CheckPart]:
        """:func:`tolsynth.compute.reduce.check` of every chunk, in chunk order.

        Parameters
        ----------
        probes
            The results' error/tolerance ratios to check.
        top
            Most violated rows (ratio > 1 + tol) kept per probe (or one count per probe);
            0: only the maximum.
        tol
            Relative violation above which a row counts as violated.
        flights
            Also every flight's exact maximum of every probe (``CheckPart.flights``), from
            the same pass.

        Returns
        -------
        list of CheckPart
            One per chunk, in chunk order.
        """
        c, src = self.client, self._source
        if self._screens is not None:
            tops = tops_of(top, len(probes))

            def run(pairs: list) -> list[CheckPart]:
                return self._gather([c.submit(_check_fresh, src, fl, probes, tops, tol, flights,
                                              pure=False) for _, fl in pairs])
            return screened_check(self._screens, probes, tops, tol, flights,
                                  self.source.model().m, run)
        if self.persist:
            futs = [c.submit(_check_chunk, f, probes, top, tol, flights, pure=False)
                    for f in self._futures]
        else:
            futs = [c.submit(_check_fresh, src, idx, probes, top, tol, flights, pure=False)
                    for idx in self.chunks]
        return self._gather(futs)

    def flight_max(self, probes: Sequence[Probe]) -> tuple[np.ndarray, np.ndarray]:
        """:func:`tolsynth.compute.reduce.flight_maxima` of every chunk: ratio and time
        (P, n_flights) of each probe's exact maximum per flight.

        Parameters
        ----------
        probes
            The P ratios to maximise.

        Returns
        -------
        ratio, time_s : np.ndarray
            Each shape (P, n_flights): the largest ratio (−inf for a flight without rows) and
            its time in s (NaN without rows).
        """
        c, src = self.client, self._source
        if self.persist:
            futs = [c.submit(_flights_chunk, f, probes, pure=False) for f in self._futures]
        else:
            futs = [c.submit(_flights_fresh, src, idx, probes, pure=False)
                    for idx in self.chunks]
        return join_flights(self._gather(futs), self._n, len(probes))

    def maps(self, flights: Sequence[int]) -> list[Maps]:
        """Full maps (all outputs) of a few flights (for curves and figures).

        Parameters
        ----------
        flights
            Global flight indices.

        Returns
        -------
        list of Maps
            One per flight, in the order given, every output.
        """
        return self._gather([self.client.submit(_full_maps, self._source, list(flights),
                                                pure=False)])[0]

    def info(self) -> dict:
        """What ran where (summary.json ``compute``).

        Returns
        -------
        dict
            ``engine``, ``persist``, ``chunks``, ``rounds`` (and for Dask ``scheduler``,
            ``workers``, ``persist_choice``, ``worker_profilers``: how many workers run
            Dask's statistical profiler).
        """
        out = {"engine": self.name, "persist": "disk" if self.spill else self.persist,
               "chunks": len(self.chunks),
               "rounds": self.rounds, "scheduler": self.scheduler or "LocalCluster"}
        if self.persist_choice is not None:
            out["persist_choice"] = dict(self.persist_choice)
        if self.client is not None:
            try:
                out["workers"] = len(self.client.scheduler_info().get("workers", {}))
                out["worker_profilers"] = sum(self.client.run(_runs_profiler).values())
            except Exception:  # noqa: BLE001 - informational only
                pass
        return out

    def close(self) -> None:
        """Release the chunks and whatever the engine started."""
        futs, self._futures = self._futures, []
        if self.client is not None and futs:
            try:
                self.client.cancel(futs)
            except Exception:  # noqa: BLE001 - closing anyway
                pass
        for obj in (self.client, self.cluster):
            if obj is not None:
                try:
                    obj.close()
                except Exception:  # noqa: BLE001 - closing anyway
                    pass
        self.client = self.cluster = None


def _runs_profiler(dask_worker: Any) -> bool:
    """Whether this worker runs Dask's statistical profiler (``client.run`` on a worker)."""
    return "profile" in dask_worker.periodic_callbacks


def make_engine(name: str = "local", *, scheduler: str | None = None, workers: int = 2,
                persist: bool | str | None = None, timeout_s: float = 10.0,
                expected_bytes: float | None = None,
                expected_spill_bytes: float | None = None) -> Engine:
    """An engine by name (:data:`ENGINES`).

    Parameters
    ----------
    name
        ``'local'`` or ``'dask'``.
    scheduler
        Dask: address ``tcp://host:port`` of a running scheduler; None starts a
        LocalCluster.
    workers
        Dask: worker processes of the LocalCluster.
    persist
        None: the engine's default (local: False, memory bounded by one chunk; dask:
        ``"auto"``, in the workers' memory when ``expected_bytes`` fit in half their memory
        limit, else ``"disk"`` when ``expected_spill_bytes`` fit in half their free local
        disk, else False); True/False; ``"disk"``: kept in a mapped file on the local
        disk of the process that made it (memory: its block bounds).
    timeout_s
        Dask: how long to try to reach the scheduler, in s.
    expected_bytes
        Dask: estimated bytes of every chunk's maps and rows (for ``"auto"``).
    expected_spill_bytes
        Dask: estimated bytes of every chunk's file with ``"disk"`` (for ``"auto"``).

    Returns
    -------
    Engine
        A :class:`LocalEngine` or :class:`DaskEngine`, not yet opened (nothing started).

    Raises
    ------
    EngineError
        An unknown ``name``.
    """
    spill = persist == "disk"
    if name == "local":
        return LocalEngine(persist=bool(persist), spill=spill)
    if name == "dask":
        mode = "auto" if persist in (None, "auto") else bool(persist)
        return DaskEngine(scheduler, workers, mode, timeout_s, spill=spill,
                          expected_bytes=expected_bytes,
                          expected_spill_bytes=expected_spill_bytes)
    raise EngineError(f"unknown engine {name!r} (use one of: {', '.join(ENGINES)})")

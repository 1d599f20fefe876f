"""The engines' tasks: top-level functions a Dask worker runs (pickled by reference), each
inside :func:`~tolsynth.compute.heap.with_heap_reuse`. ``*_chunk`` work on a kept chunk,
``*_fresh`` make the chunk of the given flights first (the maps made again)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from tolsynth.compute.heap import with_heap_reuse
from tolsynth.compute.reduce import CheckPart, Probe, ScanPart, check, flight_maxima, scan
from tolsynth.compute.screen import screen_of
from tolsynth.compute.source import Chunk, FlightSource, spill_dir
from tolsynth.core.maps import Maps

__all__: list[str] = []


def _identity(x: Any) -> Any:
    """The argument itself (a task that holds one copy of a value for the others)."""
    return x


@with_heap_reuse
def _make_chunk(source: FlightSource, flights: np.ndarray, spill: bool = False) -> Chunk:
    chunk = source.chunk(flights)
    return chunk.spill(spill_dir()) if spill else chunk


@with_heap_reuse
def _scan_chunk(chunk: Chunk, source: FlightSource, probes: Sequence[Probe], per_flight: int,
                all_epochs: bool, screened: bool = False) -> ScanPart:
    part = scan(chunk, probes, per_flight, all_epochs, source.stride_counts(chunk.mapset))
    if screened:                          # what a later check needs to skip flights
        part.screen = screen_of(chunk, probes, part)
    chunk.release()
    return part


@with_heap_reuse
def _check_chunk(chunk: Chunk, probes: Sequence[Probe], top: int | Sequence[int], tol: float,
                 flights: bool = False) -> CheckPart:
    part = check(chunk, probes, top, tol, flights=flights)
    chunk.release()
    return part


@with_heap_reuse
def _scan_fresh(source: FlightSource, flights: np.ndarray, probes: Sequence[Probe],
                per_flight: int, all_epochs: bool, screened: bool = False) -> ScanPart:
    return _scan_chunk(source.chunk(flights), source, probes, per_flight, all_epochs,
                       screened)


@with_heap_reuse
def _check_fresh(source: FlightSource, flights: np.ndarray, probes: Sequence[Probe],
                 top: int | Sequence[int], tol: float, with_flights: bool = False
                 ) -> CheckPart:
    return check(source.chunk(flights), probes, top, tol, flights=with_flights)


@with_heap_reuse
def _flights_chunk(chunk: Chunk, probes: Sequence[Probe]) -> tuple:
    part = flight_maxima(chunk, probes)
    chunk.release()
    return part


@with_heap_reuse
def _flights_fresh(source: FlightSource, flights: np.ndarray, probes: Sequence[Probe]
                   ) -> tuple:
    return flight_maxima(source.chunk(flights), probes)


@with_heap_reuse
def _full_maps(source: FlightSource, flights: Sequence[int]) -> list[Maps]:
    return source.maps(flights, outputs="all")

"""What a streaming solve asks of a compute engine (:mod:`tolsynth.compute.engine`
implements it twice: in this process and on a Dask cluster)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np

from tolsynth.compute.reduce import CheckPart, Probe, ScanPart
from tolsynth.compute.source import FlightSource
from tolsynth.core.maps import Maps

__all__ = ["Engine"]


class Engine(Protocol):
    """What a streaming solve asks of an engine (all results in chunk order)."""

    name: str

    def open(self, source: FlightSource, chunk_size: int) -> None:
        """Prepare the chunks of ``source`` (``chunk_size`` flights each).

        Parameters
        ----------
        source
            The flights, model and requirements to stream.
        chunk_size
            Flights per chunk (the last chunk may be smaller).
        """

    def scan(self, probes: Sequence[Probe], per_flight: int, all_epochs: bool
             ) -> list[ScanPart]:
        """:func:`tolsynth.compute.reduce.scan` of every chunk.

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

    def check(self, probes: Sequence[Probe], top: int | Sequence[int], tol: float,
              flights: bool = False) -> list[CheckPart]:
        """:func:`tolsynth.compute.reduce.check` of every chunk.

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

    def flight_max(self, probes: Sequence[Probe]) -> tuple[np.ndarray, np.ndarray]:
        """Per probe and flight: the exact max ratio and its time.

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

    def info(self) -> dict:
        """What ran where (summary.json ``compute``).

        Returns
        -------
        dict
            ``engine``, ``persist``, ``chunks``, ``rounds`` (and for Dask ``scheduler``,
            ``workers``, ``persist_choice``).
        """

    def close(self) -> None:
        """Release the chunks and whatever the engine started."""

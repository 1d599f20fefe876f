"""Screened checks: where the maps are made again every pass, only the flights that can
matter are made again.

An engine that keeps no chunk between passes (``persist = false``: the chunks fit neither
memory nor disk) would make every flight's maps again for every check. Instead the scan
keeps, per chunk, a :class:`Screen`: coarse block bounds of the rows (blocks of at most
:data:`SCREEN_BLOCK` rows of one flight, ≈ 0.7 byte per row, :mod:`tolsynth.compute.bounds`)
and the scan's exact per-flight maxima of its probes. A later check bounds every probe's
ratio on each flight from them (:func:`flight_bounds`; a probe that is one of the scan's
takes its exact maxima) and makes again only the flights whose bound reaches what the check
must see exactly (:func:`needed`):

* the rows above the violation floor 1 + tol, and for box and ball probes the near epochs
  above 1/(1 + near margin) (:func:`tolsynth.compute.reduce.check`);
* with per-flight maxima wanted (the risk stage), every flight that can be binding
  (ratio ≥ 1 − ``BINDING_RTOL``) unless its exact maximum is known;
* the maximum itself: after the first evaluation every flight whose bound reaches the
  largest exact ratio found (:func:`second_needed`), so that the maximum, its flight and its
  epoch are those of a full pass.

The other flights' rows are below every threshold that matters; :func:`merge` adds them to
the evaluated part as bounds: the rest bound of box and ball probes (what certifies a
slightly larger box without another pass), their single-parameter column bounds, and their
per-flight maxima (the known exact maximum, else the bound; below 1 − ``BINDING_RTOL``, so
neither binding nor violating). A check so screened answers exactly what a full pass does
about every result: the same maximum, violations, candidates and guarantee.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from tolsynth.compute.bounds import BlockBounds, block_bounds
from tolsynth.compute.reduce import (
    NEAR_MARGIN,
    CheckPart,
    EpochMaps,
    Probe,
    ScanPart,
    same_probe,
)
from tolsynth.compute.source import Chunk, FlightSource
from tolsynth.synth.flightratios import BINDING_RTOL

__all__ = ["SCREEN_BLOCK", "Screen", "screen_of", "screens_wanted", "take_screens",
           "flight_bounds", "needed", "second_needed", "screened_check", "merge"]

#: Rows per coarse block of a screen (a block never spans two flights or requirement blocks).
SCREEN_BLOCK = 512

#: (ub, exact) of :func:`flight_bounds`, each (P, c).
Bounds = tuple[np.ndarray, np.ndarray]


@dataclass(frozen=True)
class Screen:
    """A chunk's coarse bounds: ``flights`` (c,) global indices; ``bounds`` its rows' block
    bounds in blocks of at most :data:`SCREEN_BLOCK` rows and ``pos`` (nb,) the position of
    each block's flight in ``flights``; ``n_rows`` the chunk's rows; ``probes`` the scan's
    probes and ``probe_max`` (Q, c) their exact per-flight maxima."""

    flights: np.ndarray
    pos: np.ndarray
    bounds: BlockBounds
    n_rows: int
    probes: tuple
    probe_max: np.ndarray

    @property
    def nbytes(self) -> int:
        """Bytes held."""
        return int(self.pos.nbytes + self.bounds.nbytes + self.probe_max.nbytes)


def screens_wanted(persist: bool, source: FlightSource) -> bool:
    """Whether an engine's later checks are screened: its chunks are made again every pass
    (not ``persist``) and the source has no [noise] (whose noise part decides per chunk)."""
    return not persist and source.noise is None


def take_screens(parts: Sequence[ScanPart]) -> list[Screen]:
    """The scan parts' screens, in chunk order (each part's ``screen`` dropped from it)."""
    out = []
    for part in parts:
        out.append(part.screen)
        part.screen = None
    return out


def _positions(flights: np.ndarray, of: np.ndarray) -> np.ndarray:
    """Position in ``flights`` (c,) (unsorted) of each of the flights ``of``."""
    order = np.argsort(flights)
    return order[np.searchsorted(flights[order], of)]


def screen_of(chunk: Chunk, probes: Sequence[Probe], part: ScanPart) -> Screen:
    """The :class:`Screen` of a chunk from its rows and its scan ``part``."""
    rf = np.asarray(chunk.row_flight)
    bb = block_bounds(chunk.rows, rf, chunk.s1, size=SCREEN_BLOCK)
    fl = np.asarray(chunk.flights)
    return Screen(fl, _positions(fl, rf[bb.start[:-1]]).astype(np.int64), bb,
                  int(chunk.rows.K), tuple(probes), np.asarray(part.probe_max, float))


def flight_bounds(screen: Screen, probes: Sequence[Probe]) -> Bounds:
    """Upper bounds ``ub`` (P, c) of each probe's ratio on every row of each flight, and
    ``exact`` (P, c): True where ``ub`` is the flight's exact maximum (a scan probe's)."""
    c = len(screen.flights)
    ub = np.full((len(probes), c), -np.inf)
    exact = np.zeros((len(probes), c), bool)
    for i, p in enumerate(probes):
        known = [j for j, q in enumerate(screen.probes) if same_probe(p, q)]
        if known:
            ub[i], exact[i] = screen.probe_max[known[0]], True
        elif screen.bounds.n:
            np.maximum.at(ub[i], screen.pos, screen.bounds.bound(p))
    return ub, exact


def _floors(probes: Sequence[Probe], tops: Sequence[int], tol: float, near: float
            ) -> np.ndarray:
    """The ratio above which a check needs a probe's rows exactly (inf: none)."""
    out = np.full(len(probes), np.inf)
    for i, (p, top) in enumerate(zip(probes, tops, strict=True)):
        if top:
            out[i] = 1.0 / (1.0 + near) if p[0] in ("box", "ball") else 1.0 + tol
    return out


def needed(bounds: Sequence[Bounds], probes: Sequence[Probe], tops: Sequence[int],
           tol: float, flights: bool, near: float = NEAR_MARGIN) -> list[np.ndarray]:
    """Per chunk (its :func:`flight_bounds` in ``bounds``) the mask (c,) of its flights
    whose rows the check must evaluate before the maximum is known (module docstring):
    those above a floor, those that can be binding (``flights``), and per probe the flight
    of the largest bound (or known maximum)."""
    floors = _floors(probes, tops, tol, near)
    masks, lead = [], [(-np.inf, -1, -1)] * len(probes)
    for j, (ub, exact) in enumerate(bounds):
        need = np.any(ub >= floors[:, None], axis=0)
        if flights:
            need |= np.any(~exact & (ub >= 1.0 - BINDING_RTOL), axis=0)
        masks.append(need)
        for i in range(len(probes)):
            if ub.shape[1] and ub[i].max() > lead[i][0]:
                f = int(np.argmax(ub[i]))
                lead[i] = (float(ub[i, f]), j, f)
    for _, j, f in lead:
        if j >= 0:
            masks[j][f] = True
    return masks


def second_needed(bounds: Sequence[Bounds], masks: Sequence[np.ndarray],
                  parts: Sequence[CheckPart | None]) -> list[np.ndarray]:
    """Per chunk the mask (c,) of the flights not yet evaluated (``masks``) whose bound of
    some probe reaches the largest exact ratio the evaluated ``parts`` found."""
    best = np.full(bounds[0][0].shape[0] if bounds else 0, -np.inf)
    for part in parts:
        if part is not None:
            best = np.maximum(best, part.max_ratio)
    return [~mask & np.any(ub >= best[:, None], axis=0)
            for (ub, _), mask in zip(bounds, masks, strict=True)]


def screened_check(screens: Sequence[Screen], probes: Sequence[Probe],
                   tops: Sequence[int], tol: float, flights: bool, m: int,
                   run: Callable[[list[tuple[int, np.ndarray]]], list[CheckPart]]
                   ) -> list[CheckPart]:
    """The check of every chunk, made again only where it must be (module docstring).

    ``run`` checks the given (chunk index, global flight indices) pairs, every flight's
    maps made again, and returns their :class:`CheckPart` in order.
    """
    bounds = [flight_bounds(sc, probes) for sc in screens]
    masks = needed(bounds, probes, tops, tol, flights)
    parts: list[CheckPart | None] = [None] * len(screens)

    def evaluate(todo: list[int]) -> None:
        if todo:
            out = run([(j, screens[j].flights[masks[j]]) for j in todo])
            for j, part in zip(todo, out, strict=True):
                parts[j] = part

    evaluate([j for j, mk in enumerate(masks) if mk.any()])
    more = second_needed(bounds, masks, parts)
    again = [j for j, mk in enumerate(more) if mk.any()]
    for j in again:
        masks[j] = masks[j] | more[j]
    evaluate(again)
    return [merge(parts[j], screens[j], bounds[j][0], probes, tops, masks[j], m, flights)
            for j in range(len(screens))]


def merge(part: CheckPart | None, screen: Screen, ub: np.ndarray, probes: Sequence[Probe],
          tops: Sequence[int], done: np.ndarray, m: int, flights: bool) -> CheckPart:
    """The chunk's :class:`CheckPart`: ``part`` (the check of its flights ``done`` (c,), or
    None when none was evaluated) with the other flights added as their bounds ``ub``
    (P, c) of :func:`flight_bounds`."""
    n = len(probes)
    skipped = ~done
    if part is None:
        part = CheckPart(np.full(n, -np.inf), np.zeros(n, np.int64), np.full(n, np.nan),
                         np.zeros(n, np.int64),
                         [(np.zeros(0), np.zeros(0, np.int64), np.zeros(0))] * n,
                         EpochMaps.empty(m), 0, [(np.zeros(0, np.int64), np.zeros(0))] * n,
                         np.full(n, np.nan), [np.zeros(0)] * n)
    part.n_rows = screen.n_rows
    col = screen.bounds.column_bound(skipped[screen.pos])
    rest_col = list(part.rest_col)
    for i, (p, top) in enumerate(zip(probes, tops, strict=True)):
        if not (top and p[0] in ("box", "ball")) or not skipped.any():
            continue
        rest, cur = float(np.max(ub[i, skipped])), float(part.rest_max[i])
        part.rest_max[i] = rest if np.isnan(cur) else max(cur, rest)
        rest_col[i] = col if len(rest_col[i]) == 0 else np.maximum(rest_col[i], col)
    part.rest_col = rest_col
    if flights:
        ratio, time = ub.copy(), np.full(ub.shape, np.nan)
        if part.flights is not None and len(part.flights[0]):
            fl, r, t = part.flights
            at = _positions(screen.flights, fl)
            ratio[:, at], time[:, at] = r, t
        part.flights = (screen.flights, ratio, time)
    return part

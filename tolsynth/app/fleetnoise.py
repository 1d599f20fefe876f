"""Random errors ([noise]) in a streamed solve (:mod:`tolsynth.app.fleet`).

The covariance maps of the flights are made where their maps are made (per chunk, by the
engine) and dropped there; the chunk keeps per epoch the σ of every requirement kind
(position σ_i = √λ_max(P_i), velocity, tilt, azimuth) and, at a confidence level p, each
row against R_i − r_i of its own kind (:mod:`tolsynth.compute.noisereduce`).
Here, on the client:

* :class:`FleetRadius` — the random radius r_i of every kind at the epochs the solvers see
  (learnt from the epochs that travel; a flight the verification or the figures need in
  full is computed on demand), used by the same
  :class:`~tolsynth.synth.confidence.ConfidenceTolerance` requirements as in memory;
* :func:`scan_exceeds` — whether the random part alone reaches R somewhere (then the rows
  are made again against R itself, as the in-memory solve answers that case);
* :func:`finish` — the budget and ``noise_covariance.csv`` of a bounded set of flights
  (:data:`MAX_BUDGET_FLIGHTS`: the largest σ, the ball's tangent, the worst case, the
  random part's closest approach to R), named in summary.json ``noise.covariance_flights``
  and ``budget.flights``;
* :func:`summarise` — summary.json ``noise`` with the largest σ over every flight (from
  the engine's per-flight maxima) instead of over the bounded set.

The map set of candidate epochs contains every chunk's epochs (per requirement kind) of the
largest r_i/R_i, of the largest bound (constant + random) of the worst-case spec, of that
bound against R_i and of the constant part against R_i − r_i, so
:func:`tolsynth.synth.confidence.random_alone` and
:func:`~tolsynth.synth.confidence.confidence_bound` on it give the all-epoch answers of
every kind.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tolsynth.app.noisestage import NoiseData
from tolsynth.compute.reduce import EpochMaps, ScanPart
from tolsynth.compute.source import FlightSource
from tolsynth.errors import InputError
from tolsynth.synth.confidence import NoiseRadius, grid_index

__all__ = ["FleetRadius", "FleetNoise", "source_fields", "scan_exceeds", "finish",
           "summarise", "MAX_BUDGET_FLIGHTS"]

#: Flights whose covariance maps the client makes for the budget and noise_covariance.csv.
MAX_BUDGET_FLIGHTS = 4


class FleetRadius(NoiseRadius):
    """r_i = factor · σ_i of every kind of :attr:`FlightSource.noise_kinds` at the epochs
    seen so far (:meth:`learn`), and at every epoch of a flight asked for beyond them (its σ
    made here from ``source``, kept). ``factor`` the position's c_p; the other kinds' factors
    :func:`~tolsynth.synth.confidence.kind_factor`."""

    def __init__(self, source: FlightSource, confidence: float, factor: float) -> None:
        self.kinds = source.noise_kinds
        super().__init__({}, confidence, factor, {k: {} for k in self.kinds[1:]})
        self.source = source
        self.full: set[str] = set()
        self._seen: dict[str, dict[float, np.ndarray]] = {}

    def learn(self, em: EpochMaps | None) -> None:
        """Add the radius of every kind at the epochs of ``em`` (their σ travelled with
        them, one column per kind)."""
        if em is None or len(em) == 0 or em.sigma is None:
            return
        names = self.source.names
        sigma = np.asarray(em.sigma, float).reshape(len(em), len(self.kinds))
        touched = set()
        for f, t, s in zip(em.flight.tolist(), em.t.tolist(), sigma, strict=True):
            name = names[f]
            if name in self.full:
                continue
            self._seen.setdefault(name, {})[t] = s
            touched.add(name)
        for name in touched:
            d = self._seen[name]
            tt = np.array(sorted(d))
            self._set(name, tt, np.stack([d[x] for x in tt.tolist()]))

    def _set(self, name: str, t: np.ndarray, sigma: np.ndarray) -> None:
        """The radius of every kind of flight ``name`` at times ``t`` (n,) from σ (n, kinds)."""
        for j, kind in enumerate(self.kinds):
            self.tables[kind][name] = (t, self.factors[kind] * sigma[:, j])

    def _covered(self, name: str, t: np.ndarray) -> bool:
        if name not in self.table:
            return False
        return grid_index(self.table[name][0], t)[1]

    def at(self, mapset: Any, epochs: np.ndarray, kind: str = "position") -> np.ndarray:
        """r of one requirement kind at MapSet epochs (:meth:`NoiseRadius.at`); a flight
        with epochs not seen yet is computed in full first."""
        epochs = np.asarray(epochs, np.int64)
        traj = np.asarray(mapset.traj)[epochs]
        t = np.asarray(mapset.t, float)[epochs]
        for k in np.unique(traj):
            name = mapset.names[int(k)]
            if name not in self.source.names and "#" in name:
                name = name.rsplit("#", 1)[0]
            if name in self.full or self._covered(name, t[traj == k]):
                continue
            if name not in self.source.names:
                raise InputError(f"confidence: no noise covariance for trajectory '{name}'")
            self.fill(self.source.names.index(name))
        return super().at(mapset, epochs, kind)

    def fill(self, k: int) -> None:
        """Every epoch of flight k, every kind (σ made here from the source)."""
        name = self.source.names[k]
        cut = self.source.cut(k)
        self._set(name, np.asarray(cut.time - cut.time[0], float),
                  self.source.noise_sigma([k])[0])
        self.full.add(name)


@dataclass(eq=False)
class FleetNoise(NoiseData):
    """:class:`~tolsynth.app.noisestage.NoiseData` of a streamed solve: ``covs``/``cut`` of
    the bounded set of flights only; ``sigma_max``/``sigma_t`` (n_flights,) the largest σ
    [m] of every flight and its time [s] (from the engine's scan)."""

    sigma_max: np.ndarray = field(default_factory=lambda: np.zeros(0))
    sigma_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    names: Sequence[str] = ()
    flights_used: list[str] = field(default_factory=list)


def source_fields(problem: Any) -> dict:
    """The :class:`FlightSource` fields of a problem's random errors (empty without)."""
    if problem.noise is None:
        return {}
    from tolsynth.app.inputs import si_vector

    out: dict = {"noise": problem.noise, "confidence": problem.tolerance.confidence}
    if problem.worst_case is not None and problem.tolerance.confidence is not None:
        model = problem.error_model()
        out["spec_kappa"] = tuple((si_vector(model, problem.worst_case.spec)
                                   * model.scale).tolist())
    return out


def radius_of(source: FlightSource) -> FleetRadius | None:
    """The client's random radius of a source at a confidence level (None without)."""
    if source.noise is None or source.confidence is None:
        return None
    from tolsynth.core.noise import confidence_factor

    return FleetRadius(source, source.confidence, confidence_factor(source.confidence))


def scan_exceeds(parts: Sequence[ScanPart]) -> bool:
    """Whether the random part alone reaches R (r_i/R_i ≥ 1) at some epoch of some chunk."""
    return any(p.noise is not None and p.noise.alone_ratio >= 1.0 for p in parts)


def noise_data(source: FlightSource, parts: Sequence[ScanPart], radius: FleetRadius | None
               ) -> FleetNoise | None:
    """The streamed solve's noise record after the scan (None without [noise])."""
    if source.noise is None:
        return None
    n = source.n
    s_max, s_t = np.full(n, -np.inf), np.full(n, np.nan)
    for p in parts:
        if p.noise is not None:
            s_max[p.noise.flights], s_t[p.noise.flights] = p.noise.sigma_max, p.noise.sigma_t
    return FleetNoise([], radius=radius, sigma_max=s_max, sigma_t=s_t, names=source.names)


def finish(data: Any, results: dict[str, Any], engine: Any, problem: Any, featured: list
           ) -> list:
    """Covariance maps and the budget of at most :data:`MAX_BUDGET_FLIGHTS` flights (the
    largest σ, the ball's tangent and the worst case's flights, where the random part alone
    comes closest to R), into ``data.noise``. ``featured`` the full maps the figures show
    (reused); returns them."""
    noise: FleetNoise | None = data.noise
    if noise is None:
        return featured
    from tolsynth.app.noisestage import _budget_spec
    from tolsynth.core.covariance import covariance_many
    from tolsynth.synth.budget import build_budget

    names = list(noise.names)
    want = [names[int(np.argmax(noise.sigma_max))]]
    want += [r.trajectory for k, r in results.items() if k in ("ball", "worst_case")]
    if noise.alone is not None:
        want.append(noise.alone["trajectory"])
    idx = list(dict.fromkeys(names.index(w) for w in want if w in names))[:MAX_BUDGET_FLIGHTS]
    have = {mp.trajectory: mp for mp in featured}
    missing = [k for k in idx if names[k] not in have]
    for mp in engine.maps(missing) if missing else []:
        have[mp.trajectory] = mp
    maps = [have[names[k]] for k in idx]
    ms = problem.model
    cut = [data.cut[k] for k in idx]
    noise.covs = covariance_many(cut, problem.noise, ms.alignment, ms.step, ms.equations)
    noise.cut = cut
    noise.flights_used = [names[k] for k in idx]
    noise.budget = build_budget(maps, noise.covs, _budget_spec(problem))
    return featured


def summarise(noise: Any, summary: dict[str, Any]) -> None:
    """summary.json ``noise``: the largest σ over every flight; which flights the covariance
    file and the budget cover (after :func:`tolsynth.app.noisestage.summarise`)."""
    if not isinstance(noise, FleetNoise) or "noise" not in summary:
        return
    k = int(np.argmax(noise.sigma_max))
    n = summary["noise"]
    n.update(max_sigma_m=float(noise.sigma_max[k]), max_sigma_trajectory=noise.names[k],
             max_sigma_time_s=float(noise.sigma_t[k]),
             covariance_flights=list(noise.flights_used),
             covariance_scope=(f"{len(noise.flights_used)} of {len(noise.names)} flights "
                               "(streamed solve: the largest random error, the ball's tangent "
                               "and the worst case's flights, where the random part alone "
                               "comes closest to R)"))
    b = summary.get("budget")
    if b is not None:
        b["flights"] = list(noise.flights_used)
        b["epoch"] = "the epoch of the largest total variance over the flights in 'flights'"

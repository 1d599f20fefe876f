"""Streaming solve of a large flight set on a compute engine (``[compute]``).

The maps of all flights are never held in this process. The engine
(:mod:`tolsynth.compute.engine`) makes them per chunk of flights and returns reductions:

1. **scan** — per flight its epochs and largest σ₁, and the *candidate epochs*: the local
   maxima in time of σ₁ and of the ratios of the spec and box reference shapes, the
   largest single-parameter rows (:func:`tolsynth.compute.reduce.scan`);
2. every task is solved by the ordinary solvers of :mod:`tolsynth.synth.solve` on the
   small :class:`~tolsynth.core.maps.MapSet` S of the candidate epochs (every epoch up to
   the horizon, no stride). S is a subset of the constraints, so a ball, box or ellipsoid
   solved on it is a relaxation (an upper bound);
3. **check** — the engine evaluates every result exactly on every epoch of every flight
   (:func:`tolsynth.compute.reduce.check`); the epochs where a result violates the
   tolerance (the most violated, local maxima in time) and every result's binding epoch
   join S, and the violated results are solved again on the larger S; repeat until no
   epoch anywhere is violated. A result is *guaranteed* only after this all-epoch check.
   A re-solved box or ball is certified from the check that found its violation when it
   can be (the check's near epochs exactly, every other row by
   :func:`tolsynth.compute.reduce.rest_bound`), else by another pass.

Because S contains the binding epoch of every quantity that decides an answer, the answer
is the exact one over all epochs: the ball (closed form max σ₁, per-flight radii), the
worst case (every flight's largest spec ratio is a candidate), the box and the ellipsoid
(constraint generation over epochs, certified over all of them). Both engines run the
same reductions in the same order, so their results are identical.

With ``memory_epochs`` ≥ the number of epochs the scan returns every epoch and the solve
is exactly the in-memory one (stride grid, then every epoch, :mod:`tolsynth.synth.certify`).

Random errors ([noise]) are made per chunk with the maps; at a confidence level the chunk's
rows are against the reduced tolerance R_i − r_i of their own kind (position, velocity,
tilt, azimuth) and the candidate epochs carry the σ of every kind
(:mod:`tolsynth.app.fleetnoise`, :mod:`tolsynth.compute.noisereduce`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from tolsynth.app import fleetnoise
from tolsynth.app.inputs import build_requirements, check_epochs, progress_bar, si_vector
from tolsynth.app.memory import MemoryEstimate, spill_bytes_estimate
from tolsynth.app.problem import Problem
from tolsynth.app.tasks import Task
from tolsynth.compute.engine import Engine, make_engine
from tolsynth.compute.reduce import (
    EpochMaps,
    Probe,
    join_flights,
    probe_ratio,
    rest_bound,
    scaled_bound,
)
from tolsynth.compute.source import FlightSource
from tolsynth.core.errormodel import ErrorModel
from tolsynth.core.maps import Maps, MapSet
from tolsynth.errors import ProblemError
from tolsynth.synth.checks import GUARANTEE_TOL, is_guaranteed

__all__ = ["FleetRun", "flight_source", "Candidates", "LazyFlights", "result_probe"]

#: Rounds of "check every epoch, add the violated ones, solve again" before giving up.
MAX_ROUNDS = 20


def flight_source(problem: Problem) -> FlightSource:
    """The problem's flights, model and all-epoch requirements as a :class:`FlightSource`."""
    ts, ms, tol = problem.trajectories, problem.model, problem.tolerance
    reqs = tuple(build_requirements(problem, stride=False))
    position_only = all(r.kind in ("circular", "square") for r in reqs)
    common = {"problem": problem.source, "parameters": tuple(ms.parameters), "reqs": reqs,
              "label": ms.label, "alignment": ms.alignment, "step": ms.step,
              "equations": ms.equations, "horizon_s": tol.horizon_s,
              "stride_s": tol.stride_s or None,
              "outputs": "position" if position_only else "all",
              **fleetnoise.source_fields(problem)}
    if ts.synthetic:
        n = int(ts.count or 1)
        return FlightSource(names=tuple(f"synthetic_{k:03d}" for k in range(n)),
                            synthetic=(int(ts.seed or 0), float(ts.duration_s or 0.0),
                                       float(ts.dt_s)), profile=ts.profile, **common)
    from tolsynth.core.trajset import list_flights

    refs = list_flights([str(f) for f in ts.files])
    return FlightSource(names=tuple(r.name for r in refs), files=tuple(r.path for r in refs),
                        flights=refs, **common)


class LazyFlights(Sequence):
    """Flights up to the horizon, read (or generated) only when used (the INS flies a few)."""

    def __init__(self, source: FlightSource, keep: int = 4) -> None:
        self.source, self.keep = source, keep
        self._cache: dict[int, Any] = {}

    def __len__(self) -> int:
        return self.source.n

    def __getitem__(self, k):  # noqa: ANN001, ANN204 - Sequence protocol
        if isinstance(k, slice):
            return [self[i] for i in range(*k.indices(len(self)))]
        k = int(k) % len(self)
        if k not in self._cache:
            if len(self._cache) >= self.keep:
                self._cache.pop(next(iter(self._cache)))
            self._cache[k] = self.source.cut(k)
        return self._cache[k]


class Candidates:
    """The epochs S the solvers see: maps at (flight, t), added to and never removed."""

    def __init__(self, m: int, radius: fleetnoise.FleetRadius | None = None) -> None:
        self.m = m
        self._key: set[tuple[int, float]] = set()
        self._parts: list[EpochMaps] = []
        #: The random radius at the epochs added (learnt from them; None without one).
        self.radius = radius

    def __len__(self) -> int:
        return len(self._key)

    def add(self, em: EpochMaps | None, only: set[tuple[int, float]] | None = None) -> int:
        """Add the epochs of ``em`` (those in ``only``, if given) not present yet; returns
        how many were new."""
        if em is None or len(em) == 0:
            return 0
        if self.radius is not None:
            self.radius.learn(em)
        new = []
        for i, (f, t) in enumerate(zip(em.flight.tolist(), em.t.tolist(), strict=True)):
            if only is not None and (f, t) not in only:
                continue
            if (f, t) not in self._key:
                self._key.add((f, t))
                new.append(i)
        if new:
            ix = np.array(new)
            self._parts.append(EpochMaps(em.flight[ix], em.t[ix], em.F[ix], em.V[ix], em.A[ix],
                                         None if em.sigma is None else em.sigma[ix]))
        return len(new)

    def mapset(self, names: Sequence[str], model: ErrorModel, horizon_s: float | None
               ) -> MapSet:
        """S as a MapSet over all flights (``traj`` indexes ``names``), sorted by flight, t."""
        fl = np.concatenate([p.flight for p in self._parts])
        t = np.concatenate([p.t for p in self._parts])
        o = np.lexsort((t, fl))
        cat = {k: np.concatenate([getattr(p, k) for p in self._parts])[o] for k in "FVA"}
        return MapSet(t[o], fl[o], cat["F"], cat["V"], cat["A"], model, tuple(names),
                      horizon_s, None)


def result_probe(result: Any) -> Probe:
    """The probe whose exact ratio on a row is the result's (:mod:`tolsynth.synth.checks`)."""
    kind = getattr(result, "kind", "")
    if kind == "ball":
        return ("ball", float(result.radius))
    if kind == "box":
        return ("box", np.asarray(result.halfwidth_kappa, float))
    if kind == "ellipsoid":
        return ("ellipsoid", np.asarray(result.shape_kappa, float))
    if kind == "worst_case":
        if result.spec_kind == "box":
            return ("box", np.asarray(result.spec_kappa, float))
        if result.spec_kind == "ball":
            return ("ball", float(np.linalg.norm(result.combination_kappa)))
        return ("point", np.asarray(result.combination_kappa, float))
    raise TypeError(f"cannot check a {type(result).__name__}")


def _scan_probes(problem: Problem, model) -> list[Probe]:
    """Box ratios whose per-flight maxima the solvers need exactly: the worst-case spec, the
    box reference shape and the unit cube of the free parameters (default caps)."""
    probes: list[Probe] = []
    if problem.worst_case is not None:
        probes.append(("box", si_vector(model, problem.worst_case.spec) * model.scale))
    if problem.box is not None:
        free = np.array([n not in problem.box.fixed for n in model.names], float)
        if problem.box.shape:
            probes.append(("box", si_vector(model, problem.box.shape, 0.0) * model.scale
                           * free))
        probes.append(("box", free))
    return probes


@dataclass
class FleetData:
    """The pipeline's flights-and-maps record (as ``pipeline._Data``) for a streamed solve:
    ``maps`` only the featured flights, ``cut`` lazy, ``mapset``/``mapset_all`` S."""

    trajs: Sequence
    cut: Sequence
    maps: list[Maps]
    mapset: MapSet
    reqs: list
    mapset_all: MapSet
    reqs_all: list
    complete: bool = False
    noise: Any = None                  # fleetnoise.FleetNoise with [noise]

    @property
    def strided(self) -> bool:
        """True when the grid map set is not the all-epoch one."""
        return self.mapset_all is not self.mapset


@dataclass
class FleetRun:
    """One streamed solve: the engine, the source, the candidate epochs and the counts;
    with ``[risk]``, ``maxima`` every flight's maximum of each probe checked on every
    epoch (:meth:`_keep_maxima`)."""

    problem: Problem
    engine: Engine
    source: FlightSource
    chunk_flights: int = 8
    per_flight: int = 4
    memory_epochs: int = 0
    top: int = 200
    cands: Candidates | None = None
    n_epochs: int = 0
    n_epochs_grid: int = 0
    n_rows: int = 0
    complete: bool = False
    stats: dict = field(default_factory=dict)
    maxima: list = field(default_factory=list)

    @classmethod
    def from_problem(cls, problem: Problem) -> FleetRun:
        """The run of a problem with a [compute] table (its engine not yet started)."""
        c = problem.compute
        assert c is not None
        if getattr(problem, "noise_box", None) is not None:
            raise ProblemError(f"{problem.source}: [compute]: the joint box of constant and "
                               "random tolerances ([box] noise sources) is solved in memory "
                               "only; remove [compute] or the noise sources of [box]")
        source = flight_source(problem)
        sizes: dict[str, float] = {}
        if c.engine == "dask" and c.persist in (None, "auto"):   # what "auto" decides on
            from tolsynth.app.memory import estimate_in_memory

            est = estimate_in_memory(problem)      # one pass over the flights' files
            sizes = {"expected_bytes": chunk_bytes_estimate(problem, source, est),
                     "expected_spill_bytes": spill_bytes_estimate(problem, est)}
        engine = make_engine(c.engine, scheduler=c.scheduler, workers=c.workers,
                             persist=c.persist, timeout_s=c.timeout_s, **sizes)
        return cls(problem, engine, source, c.chunk_flights, c.candidates_per_flight,
                   c.memory_epochs)

    # ---------------------------------------------------------------- stage 2: scan
    def load(self, clock: Any, quiet: bool) -> FleetData:
        """Open the engine, scan every chunk, build S (the candidate epochs)."""
        problem, src = self.problem, self.source
        model = src.model()
        est = src.n * _epochs_per_flight(problem)
        all_epochs = est <= self.memory_epochs
        with clock.step("maps"):             # flights read and maps made in the scan
            self.engine.open(src, self.chunk_flights)
            parts = self.engine.scan(_scan_probes(problem, model), self.per_flight, all_epochs)
            if src.confidence is not None and src.reduce and fleetnoise.scan_exceeds(parts):
                # the random part alone reaches R somewhere: answered against R itself, as
                # in memory (noisestage.answer_random_alone), so the rows are made again
                self.source = src = replace(src, reduce=False)
                self.engine.open(src, self.chunk_flights)
                parts = self.engine.scan(_scan_probes(problem, model), self.per_flight,
                                         all_epochs)
        self.n_epochs = int(sum(p.n_epochs.sum() for p in parts))
        self.n_epochs_grid = int(sum(p.n_stride.sum() for p in parts))
        self.n_rows = int(sum(p.n_rows for p in parts))
        if self.n_epochs_grid == 0:
            check_epochs(problem, [src.trajectory(0)])     # the one-line reason
            raise ProblemError(f"{problem.source}: [tolerance]: no epoch to constrain")
        radius = fleetnoise.radius_of(src)
        self.cands = Candidates(model.m, radius)
        for p in parts:
            self.cands.add(p.candidates)
            self.cands.add(p.noise_epochs)      # where the random part's answers are decided
        self.complete = all_epochs
        self.stats = {"chunk_bytes_max": int(max(p.nbytes for p in parts)),
                      "chunk_bytes_total": int(sum(p.nbytes for p in parts))}
        if not src.reduce:          # the rows made again against R (random part alone ≥ R)
            self.stats["noise_rescan"] = True
        reqs_all, reqs_grid = (_at_confidence(build_requirements(problem, stride=False),
                                              radius),
                               _at_confidence(build_requirements(problem), radius))
        S = self.cands.mapset(src.names, model, src.horizon_s)
        noise = fleetnoise.noise_data(src, parts, radius)
        if all_epochs and problem.tolerance.stride_s:
            grid = MapSet(*_grid(S, problem.tolerance.stride_s), model, S.names,
                          src.horizon_s, float(problem.tolerance.stride_s))
            return FleetData(LazyFlights(src), LazyFlights(src), [], grid, reqs_grid, S,
                             reqs_all, True, noise)
        return FleetData(LazyFlights(src), LazyFlights(src), [], S, reqs_all, S, reqs_all,
                         all_epochs, noise)

    # ---------------------------------------------------------------- stages 4-5
    def solve(self, data: FleetData, tasks: list[Task], clock: Any, quiet: bool
              ) -> tuple[dict[str, Any], dict[str, dict]]:
        """Every task on S, then checked on every epoch by the engine; violated ones solved
        again on the grown S until none is (module docstring). Returns (results, records)."""
        from tolsynth.app.tasks import certify_all_epochs

        results: dict[str, Any] = {}
        bar = progress_bar(len(tasks), "solving", quiet)
        for task in tasks:
            with clock.step(task.name):
                on_grid = data.strided and not task.exact_on_all_epochs
                results[task.name] = task.solve(data.mapset if on_grid else data.mapset_all,
                                                data.reqs if on_grid else data.reqs_all)
            bar.update()
        bar.close()
        records: dict[str, dict] = {}
        if data.complete:
            if data.strided:
                for task in tasks:
                    if not task.exact_on_all_epochs:
                        with clock.step(task.name):
                            results[task.name], records[task.name] = certify_all_epochs(
                                results[task.name], task.solve, data.mapset_all,
                                data.reqs_all)
            return results, records       # the in-memory solve: its certificates as they are
        with clock.step("certify_all_epochs"):
            before = self._rounds(data, tasks, results, clock)
        self._finish(results, records, before)
        return results, records

    def _rounds(self, data: FleetData, tasks: list[Task], results: dict[str, Any], clock
                ) -> dict[str, dict]:
        """Check every result on every epoch; add violated epochs to S and solve again."""
        assert self.cands is not None
        by_name = {t.name: t for t in tasks}
        state = {n: {"resolved": 0, "max_violation_before": None, "checks": 0}
                 for n in results}
        names = list(results)                     # checked this round: all, then re-solved
        want_flights = self.problem.risk is not None      # the risk stage's ratios
        for _ in range(MAX_ROUNDS):
            tops = [0 if results[n].kind == "worst_case" else self.top for n in names]
            probes = [result_probe(results[n]) for n in names]
            parts = self.engine.check(probes, tops, GUARANTEE_TOL, flights=want_flights)
            if want_flights:
                self._keep_maxima(parts, probes)
            viol = np.max(np.stack([p.max_ratio for p in parts]), axis=0) - 1.0
            keep = _global_top(parts, self.top)
            added = sum(self.cands.add(p.epochs, keep) for p in parts)
            redo = [n for i, n in enumerate(names) if _needs_resolve(results[n], viol[i])]
            near = {}
            for i, n in enumerate(names):
                state[n]["max_violation"] = float(viol[i])
                state[n]["checks"] += 1
                if n in redo:
                    near[n] = _NearRecord.of(parts, i, probes[i])
            names = redo
            if not redo or not added:
                break
            S = self.cands.mapset(self.source.names, self.source.model(),
                                  self.source.horizon_s)
            data.mapset = data.mapset_all = S
            for n in redo:
                if state[n]["max_violation_before"] is None:
                    state[n]["max_violation_before"] = state[n]["max_violation"]
                state[n]["resolved"] += 1
                with clock.step(n):
                    results[n] = by_name[n].solve(S, data.reqs_all)
            # a re-solved box (ball) only slightly larger than the one just checked is
            # certified from that check (its near epochs exactly, every other row by the
            # scaling bound): no further pass over every epoch
            names = [n for n in redo
                     if not self._certify_from_check(results[n], near[n], data, state[n])]
            if not names:
                break
        data.mapset = data.mapset_all = self.cands.mapset(
            self.source.names, self.source.model(), self.source.horizon_s)
        return state

    def _keep_maxima(self, parts: list, probes: list) -> None:
        """Record every flight's maximum of each checked probe (:attr:`maxima`: (probe,
        ratio (n,), time_s (n,)), what the risk stage reuses for a result whose probe is one
        of them): exact, or where a screened check did not make a flight again the scan's
        exact maximum or an upper bound below the binding threshold
        (:class:`~tolsynth.synth.flightratios.FlightRatios`)."""
        ratio, time = join_flights([p.flights for p in parts], self.source.n, len(probes))
        self.maxima.extend((p, ratio[i], time[i]) for i, p in enumerate(probes))

    def _certify_from_check(self, result: Any, rec: _NearRecord, data: FleetData,
                            st: dict) -> bool:
        """True (and ``st`` updated) when the check of the previous result certifies
        ``result`` on every epoch: max(exact ratio on the near epochs, bound on every
        chunk's other rows by :func:`~tolsynth.compute.reduce.rest_bound`) ≤ 1 +
        GUARANTEE_TOL. Where the near epochs hold the maximum, the recorded violation is
        exact; else it is that upper bound."""
        new = result_probe(result)
        c = scaled_bound(rec.probe, new)
        rest = max((rest_bound(rec.probe, new, r, col) for r, col in rec.rest),
                   default=-np.inf)
        if not rest <= 1.0 + GUARANTEE_TOL:
            return False
        exact = -np.inf
        if len(rec.cands):
            from tolsynth.synth.requirements import build_rows

            ms = rec.cands.mapset(self.source.names, self.source.model(),
                                  self.source.horizon_s)
            exact = float(np.max(probe_ratio(build_rows(ms, data.reqs_all), new)))
        worst = max(exact, rest)
        if not np.isfinite(worst) or worst - 1.0 > GUARANTEE_TOL:
            return False
        st["max_violation"] = worst - 1.0
        st["certified_from_check"] = {"near_epochs": len(rec.cands), "scale": c,
                                      "rest_bound": rest, "near_max_ratio": exact}
        return True

    def _finish(self, results: dict[str, Any], records: dict[str, dict],
                state: dict[str, dict]) -> None:
        """Certificates say what the all-epoch check covered (every epoch of every flight)."""
        for name, res in results.items():
            cert = res.certificate
            cert.n_epochs = max(cert.n_epochs, self.n_rows)
            cert.epochs_covered = self.n_epochs
            cert.coverage = (f"all {self.n_epochs} epochs of the maps up to the horizon "
                             f"({self.source.n} flights, checked in chunks of "
                             f"{self.chunk_flights})")
            cert.stride_s = None
            if name not in state:
                continue
            st = state[name]
            viol = st.get("max_violation", float("nan"))
            if res.kind != "worst_case":
                cert.max_violation = max(cert.max_violation, viol)
                cert.guaranteed = bool(cert.guaranteed and is_guaranteed(viol))
            rec = {"epochs": self.n_epochs, "max_violation": viol,
                   "resolved": bool(st["resolved"]), "rounds": st["resolved"],
                   "candidate_epochs": len(self.cands or ()), "guaranteed": cert.guaranteed}
            if st["max_violation_before"] is not None:
                rec["max_violation_before"] = st["max_violation_before"]
            rec["checks"] = st["checks"]
            if "certified_from_check" in st:
                rec["certified_from_check"] = st["certified_from_check"]
            records[name] = rec

    def featured_maps(self, results: dict[str, Any]) -> list[Maps]:
        """Full maps of the flights the figures and the INS curves show (ball tangent
        flight, worst-case flight)."""
        want = [r.trajectory for k, r in results.items() if k in ("ball", "worst_case")]
        idx = sorted({self.source.names.index(w) for w in want if w in self.source.names})
        return self.engine.maps(idx) if idx else []

    def info(self) -> dict:
        """summary.json ``compute`` (the engine's record as it was when closed)."""
        out = dict(self.stats.get("engine") or self.engine.info())
        out.update(flights=self.source.n, chunk_flights=self.chunk_flights,
                   epochs=self.n_epochs, rows=self.n_rows,
                   candidate_epochs=len(self.cands or ()), all_epochs_in_memory=self.complete,
                   **{k: v for k, v in self.stats.items() if k != "engine"})
        return out

    def close(self) -> None:
        """Record the engine and close it (its chunks, its cluster)."""
        self.stats["engine"] = self.engine.info()
        self.engine.close()


@dataclass
class _NearRecord:
    """What one check saw of one probe: the probe, the maps at its near epochs (all
    chunks) and per chunk (ratio bound, single-parameter row norms) on its other rows
    (NaN: not recorded)."""

    probe: Probe
    cands: Candidates
    rest: list[tuple[float, np.ndarray]]

    @classmethod
    def of(cls, parts: list, i: int, probe: Probe) -> _NearRecord:
        """Probe i of the chunk parts of a check."""
        rests = [(float(p.rest_max[i]), p.rest_col[i]) if p.rest_max is not None
                 else (np.nan, None) for p in parts]
        cands = Candidates(parts[0].epochs.F.shape[2] if parts[0].epochs is not None else 0)
        # (the random radius at these epochs: learnt when the check's epochs joined S)
        for p in parts:
            if p.near and len(p.near[i][0]):
                keys = set(zip(p.near[i][0].tolist(), p.near[i][1].tolist(), strict=True))
                cands.add(p.epochs, keys)
        return cls(probe, cands, rests)


def _global_top(parts: list, top: int) -> set[tuple[int, float]]:
    """(flight, t) of each probe's maximum and its ``top`` most violated epochs over all
    chunks (each chunk sent its own most violated; ties: chunk order)."""
    keep: set[tuple[int, float]] = set()
    for i in range(len(parts[0].top)):
        r = np.concatenate([p.top[i][0] for p in parts])
        f = np.concatenate([p.top[i][1] for p in parts])
        t = np.concatenate([p.top[i][2] for p in parts])
        k = int(np.argmax(r))
        keep.add((int(f[k]), float(t[k])))
        bad = np.flatnonzero(r > 1.0 + GUARANTEE_TOL)
        for j in bad[np.argsort(-r[bad], kind="stable")][:top]:
            keep.add((int(f[j]), float(t[j])))
    return keep


def _at_confidence(reqs: list, radius: Any) -> list:
    """The requirements at the confidence level of ``radius`` (unchanged without one)."""
    if radius is None:
        return reqs
    from tolsynth.synth.confidence import with_confidence

    return with_confidence(reqs, radius)


def _needs_resolve(result: Any, violation: float) -> bool:
    if getattr(result, "kind", "") == "worst_case":
        return violation + 1.0 > result.max_ratio * (1.0 + GUARANTEE_TOL)
    return violation > GUARANTEE_TOL


def _epochs_per_flight(problem: Problem) -> float:
    """Epochs up to the horizon of one flight, estimated (for ``memory_epochs``)."""
    ts, tol = problem.trajectories, problem.tolerance
    dt = float(ts.dt_s) if ts.synthetic else 1.0
    horizon = tol.horizon_s or float(ts.duration_s or 0.0) or 3600.0
    return horizon / max(dt, 1e-3) + 1.0


def chunk_bytes_estimate(problem: Problem, source: FlightSource,
                         est: MemoryEstimate | None = None) -> float:
    """Bytes the maps and rows of every chunk take where they are made [bytes]: per epoch
    up to the horizon 8·m·(F rows + requirement rows) + 64 (times, indices, σ₁, block
    bounds) + 8 per random σ kind, F rows 2 (positions only) or 7 (:attr:`Chunk.nbytes`).
    ``est`` the problem's :func:`~tolsynth.app.memory.estimate_in_memory` (None: made
    here)."""
    from tolsynth.app.memory import estimate_in_memory, rows_per_epoch

    est = estimate_in_memory(problem) if est is None else est
    f_rows = 2 if source.outputs == "position" else 7
    # σ_i of the random part, one per epoch and requirement kind
    sigma = 8.0 * len(source.noise_kinds) if problem.noise is not None else 0.0
    return float(est.epochs) * (8.0 * est.parameters * (f_rows + rows_per_epoch(problem))
                                + 64.0 + sigma)


def _grid(S: MapSet, stride_s: float) -> tuple:
    """(t, traj, F, V, A) of the epochs of S on the stride grid."""
    from tolsynth.core.maps import select_epochs

    keep = select_epochs(S.t, S.horizon_s, stride_s)
    return S.t[keep], S.traj[keep], S.F[keep], S.V[keep], S.A[keep]


def describe(problem: Problem) -> str:
    """One line naming the engine of a problem (for progress messages)."""
    c = problem.compute
    return "in memory" if c is None else (f"{c.engine} engine" + (
        f" at {c.scheduler}" if c.scheduler else ""))


__all__ += ["describe", "FleetData", "MAX_ROUNDS", "chunk_bytes_estimate"]

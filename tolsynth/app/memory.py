"""How much memory an in-memory solve needs, and the budget past which a problem without
``[compute]`` is solved streamed on the local engine instead.

A solve without ``[compute]`` holds every flight, its maps (the 7 × m state of every
epoch), the all-epoch and stride map sets (F, V, A) and the rows of the requirements in
one process. Its peak resident memory is, measured (``benchmarks/bench_memory.py`` →
``results/bench/memory.json``; synthetic 1-h flights at 1 Hz, m = 6, 21, 24):

    bytes ≈ BASE_BYTES + samples · TRAJ_BYTES_PER_SAMPLE
            + epochs · (m · (MAP_BYTES_PER_PARAM + 8 · 1.1 · d) + MAP_BYTES_PER_EPOCH)

with ``samples`` the flight samples (whole flights), ``epochs`` those up to the horizon,
``d`` the rows per epoch of the requirements (2 for a position tolerance, +2 velocity,
+2 tilt, +1 azimuth; 1.1: the stride rows) and BASE_BYTES the imported libraries; with
random errors ([noise]) + epochs · NOISE_BYTES_PER_EPOCH (the covariance maps); with
[risk] re-solves + epochs · m · RISK_BYTES_PER_PARAM (the copy a re-solve is certified on).

Past the budget (:func:`memory_budget`: the environment variable
:data:`ENV_BUDGET` = ``TOLSYNTH_MEMORY_BUDGET``, e.g. ``"3GB"``, ``"800MB"``,
``"2.5e9"``, ``"inf"``; default :data:`DEFAULT_BUDGET_BYTES` = 3 GB) such a problem is
solved on the streamed local engine (:mod:`tolsynth.app.fleet`, memory of one chunk of
flights; the same answers: ball and worst case exactly, boxes and ellipsoid to the
constraint-generation tolerance, every result certified on every epoch), announced in one
line on stderr and recorded in summary.json ``compute.auto``; its chunks are kept in files
on the local disk between passes when they fit in half of its free space (else made again
every pass).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from tolsynth.app.problem import ComputeSpec, Problem
from tolsynth.errors import InputError

__all__ = ["ENV_BUDGET", "DEFAULT_BUDGET_BYTES", "MemoryEstimate", "parse_size",
           "memory_budget", "estimate_in_memory", "auto_compute", "rows_per_epoch",
           "blocks_per_epoch", "RISK_BYTES_PER_PARAM", "spill_bytes_estimate",
           "NOISE_BYTES_PER_EPOCH"]

#: Environment variable of the memory budget of a solve without [compute].
ENV_BUDGET = "TOLSYNTH_MEMORY_BUDGET"
#: Default budget [bytes] of an in-memory solve.
DEFAULT_BUDGET_BYTES = 3_000_000_000
#: Resident memory of the process before the flights (numpy, scipy, cvxpy, pandas) [bytes]
#: (measured 0.22-0.23 GiB).
BASE_BYTES = 240_000_000
#: Trajectory arrays per flight sample: time, position, velocity, attitude, IMU (16 doubles).
TRAJ_BYTES_PER_SAMPLE = 8 * 16
#: Per epoch and parameter: the maps' states (7 doubles), the all-epoch map set (F, V, A: 7)
#: and the transients of making and stacking them (measured slope, see the module docstring).
MAP_BYTES_PER_PARAM = 180
#: Per epoch, independent of m (times, indices, σ₁, solver and check workspaces).
MAP_BYTES_PER_EPOCH = 100
#: Per epoch with random errors ([noise]): the covariance maps P_ij (12 × 2 × 2 doubles)
#: kept, and the recursion's array and the model-frame copies while they are made (measured
#: 1.46 kB per epoch: 8 → 32 synthetic 1-h flights at 1 Hz, m = 6, 0.29 → 0.54 GB).
NOISE_BYTES_PER_EPOCH = 1500
#: Per epoch and parameter with [risk] re-solves (``support = "exact"`` or ``discard``): a
#: result re-solved without a flight is certified on a copy of the all-epoch map set of the
#: other flights (F, V, A: 56 bytes per parameter) and its rows (16), with the ratios'
#: transients (measured 1.81 kB per epoch at m = 21: 100 → 200 synthetic 1-h flights at
#: 1 Hz, 2.37 → 4.64 GB with [risk] against 1.81 → 3.42 GB without).
RISK_BYTES_PER_PARAM = 86
#: Bytes of a CSV row sampled to estimate a file's samples (its first bytes).
_CSV_SAMPLE_BYTES = 65536

_UNITS = {"": 1, "b": 1, "k": 1e3, "kb": 1e3, "m": 1e6, "mb": 1e6, "g": 1e9, "gb": 1e9,
          "t": 1e12, "tb": 1e12, "kib": 2**10, "mib": 2**20, "gib": 2**30, "tib": 2**40}


@dataclass(frozen=True)
class MemoryEstimate:
    """The estimated peak of an in-memory solve: ``flights``, ``samples`` (all flight
    samples), ``epochs`` (up to the horizon), ``parameters`` m, ``nbytes`` [bytes]."""

    flights: int
    samples: int
    epochs: int
    parameters: int
    nbytes: int

    @property
    def epochs_per_flight(self) -> int:
        """Mean epochs per flight (rounded)."""
        return round(self.epochs / max(self.flights, 1))


def parse_size(text: str, where: str = ENV_BUDGET) -> float:
    """A memory size: a number [bytes] with an optional unit (kB MB GB TB, KiB MiB GiB TiB,
    case-insensitive; ``inf``/``none``: no limit). A one-line :class:`InputError` naming
    ``where`` otherwise."""
    s = str(text).strip().lower().replace(" ", "")
    if s in ("inf", "none", "unlimited"):
        return float("inf")
    m = re.fullmatch(r"([0-9]*\.?[0-9]+(?:e[+-]?[0-9]+)?)([a-z]*)", s)
    if m is None or m.group(2) not in _UNITS:
        raise InputError(f"{where}: {text!r} is not a memory size (e.g. 3GB, 800MB, 2.5e9, "
                         "inf)")
    value = float(m.group(1)) * _UNITS[m.group(2)]
    if value <= 0:
        raise InputError(f"{where}: {text!r} must be a positive memory size")
    return value


def memory_budget(environ: Any = None) -> tuple[float, str]:
    """(budget [bytes], where it came from: ``"default"`` or :data:`ENV_BUDGET`)."""
    env = os.environ if environ is None else environ
    raw = env.get(ENV_BUDGET)
    if raw is None or not str(raw).strip():
        return float(DEFAULT_BUDGET_BYTES), "default"
    return parse_size(raw), ENV_BUDGET


def blocks_per_epoch(problem: Problem) -> int:
    """Constraint blocks (entries of :class:`~tolsynth.synth.rows.Rows`) per epoch of the
    problem's requirements: a circular position tolerance 1, a square one 2 (one per axis),
    velocity, tilt and azimuth 1 each."""
    tol = problem.tolerance
    d = 2 if tol.kind == "square" else 1
    return d + sum(x is not None for x in (tol.velocity_mps, tol.tilt_rad, tol.azimuth_rad))


def rows_per_epoch(problem: Problem) -> int:
    """Rows per epoch of the problem's requirements (position 2, velocity 2, tilt 2,
    azimuth 1)."""
    tol = problem.tolerance
    d = 2
    d += 2 if tol.velocity_mps is not None else 0
    d += 2 if tol.tilt_rad is not None else 0
    d += 1 if tol.azimuth_rad is not None else 0
    return d


def _csv_samples(path: Path, horizon_s: float | None) -> tuple[int, int]:
    """(samples, samples up to the horizon) of a CSV file from its size and first rows."""
    size = path.stat().st_size
    with path.open("rb") as fh:
        head = fh.read(_CSV_SAMPLE_BYTES)
    lines = head.splitlines()
    body = lines[1:-1] if len(head) == _CSV_SAMPLE_BYTES else lines[1:]
    body = [b for b in body if b.strip()]
    if not body:
        return 1, 1
    per_row = max(1.0, sum(len(b) + 1 for b in body) / len(body))
    samples = max(1, round((size - len(lines[0]) - 1) / per_row))
    try:
        t0, t1 = (float(b.split(b",", 1)[0]) for b in body[:2])
        dt = t1 - t0
    except (ValueError, IndexError):
        dt = 0.0
    if horizon_s is None or dt <= 0:
        return samples, samples
    return samples, min(samples, int(horizon_s / dt) + 1)


def _file_samples(problem: Problem) -> tuple[int, int, int]:
    """(flights, samples, epochs up to the horizon) of a file set; Parquet from its metadata
    (whole flights: an upper bound where the horizon is shorter), CSV from its size."""
    from tolsynth.core.trajset import list_flights

    refs = list_flights([str(f) for f in problem.trajectories.files])
    samples = epochs = 0
    rows_of: dict[str, Any] = {}
    for r in refs:
        p = Path(r.path)
        if p.suffix.lower() == ".parquet":
            if r.path not in rows_of:
                import pyarrow.parquet as pq

                rows_of[r.path] = pq.ParquetFile(r.path).metadata
            md = rows_of[r.path]
            groups = r.row_groups or range(md.num_row_groups)
            n = int(sum(md.row_group(g).num_rows for g in groups))
            samples, epochs = samples + n, epochs + n
        else:
            n, h = _csv_samples(p, problem.tolerance.horizon_s)
            samples, epochs = samples + n, epochs + h
    return len(refs), samples, epochs


def estimate_in_memory(problem: Problem) -> MemoryEstimate:
    """The estimated peak resident memory of solving ``problem`` in memory (module
    docstring); reads nothing but file sizes, the first rows of CSV files and Parquet
    metadata."""
    ts, tol = problem.trajectories, problem.tolerance
    m = len(problem.model.parameters)
    if ts.synthetic:
        n = int(ts.count or 1)
        dur, dt = float(ts.duration_s or 0.0), float(ts.dt_s)
        per = int(dur / dt) + 1
        cut = per if tol.horizon_s is None else min(per, int(tol.horizon_s / dt) + 1)
        samples, epochs = n * per, n * cut
    else:
        n, samples, epochs = _file_samples(problem)
    d = rows_per_epoch(problem)
    per_epoch = m * (MAP_BYTES_PER_PARAM + 8 * 1.1 * d) + MAP_BYTES_PER_EPOCH
    if problem.noise is not None:
        per_epoch += NOISE_BYTES_PER_EPOCH
    risk = getattr(problem, "risk", None)
    if risk is not None and (risk.support == "exact" or risk.discard):
        per_epoch += m * RISK_BYTES_PER_PARAM
    nbytes = BASE_BYTES + samples * TRAJ_BYTES_PER_SAMPLE + epochs * per_epoch
    return MemoryEstimate(n, int(samples), int(epochs), m, int(nbytes))


def _gb(x: float) -> str:
    """A size in GB (MB below 1 GB)."""
    return f"{x / 1e9:.3g} GB" if x >= 1e9 else f"{x / 1e6:.3g} MB"


def auto_compute(problem: Problem, budget: float | None = None, source: str = "default"
                 ) -> tuple[Problem, dict | None, str | None]:
    """The problem as it is solved: one without [compute] whose in-memory estimate exceeds
    ``budget`` [bytes] (None: :func:`memory_budget`) gets ``[compute] engine = "local"``
    (streamed, memory of one chunk), random errors ([noise]) included. Returns (problem,
    summary.json ``compute.auto`` record or None, the console line or None). The joint box
    of constant and random tolerances ([box] noise sources) is solved in memory only: such
    a problem stays in memory, with a warning line."""
    if problem.compute is not None:
        return problem, None, None
    if budget is None:
        budget, source = memory_budget()
    est = estimate_in_memory(problem)
    if est.nbytes <= budget:
        return problem, None, None
    head = (f"memory: {est.flights} flights × {est.epochs_per_flight} epochs need "
            f"~{_gb(est.nbytes)} in memory (budget {_gb(budget)}"
            f"{', ' + ENV_BUDGET if source == ENV_BUDGET else ''})")
    if problem.noise_box is not None:
        return problem, None, (f"{head}; the joint box ([box] noise sources) is solved in "
                               "memory only: solving in memory anyway")
    record = {"reason": "memory budget", "estimated_in_memory_bytes": est.nbytes,
              "budget_bytes": budget, "budget_source": source, "epochs": est.epochs,
              "samples": est.samples, "parameters": est.parameters}
    persist, where = _local_persist(problem, est)
    record |= where
    kept = ("the chunks kept in files on the local disk" if persist == "disk" else
            "the maps made again every pass")
    line = f"{head}; solving streamed on the local engine, {kept} (set [compute] to choose)"
    return replace(problem, compute=ComputeSpec(engine="local", persist=persist)), record, line


def spill_bytes_estimate(problem: Problem, est: MemoryEstimate | None = None) -> float:
    """Bytes the chunks' files take with ``persist = "disk"``
    (:attr:`tolsynth.compute.source.Chunk.spill_bytes`) [bytes]: per epoch up to the horizon
    16 (time, flight) + 8·m·F rows (2 with position tolerances only, else 7) + 16 per
    constraint block (its flight and σ₁) and, with [noise], 8 per random σ kind (the
    position, and at a confidence level every other requirement kind) + the rows themselves
    (8·m·requirement rows + 25 per block: they are not made again from the maps).
    Position-only circular, m = 21: 368 bytes. ``est`` the problem's
    :func:`estimate_in_memory` (None: made here)."""
    est = estimate_in_memory(problem) if est is None else est
    tol = problem.tolerance
    m, blocks = float(est.parameters), float(blocks_per_epoch(problem))
    others = sum(x is not None for x in (tol.velocity_mps, tol.tilt_rad, tol.azimuth_rad))
    per = 16.0 + 8.0 * m * (7 if others else 2) + 16.0 * blocks
    if problem.noise is not None:
        kinds = 1 + (others if tol.confidence is not None else 0)
        per += 8.0 * kinds + 8.0 * m * rows_per_epoch(problem) + 25.0 * blocks
    return float(est.epochs) * per


def _local_persist(problem: Problem, est: MemoryEstimate) -> tuple[str | bool, dict[str, Any]]:
    """Where the automatically streamed local engine keeps its chunks between passes:
    ``"disk"`` (each chunk made once, mapped read-only from a file in the temp dir: the
    checks after the scan read it instead of making the maps again — 1 000 flight-hours
    with [risk]: 4 passes of ~70 s each became one) when the chunks' files
    (:func:`spill_bytes_estimate`) fit in half of the temp dir's free
    space, else False; and the record of that choice (``persist``,
    ``estimated_spill_bytes``, ``disk_free_bytes``)."""
    import shutil
    import tempfile

    from tolsynth.compute.persistchoice import PERSIST_DISK_SHARE

    need = spill_bytes_estimate(problem, est)
    free = shutil.disk_usage(tempfile.gettempdir()).free
    persist: str | bool = "disk" if need <= PERSIST_DISK_SHARE * free else False
    return persist, {"persist": persist, "estimated_spill_bytes": int(need),
                     "disk_free_bytes": int(free)}

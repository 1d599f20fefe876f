"""The problem-file schema and the frozen specs one table each parses into.

:data:`SCHEMA` lists the keys each table accepts; the limits below (:data:`MAX_SI`,
:data:`RADIUS_RANGE_M`, :data:`MAX_WEIGHT`) and the choices (:data:`STEPS`,
:data:`EQUATIONS`, :data:`KINDS`, :data:`ENGINES`) are what the parsers of
:mod:`tolsynth.app.problemparse` check against. The spec dataclasses hold SI numbers and
resolved paths only; :class:`tolsynth.app.problem.Problem` gathers them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tolsynth.core import noise as noise_keys
from tolsynth.core.errormodel import ErrorModel
from tolsynth.synth.objectives import objective_names
from tolsynth.synth.requirements import interpolate_tolerance

__all__ = [
    "SCHEMA", "MAX_SI", "MAX_SI_TEXT", "RADIUS_RANGE_M", "MAX_WEIGHT", "STEPS", "EQUATIONS",
    "KINDS", "OBJECTIVES", "ENGINES", "TrajectorySpec", "ModelSpec", "ToleranceSpec",
    "BoxSpec", "WorstCaseSpec", "TightenSpec", "OutputSpec", "ComputeSpec", "RiskSpec",
]


# ----------------------------------------------------------------------------- schema

#: table → allowed keys (``None`` at top level = a table).
SCHEMA: dict[str, tuple[str, ...]] = {
    "": ("title", "description", "trajectories", "model", "tolerance", "ball", "box",
         "worst_case", "ellipsoid", "output", "tighten", "noise", "compute", "risk"),
    "trajectories": ("files", "synthetic"),
    "trajectories.synthetic": ("count", "seed", "duration_s", "dt_s", "profile"),
    "model": ("parameters", "alignment", "step", "equations"),
    "tolerance": ("kind", "radius_m", "horizon_s", "stride_s", "radius_table", "velocity_mps",
                  "tilt_arcsec", "azimuth_arcmin", "confidence"),
    "ball": ("cross_check",),
    "box": ("objective", "shape", "caps", "floors", "weights", "groups", "fixed"),
    "worst_case": ("spec",),
    "tighten": ("spec", "keep", "weights", "groups"),
    "ellipsoid": (),
    "output": ("dir", "plots", "report", "verify"),
    "noise": noise_keys.KEYS,
    "compute": ("engine", "scheduler", "workers", "persist", "chunk_flights", "memory_epochs",
                "candidates_per_flight", "timeout_s"),
    "risk": ("beta", "epsilon_target", "max_flights", "discard", "support"),
}

#: Largest plausible |value| of a spec-like quantity per dimension (SI): beyond these a
#: tolerance is not an instrument error but a typo (1e300 deg/h) and is refused.
MAX_SI: dict[str, float] = {"rate": 1.0, "acceleration": 100.0, "ratio": 1.0,
                            "angle": math.pi, "rate_per_g": 1.0}
MAX_SI_TEXT = {"rate": "1 rad/s (≈ 2·10⁵ deg/h)", "acceleration": "100 m/s^2 (≈ 10 g)",
               "ratio": "1 (100 %)", "angle": "pi rad (180 deg)",
               "rate_per_g": "1 rad/s/(m/s^2)"}
#: Accepted range of the tolerance radius R [m]: from 1 mm to half the Earth's circumference
#: (no horizontal position error can be larger).
RADIUS_RANGE_M = (1e-3, 2.0e7)
#: Largest log-volume weight accepted.
MAX_WEIGHT = 1e6

STEPS = ("increments", "heun", "euler")
EQUATIONS = ("complete", "paper", "corrected", "printed")
KINDS = ("circular", "square")
#: Box objective names at import (the registry, :func:`objective_names`, is read when parsing).
OBJECTIVES = objective_names()
ENGINES = ("local", "dask")


# ----------------------------------------------------------------------------- dataclasses

@dataclass(frozen=True)
class TrajectorySpec:
    """[trajectories]: resolved files or a synthetic set.

    Attributes
    ----------
    files
        Absolute paths (sorted per glob); empty for a synthetic set.
    count
        Synthetic: number of flights.
    seed
        Synthetic: seed of the set (flight k: ``SeedSequence(seed, spawn_key=(k,))``).
    duration_s
        Synthetic: length of each flight, in s.
    dt_s
        Synthetic: sampling interval, in s.
    profile
        Synthetic: mission profile (:class:`tolsynth.sim.profiles.Profile`, frozen and
        hashable); None = the ``default`` profile.
    """

    files: tuple[Path, ...] = ()
    count: int | None = None
    seed: int | None = None
    duration_s: float | None = None
    dt_s: float = 1.0
    profile: Any = None

    @property
    def synthetic(self) -> bool:
        """True when the flights are generated ([trajectories.synthetic]), not read from files."""
        return not self.files


@dataclass(frozen=True)
class ModelSpec:
    """[model]: the instrument-error model z and how the maps are computed.

    Attributes
    ----------
    parameters
        Parameter names of z, in order (paper order for the named models).
    label
        The model's name (``'standard21'`` …) or None for a list of names.
    alignment
        ``'ground'`` (self-alignment at rest from the corrupted sensors) or ``'none'``.
    step
        Integration of the error equations: ``'increments'``, ``'heun'`` or ``'euler'``.
    equations
        ``'complete'``, ``'paper'``, ``'corrected'`` or ``'printed'``.
    """

    parameters: tuple[str, ...]
    label: str | None = None
    alignment: str = "ground"
    step: str = "increments"
    equations: str = "complete"

    def error_model(self) -> ErrorModel:
        """The error model of the listed parameters.

        Returns
        -------
        ErrorModel
            A new model with ``parameters`` and ``label``.
        """
        return ErrorModel(self.parameters, label=self.label)


@dataclass(frozen=True)
class ToleranceSpec:
    """[tolerance]: R (or R(t)), horizon, stride and the optional extra tolerances (SI).

    Attributes
    ----------
    kind
        ``'circular'`` (‖Δr‖ ≤ R) or ``'square'`` (|Δr₁|, |Δr₂| ≤ R).
    radius_m
        R, in m (None with a ``radius_table`` only).
    horizon_s
        Epochs 0 < t ≤ horizon are constrained, in s (None: the whole flight).
    stride_s
        Spacing of the epochs the constraints are generated on, in s (falsy: every epoch).
    radius_table
        ``((t_s, R_m), ...)`` with increasing t: R(t) linear in between, constant outside.
    velocity_mps
        Optional ‖ΔV‖ ≤ value, in m/s.
    tilt_rad
        Optional ‖(α₁, α₂)‖ ≤ value, in rad.
    azimuth_rad
        Optional |β₃| ≤ value, in rad.
    confidence
        p of a guarantee at a confidence level with random errors ([noise]), or None.
    """

    kind: str
    radius_m: float | None
    horizon_s: float | None
    stride_s: float
    radius_table: tuple[tuple[float, float], ...] = ()
    velocity_mps: float | None = None
    tilt_rad: float | None = None
    azimuth_rad: float | None = None
    confidence: float | None = None

    def radius_at(self, t_s: float) -> float:
        """The tolerance radius R(t).

        Parameters
        ----------
        t_s
            Time from the start of the flight, in s.

        Returns
        -------
        float
            R(t), in m (``radius_m`` without a table).
        """
        if not self.radius_table:
            assert self.radius_m is not None
            return self.radius_m
        return float(interpolate_tolerance(self.radius_table, t_s))


@dataclass(frozen=True)
class BoxSpec:
    """[box]: box synthesis options; all values SI and per parameter name (groups expanded).

    Attributes
    ----------
    objectives
        One box per objective name (``'uniform'``, ``'logvolume'`` …).
    shape
        Reference half-widths w of ``uniform`` (h = t·w); empty: the paper's cube.
    caps
        Upper bounds h_j ≤ cap_j (the validity limits always apply).
    floors
        Lower bounds h_j ≥ floor_j.
    weights
        Log-volume weights w_j (absent: 1).
    groups
        Tuples of parameter names with one common half-width (singletons dropped).
    fixed
        Known half-widths, not optimised.
    """

    objectives: tuple[str, ...] = ("uniform",)
    shape: dict[str, float] = field(default_factory=dict)
    caps: dict[str, float] = field(default_factory=dict)
    floors: dict[str, float] = field(default_factory=dict)
    weights: dict[str, float] = field(default_factory=dict)
    groups: tuple[tuple[str, ...], ...] = ()
    fixed: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class WorstCaseSpec:
    """[worst_case]: the spec whose worst error is computed exactly.

    Attributes
    ----------
    spec
        {parameter: half-width of the spec box}, SI, every parameter of the model.
    """

    spec: dict[str, float]


@dataclass(frozen=True)
class TightenSpec:
    """[tighten]: the smallest tightening of a spec that meets the requirement.

    That is the largest log-volume box with every half-width ≤ its spec value.

    Attributes
    ----------
    spec
        {parameter: spec half-width}, SI, every parameter of the model.
    keep
        Parameters held at their spec value.
    weights
        Log-volume weights (absent: 1).
    groups
        Tied half-widths (as in [box]).
    """

    spec: dict[str, float]
    keep: tuple[str, ...] = ()
    weights: dict[str, float] = field(default_factory=dict)
    groups: tuple[tuple[str, ...], ...] = ()


@dataclass(frozen=True)
class OutputSpec:
    """[output]: the output directory and which optional outputs to write.

    Attributes
    ----------
    dir
        Output directory (resolved against the problem file).
    plots
        Write the PNG figures.
    report
        Write ``report.html``.
    verify
        Fly the extreme points and worst combinations through the nonlinear INS.
    """

    dir: Path
    plots: bool = True
    report: bool = True
    verify: bool = True


@dataclass(frozen=True)
class ComputeSpec:
    """[compute]: where the per-chunk reductions run (:mod:`tolsynth.compute`).

    ``engine`` 'local' | 'dask'; ``scheduler`` 'tcp://host:port' of a running Dask
    scheduler (dask; None: a LocalCluster of ``workers`` processes started and closed by
    the run); ``persist`` keep each chunk's maps where they were made between rounds
    (None: local False, dask "auto"; "disk": in a mapped file on that process's local disk;
    "auto": in the workers' memory when the whole set fits in half their memory limit, else
    "disk");
    ``chunk_flights`` flights per chunk (task);
    ``memory_epochs`` up to this many epochs the whole map set is held (the in-memory
    solve); ``candidates_per_flight`` candidate epochs per flight and score;
    ``timeout_s`` how long to try to reach the scheduler.
    """

    engine: str = "local"
    scheduler: str | None = None
    workers: int = 2
    persist: bool | str | None = None
    chunk_flights: int = 8
    memory_epochs: int = 0
    candidates_per_flight: int = 4
    timeout_s: float = 10.0


@dataclass(frozen=True)
class RiskSpec:
    """[risk]: out-of-sample risk certificates (:mod:`tolsynth.synth.risk`).

    Attributes
    ----------
    beta
        The confidence parameter β (the certificate holds with confidence 1 − β).
    epsilon_target
        Draw synthetic flights in batches until every result's ε ≤ it (None: solve once).
    max_flights
        The most flights that loop may draw.
    discard
        q flights removed from each ball/box result by sampling-and-discarding (reported
        apart; the main results keep every flight).
    support
        ``'exact'`` (re-solve without each binding flight) or ``'bound'`` (count the
        binding flights: an upper bound, no re-solves).
    """

    beta: float = 1e-6
    epsilon_target: float | None = None
    max_flights: int | None = None
    discard: int = 0
    support: str = "exact"

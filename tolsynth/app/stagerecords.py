"""The records the stages of :func:`tolsynth.app.pipeline.run` share: the context every
stage sees, the flights-and-maps record, and the summary.json record of a combination flown
through the nonlinear INS."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from tolsynth.app.problem import Problem
from tolsynth.app.runrecord import Clock
from tolsynth.core.errormodel import ErrorModel

if TYPE_CHECKING:
    from tolsynth.core.maps import MapSet
    from tolsynth.synth.requirements import Reqs


@dataclass
class _Context:
    """What every stage sees: the problem, where to write, the effective [output] flags."""

    problem: Problem
    out: Path
    quiet: bool
    plots: bool
    report: bool
    verify: bool
    model: ErrorModel
    clock: Clock = field(default_factory=Clock)


@dataclass
class _Data:
    """Flights and maps: ``cut`` the flights up to the horizon, ``maps`` one per flight,
    ``mapset``/``reqs`` on the stride grid, ``mapset_all``/``reqs_all`` every epoch."""

    trajs: list
    cut: list
    maps: list
    mapset: MapSet
    reqs: Reqs
    mapset_all: MapSet
    reqs_all: Reqs
    #: Random errors ([noise]): :class:`tolsynth.app.noisestage.NoiseData` or None.
    noise: Any = None

    @property
    def strided(self) -> bool:
        return self.mapset_all is not self.mapset


def _flown_record(tname: str, lin: np.ndarray, ins_err: np.ndarray, drift0: float, traj
                  ) -> dict:
    """summary.json ``verify[label]`` of one combination flown through the INS."""
    return {"trajectory": tname,
            "linear_max_m": float(lin.max()),
            "ins_max_m": float(np.max(ins_err)),
            "ins_at_horizon_m": float(ins_err[-1]),
            "ins_zero_error_drift_m": drift0,
            "ins_imu_dt_s": float(np.median(np.diff(traj.time))),
            "linear_at_horizon_m": float(lin[-1]),
            "relative_difference_max": float(
                (np.max(ins_err) - lin.max()) / max(lin.max(), 1e-30))}

"""What a solve records and touches besides its numbers: the files it reads
(:func:`problem_inputs`) and writes (:data:`SOLVE_OUTPUTS`, :func:`answer_outputs`; the
safe-output contract of :mod:`tolsynth.outputs`), the wall-clock timings of its steps
(:class:`Clock`), the versions of the numerical stack (:func:`versions`) and JSON-safe
values for summary.json (:func:`jsonable`).
"""

from __future__ import annotations

import platform
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from tolsynth.app import noisestage
from tolsynth.app.problem import Problem
from tolsynth.app.tasks import plan_tasks

__all__ = ["Clock", "versions", "jsonable", "SOLVE_OUTPUTS", "answer_outputs",
           "problem_inputs"]


class Clock:
    """Wall-clock timings of named steps [s]."""

    def __init__(self) -> None:
        self.timings: dict[str, float] = {}

    @contextmanager
    def step(self, name: str) -> Iterator[None]:
        """Time the ``with`` block, added to ``timings[name]`` (rounded to 0.1 ms)."""
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.timings[name] = round(self.timings.get(name, 0.0) + time.perf_counter() - t0, 4)


def versions() -> dict[str, str]:
    """Versions of tolsynth and of the numerical stack (recorded in summary.json).

    Returns
    -------
    dict of str to str
        ``python`` and each of tolsynth, numpy, scipy, cvxpy, clarabel, pandas,
        matplotlib (``'unknown'`` when not found).
    """
    out = {"python": platform.python_version()}
    for mod in ("tolsynth", "numpy", "scipy", "cvxpy", "clarabel", "pandas", "matplotlib"):
        try:
            from importlib.metadata import version

            out[mod] = version(mod)
        except Exception:
            try:
                out[mod] = str(__import__(mod).__version__)
            except Exception:
                out[mod] = "0.1.0" if mod == "tolsynth" else "unknown"
    return out


def jsonable(x: Any) -> Any:
    """``x`` with numpy scalars and arrays, tuples and paths made plain JSON values
    (dict keys as strings; a non-finite float as None)."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, np.bool_ | bool):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, float | np.floating):
        return float(x) if np.isfinite(x) else None
    if isinstance(x, Path):
        return str(x)
    return x


#: Files `tolsynth solve` writes (PNG names as in
#: :func:`tolsynth.app.figures.make_plots`).
SOLVE_OUTPUTS = ("summary.json", "tolerances.csv", "tolerances.xlsx", "problem.toml",
                 "report.html", "error_vs_time.png", "cylinders.png", "projection.png",
                 "radii.png", "sources.png", "tolerances.png")
SOLVE_OUTPUTS += noisestage.NOISE_OUTPUTS          # random errors


def answer_outputs(problem: Problem) -> tuple[str, ...]:
    """The engineer's tables a solve of ``problem`` writes besides :data:`SOLVE_OUTPUTS`:
    ``tolerances_<result>.csv`` per box result (and ``tighten``), ``ranking.csv``."""
    names = [f"tolerances_{t.name}.csv" for t in plan_tasks(problem) if t.kind == "box"]
    if problem.worst_case is not None or problem.tighten is not None:
        names.append("ranking.csv")
    return tuple(names)


def problem_inputs(problem: Problem) -> list[Path]:
    """Every file a problem reads: the problem file itself, its trajectory files and its
    spec sheets."""
    src = Path(problem.source)
    files = [src] if problem.source and not problem.source.startswith("<") else []
    return files + list(problem.trajectories.files) + list(problem.spec_sheets)

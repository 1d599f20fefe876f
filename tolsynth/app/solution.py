"""The Python entry point: :func:`solve` a problem and get a typed :class:`Solution`.

    >>> import tolsynth
    >>> sol = tolsynth.solve("problems/demo.toml")          # nothing written
    >>> sol.worst_case.meets_tolerance, sol.box_logvolume.halfwidth_nav
    >>> sol.to_frame()                                       # one row per parameter
    >>> sol.write("out/demo")                                # exactly what `tolsynth solve` writes

:func:`solve` runs the same pipeline as ``tolsynth solve`` (:func:`tolsynth.app.pipeline.
run_with_results`); without ``out`` it solves into a temporary directory and keeps the files
in memory, so :meth:`Solution.write` later writes exactly the files the CLI writes.
"""

from __future__ import annotations

import html
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from tolsynth.app import pipeline, runrecord
from tolsynth.app.console import format_summary
from tolsynth.app.problem import Problem, load_problem
from tolsynth.outputs import MANIFEST, OutputDir
from tolsynth.synth.verdicts import Verdict, verdicts

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["solve", "Solution", "SummaryDict", "ENGINES"]

#: Values of ``solve(engine=...)``: None keeps the problem's [compute] table.
ENGINES = (None, "local", "dask")
#: Most lines of ``repr(Solution)``.
REPR_LINES = 40


class SummaryDict(dict):
    """summary.json as a dict (``sol.summary["ball"]["radius"]``); calling it gives the
    console digest of ``tolsynth solve`` (:func:`tolsynth.app.console.format_summary`)."""

    def __call__(self) -> str:
        return format_summary(self)


def solve(problem: str | Path | Problem | Mapping[str, Any], out: str | Path | None = None, *,
          engine: str | None = None, progress: bool = False, plots: bool | None = None,
          report: bool | None = None, verify: bool | None = None) -> Solution:
    """Solve a problem (a problem file, a :class:`Problem` or its TOML content as a dict).

    Parameters
    ----------
    problem
        Path of a problem TOML file, a :class:`Problem` (e.g. from :func:`load_problem`
        and its ``with_spec``/``with_tolerance`` helpers) or a dict of TOML content.
    out
        Output directory: the files of ``tolsynth solve`` are written there (safely, as by
        the CLI). None: nothing is written; the files are kept for :meth:`Solution.write`.
    engine
        None (the problem's [compute] table), ``"local"`` or ``"dask"``: the compute engine
        of a streamed solve (overrides [compute] engine).
    progress
        Show progress bars on stderr.
    plots, report, verify
        Override the problem's [output] flags when not None (as ``--no-plots`` …).

    Returns
    -------
    Solution
        The summary, the result objects and the verdicts. Bad input raises
        :class:`~tolsynth.errors.InputError` (one line), a solver failure
        :class:`~tolsynth.errors.SolverError`.
    """
    prob = _as_problem(problem)
    if engine is not None:
        if engine not in ENGINES:
            from tolsynth.errors import ProblemError

            raise ProblemError(f"{prob.source}: solve(engine=...) must be one of 'local', "
                               f"'dask' or None, got {engine!r}")
        prob = prob.with_compute(engine=engine)
    flags = {"plots": plots, "report": report, "verify": verify}
    if out is not None:
        summary, results = pipeline.run_with_results(prob, out, quiet=not progress, **flags)
        return Solution(prob, SummaryDict(summary), results, _read_files(Path(out)), Path(out))
    with tempfile.TemporaryDirectory(prefix="tolsynth-solve-") as tmp:
        where = Path(tmp) / "result"
        summary, results = pipeline.run_with_results(prob, where, quiet=not progress, **flags)
        files = _read_files(where)
    return Solution(prob, SummaryDict(summary), results, files, None)


def _as_problem(problem: str | Path | Problem | Mapping[str, Any]) -> Problem:
    if isinstance(problem, Problem):
        return problem
    if isinstance(problem, Mapping):
        return Problem.from_dict(problem, source="<dict>")
    if isinstance(problem, str | Path):
        return load_problem(problem)
    from tolsynth.errors import InputError

    raise InputError(f"solve: problem must be a path, a Problem or a dict, got "
                     f"{type(problem).__name__}")


def _read_files(directory: Path) -> dict[str, bytes]:
    """Every file of a result directory (relative POSIX name → bytes), without the manifest."""
    return {p.relative_to(directory).as_posix(): p.read_bytes()
            for p in sorted(directory.rglob("*")) if p.is_file() and p.name != MANIFEST}


@dataclass(eq=False, repr=False)
class Solution:
    """What :func:`solve` returns (scipy ``OptimizeResult`` style).

    Further attributes (properties): ``ball``, ``boxes`` (objective → result; also
    ``box_uniform`` … by name), ``worst_case``, ``tighten``, ``ellipsoid`` (None when not
    asked for), ``joint_box`` and ``risk`` (summary entries or None), ``verdicts``,
    ``success``, ``status``, ``message``.

    Attributes
    ----------
    problem
        The solved :class:`Problem`.
    summary
        The summary.json dict (call it for the console text).
    results
        Result objects (:mod:`tolsynth.synth.results`) by summary key.
    files
        The output files (name → bytes) that :meth:`write` writes.
    out
        Where they were written (None: not written).
    """

    problem: Problem
    summary: SummaryDict
    results: dict[str, Any]
    files: dict[str, bytes] = field(default_factory=dict)
    out: Path | None = None

    def __getattr__(self, name: str) -> Any:
        results = self.__dict__.get("results") or {}
        if name in results:
            return results[name]
        raise AttributeError(f"{type(self).__name__!r} has no attribute {name!r} (results: "
                             f"{', '.join(results) or 'none'})")

    def __dir__(self) -> list[str]:
        return sorted(set(super().__dir__()) | set(self.results))

    @property
    def ball(self) -> Any:
        """:class:`~tolsynth.synth.results.BallResult` or None."""
        return self.results.get("ball")

    @property
    def boxes(self) -> dict[str, Any]:
        """Box results by objective (``uniform``, ``logvolume``, …), without ``tighten``."""
        return {r.objective: r for n, r in self.results.items()
                if r.kind == "box" and n != "tighten"}

    @property
    def worst_case(self) -> Any:
        """:class:`~tolsynth.synth.results.WorstCaseResult` or None."""
        return self.results.get("worst_case")

    @property
    def tighten(self) -> Any:
        """:class:`~tolsynth.synth.tighten.TightenResult` or None."""
        return self.results.get("tighten")

    @property
    def ellipsoid(self) -> Any:
        """:class:`~tolsynth.synth.results.EllipsoidResult` or None."""
        return self.results.get("ellipsoid")

    @property
    def joint_box(self) -> dict | None:
        """summary.json ``joint_box`` (random and constant errors together) or None."""
        return self.summary.get("joint_box")

    @property
    def risk(self) -> dict | None:
        """summary.json ``risk`` (out-of-sample certificates, [risk]) or None."""
        return self.summary.get("risk")

    @property
    def verdicts(self) -> list[Verdict]:
        """One :class:`~tolsynth.synth.verdicts.Verdict` per result, from the certificates."""
        return verdicts(self.summary)

    @property
    def success(self) -> bool:
        """True when every result is guaranteed and the spec meets the tolerance."""
        v = self.verdicts
        return bool(v) and all(x.ok for x in v)

    @property
    def status(self) -> int:
        """0 every verdict holds; 1 at least one result is not proved (see ``message``)."""
        return 0 if self.success else 1

    @property
    def message(self) -> str:
        """One line: what holds or which verdicts fail."""
        if self.success:
            return "every result is guaranteed (and the spec meets the tolerance)"
        bad = [v for v in self.verdicts if not v.ok]
        if not bad:
            return "nothing was certified"
        return "not proved: " + "; ".join(f"{v.name}: {v.text.split(':')[0]}" for v in bad)

    def summary_text(self) -> str:
        """The console digest of ``tolsynth solve`` (= ``self.summary()``).

        Returns
        -------
        str
            The lines ``tolsynth solve`` prints: headline answers, verdicts, tolerances.
        """
        return format_summary(self.summary)

    def to_frame(self) -> pd.DataFrame:
        """One row per parameter: the spec (if any) and every result's tolerance, in
        navigation units (``*_nav``, unit in ``nav_unit``) and SI (``*_si``, ``si_unit``).

        Returns
        -------
        pandas.DataFrame
            m rows (one per parameter, in model order); columns ``parameter``, ``group``,
            ``si_unit``, ``nav_unit``, ``spec_si``/``spec_nav`` and per result its vector,
            e.g. ``ball_tangent_si``, ``box_uniform_halfwidth_nav``.
        """
        from tolsynth.app.solutionframe import solution_frame

        return solution_frame(self.problem, self.results)

    def write(self, directory: str | Path) -> Path:
        """Write the files of ``tolsynth solve`` into a directory (checked and swapped in
        safely, as by the CLI: :class:`tolsynth.outputs.OutputDir`).

        Parameters
        ----------
        directory
            The output directory (created; an existing one must hold tolsynth's files).

        Returns
        -------
        pathlib.Path
            The directory written.
        """
        prob = self.problem
        target = OutputDir(directory, command="solve", inputs=runrecord.problem_inputs(prob),
                           expected=runrecord.SOLVE_OUTPUTS + runrecord.answer_outputs(prob),
                           marker="summary.json")
        target.check()
        stage = target.stage()
        try:
            for name, data in self.files.items():
                path = stage / name
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_bytes(data)
        except BaseException:
            target.abort()
            raise
        target.commit()
        return Path(directory)

    def __repr__(self) -> str:
        p = self.summary.get("problem", {})
        lines = [f"Solution: {p.get('title', self.problem.title)}",
                 f"  {p.get('n_trajectories')} flights, {p.get('n_epochs')} epochs, "
                 f"{len(p.get('model', []))} parameters; success={self.success}"]
        lines += [f"  {v.line()}" for v in self.verdicts]
        lines.append(f"  results: {', '.join(self.results) or 'none'}"
                     + (f"; written to {self.out}" if self.out is not None else ""))
        if len(lines) > REPR_LINES:
            lines = lines[:REPR_LINES - 1] + [f"  … {len(lines) - REPR_LINES + 1} more lines"]
        return "\n".join(lines)

    def _repr_html_(self) -> str:
        esc = html.escape
        rows = "".join(f"<tr><td>{esc(v.name)}</td><td>{'✔' if v.ok else '✘'}</td>"
                       f"<td>{esc(v.text)}</td></tr>" for v in self.verdicts)
        frame = self.to_frame()
        cols = ["parameter", "nav_unit"] + [c for c in frame.columns if c.endswith("_nav")]
        return (f"<div><b>{esc(self.problem.title)}</b> — {esc(self.message)}"
                f"<table><tr><th>result</th><th>ok</th><th>verdict</th></tr>{rows}</table>"
                + frame[cols].to_html(index=False, float_format=lambda x: f"{x:.4g}")
                + "</div>")

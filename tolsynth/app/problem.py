"""Problem files (TOML) → a validated, frozen :class:`Problem`.

All validation of problem files lives here (one place, like scipy's ``_linprog_util``): the
rest of the package receives SI numbers and resolved paths only. Every error is a
:class:`~tolsynth.errors.ProblemError` with ONE line naming the file and the key, e.g.::

    problems/x.toml: [tolerance] radius_m: must be > 0, got -5

Structure (one module per concept; this one is the public face and re-exports the names
importers use): :mod:`tolsynth.app.problemspec` — :data:`SCHEMA`, the limits and the frozen
spec dataclasses; :mod:`tolsynth.app.problemcheck` — ``Checker``, the validation helpers
(typed reads, one-line errors); :mod:`tolsynth.app.problemparse` — one parser per table
(``_parse_model`` [model], ``_parse_trajectories``, ``_parse_tolerance``, ``_parse_ball``,
``_parse_output``, ``_parse_compute``, ``_parse_risk``, ``_parse_noise``) and
``parse_problem_fields`` running them in order and checking across tables;
:mod:`tolsynth.app.problembox` — the spec-like tables [box], [worst_case], [tighten];
:mod:`tolsynth.app.problemhorizon` — the horizon against the flights' durations. A new table
is a key of :data:`SCHEMA`, a spec dataclass, a parser and one line in
``parse_problem_fields``. The demo problem (:data:`DEMO`) is the package file
``tolsynth/data/demo.toml``.

Layout of a problem file (every table except [trajectories] and [tolerance] is
optional)::

    title = "..."                                  # optional
    [trajectories]
    files = ["flights/*.csv"]                      # paths/globs relative to this file, or
    synthetic = {count = 12, seed = 1, duration_s = 3600, dt_s = 1.0}
    # optional: profile = "airliner"  or  {base = "airliner", bank_deg = [10, 20], ...}
    [model]
    parameters = "standard21"                      # a model name or a list of names (z)
    alignment = "ground"                           # "ground" | "none"
    step = "increments"                            # "increments" | "heun" | "euler"
    equations = "complete"                         # "complete" | "paper" (= "corrected") | "printed"
    [tolerance]
    kind = "circular"                              # ||dr_i|| <= R  |  "square": |dr_1|,|dr_2| <= R
    radius_m = 2000.0                              # R (or radius_table = [[t_s, R_m], ...])
    horizon_s = 3600.0                             # epochs 0 < t_i <= horizon
    stride_s = 10.0                                # keep every stride-th second
    velocity_mps = 5.0                             # optional ||dV_i|| <= ...
    tilt_arcsec = 60.0                             # optional |α_1|, |α_2| <= ...
    azimuth_arcmin = 10.0                          # optional |β_3| <= ...
    [ball]                                         # largest ball r = ρ*/max σ₁(N_i)
    [box]
    objective = ["uniform", "logvolume"]           # or one of them
    shape = {nu0 = "0.01 deg/h", df0 = "50 ug"}    # reference spec w (uniform: h = t w)
    caps = {Gamma_misalignment = "300 arcsec"}     # h_j <= cap_j
    floors = {nu0 = "0.001 deg/h"}                 # h_j >= floor_j
    weights = {nu0 = 2.0}                          # log-volume weights w_j (default 1)
    groups = ["nu0", ["Theta_12", "Theta_13"]]     # tied half-widths
    fixed = {df0_3 = "30 ug"}                      # known half-widths, not optimised
    [worst_case]
    spec = {nu0 = "0.01 deg/h", df0 = "50 ug", ...}   # max error of this spec box
    # spec = "navgrade_spec.csv"                  # or a spec sheet (parameter, value, unit)
    [tighten]                                      # smallest tightening of the spec
    keep = ["Gamma_scale"]                         # held at their spec value (optional)
    weights = {nu0 = 2.0}                          # log-volume weights (default 1)
    # spec = ...                                   # default: the [worst_case] spec
    [ellipsoid]
    [output]
    dir = "out/demo"                               # relative to this file
    plots = true
    report = true
    verify = true                                  # fly worst combinations (nonlinear INS)

Values "value unit" are parsed by :func:`tolsynth.core.units.parse_quantity` with the
parameter's dimension (``errormodel.CATALOGUE[name].dimension``); a bare number is SI.
Keys of spec-like tables are parameter names or groups (``nu0``, ``df0``, ``Gamma_scale``,
``Gamma_misalignment``, ``Theta_scale``, ``Theta_misalignment``, …); a group expands to
its members present in the model. A spec-like value (``[worst_case] spec``, ``[box]
shape/caps/floors/fixed``, ``[tighten] spec``) may instead be the path of a spec sheet
(``.csv``/``.xlsx``, columns ``parameter, value, unit``; :mod:`tolsynth.core.specsheet`),
relative to the problem file; its errors name the sheet, the row and the column.
"""

from __future__ import annotations

import copy
import os
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

from tolsynth.app.problemcheck import Checker
from tolsynth.app.problemhorizon import _file_duration as _file_duration
from tolsynth.app.problemhorizon import _flight_durations as _flight_durations
from tolsynth.app.problemparse import parse_problem_fields
from tolsynth.app.problemspec import ENGINES as ENGINES
from tolsynth.app.problemspec import EQUATIONS as EQUATIONS
from tolsynth.app.problemspec import KINDS as KINDS
from tolsynth.app.problemspec import MAX_SI as MAX_SI
from tolsynth.app.problemspec import MAX_SI_TEXT as MAX_SI_TEXT
from tolsynth.app.problemspec import MAX_WEIGHT as MAX_WEIGHT
from tolsynth.app.problemspec import OBJECTIVES as OBJECTIVES
from tolsynth.app.problemspec import RADIUS_RANGE_M as RADIUS_RANGE_M
from tolsynth.app.problemspec import (
    SCHEMA,
    BoxSpec,
    ComputeSpec,
    ModelSpec,
    OutputSpec,
    RiskSpec,
    TightenSpec,
    ToleranceSpec,
    TrajectorySpec,
    WorstCaseSpec,
)
from tolsynth.app.problemspec import STEPS as STEPS
from tolsynth.core.errormodel import ErrorModel
from tolsynth.errors import InputError, ProblemError, SizeError
from tolsynth.limits import MAX_PROBLEM_BYTES

__all__ = [
    "Problem", "TrajectorySpec", "ModelSpec", "ToleranceSpec", "BoxSpec", "WorstCaseSpec",
    "TightenSpec", "OutputSpec", "RiskSpec", "load_problem", "default_problem", "DEMO", "SCHEMA", "to_toml",
]

# ----------------------------------------------------------------------------- the demo

def _demo_data() -> dict[str, Any]:
    """The demo problem as parsed TOML: the package file ``tolsynth/data/demo.toml``."""
    text = resources.files("tolsynth").joinpath("data/demo.toml").read_text(encoding="utf-8")
    return tomllib.loads(text)


#: The embedded demo (``tolsynth/data/demo.toml``, = problems/demo.toml up to the [output]
#: dir): built-in synthetic flights, 21 parameters, 2 km at 1 h; ball, box (uniform +
#: log-volume), worst case of a navigation-grade spec and its tightening.
DEMO: dict[str, Any] = _demo_data()
#: The navigation-grade spec of the demo (its [worst_case] spec and [box] shape).
NAVGRADE_SPEC: dict[str, str] = dict(DEMO["worst_case"]["spec"])


# ----------------------------------------------------------------------------- the problem

@dataclass(frozen=True)
class Problem:
    """A validated problem (:meth:`from_dict`, :func:`load_problem`); SI numbers inside.

    Attributes
    ----------
    source
        Names the problem in messages (its file path, or e.g. ``'<problem>'``).
    title
        The problem's title.
    trajectories
        [trajectories]: files or a synthetic set.
    model
        [model]: parameters and map computation.
    tolerance
        [tolerance]: the navigation requirement.
    ball
        Solve the largest ball ([ball] present).
    ball_cross_check
        Also solve the free-centre ball by CVXPY as a check.
    box
        [box] options, or None.
    worst_case
        [worst_case] spec, or None.
    ellipsoid
        Solve the maximum-volume inscribed ellipsoid ([ellipsoid] present).
    output
        [output]: directory and optional outputs.
    data
        The normalised TOML content (``__repr__`` rebuilds the problem from it).
    base_dir
        Directory relative paths were resolved against.
    tighten
        [tighten] spec, or None.
    spec_sheets
        Spec sheets the problem read (inputs of the run).
    noise
        Random sensor errors ([noise], :class:`tolsynth.core.noise.NoiseModel`) or None.
    noise_box
        Noise sources named in [box] shape/caps/floors/fixed: {key: {source: SI}} or None.
    compute
        [compute]: where the reductions run, or None (in memory).
    risk
        [risk]: out-of-sample certificates, or None.
    """

    source: str
    title: str
    trajectories: TrajectorySpec
    model: ModelSpec
    tolerance: ToleranceSpec
    ball: bool
    ball_cross_check: bool
    box: BoxSpec | None
    worst_case: WorstCaseSpec | None
    ellipsoid: bool
    output: OutputSpec
    data: dict[str, Any] = field(repr=False, compare=False)
    base_dir: Path = field(default=Path("."), compare=False)
    tighten: TightenSpec | None = None
    spec_sheets: tuple[Path, ...] = field(default=(), compare=False)
    noise: Any = field(default=None, compare=False)
    noise_box: Any = field(default=None, compare=False)
    compute: ComputeSpec | None = None
    risk: RiskSpec | None = None

    def __repr__(self) -> str:
        return (f"Problem.from_dict({self.data!r}, source={self.source!r}, "
                f"base_dir={str(self.base_dir)!r})")

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], source: str = "<problem>",
                  base_dir: str | Path | None = None, *, check_files: bool = True) -> Problem:
        """Validate a problem given as a dict (the parsed TOML).

        Parameters
        ----------
        d
            The problem's tables and keys, as ``tomllib`` returns them.
        source
            Names the problem in error messages.
        base_dir
            Relative paths are resolved against it (default: the directory of ``source``
            if it is a ``.toml`` file, else the current directory).
        check_files
            False skips the horizon-vs-file-duration check (it reads the ``time_s`` column
            of every file).

        Returns
        -------
        Problem
            The validated problem (one-line ProblemError naming source and key otherwise).
        """
        if base_dir is None:
            sp = Path(source)
            base_dir = sp.parent if sp.suffix == ".toml" else Path(".")
        return cls(**parse_problem_fields(Checker(source, Path(base_dir)), d,
                                         check_files=check_files))

    def error_model(self) -> ErrorModel:
        """The problem's error model.

        Returns
        -------
        ErrorModel
            The model of ``[model]``, parameters in the order of z.
        """
        return self.model.error_model()

    def to_toml(self) -> str:
        """The problem as TOML text.

        Returns
        -------
        str
            TOML that round-trips through :func:`load_problem`.
        """
        return to_toml(self.data)

    def with_spec(self, scale: float) -> Problem:
        """A new problem with the [worst_case] spec and the [tighten] spec multiplied by
        a factor (units kept; a trade study of spec sheets ×0.5, ×2 …), re-validated.

        Parameters
        ----------
        scale
            Dimensionless factor applied to every spec value.

        Returns
        -------
        Problem
            A new, re-validated problem (one-line ProblemError on a bad key or value).
        """
        from tolsynth.app.problemedit import scaled_spec_data

        return self._revalidated(scaled_spec_data(self.data, scale, self.source))

    def with_tolerance(self, **changes: Any) -> Problem:
        """A new problem with [tolerance] keys changed (``radius_m``, ``horizon_s``,
        ``stride_s``, ``radius_table``, …; None removes a key; ``radius_m`` replaces a
        ``radius_table`` and the other way round), re-validated (one-line errors).

        Parameters
        ----------
        **changes
            [tolerance] keys and their new values, in the file's units (m, s).

        Returns
        -------
        Problem
            A new, re-validated problem (one-line ProblemError on a bad key or value).
        """
        from tolsynth.app.problemedit import changed_table_data

        data = changed_table_data(self.data, "tolerance", SCHEMA["tolerance"], changes,
                                  self.source, {"radius_m": "radius_table",
                                                "radius_table": "radius_m"})
        return self._revalidated(data)

    def with_flights(self, **changes: Any) -> Problem:
        """A new problem with [trajectories.synthetic] keys changed (``count``, ``seed``,
        ``duration_s``, ``dt_s``, ``profile``), re-validated; only for synthetic flights.

        Parameters
        ----------
        **changes
            [trajectories.synthetic] keys and their new values (durations in s).

        Returns
        -------
        Problem
            A new, re-validated problem (one-line ProblemError on a bad key or value).
        """
        from tolsynth.app.problemedit import changed_table_data

        if not self.trajectories.synthetic:
            raise ProblemError(f"{self.source}: with_flights: the flights are read from "
                               "files ([trajectories] files), not synthetic")
        traj = dict(self.data.get("trajectories") or {})
        syn = changed_table_data(traj, "synthetic", SCHEMA["trajectories.synthetic"],
                                 changes, self.source, label="trajectories.synthetic")
        return self._revalidated({**self.data, "trajectories": syn})

    def with_compute(self, **changes: Any) -> Problem:
        """A new problem with [compute] keys changed (``engine`` 'local' | 'dask',
        ``workers``, ``chunk_flights``, …; the table is added if missing), re-validated.

        Parameters
        ----------
        **changes
            [compute] keys and their new values.

        Returns
        -------
        Problem
            A new, re-validated problem (one-line ProblemError on a bad key or value).
        """
        from tolsynth.app.problemedit import changed_table_data

        return self._revalidated(changed_table_data(self.data, "compute", SCHEMA["compute"],
                                                    changes, self.source))

    def with_output(self, **changes: Any) -> Problem:
        """A new problem with [output] keys changed (``plots``, ``report``, ``verify``,
        ``dir``), re-validated.

        Parameters
        ----------
        **changes
            [output] keys and their new values.

        Returns
        -------
        Problem
            A new, re-validated problem (one-line ProblemError on a bad key or value).
        """
        from tolsynth.app.problemedit import changed_table_data

        return self._revalidated(changed_table_data(self.data, "output", SCHEMA["output"],
                                                    changes, self.source))

    def _revalidated(self, data: dict[str, Any]) -> Problem:
        """``data`` parsed as this problem's source (same base directory, spec sheets)."""
        new = Problem.from_dict(data, source=self.source, base_dir=self.base_dir)
        return replace(new, spec_sheets=self.spec_sheets)


def load_problem(path: str | Path, *, check_files: bool = True) -> Problem:
    """Read and validate a problem TOML file.

    Parameters
    ----------
    path
        The problem file; relative paths in it are resolved against its directory.
    check_files
        False skips the horizon-vs-file-duration check of trajectory files.

    Returns
    -------
    Problem
        The validated problem (one-line ProblemError naming file and key otherwise).
    """
    p = Path(path)
    src = str(path)
    if not p.is_file():
        raise ProblemError(f"{src}: problem file not found")
    try:
        with p.open("rb") as fh:
            # sized before parsing: junk of many MB would take a minute to be refused
            data = fh.read(MAX_PROBLEM_BYTES + 1)
            if len(data) > MAX_PROBLEM_BYTES:
                size = max(os.fstat(fh.fileno()).st_size, len(data))
                raise SizeError(f"{src}: problem file of {size:,} bytes exceeds the limit of "
                                f"{MAX_PROBLEM_BYTES:,} bytes (a problem file is a few KB; "
                                "list many trajectories with a glob in [trajectories] files)")
        d = tomllib.loads(data.decode("utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ProblemError(f"{src}: not valid TOML: {exc}") from None
    except RecursionError:
        raise ProblemError(f"{src}: not valid TOML: arrays or tables nested too deeply") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ProblemError(f"{src}: cannot read: {exc}") from None
    return Problem.from_dict(d, source=src, base_dir=p.parent, check_files=check_files)


def default_problem() -> Problem:
    """The embedded demo problem (12 synthetic 1-h flights, 21 parameters, 2 km at 1 h).

    Returns
    -------
    Problem
        The demo, its relative paths resolved against the current directory.
    """
    return Problem.from_dict(copy.deepcopy(DEMO), source="<demo>", base_dir=Path("."))


def to_toml(d: Mapping[str, Any]) -> str:
    """Minimal TOML writer for problem dicts (scalars, lists, inline tables, one level of tables).

    Parameters
    ----------
    d
        {key: value}: bool, int, float, str, list/tuple, dict (a dict at top level is a
        ``[table]``, deeper an inline table).

    Returns
    -------
    str
        The TOML text, top-level keys first, ending in a newline.

    Raises
    ------
    InputError
        A value of another type.
    """
    def val(x: Any) -> str:
        if isinstance(x, bool):
            return "true" if x else "false"
        if isinstance(x, int | float):
            return repr(x)
        if isinstance(x, str):
            return '"' + x.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(x, list | tuple):
            return "[" + ", ".join(val(e) for e in x) + "]"
        if isinstance(x, dict):
            return "{" + ", ".join(f"{_key(k)} = {val(e)}" for k, e in x.items()) + "}"
        raise InputError(f"cannot write {x!r} as TOML")

    lines = [f"{_key(k)} = {val(v)}" for k, v in d.items() if not isinstance(v, dict)]
    for k, v in d.items():
        if isinstance(v, dict):
            lines.append("")
            lines.append(f"[{_key(k)}]")
            lines.extend(f"{_key(kk)} = {val(vv)}" for kk, vv in v.items())
    return "\n".join(lines).lstrip("\n") + "\n"


def _key(k: str) -> str:
    return k if k.replace("_", "").replace("-", "").isalnum() else val_str(k)


def val_str(k: str) -> str:
    """A TOML basic string literal for ``k``."""
    return '"' + k.replace('"', '\\"') + '"'

"""``tolsynth import-traj``: another tool's trajectory → a contract trajectory CSV.

The source is read by the one reader registry (:mod:`tolsynth.core.readers`, kind
``"trajectory"``): CSV (``.csv``, ``.csv.gz``), Parquet, and — recognised by their headers —
gnss-ins-sim simulations (``ref_pos.csv`` or its directory) and pyins trajectories
(:mod:`tolsynth.core.toolformats`). Each *target* — a contract column (:data:`TARGETS`:
``time_s, lat_deg, lon_deg, alt_m, ve_mps, vn_mps, vu_mps, heading_deg, pitch_deg,
roll_deg``, the six optional IMU columns) or ``vd_mps`` (down velocity, stored as
``vu_mps = −vd_mps``) — is taken from the source column ``--columns target=source`` names, or
else from a source column of the target's own name, and converted from ``--units
target=unit`` (:data:`UNITS`; default the contract's unit). Time: ``--time s`` numbers
(seconds, or the ``time_s`` unit), ``--time iso`` ISO-8601 date-times (time zones honoured,
``Z`` or ``±hh:mm``; without a zone taken as UTC; all rows with or all without a zone) as
seconds from the first row; ``auto`` (default): numbers if every cell is one, else ISO.

The result is validated exactly like any trajectory file
(:func:`tolsynth.core.trajectory.trajectory_from_frame`: columns, time order, gaps, ranges,
radians, positions against velocities, :func:`~tolsynth.core.trajectory.check_plausible`)
and only then written, atomically, with the contract columns (plus the IMU columns when the
source has them), ``%.12g``; the output is refused before anything is read when it is an
input or a file tolsynth did not write (unless ``overwrite``), as for ``import-adsb``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from tolsynth.core import readers
from tolsynth.core.trajectory import (
    COLUMNS,
    FLOAT_FORMAT,
    IMU_COLUMNS,
    Trajectory,
    trajectory_from_frame,
)

if TYPE_CHECKING:               # pandas is imported where used (CLI start-up time)
    import pandas as pd
from tolsynth.errors import InputError, TrajectoryError

__all__ = ["TARGETS", "UNITS", "import_traj", "import_traj_to_csv", "parse_pairs",
           "ImportTrajReport"]

#: Targets of ``--columns``/``--units``: the contract columns, the IMU columns, ``vd_mps``.
TARGETS: tuple[str, ...] = COLUMNS + IMU_COLUMNS + ("vd_mps",)

_FT = 0.3048
_NMI = 1852.0
#: Dimension → {unit: factor to the contract unit}.
UNITS: dict[str, dict[str, float]] = {
    "time": {"s": 1.0, "sec": 1.0, "ms": 1e-3, "us": 1e-6, "min": 60.0, "h": 3600.0},
    "angle": {"deg": 1.0, "degrees": 1.0, "rad": 180.0 / np.pi, "radians": 180.0 / np.pi},
    "length": {"m": 1.0, "km": 1e3, "ft": _FT, "feet": _FT, "nmi": _NMI},
    "speed": {"m/s": 1.0, "km/h": 1.0 / 3.6, "kt": _NMI / 3600.0, "kn": _NMI / 3600.0,
              "knots": _NMI / 3600.0, "ft/min": _FT / 60.0, "fpm": _FT / 60.0, "ft/s": _FT,
              "mph": 1609.344 / 3600.0},
    "accel": {"m/s^2": 1.0, "m/s2": 1.0, "g": 9.80665, "ft/s^2": _FT},
    "rate": {"rad/s": 1.0, "deg/s": np.pi / 180.0, "deg/h": np.pi / 180.0 / 3600.0},
}
_DIMENSION: dict[str, str] = {
    "time_s": "time", "lat_deg": "angle", "lon_deg": "angle", "alt_m": "length",
    "ve_mps": "speed", "vn_mps": "speed", "vu_mps": "speed", "vd_mps": "speed",
    "heading_deg": "angle", "pitch_deg": "angle", "roll_deg": "angle",
    **{c: "accel" for c in IMU_COLUMNS[:3]}, **{c: "rate" for c in IMU_COLUMNS[3:]},
}
_DEFAULT_UNIT = {"time": "s", "angle": "deg", "length": "m", "speed": "m/s",
                 "accel": "m/s^2", "rate": "rad/s"}
_ZONE = re.compile(r"(?:Z|[+-]\d{2}(?::?\d{2})?)$", re.IGNORECASE)


@dataclass
class ImportTrajReport:
    """What ``import-traj`` read: the source format, rows, duration and the column mapping.

    Attributes
    ----------
    source
        The file read.
    format
        Name of the reader's format (:mod:`tolsynth.core.readers`), e.g. ``'csv'``.
    rows
        Epochs of the trajectory.
    duration_s
        Its duration, in s.
    mapping
        One text ``"target ← source (unit)"`` per column renamed or converted (empty when
        every column had the contract's name and unit).
    imu
        True when the source had the six IMU columns (written too).
    """

    source: str
    format: str
    rows: int
    duration_s: float
    mapping: list[str] = field(default_factory=list)
    imu: bool = False

    def summary(self) -> str:
        """One line for the console.

        Returns
        -------
        str
            Source, format, rows, duration and the mapping (no newline).
        """
        return (f"{self.source}: {self.format} trajectory, {self.rows} rows, "
                f"{self.duration_s:g} s{', IMU columns' if self.imu else ''}"
                + (f"; {', '.join(self.mapping)}" if self.mapping else ""))


def parse_pairs(text: str | None, flag: str) -> dict[str, str]:
    """``"alt_m=altitude, vd_mps=vdown"`` → ``{"alt_m": "altitude", "vd_mps": "vdown"}``.

    Parameters
    ----------
    text
        Comma-separated ``TARGET=VALUE`` items; None or ``''`` gives ``{}``.
    flag
        The CLI flag (``'--columns'`` or ``'--units'``), named in errors.

    Returns
    -------
    dict of str to str
        {target: value}, in the order given.

    Raises
    ------
    InputError
        One line naming the flag and the item: not ``TARGET=VALUE``, a target not in
        :data:`TARGETS`, or a target given twice.
    """
    out: dict[str, str] = {}
    for item in [s.strip() for s in (text or "").split(",") if s.strip()]:
        target, eq, value = (s.strip() for s in item.partition("="))
        if not eq or not target or not value:
            raise InputError(f"{flag}: expected TARGET=VALUE, got {item!r}")
        if target not in TARGETS:
            raise InputError(f"{flag}: unknown target column '{target}' (targets: "
                             f"{', '.join(TARGETS)})")
        if target in out:
            raise InputError(f"{flag}: target column '{target}' given twice")
        out[target] = value
    return out


def _source_path(path: Path) -> Path:
    """A gnss-ins-sim simulation directory is read through its ``ref_pos.csv``."""
    if path.is_dir() and (path / "ref_pos.csv").is_file():
        return path / "ref_pos.csv"
    return path


def _numbers(series: pd.Series, src: str, column: str, line_offset: int | None
             ) -> np.ndarray:
    if series.dtype.kind in "fiu":
        x = series.to_numpy(dtype=float)
    else:
        import pandas as pd

        x = pd.to_numeric(series.astype(str).str.strip(), errors="coerce").to_numpy(float)
    bad = ~np.isfinite(x)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        line = "" if line_offset is None else f" (file line {i + 1 + line_offset})"
        raise TrajectoryError(f"non-numeric, empty or non-finite value "
                              f"{str(series.iloc[i]).strip()!r}{line}", source=src, row=i + 1,
                              column=column)
    return x


def _iso_seconds(series: pd.Series, src: str, column: str, line_offset: int | None
                 ) -> np.ndarray:
    """ISO-8601 date-times → seconds from the first row (zones honoured; naive = UTC)."""
    import pandas as pd

    text = series.astype(str).str.strip()
    stamps = pd.to_datetime(text, utc=True, format="ISO8601", errors="coerce")
    bad = stamps.isna().to_numpy()

    def line(i: int) -> str:
        return "" if line_offset is None else f" (file line {i + 1 + line_offset})"

    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise TrajectoryError(f"not an ISO-8601 date-time: {text.iloc[i]!r}{line(i)} "
                              "(e.g. 2024-05-01T10:00:00+02:00)", source=src, row=i + 1,
                              column=column)
    zoned = text.str.contains(_ZONE).to_numpy()
    if zoned.any() and not zoned.all():
        i = int(np.flatnonzero(zoned != zoned[0])[0])
        raise TrajectoryError(f"time {text.iloc[i]!r}{line(i)} "
                              f"{'has' if zoned[i] else 'lacks'} a time zone, the first row "
                              f"{'does not' if zoned[i] else 'does'}; give every row a zone",
                              source=src, row=i + 1, column=column)
    ns = stamps.to_numpy(dtype="datetime64[ns]").astype(np.int64)
    return (ns - ns[0]).astype(float) * 1e-9


def _unit(target: str, units: dict[str, str], src: str, source_col: str) -> tuple[str, float]:
    dim = _DIMENSION[target]
    unit = units.get(target, _DEFAULT_UNIT[dim])
    table = UNITS[dim]
    if unit not in table and unit.lower() in table:       # KT, Ft, DEG
        unit = unit.lower()
    if unit not in table:
        raise TrajectoryError(f"--units {target}={unit}: unknown unit '{unit}' for "
                              f"{'an' if dim[0] in 'ae' else 'a'} {dim} (use one of: "
                              f"{', '.join(table)})", source=src, column=source_col)
    return unit, table[unit]


def _resolve(raw: pd.DataFrame, src: str, columns: dict[str, str]) -> dict[str, str]:
    """target → source column, for every target the file provides."""
    have = [str(c) for c in raw.columns]
    shown = ", ".join(have[:20]) + (", ..." if len(have) > 20 else "")
    out: dict[str, str] = {}
    for target in TARGETS:
        if target in columns:
            if columns[target] not in have:
                raise TrajectoryError(f"not in the file (--columns {target}="
                                      f"{columns[target]}; the file has: {shown})",
                                      source=src, column=columns[target])
            out[target] = columns[target]
        elif target in have:
            out[target] = target
    if "vd_mps" in out and "vu_mps" in out:
        raise InputError(f"{src}: both an up velocity ('{out['vu_mps']}') and a down velocity "
                         f"('{out['vd_mps']}') are given; map one of vu_mps, vd_mps")
    for target in COLUMNS:
        if target not in out and not (target == "vu_mps" and "vd_mps" in out):
            raise TrajectoryError(f"no source column for '{target}' (map one with --columns "
                                  f"{target}=SOURCE; the file has: {shown})", source=src,
                                  column=target)
    return out


def _convert(raw: pd.DataFrame, src: str, fmt: readers.Format, columns: dict[str, str],
             units: dict[str, str], time: str) -> tuple[pd.DataFrame, list[str]]:
    """The contract frame (floats) and the mapping lines ``target ← source [unit]``."""
    import pandas as pd

    if time not in ("auto", "s", "iso"):
        raise InputError(f"--time: expected s, iso or auto, got {time!r}")
    use = _resolve(raw, src, columns)
    for target in units:
        if target not in use:
            raise InputError(f"{src}: --units {target}={units[target]}: the file has no "
                             f"column '{target}' and --columns maps none to it")
    offset = 1 if fmt.text else None
    data: dict[str, np.ndarray] = {}
    mapping: list[str] = []
    for target, col in use.items():
        series = raw[col]
        if target == "time_s":
            numeric = series.dtype.kind in "fiu" or bool(pd.to_numeric(
                series.astype(str).str.strip(), errors="coerce").notna().all())
            mode = ("s" if numeric else "iso") if time == "auto" else time
            if mode == "iso":
                if "time_s" in units:
                    raise InputError(f"--units time_s={units['time_s']}: ISO-8601 times "
                                     "carry their own unit (drop it or use --time s)")
                data["time_s"] = _iso_seconds(series, src, col, offset)
                mapping.append(f"time_s ← {col} [ISO-8601, s from the first row]")
                continue
        unit, factor = _unit(target, units, src, col)
        x = _numbers(series, src, col, offset) * factor
        if target == "vd_mps":
            data["vu_mps"] = -x
            mapping.append(f"vu_mps ← −{col} [{unit}]")
        else:
            data[target] = x
            if col != target or unit != _DEFAULT_UNIT[_DIMENSION[target]]:
                mapping.append(f"{target} ← {col} [{unit}]")
    order = [c for c in COLUMNS + IMU_COLUMNS if c in data]
    return pd.DataFrame({c: data[c] for c in order}), mapping


def import_traj(path: str | Path, columns: dict[str, str] | str | None = None,
                units: dict[str, str] | str | None = None, time: str = "auto",
                name: str | None = None) -> tuple[Trajectory, pd.DataFrame, ImportTrajReport]:
    """Read another tool's trajectory and validate it as a contract trajectory.

    Parameters
    ----------
    path : str or Path
        CSV/Parquet file, gnss-ins-sim ``ref_pos.csv`` (or its directory) or pyins CSV.
    columns : dict or str, optional
        ``{target: source column}`` (or the ``--columns`` text ``"alt_m=alt_ft, ..."``).
    units : dict or str, optional
        ``{target: unit}`` (or the ``--units`` text), units in :data:`UNITS`.
    time : {'auto', 's', 'iso'}
        How the time column is read (module docstring).
    name : str, optional
        Trajectory name (default: the file stem).

    Returns
    -------
    (Trajectory, pandas.DataFrame, ImportTrajReport)
        The validated trajectory, the contract frame that is written (SI/degrees, ENU), and
        the report.
    """
    cols = parse_pairs(columns, "--columns") if isinstance(columns, str | type(None)) \
        else dict(columns)
    unit_map = parse_pairs(units, "--units") if isinstance(units, str | type(None)) \
        else dict(units)
    p = _source_path(Path(path))
    src = str(path) if p == Path(path) else str(p)
    if not p.is_file():
        raise TrajectoryError("file not found", source=src)
    raw, fmt = readers.read_frame("trajectory", p)
    raw = raw.rename(columns=lambda c: str(c).strip())
    frame, mapping = _convert(raw, src, fmt, cols, unit_map, time)
    traj = trajectory_from_frame(frame, source=src, name=name or p.name.split(".")[0],
                                 line_offset=1 if fmt.text else None)
    rep = ImportTrajReport(src, fmt.name, traj.n, traj.duration, mapping,
                           imu=all(c in frame.columns for c in IMU_COLUMNS))
    return traj, frame, rep


def import_traj_to_csv(path: str | Path, out: str | Path, columns: str | dict | None = None,
                       units: str | dict | None = None, time: str = "auto",
                       overwrite: bool = False) -> ImportTrajReport:
    """CLI back end of ``tolsynth import-traj SRC --out TRAJ.csv``.

    The output is checked before the source is read (never an input, never a file tolsynth
    did not write unless ``overwrite``) and written atomically (:func:`tolsynth.outputs.write_file`).

    Parameters
    ----------
    path
        The source trajectory (as for :func:`import_traj`).
    out
        The contract CSV to write.
    columns
        ``{target: source column}`` or the ``--columns`` text.
    units
        ``{target: unit}`` or the ``--units`` text.
    time
        ``'auto'``, ``'s'`` or ``'iso'`` (module docstring).
    overwrite
        Replace a file tolsynth did not write.

    Returns
    -------
    ImportTrajReport
        What was read.

    Raises
    ------
    OutputError
        The target may not be written.
    InputError
        Bad ``columns``/``units``/``time``, or a source that is not a valid trajectory.
    """
    from tolsynth.core.toolformats import GNSS_INS_SIM_FILES
    from tolsynth.errors import OutputError
    from tolsynth.outputs import check_target, owned, write_file

    p = _source_path(Path(path))
    inputs = [Path(path), p] + ([p.parent / n for n in GNSS_INS_SIM_FILES]
                                if p.name == "ref_pos.csv" else [])
    outp = check_target(out, kind="file", inputs=inputs)
    if outp.exists() and not overwrite and not owned(outp.parent, outp.name, check_hash=True):
        raise OutputError(f"--out {out}: the file exists and was not written by tolsynth (or "
                          "was changed since); refusing to overwrite it (remove it, choose "
                          "another name or add --overwrite)")
    _, frame, rep = import_traj(path, columns, units, time)
    text = frame.to_csv(index=False, float_format=FLOAT_FORMAT).encode()
    write_file(out, lambda fh: fh.write(text), command="import-traj", inputs=inputs,
               overwrite=True)
    return rep

"""Reading and writing trajectory files (CSV [optionally .gz] and Parquet).

Part of :mod:`tolsynth.core.trajectory` (which re-exports every name); the file contract
and the checks are in its docstring and :mod:`tolsynth.core.trajcheck`.
"""

from __future__ import annotations

import os
import zlib
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from tolsynth.core import readers
from tolsynth.core.trajcheck import COLUMNS, IMU_COLUMNS, _first_line
from tolsynth.core.trajdata import Trajectory, trajectory_from_frame
from tolsynth.errors import OutputError, TrajectoryError

if TYPE_CHECKING:               # pandas is imported where used (start-up time)
    import pandas as pd

#: Float format used by :func:`write_trajectory` (round-trips maps to ~1e-10 relative).
FLOAT_FORMAT = "%.12g"


# ====================================================================== reading and writing
def read_trajectory(path: str | Path, name: str | None = None) -> Trajectory:
    """Read and validate a trajectory file (``.csv`` [optionally ``.gz``] or ``.parquet``).

    See the module docstring for the columns, the checks and the row-number convention.
    Without IMU columns the IMU comes from :func:`imu_from_kinematics`
    (``imu_source='kinematics'``), otherwise from the file (``'given'``). The reader is picked
    by :func:`tolsynth.core.readers.find` (kind ``"trajectory"``; formats registered below).

    Parameters
    ----------
    path
        The file.
    name
        Name of the flight (None: the file name up to its first dot).

    Returns
    -------
    Trajectory
        The validated flight in SI (angles in rad), ``source`` = ``str(path)``.

    Raises
    ------
    TrajectoryError
        In one line naming the file (and the data row and column when one is at fault):
        not found, unreadable, or a failed check.
    """
    p = Path(path)
    src = str(p)
    df, fmt = read_trajectory_frame(p)
    return trajectory_from_frame(df, source=src, name=name or p.name.split(".")[0],
                                 line_offset=1 if fmt.text else None)


def read_trajectory_frame(path: str | Path, columns: list[str] | None = None
                          ) -> tuple[pd.DataFrame, readers.Format]:
    """The raw frame of a trajectory file (not validated) and the format that read it.

    Parameters
    ----------
    path
        The file (``.csv``, ``.csv.gz``, ``.parquet`` or a registered tool format).
    columns
        Read only these (e.g. ``["time_s"]``; None: every column).

    Returns
    -------
    frame : pandas.DataFrame
        The rows as read: a CSV's cells as floats when all are finite numbers, else as
        text; a Parquet file's columns as stored.
    format : tolsynth.core.readers.Format
        The registered format that read it (``format.text``: messages may name file lines).

    Raises
    ------
    TrajectoryError
        A one-line reason: file not found, empty, unparsable, corrupt.
    """
    p = Path(path)
    if not p.is_file():
        raise TrajectoryError("file not found", source=str(p))
    return readers.read_frame("trajectory", p, columns)


def _read_parquet(p: Path, src: str, columns: Sequence[str] | None) -> pd.DataFrame:
    """A one-flight Parquet file (:func:`tolsynth.core.parquetset.read_single`: column types
    checked; a file of many flights is listed by :mod:`tolsynth.core.trajset`)."""
    from tolsynth.core import parquetset

    return parquetset.read_single(p, src, columns, COLUMNS + IMU_COLUMNS)


def _read_csv(p: Path, src: str, columns: Sequence[str] | None) -> pd.DataFrame:
    """A trajectory CSV as a frame. The common case — every cell a finite number — is parsed
    straight to floats by pandas' C parser (the same values as the text path's
    ``pd.to_numeric``: bit-identical on the shipped and generated flights); anything else is
    read again as text so that the validation can name the row, column and value. ~5× faster
    for a clean 1-h file (58 → 11 ms)."""
    import pandas as pd

    usecols = None if columns is None else list(columns)
    try:
        frame = pd.read_csv(p, dtype=float, keep_default_na=False, skipinitialspace=True,
                            comment=None, usecols=usecols)
        if frame.shape[1] and np.isfinite(frame.to_numpy()).all():
            return frame
    except Exception:  # noqa: BLE001, S110 - the text path below reports what is wrong
        pass
    try:
        return pd.read_csv(p, dtype=str, keep_default_na=False, skipinitialspace=True,
                           comment=None, usecols=usecols)
    except pd.errors.EmptyDataError:
        raise TrajectoryError("file is empty (no header, no data)", source=src) from None
    except (pd.errors.ParserError, UnicodeDecodeError, ValueError) as exc:
        raise TrajectoryError(f"cannot parse CSV ({_first_line(exc)})", source=src) from None
    except (EOFError, OSError, zlib.error) as exc:   # truncated or corrupt .gz
        raise TrajectoryError(f"cannot read the file: corrupt or truncated "
                              f"({_first_line(exc)})", source=src) from None


# Trajectory formats (adding one: a reader above + one line here; see tolsynth.core.readers).
readers.register("trajectory", "parquet", _read_parquet, suffixes=(".parquet", ".pq"),
                 gzip=False, text=False)
readers.register("trajectory", "csv", _read_csv, suffixes=(".csv",), default=True)
# other tools' trajectory CSVs (gnss-ins-sim, pyins), claimed by their headers
from tolsynth.core import toolformats  # noqa: E402,F401  (registers its formats)


def write_trajectory(traj: Trajectory, path: str | Path, *, command: str = "write",
                     inputs: tuple[str | Path, ...] = (), overwrite: bool = True) -> Path:
    """Write the contract columns + IMU columns to ``.csv`` (``%.12g``) or ``.parquet``,
    atomically (temporary sibling, then rename; see :mod:`tolsynth.outputs`).

    Parameters
    ----------
    traj
        The flight (written in the file units: degrees, m, m/s; IMU in m/s², rad/s).
    path
        The output file; ``.parquet`` or ``.pq`` writes Parquet, anything else CSV.
    command
        The command recorded for the file in the directory's manifest.
    inputs
        The files the command reads: ``path`` must not be one of them.
    overwrite
        Replace an existing file tolsynth did not write (False: refuse it).

    Returns
    -------
    pathlib.Path
        The path written.

    Raises
    ------
    OutputError
        In one line naming ``--out`` and the path: a bad target, an existing file that may
        not be replaced, an I/O failure, or no Parquet engine.
    """
    from tolsynth.outputs import write_file

    p = Path(path)
    parquet = is_parquet(p)
    if parquet:
        require_parquet_engine(f"--out {os.fspath(path)}")
    df = traj.to_frame()

    def writer(fh) -> None:
        if parquet:
            try:
                df.to_parquet(fh, index=False)
            except ImportError as exc:      # an engine that is installed but cannot load
                raise OutputError(f"--out {os.fspath(path)}: writing Parquet needs the "
                                  f"package 'pyarrow' ({_first_line(exc)}); install it or "
                                  "write .csv") from None
        else:
            fh.write(csv_bytes(df))

    write_file(p, writer, command=command, inputs=inputs, overwrite=overwrite)
    return p


#: The packages pandas can write and read Parquet with (either is enough).
PARQUET_ENGINES = ("pyarrow", "fastparquet")


def is_parquet(path: str | Path) -> bool:
    """Whether a path names a Parquet file, by its suffix.

    Parameters
    ----------
    path
        The file name (need not exist).

    Returns
    -------
    bool
        True for the suffixes ``.parquet`` and ``.pq`` (any case).
    """
    return Path(path).suffix.lower() in (".parquet", ".pq")


def require_parquet_engine(shown: str) -> None:
    """Refuse (one line, exit 2) before any work when no Parquet engine can be imported.

    Parameters
    ----------
    shown
        The option and path for the message, e.g. ``"--out x.parquet"``.

    Raises
    ------
    OutputError
        Neither of :data:`PARQUET_ENGINES` can be imported.
    """
    import importlib

    for name in PARQUET_ENGINES:
        try:
            importlib.import_module(name)
            return
        except ImportError:
            continue
    raise OutputError(f"{shown}: writing Parquet needs the package 'pyarrow', which is not "
                      "installed (pip install pyarrow), or write .csv")


def csv_bytes(df: pd.DataFrame) -> bytes:
    """``df.to_csv(index=False, float_format=FLOAT_FORMAT)`` encoded, byte for byte.

    A frame of finite float64 columns with plain names (every trajectory tolsynth writes)
    is formatted one whole row per C-level ``%`` operation (~20× faster than pandas, which
    formats value by value in Python); anything else goes through pandas.

    Parameters
    ----------
    df
        The frame to write (any columns).

    Returns
    -------
    bytes
        The CSV text: a header line then one line per row, lines ended by ``os.linesep``.
    """
    names = [str(c) for c in df.columns]
    vals = df.to_numpy()
    plain = all(c.isidentifier() for c in names) and len(names) > 0
    if not (plain and all(dt == np.float64 for dt in df.dtypes) and np.isfinite(vals).all()):
        return df.to_csv(index=False, float_format=FLOAT_FORMAT).encode()
    row = ",".join([FLOAT_FORMAT] * len(names))
    lines = [",".join(names)] + [row % r for r in map(tuple, vals.tolist())]
    return (os.linesep.join(lines) + os.linesep).encode()

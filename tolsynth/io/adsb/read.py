"""Stage "read": ADS-B recordings (JSON, gzipped JSON, CSV, Parquet) into DataFrames with
canonical column names; timestamps to POSIX seconds."""

from __future__ import annotations

import gzip
import io
import json
import zlib
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from tolsynth.core import readers
from tolsynth.errors import TrajectoryError
from tolsynth.io.adsb.report import ImportReport

#: Column aliases (same units) → canonical names.
ALIASES = {
    "time": "timestamp", "t": "timestamp", "lat": "latitude", "lon": "longitude",
    "lng": "longitude", "baroaltitude": "altitude", "alt": "altitude", "gs": "groundspeed",
    "speed": "groundspeed", "vertrate": "vertical_rate",
    "vertical_speed": "vertical_rate", "on_ground": "onground",
}
REQUIRED = ("timestamp", "latitude", "longitude", "groundspeed", "track")


def read_recording(path: str | Path) -> pd.DataFrame:
    """Read an ADS-B recording into a DataFrame with canonical, lower-case column names.

    JSON (list of records, or column-oriented ``{column: {row: value}}`` / ``{column: [...]}``),
    gzipped JSON (``.gz``), CSV (also gzipped) or Parquet. Values are not converted (see
    :func:`import_adsb` for units); column names are stripped, lower-cased and aliased. The
    reader is picked by :func:`tolsynth.core.readers.find` (kind ``"recording"``; formats
    registered below: a ``.parquet``/``.pq`` suffix, a ``.json`` suffix or text starting with
    ``[``/``{``, otherwise CSV).

    Parameters
    ----------
    path
        The recording file.

    Returns
    -------
    pandas.DataFrame
        One row per record, canonical column names, values as read (0-based index).

    Raises
    ------
    TrajectoryError
        One line naming the file: missing, unreadable, or ambiguous columns.
    """
    p = Path(path)
    src = str(path)
    if not p.is_file():
        raise TrajectoryError("file not found", source=src)
    try:
        df, _ = readers.read_frame("recording", p)
    except TrajectoryError:
        raise
    except RecursionError:
        raise TrajectoryError("cannot read recording (JSON nested too deeply)",
                              source=src) from None
    except (ValueError, OSError, UnicodeDecodeError, ImportError, EOFError, zlib.error,
            OverflowError, TypeError, MemoryError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise TrajectoryError(f"cannot read recording ({msg})", source=src) from None
    df.columns = canonical_columns(df.columns, src)
    return df.reset_index(drop=True)


def _recording_text(p: Path) -> str:
    raw = p.read_bytes()
    if raw[:2] == b"\x1f\x8b":
        raw = gzip.decompress(raw)
    return raw.decode("utf-8-sig")


def _read_recording_parquet(p: Path, src: str, columns: Sequence[str] | None) -> pd.DataFrame:
    return pd.read_parquet(p, columns=None if columns is None else list(columns))


def _read_recording_json(p: Path, src: str, columns: Sequence[str] | None) -> pd.DataFrame:
    df = _frame_from_json(json.loads(_recording_text(p)))
    return df if columns is None else df[list(columns)]


def _read_recording_csv(p: Path, src: str, columns: Sequence[str] | None) -> pd.DataFrame:
    return pd.read_csv(io.StringIO(_recording_text(p)),
                       usecols=None if columns is None else list(columns))


# Recording formats (adding one: a reader above + one line here; see tolsynth.core.readers).
# Errors are wrapped by read_recording. Empty text counts as JSON (json.loads names it).
readers.register("recording", "parquet", _read_recording_parquet, suffixes=(".parquet", ".pq"),
                 text=False)
readers.register("recording", "json", _read_recording_json, suffixes=(".json",),
                 sniff=lambda head: head[:1] in "[{")
readers.register("recording", "csv", _read_recording_csv, default=True)


def canonical_columns(columns: object, src: str) -> list[str]:
    """Lower-cased, aliased column names.

    Two columns that name the same quantity (``lat`` and ``latitude``, or a repeated name —
    pandas reads it as ``name.1``) are refused as ambiguous rather than one of them being
    used silently.

    Parameters
    ----------
    columns
        The header (an iterable of column labels).
    src
        The recording's name, for error messages.

    Returns
    -------
    list of str
        Canonical names (:data:`ALIASES` applied), in header order.

    Raises
    ------
    TrajectoryError
        One line naming the file and the column.
    """
    raw = [str(c).strip() for c in columns]  # type: ignore[attr-defined]
    lower = [c.lower() for c in raw]
    out: list[str] = []
    seen: dict[str, str] = {}
    for c, lc in zip(raw, lower, strict=True):
        base, _, num = lc.rpartition(".")
        if base and num.isdigit() and base in lower:
            raise TrajectoryError(f"column '{base}' appears twice in the header; keep one",
                                  source=src, column=base)
        canon = ALIASES.get(lc, lc)
        if canon in seen:
            raise TrajectoryError(f"columns '{seen[canon]}' and '{c}' both give '{canon}' "
                                  "(ambiguous); keep one of them", source=src, column=canon)
        seen[canon] = c
        out.append(canon)
    return out


def _short(x: object, n: int = 40) -> str:
    r = repr(x)
    return r if len(r) <= n else f"{r[:n]}… ({len(r)} characters)"


def _to_numeric(col: pd.Series) -> pd.Series:
    """pd.to_numeric(errors='coerce') that maps integers too large for a float to ±inf."""
    try:
        return pd.to_numeric(col, errors="coerce")
    except (OverflowError, TypeError, ValueError):
        def one(x: object) -> float:
            try:
                return float(x)  # type: ignore[arg-type]
            except OverflowError:
                return float("inf")
            except (TypeError, ValueError):
                return float("nan")
        return pd.Series([one(x) for x in col], index=col.index, dtype=float)


def _frame_from_json(obj: object) -> pd.DataFrame:
    if isinstance(obj, list):
        if obj and not all(isinstance(r, dict) for r in obj):
            raise ValueError("JSON list must hold one object per fix")
        return pd.DataFrame.from_records(obj)
    if isinstance(obj, dict):
        for key in ("data", "records", "states"):
            if key in obj and isinstance(obj[key], list) and len(obj) <= 3:
                return _frame_from_json(obj[key])
        cols = {}
        for k, v in obj.items():
            if isinstance(v, dict):
                s = pd.Series(v)
                try:
                    s.index = s.index.astype(int)
                    s = s.sort_index()
                except (TypeError, ValueError):
                    pass
                cols[k] = s
            elif isinstance(v, list):
                cols[k] = pd.Series(v)
            else:
                raise ValueError(f"column '{k}' is neither a list nor an object")
        return pd.DataFrame(cols).reset_index(drop=True)
    raise ValueError("JSON must be a list of records or an object of columns")


def _unix_seconds(col: pd.Series, src: str) -> np.ndarray:
    """Timestamps → POSIX seconds (NaN where unparsable)."""
    if pd.api.types.is_datetime64_any_dtype(col):
        s = col.dt.tz_localize(None) if getattr(col.dt, "tz", None) is not None else col
        out = s.astype("datetime64[ns]").astype("int64").to_numpy() / 1e9
        out[s.isna().to_numpy()] = np.nan
        return out
    num = _to_numeric(col)
    num = num.where(np.isfinite(num.to_numpy(dtype=float)))
    numeric_share = num.notna().mean() if len(col) else 1.0
    if numeric_share >= 0.5:
        t = num.to_numpy(dtype=float)
        med = np.nanmedian(np.abs(t)) if np.isfinite(t).any() else 0.0
        scale = 1e-6 if med > 1e14 else 1e-3 if med > 1e11 else 1.0
        return t * scale
    dt = pd.to_datetime(col, errors="coerce", utc=True)
    out = (dt.dt.tz_localize(None).astype("datetime64[ns]").astype("int64").to_numpy() / 1e9)
    out[dt.isna().to_numpy()] = np.nan
    return out


def _read_input(path: str | Path | pd.DataFrame, name: str | None
                ) -> tuple[str, pd.DataFrame, str, ImportReport]:
    """Stage "read": source name, recording (canonical columns), trajectory name, report;
    refuses a recording without the required columns or with fewer than 10 rows."""
    if isinstance(path, pd.DataFrame):
        src, df = (name or "recording"), path.copy()
        df.columns = canonical_columns(df.columns, src)
    else:
        src, df = str(path), read_recording(path)
    stem = name or (Path(src).name.split(".")[0] if not isinstance(path, pd.DataFrame) else src)
    rep = ImportReport(source=src, n_rows=len(df))
    # 'track' is the course over ground, 'heading' the aircraft's (Mode-S) heading: they
    # differ by the wind drift, so they are never aliases; heading is the course only
    # when there is no track
    if "heading" in df.columns and "track" not in df.columns:
        df = df.rename(columns={"heading": "track"})
        rep.notes.append("no 'track' column: the course over ground is taken from 'heading' "
                         "(the aircraft's heading; it differs from the course by the wind "
                         "drift angle)")
    elif "heading" in df.columns:
        rep.notes.append("the course over ground is the 'track' column; 'heading' (the "
                         "aircraft's heading) is not used")
    for col in REQUIRED:
        if col not in df.columns:
            raise TrajectoryError(f"missing column '{col}' (have: {', '.join(map(str, df.columns))})",
                                  source=src)
    if len(df) < 10:
        raise TrajectoryError(f"too short: {len(df)} fixes", source=src)
    return src, df, stem, rep

"""The one reader registry (tolsynth.core.readers): suffix/content → reader, for trajectory
files and ADS-B recordings, and the problem's horizon check reading through it."""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from tolsynth.app.problem import _file_duration
from tolsynth.core import readers
from tolsynth.core.trajectory import read_trajectory, write_trajectory
from tolsynth.errors import TrajectoryError
from tolsynth.io import adsb
from tolsynth.sim.flights import generate_flight


def _old_file_duration(path: Path) -> float | None:
    """The horizon check's duration before the registry (reference for equal answers)."""
    try:
        if path.suffix.lower() in (".parquet", ".pq"):
            col = pd.read_parquet(path, columns=["time_s"])["time_s"]
        else:
            col = pd.read_csv(path, usecols=["time_s"], comment="#")["time_s"]
        col = pd.to_numeric(col, errors="coerce").dropna()
        return None if col.empty else float(col.iloc[-1] - col.iloc[0])
    except Exception:
        return None


@pytest.mark.parametrize("name, kind, fmt", [
    ("a.csv", "trajectory", "csv"), ("a.CSV.gz", "trajectory", "csv"),
    ("a.parquet", "trajectory", "parquet"), ("a.pq", "trajectory", "parquet"),
    ("a.parquet.gz", "trajectory", "csv"),      # as before: parquet is never gzipped here
    ("a.txt", "trajectory", "csv"),
    ("a.json.gz", "recording", "json"), ("a.json", "recording", "json"),
    ("a.parquet", "recording", "parquet"), ("a.pq.gz", "recording", "parquet"),
])
def test_suffix_resolution(tmp_path: Path, name: str, kind: str, fmt: str) -> None:
    (tmp_path / name).write_bytes(b"x,y\n1,2\n")
    assert readers.find(kind, tmp_path / name).name == fmt


@pytest.mark.parametrize("body, gz, fmt", [
    (b"  [{\"a\": 1}]", False, "json"), (b"\xef\xbb\xbf{\"a\": [1]}", True, "json"),
    (b"", False, "json"),                       # empty text: json.loads names the problem
    (b"a,b\n1,2\n", False, "csv"), (b"a,b\n1,2\n", True, "csv"),
])
def test_recording_content_sniffing(tmp_path: Path, body: bytes, gz: bool, fmt: str) -> None:
    p = tmp_path / "rec.csv"                    # content wins over a .csv suffix, as before
    p.write_bytes(gzip.compress(body) if gz else body)
    assert readers.find("recording", p).name == fmt


def test_split_suffix() -> None:
    assert readers.split_suffix("x/a.b.CSV.gz") == (".csv", True)
    assert readers.split_suffix("a.parquet") == (".parquet", False)
    assert readers.split_suffix("noext") == ("", False)


def test_register_replaces_and_is_per_kind(tmp_path: Path) -> None:
    seen = []

    def reader(p, src, columns):
        seen.append(src)
        return pd.DataFrame({"v": [1]})

    try:
        readers.register("test-kind", "v", reader, suffixes=(".v",), default=True)
        readers.register("test-kind", "v", reader, suffixes=(".v", ".w"), default=True)
        assert [f.name for f in readers.formats("test-kind")] == ["v"]
        (tmp_path / "a.w").write_text("")
        df, fmt = readers.read_frame("test-kind", tmp_path / "a.w")
        assert fmt.suffixes == (".v", ".w") and list(df.columns) == ["v"] and seen
        assert readers.find("trajectory", tmp_path / "a.w").name == "csv"
    finally:
        readers._REGISTRY.pop("test-kind", None)


@pytest.fixture(scope="module")
def flight():
    return generate_flight(np.random.default_rng(3), duration_s=120.0)


@pytest.mark.parametrize("name", ["f.csv", "f.csv.gz", "f.parquet"])
def test_file_duration_same_answers(tmp_path: Path, flight, name: str) -> None:
    p = tmp_path / name
    if name.endswith(".gz"):
        raw = tmp_path / "raw.csv"
        write_trajectory(flight, raw)
        p.write_bytes(gzip.compress(raw.read_bytes()))
    else:
        write_trajectory(flight, p)
    dur = _file_duration(p)
    assert dur == _old_file_duration(p)
    assert dur == pytest.approx(read_trajectory(p).duration, abs=1e-9)


@pytest.mark.parametrize("text", ["", "a,b\n1,2\n", "time_s\n", "time_s\nx\ny\n",
                                  "time_s, lat_deg\n 0, 1\n 5 ,2\n"])
def test_file_duration_bad_or_odd_files(tmp_path: Path, text: str) -> None:
    p = tmp_path / "t.csv"
    p.write_text(text)
    assert _file_duration(p) == _old_file_duration(p)
    assert _file_duration(tmp_path / "missing.csv") is None


def test_trajectory_errors_stay_one_line(tmp_path: Path) -> None:
    (tmp_path / "e.csv").write_text("")
    (tmp_path / "bad.parquet").write_bytes(b"not parquet")
    (tmp_path / "bad.csv.gz").write_bytes(b"\x1f\x8b\x08\x00garbage")
    for name, frag in [("e.csv", "file is empty"), ("bad.parquet", "cannot read Parquet"),
                       ("bad.csv.gz", "corrupt or truncated"), ("nope.csv", "file not found")]:
        with pytest.raises(TrajectoryError) as ei:
            read_trajectory(tmp_path / name)
        assert frag in str(ei.value) and "\n" not in str(ei.value)


def test_recording_readers_round_trip(tmp_path: Path) -> None:
    recs = [{"timestamp": 1000 + i, "latitude": 48.0 + 1e-3 * i, "longitude": 11.0,
             "altitude": 3000.0} for i in range(5)]
    (tmp_path / "r.json.gz").write_bytes(gzip.compress(json.dumps(recs).encode()))
    pd.DataFrame(recs).to_csv(tmp_path / "r.csv", index=False)
    pd.DataFrame(recs).to_parquet(tmp_path / "r.parquet")
    frames = [adsb.read_recording(tmp_path / n) for n in ("r.json.gz", "r.csv", "r.parquet")]
    for df in frames[1:]:
        assert list(df.columns) == list(frames[0].columns)
        np.testing.assert_allclose(df["latitude"].to_numpy(float),
                                   frames[0]["latitude"].to_numpy(float))
    (tmp_path / "empty.json").write_text("  ")
    with pytest.raises(TrajectoryError, match="cannot read recording"):
        adsb.read_recording(tmp_path / "empty.json")

"""Shared by the benchmark scripts: write a figure set to ``results/bench/<name>.json``."""

from __future__ import annotations

import json
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def write_json(name: str, rows: list[dict]) -> Path:
    """``results/bench/<name>.json`` with the rows and the time of the run; prints the path."""
    out = ROOT / "results" / "bench"
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{name}.json"
    path.write_text(json.dumps({"time": time.strftime("%Y-%m-%d %H:%M:%S"), "rows": rows},
                               indent=2))
    print(f"wrote {path}")
    return path

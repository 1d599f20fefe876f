"""The memory budget of a solve without [compute]: the in-memory estimate, the switch to
the streamed local engine past the budget (same answers as the in-memory solve), the
budget's one-line refusals."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tolsynth.app import pipeline
from tolsynth.app.cli import main
from tolsynth.app.memory import (
    BASE_BYTES,
    ENV_BUDGET,
    auto_compute,
    estimate_in_memory,
    memory_budget,
    parse_size,
)
from tolsynth.errors import InputError
from tolsynth.synth.checks import GUARANTEE_TOL
from tolsynth.synth.solve import GENERATION_TOL

from .test_engine import _problem


def test_parse_size_units_and_refusals() -> None:
    assert parse_size("3GB") == 3e9
    assert parse_size("800 mb") == 8e8
    assert parse_size("2.5e9") == 2.5e9
    assert parse_size("1GiB") == 2**30
    assert parse_size("inf") == float("inf")
    for bad in ("three", "3 parsecs", "-1GB", "0"):
        with pytest.raises(InputError, match=ENV_BUDGET):
            parse_size(bad)
    assert memory_budget({}) == (3e9, "default")
    assert memory_budget({ENV_BUDGET: "1MB"}) == (1e6, ENV_BUDGET)


def test_estimate_counts_epochs_and_files_alike(tmp_path) -> None:
    """Synthetic flights and the same flights as CSV files give the same epoch count (the
    CSV one from file sizes and the first rows: within the row-length spread, 1 %), and the
    estimate grows linearly in the epochs and in the parameters."""
    from tolsynth.app.commands import generate

    syn = _problem(count=3)
    e = estimate_in_memory(syn)
    assert (e.flights, e.epochs, e.parameters) == (3, 3 * 1201, 21)
    files = generate(3, 1, 1200.0, 1.0, tmp_path / "f")
    ef = estimate_in_memory(_problem(files=files))
    assert ef.flights == 3 and abs(ef.epochs - e.epochs) <= 0.01 * e.epochs
    e6 = estimate_in_memory(_problem(count=6))
    assert e6.nbytes - BASE_BYTES == pytest.approx(2 * (e.nbytes - BASE_BYTES), rel=1e-3)


def test_risk_resolves_add_their_copy_of_the_maps() -> None:
    """[risk] with re-solves (support "exact", or discard) certifies each re-solve on a copy
    of the other flights' all-epoch maps: the estimate adds m · RISK_BYTES_PER_PARAM per
    epoch; support "bound" makes no re-solve and adds nothing."""
    import dataclasses

    from tolsynth.app.memory import RISK_BYTES_PER_PARAM
    from tolsynth.app.problemspec import RiskSpec

    base = _problem(count=3)
    e0 = estimate_in_memory(base)
    for spec, extra in ((RiskSpec(), True), (RiskSpec(support="bound"), False),
                        (RiskSpec(support="bound", discard=2), True)):
        e = estimate_in_memory(dataclasses.replace(base, risk=spec))
        assert e.nbytes - e0.nbytes == (e0.epochs * 21 * RISK_BYTES_PER_PARAM if extra else 0)


def _numbers_match(s: dict, c: dict) -> None:
    """Streamed (s) against in-memory (c): ball and worst case exactly, boxes to the
    constraint-generation tolerance, every result certified on every epoch."""
    assert s["ball"]["radius"] == c["ball"]["radius"]
    assert (s["ball"]["trajectory"], s["ball"]["time_s"]) == (c["ball"]["trajectory"],
                                                             c["ball"]["time_s"])
    assert s["worst_case"]["max_error_m"] == c["worst_case"]["max_error_m"]
    assert s["worst_case"]["combination_si"] == c["worst_case"]["combination_si"]
    assert s["problem"]["n_epochs"] == c["problem"]["n_epochs"]
    for name in ("box_uniform", "box_logvolume", "tighten"):
        if name not in c:
            continue
        n_free = len(c[name].get("halfwidth_si", {})) or 21
        assert abs(s[name]["objective_value"] - c[name]["objective_value"]) <= (
            n_free * GENERATION_TOL * max(1.0, abs(c[name]["objective_value"])))
        assert s[name]["guaranteed"] and c[name]["guaranteed"]
        assert s[name]["all_epochs_check"]["max_violation"] <= GUARANTEE_TOL


def test_past_the_budget_a_solve_is_streamed_with_the_same_answers(tmp_path, monkeypatch,
                                                                   capsys) -> None:
    """A budget below the estimate switches a problem without [compute] to the streamed local
    engine: one line on stderr, summary.json ``compute.auto``, the in-memory answers."""
    classic = pipeline.run(_problem(), tmp_path / "mem", quiet=True)
    assert "compute" not in classic
    monkeypatch.setenv(ENV_BUDGET, "100MB")
    est = estimate_in_memory(_problem())
    assert est.nbytes > 1e8
    _, rec, line = auto_compute(_problem())
    assert rec is not None and rec["estimated_in_memory_bytes"] == est.nbytes
    s = pipeline.run(_problem(), tmp_path / "auto", quiet=False)
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("memory:")]
    assert lines == [line]
    assert "3 flights × 1201 epochs" in line and "streamed on the local engine" in line
    comp = s["compute"]
    assert comp["engine"] == "local" and not comp["all_epochs_in_memory"]
    assert comp["auto"]["budget_bytes"] == 1e8
    assert comp["auto"]["budget_source"] == ENV_BUDGET
    assert comp["candidate_epochs"] < comp["epochs"] / 5
    written = json.loads((tmp_path / "auto" / "summary.json").read_text())
    assert written["compute"]["auto"]["reason"] == "memory budget"
    _numbers_match(s, classic)


def test_the_switched_solve_keeps_its_chunks_on_disk_when_they_fit(tmp_path, monkeypatch
                                                                    ) -> None:
    """Past the budget the local engine keeps each chunk in a file (made once, the checks
    read it) when the chunks' files fit in half the temp dir's free space, else it makes the
    maps again every pass; the answers are the in-memory ones either way."""
    import tolsynth.compute.persistchoice as persistchoice

    classic = pipeline.run(_problem(), tmp_path / "mem", quiet=True)
    monkeypatch.setenv(ENV_BUDGET, "100MB")
    disk = pipeline.run(_problem(), tmp_path / "disk", quiet=True)
    auto = disk["compute"]["auto"]
    assert auto["persist"] == "disk" and disk["compute"]["persist"] == "disk"
    assert 0 < auto["estimated_spill_bytes"] <= 0.5 * auto["disk_free_bytes"]
    _numbers_match(disk, classic)
    monkeypatch.setattr(persistchoice, "PERSIST_DISK_SHARE", 1e-12)
    again = pipeline.run(_problem(), tmp_path / "again", quiet=True)
    assert again["compute"]["auto"]["persist"] is False
    assert again["compute"]["persist"] is False
    _numbers_match(again, classic)


def test_within_the_budget_or_with_compute_nothing_changes(monkeypatch) -> None:
    monkeypatch.setenv(ENV_BUDGET, "inf")
    p = _problem()
    assert auto_compute(p)[0] is p
    monkeypatch.setenv(ENV_BUDGET, "1MB")
    q = _problem({"engine": "local", "chunk_flights": 2})
    assert auto_compute(q) == (q, None, None)


def test_malformed_budget_is_one_line_exit_2_nothing_written(tmp_path, monkeypatch,
                                                             capsys) -> None:
    prob = tmp_path / "p.toml"
    prob.write_text(_problem().to_toml())
    monkeypatch.setenv(ENV_BUDGET, "lots")
    out = tmp_path / "out"
    assert main(["solve", str(prob), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and ENV_BUDGET in err and "'lots'" in err
    assert not out.exists() or not any(out.iterdir())
    assert np.isfinite(parse_size("1"))

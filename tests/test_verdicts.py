"""Every verdict shown (console, report) is read from the certificates: with an R(t) table
or a velocity limit that the spec breaks, both say it does not meet the tolerance even
where its position error stays below the largest R."""

from __future__ import annotations

import copy

import pytest

from tolsynth.app import pipeline
from tolsynth.app.problem import Problem
from tolsynth.synth.verdicts import verdicts

BASE = {
    "title": "verdicts",
    "trajectories": {"synthetic": {"count": 2, "seed": 5, "duration_s": 600.0}},
    "model": {"parameters": "gyro_drifts"},
    "tolerance": {"kind": "circular", "radius_m": 5000.0, "horizon_s": 600.0,
                  "stride_s": 30.0},
    "box": {"objective": "uniform"},
    "worst_case": {"spec": {"nu0": "0.05 deg/h"}},
    "output": {"plots": False, "report": True, "verify": False},
}


def _solve(tmp_path, tolerance: dict) -> tuple[dict, str]:
    d = copy.deepcopy(BASE)
    d["tolerance"] = tolerance
    s = pipeline.run(Problem.from_dict(d, source="<verdicts>"), tmp_path, quiet=True)
    return s, (tmp_path / "report.html").read_text()


def _worst_verdict(s: dict):
    return next(v for v in verdicts(s) if v.name == "worst_case")


def test_radius_table_spec_fails(tmp_path) -> None:
    """R(t) rises from 1 m to 20 m; the spec reaches far more, although the summary's
    ``radius_m`` is None (the old report compared with it and said 'within R')."""
    s, html = _solve(tmp_path, {"kind": "circular", "radius_table": [[0, 1.0], [600, 20.0]],
                                "horizon_s": 600.0, "stride_s": 30.0})
    w = s["worst_case"]
    assert w["max_error_m"] > 20.0 and w["max_ratio"] > 1.0
    assert w["meets_tolerance"] is False
    assert s["certificates"]["worst_case"]["guaranteed"] is False
    assert not _worst_verdict(s).ok
    text = pipeline.format_summary(s)
    assert "verdict: worst_case: the spec does NOT meet the tolerance" in text
    assert "(within R)" not in html
    assert "worst error of the spec (does not meet the tolerance)" in html
    assert "the spec does NOT meet the tolerance" in html
    # the box is guaranteed under the same R(t): its verdict line says so
    assert "verdict: box_uniform: guaranteed" in text


def test_velocity_limit_spec_fails(tmp_path) -> None:
    """The position error is well inside R = 5 km; the velocity limit is broken."""
    s, html = _solve(tmp_path, {"kind": "circular", "radius_m": 5000.0, "horizon_s": 600.0,
                                "stride_s": 30.0, "velocity_mps": 0.01})
    w = s["worst_case"]
    assert w["max_error_m"] < 5000.0
    assert w["meets_tolerance"] is False and w["max_ratio"] > 1.0
    assert "velocity" in str(w["block"]).lower()
    assert "verdict: worst_case: the spec does NOT meet the tolerance" in \
        pipeline.format_summary(s)
    assert "worst error of the spec (does not meet the tolerance)" in html


def test_spec_within_tolerance(tmp_path) -> None:
    s, html = _solve(tmp_path, dict(BASE["tolerance"]))
    assert s["worst_case"]["meets_tolerance"] is True
    assert "verdict: worst_case: the spec meets the tolerance" in pipeline.format_summary(s)
    assert "worst error of the spec (meets the tolerance)" in html


@pytest.mark.parametrize("field,value,reason", [
    ("nonlinear_check", "failed", "nonlinear INS exceeds"),
    ("within_validity", False, "validity limits"),
])
def test_box_verdict_reads_the_certificate(field, value, reason) -> None:
    """A certificate that says not guaranteed is never shown as guaranteed, whatever the
    other numbers say (the verdict is not recomputed from them)."""
    cert = {"guaranteed": False, "max_violation": -1e-12, "nonlinear_check": "passed",
            "within_validity": True, field: value}
    s = {"problem": {}, "box_uniform": {"gap": 0.0, "max_violation": -1e-12,
                                        "guaranteed": True},
         "certificates": {"box_uniform": cert}}
    (v,) = verdicts(s)
    assert not v.ok and v.text.startswith("NOT guaranteed") and reason in v.text

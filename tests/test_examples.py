"""The example scripts of examples/ run as they are (jupytext percent format, plain Python)
and print the values their objects hold: each is executed with runpy and its namespace and
output checked against the Solution it built."""

from __future__ import annotations

import math
import runpy
from pathlib import Path

import pytest

from tolsynth.synth.checks import GUARANTEE_TOL

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _run(name: str, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch,
         tmp_path: Path) -> tuple[dict, str]:
    monkeypatch.chdir(tmp_path)              # anything written by mistake lands here
    ns = runpy.run_path(str(EXAMPLES / name), run_name="__main__")
    return ns, capsys.readouterr().out


def test_examples_are_percent_scripts() -> None:
    scripts = sorted(EXAMPLES.glob("*.py"))
    assert len(scripts) >= 2
    for path in scripts:
        text = path.read_text(encoding="utf-8")
        assert "# %% [markdown]" in text and "\n# %%\n" in text, path.name


def test_demo_api_example(capsys, monkeypatch, tmp_path) -> None:
    ns, out = _run("demo_api.py", capsys, monkeypatch, tmp_path)
    sol, ball = ns["sol"], ns["ball"]
    assert ball.radius == sol.summary["ball"]["radius"]
    assert f"ball radius: {sol.summary['ball']['radius']:.6g} (kappa)" in out
    for verdict in sol.verdicts:
        assert verdict.line() in out
    assert "verdict: ball: guaranteed" in out
    # the worst error of a box spec is homogeneous of degree 1 in the spec: scaling the
    # sheet by k scales the ratio by k (to the solver's relative accuracy, far below 1e-6)
    ratio = ns["worst_ratio"]
    assert sorted(ratio) == [0.5, 1.0, 2.0]
    assert math.isclose(ratio[2.0], 2 * ratio[1.0], rel_tol=1e-6)
    assert math.isclose(ratio[0.5], 0.5 * ratio[1.0], rel_tol=1e-6)
    assert ratio[1.0] == pytest.approx(sol.worst_case.max_ratio, rel=1e-9)
    assert f"spec x1: worst-case ratio {ratio[1.0]:.4f}" in out
    assert list(tmp_path.iterdir()) == []


def test_own_flights_example(capsys, monkeypatch, tmp_path) -> None:
    ns, out = _run("own_flights.py", capsys, monkeypatch, tmp_path)
    sol, ball, cert = ns["sol"], ns["ball"], ns["cert"]
    assert [t.name for t in ns["flights"]] == ["synthetic_000", "synthetic_001"]
    assert ball.radius == sol.summary["ball"]["radius"]
    assert f"ball radius: {ball.radius:.6g} (kappa)" in out
    # the nonlinear INS agrees with the linear model to its accuracy (1 %, conventions)
    assert cert.nonlinear_check == "passed"
    assert abs(cert.nonlinear_ratio_max - 1.0) <= 0.01
    assert ball.guaranteed and "guaranteed: True" in out
    assert "summary.json" in out and "tolerances.csv" in out
    assert not Path(ns["root"]).exists()                  # the temporary directory is gone
    assert list(tmp_path.iterdir()) == []


def test_risk_validate_example(capsys, monkeypatch, tmp_path) -> None:
    ns, out = _run("risk_validate.py", capsys, monkeypatch, tmp_path)
    beta, n = ns["BETA"], 40
    # one decision variable: the a-priori bound is exact, ε = 1 − β^(1/N) (closed form)
    closed = 1.0 - beta ** (1.0 / n)
    for name, r in ns["certificates"].items():
        assert r["flights"] == n
        assert r["epsilon"] == pytest.approx(closed, rel=1e-9), name
        assert f"{name}: epsilon {r['epsilon']:.4f} from {n} flights" in out
    rep = ns["report"]
    assert rep["flights"] == 200
    for name, r in rep["results"].items():
        # the count is the flights whose exact all-epoch ratio exceeds 1 (the guarantee's
        # own tolerance)
        ratios = [f["ratio"] for f in r["per_flight"].values()]
        assert r["violating_flights"] == sum(x > 1.0 + GUARANTEE_TOL for x in ratios)
        assert (f"{name}: {r['violating_flights']} of 200 fresh flights leave the tolerance"
                in out)
        # the certificate holds with probability ≥ 1 − β: a contradiction would be a bug
        assert r["consistent"]
    # flights for ε: the smallest N with 1 − β^(1/N) ≤ ε, i.e. N = ⌈ln β / ln(1 − ε)⌉
    for eps, got in ns["needed"].items():
        assert got == math.ceil(math.log(beta) / math.log(1.0 - eps))
        assert f"epsilon {eps}: {got} flights" in out
    assert list(tmp_path.iterdir()) == []

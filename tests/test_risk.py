"""Out-of-sample risk certificates ([risk]) and ``tolsynth validate``: per-flight ratios
against flight-by-flight evaluation, support flights against brute-force re-solves without
every flight, the bounds against :mod:`tolsynth.synth.scenario`, discarding against the
closed form of the ball, validation of fresh flights (consistent and contradicted), the
streamed engine against the in-memory solve, and bad input."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from tolsynth.app import pipeline, riskstage
from tolsynth.app.cli import main
from tolsynth.app.problem import DEMO, Problem, to_toml
from tolsynth.app.runrecord import Clock
from tolsynth.app.tasks import plan_tasks
from tolsynth.app.validate import EXIT_CONTRADICTED
from tolsynth.core.maps import MapSet
from tolsynth.synth import risk as rk
from tolsynth.synth import scenario
from tolsynth.synth.checks import result_ratio
from tolsynth.synth.requirements import build_rows
from tolsynth.synth.solve import GENERATION_TOL

DURATION = 900.0
COUNT = 6
PARAMS = ["nu0_1", "nu0_2", "nu0_3", "df0_1", "df0_2", "df0_3"]


def _dict(count: int = COUNT, seed: int = 3, risk: dict | None = None,
          compute: dict | None = None) -> dict:
    d = copy.deepcopy(DEMO)
    d["trajectories"] = {"synthetic": {"count": count, "seed": seed, "duration_s": DURATION,
                                       "dt_s": 1.0}}
    d["model"]["parameters"] = PARAMS
    d["tolerance"].update(horizon_s=DURATION, radius_m=300.0, stride_s=10.0)
    d["box"] = {"objective": ["uniform", "logvolume"],
                "caps": {"nu0": "1 deg/h", "df0": "1000 ug"}, "groups": ["nu0", "df0"]}
    d["worst_case"] = {"spec": {"nu0": "0.01 deg/h", "df0": "50 ug"}}
    d.pop("tighten", None)
    d["output"] = {"plots": False, "report": False, "verify": False}
    d["risk"] = risk if risk is not None else {"beta": 1e-3}
    if compute is not None:
        d["compute"] = compute
    return d


def _problem(**kw) -> Problem:
    return Problem.from_dict(_dict(**kw), source="<risk test>")


@pytest.fixture(scope="module")
def solved(tmp_path_factory):
    out = tmp_path_factory.mktemp("risk")
    prob = _problem()
    summary = pipeline.run(prob, out, quiet=True)
    ctx = pipeline._prepare_output(prob, tmp_path_factory.mktemp("scratch"), True, False,
                                   False, False)
    data = pipeline._load(ctx)
    return prob, out, summary, data


def _solve_on(task, data, mask):
    return riskstage._memory_resolver(task, data)(mask)


def test_flight_ratios_match_flight_by_flight(solved):
    """The per-flight maxima of one stacked evaluation equal each flight evaluated alone."""
    prob, _, _, data = solved
    task = plan_tasks(prob)[2]                               # box_logvolume
    res = _solve_on(task, data, np.ones(COUNT, bool))
    fr = rk.flight_ratios(res, data.mapset_all, data.reqs_all)
    for k in range(COUNT):
        one = MapSet.stack([data.maps[k]], prob.tolerance.horizon_s)
        r = result_ratio(res, build_rows(one, data.reqs_all))
        assert fr.ratio[k] == pytest.approx(r.max(), rel=1e-12)
        assert fr.time_s[k] == pytest.approx(one.t[build_rows(one, data.reqs_all).epoch][
            int(np.argmax(r))])


def test_support_flights_against_brute_force(solved):
    """Re-solving without EVERY flight (not only the binding ones): the flights whose
    removal changes the log-volume box are exactly the support flights found, and the
    support flights alone give the box."""
    prob, _, summary, data = solved
    task = next(t for t in plan_tasks(prob) if t.name == "box_logvolume")
    full = _solve_on(task, data, np.ones(COUNT, bool))
    base = rk.objective_of(full)
    brute = []
    for k in range(COUNT):
        mask = np.ones(COUNT, bool)
        mask[k] = False
        if rk.objective_of(_solve_on(task, data, mask)) - base > rk.CHANGE_RTOL:
            brute.append(data.mapset_all.names[k])
    cert = summary["risk"]["box_logvolume"]
    assert sorted(cert["support_flight_names"]) == sorted(brute)
    assert cert["support_flights"] == len(brute) >= 1
    assert cert["support_method"].startswith("exact")
    alone = np.isin(np.array(data.mapset_all.names), brute)
    assert abs(rk.objective_of(_solve_on(task, data, alone)) - base) <= rk.CHANGE_RTOL
    # removing a constraint never shrinks the optimum (a relaxation), to solver accuracy
    assert rk.objective_of(_solve_on(task, data, ~alone | alone)) == pytest.approx(base)


def test_certificates_use_the_theorems(solved):
    _, _, summary, data = solved
    risk, beta, n = summary["risk"], 1e-3, COUNT
    for name in ("ball", "box_uniform"):                     # one-dimensional decisions
        c = risk[name]
        assert c["support_flights"] == 1 and c["decision_variables"] == 1
        # d = 1: the a-priori bound is exact (fully supported), chosen by d before the data
        assert c["method"] == "a_priori"
        assert c["epsilon"] == pytest.approx(1 - beta ** (1 / n))
        assert c["epsilon_a_priori"] == c["epsilon"]
        assert c["epsilon_risk_and_complexity"] == pytest.approx(
            scenario.risk_complexity_epsilon(n, 1, beta))
        assert c["epsilon_wait_and_judge"] == pytest.approx(
            scenario.wait_and_judge_epsilon(n, 1, beta))
        assert c["violating_flights"] == 0 and c["beta"] == beta
        assert "independent flights of one profile" in c["statement"]
    lv = risk["box_logvolume"]
    assert lv["decision_variables"] == 2                    # the groups nu0 and df0
    assert lv["method"] == "risk_and_complexity"
    assert lv["epsilon"] == pytest.approx(
        scenario.risk_complexity_epsilon(n, lv["support_flights"], beta))
    wc = risk["worst_case"]
    assert wc["method"] == "binomial"
    assert wc["epsilon"] == pytest.approx(scenario.binomial_upper(n, wc["violating_flights"],
                                                                  beta))
    # the ball's support flight is the flight of the largest sigma_1 (closed form)
    s1 = build_rows(data.mapset_all, data.reqs_all).sigma_max()
    fl = np.asarray(data.mapset_all.traj)[build_rows(data.mapset_all, data.reqs_all).epoch]
    assert risk["ball"]["support_flight_names"] == [data.mapset_all.names[fl[np.argmax(s1)]]]
    # one verdict line per certified result
    lines = pipeline.format_summary(summary).splitlines()
    for name in ("ball", "box_uniform", "box_logvolume", "worst_case"):
        assert any(x.startswith(f"verdict: {name} out of sample:") for x in lines)


def test_worst_case_violating_flights_counted_exactly(solved):
    prob, _, summary, data = solved
    res = next(t for t in plan_tasks(prob) if t.name == "worst_case").solve(
        data.mapset_all, data.reqs_all)
    per_flight = [result_ratio(res, build_rows(MapSet.stack([m], DURATION), data.reqs_all)
                               ).max() for m in data.maps]
    v = sum(r > 1.0 + 1e-9 for r in per_flight)
    assert summary["risk"]["worst_case"]["violating_flights"] == v


def test_discarding_the_ball_is_the_closed_form(tmp_path):
    """Discarding q flights from the ball leaves r = ρ*/(the (q+1)-th largest per-flight
    max σ₁); the discarded flights are violated; ε is the sampling-and-discarding bound."""
    q = 2
    prob = _problem(risk={"beta": 1e-3, "discard": q})
    summary = pipeline.run(prob, tmp_path / "out", quiet=True)
    ctx = pipeline._prepare_output(prob, tmp_path / "s", True, False, False, False)
    data = pipeline._load(ctx)
    rows = build_rows(data.mapset_all, data.reqs_all)
    fl = np.asarray(data.mapset_all.traj)[rows.epoch]
    per = np.full(COUNT, -np.inf)
    np.maximum.at(per, fl, rows.sigma_max())
    order = np.argsort(-per)
    dc = summary["risk"]["ball"]["discard"]
    assert dc["radius"] == pytest.approx(1.0 / per[order[q]], rel=1e-9)
    assert sorted(dc["discarded_flights"]) == sorted(data.mapset_all.names[i]
                                                     for i in order[:q])
    assert dc["epsilon"] == pytest.approx(scenario.discarding_epsilon(COUNT, 1, q, 1e-3))
    assert dc["certified_on_kept_flights"]
    assert summary["ball"]["radius"] == pytest.approx(1.0 / per[order[0]], rel=1e-9)


def test_streamed_engine_gives_the_same_certificates(solved, tmp_path):
    _, _, summary, _ = solved
    streamed = pipeline.run(_problem(compute={"engine": "local", "chunk_flights": 2}),
                            tmp_path / "fleet", quiet=True)
    for name in ("ball", "box_uniform", "box_logvolume", "worst_case"):
        a, b = summary["risk"][name], streamed["risk"][name]
        assert a["violating_flights"] == b["violating_flights"]
        assert a["support_flights"] == b["support_flights"], name
        assert a["epsilon"] == pytest.approx(b["epsilon"])


def test_without_risk_nothing_changes(tmp_path):
    d = _dict()
    d.pop("risk")
    s = pipeline.run(Problem.from_dict(d, source="<no risk>"), tmp_path / "o", quiet=True)
    assert "risk" not in s
    assert not any(k.endswith("out of sample") for k in s["verdicts"])


def test_epsilon_target_draws_more_flights(tmp_path):
    """With epsilon_target the solve is repeated on more flights of the same seed until
    every ε meets it (or max_flights)."""
    d = _dict(count=4)
    d["risk"] = {"beta": 0.05, "epsilon_target": 0.6, "max_flights": 16}
    d.pop("worst_case")                         # a failing spec would never meet a target
    prob = Problem.from_dict(d, source="<target>")
    s = pipeline.run(prob, tmp_path / "o", quiet=True)
    b = s["risk"]["batches"]
    assert b[0]["flights"] == 4 and len(b) >= 2
    assert s["problem"]["n_trajectories"] == b[-1]["flights"] <= 16
    assert s["risk"]["target_met"] == (s["risk"]["epsilon_max"] <= 0.6)
    assert s["risk"]["target_met"]
    assert all(b[i]["epsilon_max"] >= b[i + 1]["epsilon_max"] for i in range(len(b) - 1))


# ----------------------------------------------------------------------------- validate

def _fresh(tmp_path, count=5, seed=11):
    out = tmp_path / "fresh"
    assert main(["generate", "--count", str(count), "--seed", str(seed), "--duration-s",
                 str(DURATION), "--out", str(out), "--quiet"]) == 0
    return sorted(out.glob("*.csv"))


def test_validate_on_training_flights_reproduces_the_solve(solved, tmp_path, capsys):
    """The training flights written as files and validated: every flight's ratio equals the
    solve's own per-flight ratio (engine path against the in-memory path)."""
    prob, out, summary, data = solved
    files = tmp_path / "train"
    assert main(["generate", "--count", str(COUNT), "--seed", "3", "--duration-s",
                 str(DURATION), "--out", str(files), "--quiet"]) == 0
    assert main(["validate", str(out), str(files / "*.csv"), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["flights"] == COUNT
    task = next(t for t in plan_tasks(prob) if t.name == "box_logvolume")
    res = _solve_on(task, data, np.ones(COUNT, bool))
    fr = rk.flight_ratios(res, data.mapset_all, data.reqs_all)
    got = rep["results"]["box_logvolume"]["per_flight"]
    for k, name in enumerate(data.mapset_all.names):
        # CSV rounding of the trajectory moves the maps by far less than the solver tol
        assert got[name]["ratio"] == pytest.approx(fr.ratio[k], rel=GENERATION_TOL * 10)
    for name, r in rep["results"].items():
        assert set(r) >= {"violating_flights", "rate", "rate_upper", "epsilon", "consistent",
                          "per_flight"}
        assert r["consistent"]
        assert r["epsilon"] == pytest.approx(summary["risk"][name]["epsilon"])
        v = r["violating_flights"]
        assert r["rate_upper"] == pytest.approx(scenario.binomial_upper(COUNT, v, 1e-3))
        assert v == sum(f["violates"] for f in r["per_flight"].values())


def test_validate_contradicted_certificate_exits_4(solved, tmp_path, capsys):
    """A certificate edited to claim ε = 0.01 for a spec ten times the solved one (which
    fails on every flight: the error is linear in the spec) is contradicted by fresh
    flights: exit code 4, the result named; the untouched results stay consistent."""
    _, out, summary, _ = solved
    bad = tmp_path / "bad"
    bad.mkdir()
    s = copy.deepcopy(summary)
    wc = s["worst_case"]
    wc["combination_dimensionless"] = [10 * x for x in wc["combination_dimensionless"]]
    s["risk"]["worst_case"]["epsilon"] = 0.01
    (bad / "summary.json").write_text(json.dumps(s))
    (bad / "problem.toml").write_text((out / "problem.toml").read_text())
    files = _fresh(tmp_path)
    assert main(["validate", str(bad), *map(str, files), "--json"]) == EXIT_CONTRADICTED
    rep = json.loads(capsys.readouterr().out)
    assert not rep["results"]["worst_case"]["consistent"]
    assert rep["results"]["worst_case"]["violating_flights"] == len(files)
    assert all(r["consistent"] for n, r in rep["results"].items() if n != "worst_case")
    assert main(["validate", str(bad), *map(str, files)]) == EXIT_CONTRADICTED
    assert "CONTRADICTS" in capsys.readouterr().out


@pytest.mark.parametrize("case", ["no_summary", "no_flights_match", "short_flight"])
def test_validate_bad_input(solved, tmp_path, capsys, case):
    _, out, _, _ = solved
    if case == "no_summary":
        args = ["validate", str(tmp_path), str(out / "problem.toml")]
    elif case == "no_flights_match":
        args = ["validate", str(out), str(tmp_path / "none*.csv")]
    else:
        short = tmp_path / "short"
        assert main(["generate", "--count", "1", "--seed", "1", "--duration-s", "300",
                     "--out", str(short), "--quiet"]) == 0
        args = ["validate", str(out), str(next(short.glob("*.csv")))]
    before = sorted(p.name for p in tmp_path.rglob("*"))
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("tolsynth: error:")
    assert {"no_summary": "summary.json", "no_flights_match": "no file matches",
            "short_flight": "horizon_s"}[case] in err[0]
    assert sorted(p.name for p in tmp_path.rglob("*")) == before


@pytest.mark.parametrize("risk, key", [({"beta": 0.0}, "beta"), ({"beta": 1.5}, "beta"),
                                       ({"epsilon_target": 0.0}, "epsilon_target"),
                                       ({"epsilon_target": -1}, "epsilon_target"),
                                       ({"discard": COUNT}, "discard"),
                                       ({"max_flights": 10}, "max_flights"),
                                       ({"support": "maybe"}, "support")])
def test_bad_risk_table(tmp_path, capsys, risk, key):
    p = tmp_path / "p.toml"
    d = _dict(risk=risk)
    p.write_text(to_toml(d))
    assert main(["solve", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"[risk] {key}" in err[0]
    assert not (tmp_path / "o").exists()



def test_plan_inverts_the_bounds(solved, tmp_path, capsys):
    """plan: the a-priori N from d and the expected N from the pilot's k are the smallest
    flight counts whose ε meets the target."""
    prob, _, summary, _ = solved
    p = tmp_path / "p.toml"
    p.write_text(to_toml(_dict()))
    eps = 0.05
    assert main(["plan", str(p), "--epsilon", str(eps), "--json", "--quiet"]) == 0
    assert capsys.readouterr().out == ""
    assert main(["plan", str(p), "--epsilon", str(eps), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    beta = 1e-3
    for name, r in rep["results"].items():
        c = summary["risk"][name]
        if r["method"] == "binomial":
            n = r["flights_a_priori"]
            assert scenario.binomial_upper(n, 0, beta) <= eps < scenario.binomial_upper(
                n - 1, 0, beta)
            continue
        d, n = r["decision_variables"], r["flights_a_priori"]
        assert scenario.a_priori_epsilon(n, d, beta) <= eps < scenario.a_priori_epsilon(
            n - 1, d, beta)
        n = r["flights_expected"]
        assert rk.epsilon_at(c, n) <= eps < rk.epsilon_at(c, n - 1)
    assert main(["plan", str(p), "--epsilon", "0"]) == 2


def test_validate_synthetic_flights_of_the_same_kind(solved, capsys):
    """--count/--seed: new synthetic flights generated where the checks run; the same
    flights as files give the same ratios."""
    _, out, _, _ = solved
    assert main(["validate", str(out), "--count", "3", "--seed", "3", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["flights"] == 3 and set(rep["results"]["ball"]["per_flight"]) == {
        "synthetic_000", "synthetic_001", "synthetic_002"}
    # seed 3 is the training seed: its first flights are training flights, never violated
    assert all(r["violating_flights"] == 0 for n, r in rep["results"].items()
               if n != "worst_case")
    assert main(["validate", str(out), "--count", "3"]) == 2


def test_joint_box_certificate(tmp_path):
    """[noise] joint box: a certificate from its exact per-flight joint ratios; the largest
    of them is the joint box's own exact check (1 + max_violation, another code path)."""
    d = copy.deepcopy(DEMO)
    d["trajectories"] = {"synthetic": {"count": 3, "seed": 1, "duration_s": 600.0,
                                       "dt_s": 1.0}}
    d["model"]["parameters"] = PARAMS
    d["tolerance"].update(horizon_s=600.0, radius_m=500.0, stride_s=10.0, confidence=0.95)
    d["noise"] = {"gyro_arw": "0.002 deg/sqrt(h)", "accel_vrw": "25 ug/sqrt(Hz)",
                  "alignment_s": 60}
    d["box"] = {"objective": "logvolume", "caps": {"accel_vrw": "250 ug/sqrt(Hz)"}}
    for k in ("worst_case", "tighten", "ball"):
        d.pop(k, None)
    d["output"] = {"plots": False, "report": False, "verify": False}
    d["risk"] = {"beta": 1e-3}
    s = pipeline.run(Problem.from_dict(d, source="<joint>"), tmp_path / "o", quiet=True)
    c = s["risk"]["joint_box"]
    assert 1 <= c["support_flights"] == c["binding_flights"] <= 3
    assert c["epsilon"] == pytest.approx(scenario.risk_complexity_epsilon(
        3, c["support_flights"], 1e-3))
    assert c["decision_variables"] == len(PARAMS) + len(s["joint_box"]["noise_free"])
    assert c["violating_flights"] == 0
    assert any(x.startswith("verdict: joint_box out of sample:")
               for x in pipeline.format_summary(s).splitlines())


def test_workbook_risk_sheet_read_back(solved):
    """The workbook keeps the sheets of a solve without [risk] first, then a ``risk`` sheet
    of ε against the number of flights; its ε column equals summary.json's."""
    import openpyxl

    _, out, summary, _ = solved
    wb = openpyxl.load_workbook(out / "tolerances.xlsx")
    assert wb.sheetnames[0] == "tolerances" and wb.sheetnames[-1] == "risk"
    ws = wb["risk"]
    header = [c.value for c in ws[1]]
    rows = {r[0]: dict(zip(header, r, strict=True))
            for r in ws.iter_rows(min_row=2, values_only=True)}
    for name in ("ball", "box_uniform", "box_logvolume", "worst_case"):
        assert rows[name]["epsilon"] == pytest.approx(summary["risk"][name]["epsilon"],
                                                      rel=1e-12)
        assert rows[name]["N=1000"] == pytest.approx(
            rk.epsilon_at(summary["risk"][name], 1000), rel=1e-12)


def test_final_check_serves_the_per_flight_ratios(solved, tmp_path, monkeypatch):
    """A streamed solve with the maps made again every pass: the risk stage takes every
    flight's maximum from the final check (no pass of its own). Each is, bit for bit, what a
    separate per-flight pass over the chunks gives, or — for a flight the screened check
    did not make again — the scan's exact maximum or an upper bound that is neither binding
    nor violating."""
    from tolsynth.app.fleet import FleetRun, result_probe
    from tolsynth.compute.engine import LocalEngine
    from tolsynth.compute.reduce import same_probe

    passes = []
    original = LocalEngine.flight_max
    monkeypatch.setattr(LocalEngine, "flight_max",
                        lambda self, probes: passes.append(len(probes))
                        or original(self, probes))
    _, _, summary, _ = solved
    prob = _problem(compute={"engine": "local", "chunk_flights": 2, "persist": False})
    streamed = pipeline.run(prob, tmp_path / "fleet", quiet=True)
    assert passes == []
    for name in ("ball", "box_uniform", "box_logvolume", "worst_case"):
        assert streamed["risk"][name]["support_flights"] == \
            summary["risk"][name]["support_flights"], name
    # the fused maxima against the separate pass, on the same engine and results
    run = FleetRun.from_problem(prob)
    try:
        data = run.load(Clock(), True)
        results, _ = run.solve(data, plan_tasks(prob), Clock(), True)
        probes = [result_probe(r) for r in results.values()]
        ratio, time = original(run.engine, probes)
        for i, p in enumerate(probes):
            kept = [(r, t) for q, r, t in run.maxima if same_probe(q, p)]
            assert kept, list(results)[i]
            r, t = kept[-1]
            made = ~np.isnan(t)
            np.testing.assert_array_equal(r[made], ratio[i][made])
            np.testing.assert_array_equal(t[made], time[i][made])
            # a flight the screened check did not make again: its exact maximum known from
            # the scan (the spec), else an upper bound that is neither binding nor violating
            up, ex = r[~made], ratio[i][~made]
            assert np.all((up == ex) | ((up >= ex) & (up < 1.0 - rk.BINDING_RTOL)))
    finally:
        run.close()

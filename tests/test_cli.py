"""CLI: exit codes, one-line error messages without tracebacks, the contract outputs of
`solve` and `maps` (checked against independent computations), `generate`, `verify`."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from tolsynth.app import cli
from tolsynth.core import earth

REPO = Path(__file__).resolve().parents[1]

TINY = """\
[trajectories]
synthetic = {{count = 2, seed = 1, duration_s = 600.0}}
[model]
parameters = "standard21"
[tolerance]
radius_m = 300.0
horizon_s = 600.0
stride_s = 30.0
[ball]
[box]
objective = ["uniform", "logvolume"]
groups = ["nu0", "df0"]
{box_extra}
[worst_case]
spec = {{nu0 = "0.01 deg/h", df0 = "50 ug", Gamma_scale = "100 ppm", Gamma_misalignment = "20 arcsec", Theta_scale = "10 ppm", Theta_misalignment = "5 arcsec"}}
[output]
plots = false
report = false
verify = false
"""


def run_cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    return subprocess.run([sys.executable, "-m", "tolsynth", *args], capture_output=True,
                          text=True, cwd=cwd or REPO, env=env, timeout=300)


def one_line_error(p: subprocess.CompletedProcess) -> str:
    err = p.stderr.strip()
    assert "Traceback" not in err, err
    lines = [ln for ln in err.splitlines() if ln.startswith("tolsynth:")]
    assert len(lines) == 1, err
    assert lines[0].startswith("tolsynth: error: "), err
    return lines[0]


@pytest.fixture(scope="module")
def solved(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    d = tmp_path_factory.mktemp("solve")
    prob = d / "tiny.toml"
    prob.write_text(TINY.format(box_extra=""))
    out = d / "out"
    p = run_cli("solve", str(prob), "--out", str(out), "--quiet")
    assert p.returncode == 0, p.stderr
    return out, json.loads((out / "summary.json").read_text())


def test_help_reads_well() -> None:
    p = run_cli("--help")
    assert p.returncode == 0
    for word in ("solve", "maps", "generate", "verify", "import-adsb", "demo", "examples:",
                 "exit codes"):
        assert word in p.stdout
    p = run_cli("maps", "--help")
    assert p.returncode == 0 and "--alignment" in p.stdout and "example" in p.stdout


def test_user_errors_exit_2_one_line(tmp_path: Path) -> None:
    p = run_cli("solve", str(tmp_path / "nope.toml"))
    assert p.returncode == 2
    assert "nope.toml: problem file not found" in one_line_error(p)
    bad = tmp_path / "bad.toml"
    bad.write_text(TINY.format(box_extra="").replace("radius_m = 300.0", "radius_m = -5"))
    p = run_cli("solve", str(bad), "--out", str(tmp_path / "o"))
    assert p.returncode == 2
    msg = one_line_error(p)
    assert "bad.toml: [tolerance] radius_m: must be > 0, got -5" in msg
    p = run_cli("solve")  # argparse error → one line too
    assert p.returncode == 2 and "PROBLEM.toml" in one_line_error(p)
    p = run_cli("generate", "--count", "zero", "--out", str(tmp_path))
    assert p.returncode == 2 and "--count" in one_line_error(p)
    p = run_cli("maps", str(tmp_path / "missing.csv"), "--out", str(tmp_path / "m.npz"))
    assert p.returncode == 2 and "missing.csv" in one_line_error(p)
    junk = tmp_path / "junk.json"
    junk.write_text("{not json")
    p = run_cli("import-adsb", str(junk), "--out", str(tmp_path / "t.csv"))
    assert p.returncode == 2 and "junk.json" in one_line_error(p)


def test_solver_failure_exit_3(tmp_path: Path) -> None:
    prob = tmp_path / "infeasible.toml"
    prob.write_text(TINY.format(box_extra='fixed = {nu0_1 = "10 deg/h"}').replace(
        'groups = ["nu0", "df0"]', 'groups = ["df0"]'))
    (tmp_path / "o").mkdir()
    (tmp_path / "o" / "summary.json").write_text("{}")      # an earlier run's result
    p = run_cli("solve", str(prob), "--out", str(tmp_path / "o"), "--quiet")
    assert p.returncode == 3, p.stderr
    assert "fixed values alone already violate" in one_line_error(p)
    # no partial or stale result that looks like success
    assert not (tmp_path / "o" / "summary.json").exists()


def test_unexpected_error_exit_1(monkeypatch: pytest.MonkeyPatch,
                                 capsys: pytest.CaptureFixture) -> None:
    def boom(args):
        raise RuntimeError("kaboom\nsecond line")

    monkeypatch.setitem(cli.COMMANDS, "generate", boom)
    rc = cli.main(["generate", "--count", "1", "--out", "x"])
    err = capsys.readouterr().err
    assert rc == 1
    assert err.strip() == ("tolsynth: error: unexpected RuntimeError: kaboom second line "
                           "(rerun with --debug for the traceback)")
    rc = cli.main(["--debug", "generate", "--count", "1", "--out", "x"])
    assert rc == 1 and "Traceback" in capsys.readouterr().err


def test_solve_contract(solved: tuple[Path, dict]) -> None:
    out, s = solved
    for key in ("radius", "worst_point_si", "trajectory", "time_s"):
        assert key in s["ball"]
    for key in ("halfwidth_si", "halfwidth_dimensionless", "gap", "max_violation"):
        assert key in s["box"]
    for key in ("max_error_m", "trajectory", "time_s", "combination_si"):
        assert key in s["worst_case"]
    assert set(s["versions"]) >= {"tolsynth", "numpy", "cvxpy", "clarabel"}
    assert s["timings"]["maps"] >= 0 and "certificates" in s
    assert list(s["ball"]["worst_point_si"]) == list(s["problem"]["model"])
    assert s["box"]["max_violation"] <= 1e-6 and s["box"]["guaranteed"]
    # ball radius against an independent SVD of the maps: r = rho*/max sigma1(N_i)
    from tolsynth.core import maps as mp
    from tolsynth.core.errormodel import ErrorModel
    from tolsynth.sim.flights import generate_set

    model = ErrorModel.named("standard21")
    ms = mp.MapSet.stack(mp.compute_maps_many(generate_set(2, 1, duration_s=600.0), model),
                         600.0, 30.0)
    s1 = np.linalg.svd(ms.N, compute_uv=False)[:, 0]
    assert s["ball"]["radius"] == pytest.approx(300.0 / earth.R_STAR / s1.max(), rel=1e-9)
    # the worst-point has norm r in kappa and gives exactly R at its epoch
    z = np.array(list(s["ball"]["worst_point_si"].values()))
    assert np.linalg.norm(z * model.scale) == pytest.approx(s["ball"]["radius"], rel=1e-9)
    err = np.linalg.norm(np.einsum("nim,m->ni", ms.F, z), axis=1)
    assert err.max() == pytest.approx(300.0, rel=1e-6)
    # the box: its worst vertex error (exact, all epochs) is <= R
    from tolsynth.synth import zonotope

    h = np.array(list(s["box"]["halfwidth_si"].values()))
    worst = zonotope.max_norm_box(ms.F, h, with_vertex=False)
    worst = np.max(worst[0] if isinstance(worst, tuple) else worst)
    assert worst <= 300.0 * (1 + 1e-6)
    assert worst >= 300.0 * (1 - 1e-3)  # and it touches R (optimality of uniform scaling)


def test_tables_read_back(solved: tuple[Path, dict]) -> None:
    out, s = solved
    csv = pd.read_csv(out / "tolerances.csv")
    assert set(csv["problem"]) == {"ball", "box_uniform", "box_logvolume", "worst_case"}
    sheets = pd.read_excel(out / "tolerances.xlsx", sheet_name=None)
    assert set(sheets) == {"tolerances", "verdicts", "ranking", "ball", "box_uniform",
                           "box_logvolume", "worst_case", "certificates"}
    bu = sheets["box_uniform"].set_index("parameter")
    assert list(bu.index) == list(s["problem"]["model"])
    for name, v in s["box_uniform"]["halfwidth_si"].items():
        assert bu.loc[name, "halfwidth_si"] == pytest.approx(v, rel=1e-12)
    # nav units are the display units of the catalogue
    assert bu.loc["nu0_1", "nav_unit"] == "deg/h" and bu.loc["Theta_12", "nav_unit"] == "arcsec"
    assert bu.loc["nu0_1", "halfwidth_nav"] == pytest.approx(
        bu.loc["nu0_1", "halfwidth_si"] * 180 / np.pi * 3600, rel=1e-12)
    # tied groups really are tied
    bl = sheets["box_logvolume"].set_index("parameter")["halfwidth_si"]
    assert bl["nu0_1"] == pytest.approx(bl["nu0_2"]) == pytest.approx(bl["nu0_3"])
    wc = sheets["worst_case"].set_index("parameter")
    assert np.allclose(np.abs(wc["combination_si"]), wc["spec_halfwidth_si"], rtol=1e-12)
    # the front sheet repeats the guaranteed half-widths in navigation units (the exact
    # values; the cells display 3 significant digits), its header in row 1 (the cover
    # block stands beside the table)
    front = sheets["tolerances"].dropna(subset=["parameter"]).set_index("parameter")
    g = front["box_uniform: guaranteed"]
    assert np.allclose(g, bu["halfwidth_nav"], rtol=1e-12)
    certs = sheets["certificates"].set_index("problem")
    assert bool(certs.loc["box_uniform", "guaranteed"]) == s["box_uniform"]["certificate"][
        "guaranteed"]
    # the nonlinear INS column is explained beside its raw value (it confirms the linear
    # prediction; it does not say that a spec meets the tolerance)
    label = "linear prediction confirmed by the nonlinear INS"
    cols = list(certs.columns)
    assert cols.index(label) == cols.index("nonlinear_check") + 1
    words = {"passed": "yes (linear prediction confirmed by the nonlinear INS)",
             "failed": "NO: the nonlinear INS departs from the linear prediction",
             "not run": "not run"}
    for name, row in certs.iterrows():
        assert row[label] == words[s["certificates"][name]["nonlinear_check"]]


def test_generate_maps_verify(tmp_path: Path) -> None:
    d = tmp_path / "flights"
    p = run_cli("generate", "--count", "1", "--seed", "3", "--duration-s", "300",
                "--out", str(d))
    assert p.returncode == 0, p.stderr
    files = sorted(d.glob("*.csv"))
    assert len(files) == 1
    head = files[0].read_text().splitlines()[0].split(",")
    assert head[:10] == ["time_s", "lat_deg", "lon_deg", "alt_m", "ve_mps", "vn_mps", "vu_mps",
                         "heading_deg", "pitch_deg", "roll_deg"]
    npz = tmp_path / "maps.npz"
    p = run_cli("maps", str(files[0]), "--out", str(npz), "--model", "gyro_drifts")
    assert p.returncode == 0, p.stderr
    z = np.load(npz)
    n = len(pd.read_csv(files[0]))
    assert z["t"].shape == (n,) and z["F"].shape == (n, 2, 3) and z["N"].shape == (n, 2, 3)
    assert list(z["params"]) == ["nu0_1", "nu0_2", "nu0_3"]
    assert z["t"][0] == 0.0 and np.all(z["F"][0] == 0.0)
    assert np.allclose(z["N"], z["F"] / (earth.R_STAR * earth.T_STAR))
    # verify a point through the nonlinear INS: the printed errors match the linear map
    p = run_cli("verify", "--traj", str(files[0]), "--point", "nu0=0.05 deg/h",
                "--model", "gyro_drifts", "--out", str(tmp_path / "v"))
    assert p.returncode == 0, p.stderr
    rows = pd.read_csv(tmp_path / "v" / "verify.csv")
    zsi = np.full(3, 0.05 * np.pi / 180 / 3600)
    lin = np.linalg.norm(z["F"] @ zsi, axis=1)
    last = rows.iloc[-1]
    assert last["linear_m"] == pytest.approx(lin[-1], rel=1e-6)
    assert last["ins_m"] == pytest.approx(lin[-1], rel=0.05, abs=1.0)
    assert (tmp_path / "v" / "verify.png").stat().st_size > 1000
    p = run_cli("verify", "--traj", str(files[0]), "--point", "nu9=1 deg/h",
                "--model", "gyro_drifts")
    assert p.returncode == 2 and "nu9" in one_line_error(p)

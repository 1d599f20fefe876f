"""Random sensor errors: noise model and units, covariance maps against closed
forms at rest and against a Monte-Carlo of the nonlinear INS with noise injected at its
integration step, guarantees at a confidence level, the statistical budget."""

from __future__ import annotations

import copy
import json
import math

import numpy as np
import pandas as pd
import pytest
from scipy.stats import norm

from tolsynth.app.problem import DEMO, Problem
from tolsynth.core import covariance as cv
from tolsynth.core import earth, units
from tolsynth.core import noise as nz
from tolsynth.core.errormodel import ErrorModel
from tolsynth.errors import InfeasibleError, ProblemError
from tolsynth.sim import ins
from tolsynth.sim.flights import generate_member, generate_static
from tolsynth.synth import budget as bd

DEG = math.pi / 180.0


# ----------------------------------------------------------------------------- model, units

def test_density_units() -> None:
    assert units.parse_quantity("0.002 deg/sqrt(h)", "arw") == pytest.approx(0.002 * DEG / 60)
    assert units.parse_quantity("0.06 m/s/sqrt(h)", "vrw") == pytest.approx(1e-3)
    assert units.parse_quantity("25 ug/sqrt(Hz)", "vrw") == pytest.approx(25e-6 * units.G0)
    assert units.parse_quantity("1 deg/h/sqrt(Hz)", "arw") == pytest.approx(DEG / 3600)


def _problem(noise: dict, **tol) -> dict:
    d = copy.deepcopy(DEMO)
    d["noise"] = noise
    d["tolerance"].update(tol)
    return d


@pytest.mark.parametrize("noise, tol, key", [
    ({"gyro_arw": "0.002 deg/h"}, {}, "[noise] gyro_arw: unknown unit 'deg/h'"),
    ({"accel_vrw": "-1 ug/sqrt(Hz)"}, {}, "[noise] accel_vrw: must be >= 0"),
    ({"gyro_bias_instability": {"sigma": "1 ug", "tau_s": 60}}, {},
     "[noise] gyro_bias_instability.sigma: unknown unit 'ug'"),
    ({"accel_bias_instability": {"sigma": "10 ug", "tau_s": 0}}, {},
     "[noise] accel_bias_instability.tau_s: must be a correlation time > 0"),
    ({"accel_bias_instability": {"sigma": "10 ug"}}, {}, "[noise] accel_bias_instability: must be"),
    ({"gyro_arw": ["1 deg/sqrt(h)", "2 deg/sqrt(h)"]}, {}, "give one value or a list of 3"),
    ({"gyro_awr": "1 deg/sqrt(h)"}, {}, "[noise] gyro_awr: unknown key"),
    ({"gyro_arw": "0 deg/sqrt(h)"}, {}, "every noise value is zero"),
    ({"gyro_arw": "0.002 deg/sqrt(h)"}, {"confidence": 1.0}, "[tolerance] confidence: must be"),
])
def test_bad_noise_values_refused_in_one_line(noise: dict, tol: dict, key: str) -> None:
    with pytest.raises(ProblemError) as exc:
        Problem.from_dict(_problem(noise, **tol), source="p.toml")
    msg = str(exc.value)
    assert key in msg and "\n" not in msg and msg.startswith("p.toml: ")


def test_confidence_needs_noise() -> None:
    d = copy.deepcopy(DEMO)
    d["tolerance"]["confidence"] = 0.99
    with pytest.raises(ProblemError, match=r"\[tolerance\] confidence: needs a \[noise\] table"):
        Problem.from_dict(d, source="p.toml")


def test_per_axis_and_defaults() -> None:
    p = Problem.from_dict(_problem({
        "gyro_arw": ["0.001 deg/sqrt(h)", "0 deg/sqrt(h)", "0.003 deg/sqrt(h)"],
        "accel_bias_instability": {"sigma": "10 ug", "tau_s": [60, 120, 240]}}), source="p")
    nm = p.noise
    assert nm.gyro_arw == pytest.approx(np.array([1, 0, 3]) * 1e-3 * DEG / 60)
    assert nm.accel_bi_tau.tolist() == [60, 120, 240]
    assert nm.alignment_s == nz.DEFAULT_ALIGNMENT_S
    assert nm.q[nz.COMPONENTS.index("accel_bias_instability_2")] == pytest.approx(
        (10e-6 * units.G0) ** 2)


def test_gauss_markov_alignment_moments_exact() -> None:
    """var b̄ and cov(b̄, b₀) of the alignment average against the explicit AR(1) covariance
    matrix φ^|i−j| of N + 1 samples."""
    for phi, n in ((0.99, 300), (0.5, 7), (1.0 - 1e-14, 50)):
        idx = np.arange(n + 1)
        c = phi ** np.abs(idx[:, None] - idx[None, :]).astype(float)
        w = np.zeros(n + 1)
        w[:n] = 1.0 / n
        var, cov = nz.gm_average_moments(np.array(phi), n)
        assert var == pytest.approx(w @ c @ w, rel=1e-10)
        assert cov == pytest.approx(w @ c[:, n], rel=1e-10)


def test_sample_noise_statistics() -> None:
    """The sampler: white variance q/Δt per interval, GM stationary σ² and lag-1 correlation."""
    nm = nz.NoiseModel(accel_vrw=np.full(3, 2e-3), gyro_bi_sigma=np.full(3, 1e-7),
                       gyro_bi_tau=np.full(3, 50.0), alignment_s=20.0)
    s = nz.sample_noise(nm, np.arange(0.0, 400.5, 0.5), 2000, np.random.default_rng(3))
    assert s.accel.shape == (2000, 800, 3)
    assert np.var(s.accel[:, 100]) == pytest.approx(4e-6 / 0.5, rel=0.06)
    g = s.gyro[:, :, 0]
    assert np.var(g[:, -1]) == pytest.approx(1e-14, rel=0.08)
    rho = np.mean(g[:, 1:] * g[:, :-1]) / np.mean(g * g)
    assert rho == pytest.approx(math.exp(-0.5 / 50.0), abs=5e-3)


# ----------------------------------------------------------------------------- closed forms

@pytest.fixture(scope="module")
def rest_parts():
    tr = generate_static(3000.0, 1.0, lat_deg=45.0)
    c = cv.covariance_many([tr], nz.NoiseModel(accel_vrw=np.ones(3)), alignment="none")[0]
    g = float(earth.gravity(tr.lat[0], tr.alt[0]))
    re, rn = earth.principal_radii(tr.lat[:1], tr.alt[:1])
    w = math.sqrt(g / math.sqrt(re[0] * rn[0]))      # Schuler frequency
    return c, g, w


def _half_trace(p: np.ndarray) -> np.ndarray:
    return 0.5 * np.trace(p, axis1=-2, axis2=-1)


def test_vrw_at_rest_short_time_and_schuler(rest_parts) -> None:
    """Horizontal accelerometers (body x, z at rest, level), unit q, alignment none: per axis
    σ² = q t³/3 for t ≪ Schuler period; exactly q/ω² (t/2 − sin 2ωt/(4ω)) with the Schuler
    loop (linear growth, not t³: bounded velocity error)."""
    c, _, w = rest_parts
    p = _half_trace(c.parts[:, nz.COMPONENTS.index("accel_vrw_1")]
                    + c.parts[:, nz.COMPONENTS.index("accel_vrw_3")])
    t = c.t
    assert p[60] == pytest.approx(t[60] ** 3 / 3, rel=2e-3)
    exact = (t / 2 - np.sin(2 * w * t) / (4 * w)) / w**2
    k = np.array([60, 300, 1000, 2000, 3000])
    assert np.max(np.abs(p[k] / exact[k] - 1)) < 3e-3
    assert p[3000] < 0.1 * t[3000] ** 3 / 3               # Schuler-bounded, not t³


def test_arw_at_rest_short_time_and_schuler() -> None:
    """Horizontal gyros (body x, z), unit q: σ² = g² q t⁵/20 short-time, exactly
    g² q/ω⁴ (3t/2 − 2 sin ωt/ω + sin 2ωt/(4ω)) with the Schuler loop."""
    tr = generate_static(3000.0, 1.0, lat_deg=45.0)
    nm = nz.NoiseModel(gyro_arw=np.ones(3))
    c = cv.covariance_many([tr], nm, alignment="none")[0]
    g = float(earth.gravity(tr.lat[0], tr.alt[0]))
    re, rn = earth.principal_radii(tr.lat[:1], tr.alt[:1])
    w = math.sqrt(g / math.sqrt(re[0] * rn[0]))
    p = _half_trace(c.parts[:, 0] + c.parts[:, 2])
    t = c.t
    assert p[60] == pytest.approx(g**2 * t[60] ** 5 / 20, rel=2e-3)
    exact = g**2 / w**4 * (1.5 * t - 2 * np.sin(w * t) / w + np.sin(2 * w * t) / (4 * w))
    k = np.array([60, 300, 1000, 2000, 3000])
    assert np.max(np.abs(p[k] / exact[k] - 1)) < 6e-3     # Earth-rate couplings: 0.5 % at 50 min


# ----------------------------------------------------------------------------- Monte Carlo

NAV = dict(gyro_arw=np.full(3, 0.003 * DEG / 60), accel_vrw=np.full(3, 0.03 / 60),
           gyro_bi_sigma=np.full(3, 0.01 * DEG / 3600), gyro_bi_tau=np.full(3, 300.0),
           accel_bi_sigma=np.full(3, 50e-6 * units.G0), accel_bi_tau=np.full(3, 200.0))


def _monte_carlo(traj, noise: nz.NoiseModel, alignment: str, k_runs: int, seed: int
                 ) -> np.ndarray:
    """Position errors (K, n, 2) [m], model axes, of the nonlinear INS with noise only."""
    rng = np.random.default_rng(seed)
    sample = nz.sample_noise(noise, traj.time, k_runs, rng)
    model = ErrorModel.named("gyro_drifts")
    res = ins.fly(traj, model, np.zeros((k_runs, 3)), alignment=alignment, noise=sample)
    return res.pos_err


def _compare(P: np.ndarray, e: np.ndarray, epochs: list[int], n_se: float) -> None:
    """λ_max and trace of P (n, 2, 2) against the runs e (K, n, 2), within n_se standard
    errors of the Monte-Carlo estimates (estimated from the runs' own 4th moments)."""
    k_runs = e.shape[0]
    for i in epochs:
        lam, vec = np.linalg.eigh(P[i])
        x = e[:, i]
        r2 = np.sum(x * x, axis=1)
        tr_mc, tr_se = r2.mean(), r2.std() / math.sqrt(k_runs)
        assert abs(tr_mc - np.trace(P[i])) < n_se * tr_se, (i, tr_mc, np.trace(P[i]), tr_se)
        s = np.cov(x.T, bias=True)
        lam_mc = np.linalg.eigvalsh(s)[-1]
        proj = (x @ vec[:, -1]) ** 2
        lam_se = proj.std() / math.sqrt(k_runs)
        assert abs(lam_mc - lam[-1]) < n_se * lam_se, (i, lam_mc, lam[-1])


@pytest.fixture(scope="module")
def short_flight():
    return generate_member(3, 0, duration_s=600.0, dt=1.0)


@pytest.mark.parametrize("alignment", ["ground", "none"])
def test_covariance_matches_monte_carlo(short_flight, alignment: str) -> None:
    """All four sources, a 10-min flight with its manoeuvres; 400 INS runs: λ_max and trace
    within 4 standard errors at 4 epochs (ground: the alignment averages verified too)."""
    nm = nz.NoiseModel(**NAV, alignment_s=300.0)
    P = cv.covariance_many([short_flight], nm, alignment=alignment)[0].P
    e = _monte_carlo(short_flight, nm, alignment, 400, seed=11)
    _compare(P, e, [60, 200, 400, 600], 4.0)


def test_confidence_bound_holds_and_is_not_loose(short_flight) -> None:
    """c_p √λ_max(P_i) contains ≥ p of the runs (minus 3 binomial s.e.) and the runs'
    p-quantile is ≥ 0.75 of it, at several epochs; p = 0.9 and 0.99."""
    nm = nz.NoiseModel(**NAV, alignment_s=300.0)
    c = cv.covariance_many([short_flight], nm, alignment="ground")[0]
    e = _monte_carlo(short_flight, nm, "ground", 400, seed=12)
    err = np.linalg.norm(e, axis=-1)
    for p in (0.9, 0.99):
        bound = nz.confidence_factor(p) * np.sqrt(c.lambda_max())
        for i in (120, 300, 600):
            inside = np.mean(err[:, i] <= bound[i])
            assert inside >= p - 3 * math.sqrt(p * (1 - p) / err.shape[0])
            assert np.quantile(err[:, i], p) >= 0.75 * bound[i]


@pytest.mark.slow
def test_covariance_matches_monte_carlo_long() -> None:
    """3000 runs of two 30-min manoeuvring flights, 3 standard errors at 6 epochs."""
    nm = nz.NoiseModel(**NAV, alignment_s=600.0)
    for k in (0, 1):
        tr = generate_member(5, k, duration_s=1800.0, dt=1.0)
        P = cv.covariance_many([tr], nm, alignment="ground")[0].P
        e = _monte_carlo(tr, nm, "ground", 3000, seed=21 + k)
        _compare(P, e, [100, 300, 600, 900, 1200, 1800], 3.0)


def test_covariance_vectorised_over_flights_equals_one_by_one() -> None:
    """Stacking flights of different lengths (padding) changes nothing."""
    a = generate_member(3, 1, duration_s=400.0, dt=1.0)
    b = generate_member(3, 2, duration_s=300.0, dt=1.0)
    nm = nz.NoiseModel(**NAV)
    both = cv.covariance_many([a, b], nm)
    for one, tr in zip(both, (a, b), strict=True):
        alone = cv.covariance_many([tr], nm)[0]
        assert one.parts.shape == alone.parts.shape
        np.testing.assert_allclose(one.parts, alone.parts, rtol=1e-12,
                                   atol=1e-12 * np.abs(alone.parts).max())


# ----------------------------------------------------------------------------- budget radii

def test_radius_at_probability_closed_forms() -> None:
    """Isotropic: r = σ c_p exactly; flat (λ₂ → 0): the 1-D quantile σ Φ⁻¹((1+p)/2)."""
    for p in (0.5, 0.95, 0.99):
        assert bd.radius_at_probability(np.diag([4.0, 4.0]), p) == pytest.approx(
            2.0 * nz.confidence_factor(p), rel=1e-9)
        assert bd.radius_at_probability(np.diag([9.0, 1e-14]), p) == pytest.approx(
            3.0 * norm.ppf(0.5 + p / 2), rel=1e-5)
    rng = np.random.default_rng(0)
    P = np.array([[5.0, 1.5], [1.5, 2.0]])
    x = rng.multivariate_normal(np.zeros(2), P, size=400_000)
    r = bd.radius_at_probability(P, 0.95)
    assert np.mean(np.linalg.norm(x, axis=1) <= r) == pytest.approx(0.95, abs=2e-3)


# ----------------------------------------------------------------------------- pipeline

def _small_problem(tmp_path, noise: dict, confidence: float | None = 0.95) -> Problem:
    d = {
        "title": "noise small",
        "trajectories": {"synthetic": {"count": 2, "seed": 4, "duration_s": 900.0}},
        "model": {"parameters": "biases", "alignment": "ground"},
        "tolerance": {"kind": "circular", "radius_m": 1000.0, "horizon_s": 900.0,
                      "stride_s": 10.0},
        "noise": noise,
        "ball": {},
        "worst_case": {"spec": {"nu0": "0.01 deg/h", "df0": "50 ug"}},
        "output": {"dir": str(tmp_path / "out"), "plots": False, "report": False,
                   "verify": True},
    }
    if confidence is not None:
        d["tolerance"]["confidence"] = confidence
    return Problem.from_dict(d, source=str(tmp_path / "p.toml"), base_dir=tmp_path)


NAV_TOML = {"gyro_arw": "0.003 deg/sqrt(h)", "accel_vrw": "0.03 m/s/sqrt(h)",
            "gyro_bias_instability": {"sigma": "0.01 deg/h", "tau_s": 300},
            "accel_bias_instability": {"sigma": "50 ug", "tau_s": 200}}


def test_solve_at_confidence(tmp_path) -> None:
    """summary keys, noise_covariance.csv, budget.csv; the confidence bound = constant part
    + noise part at its epoch, against an independent recomputation; the ball against the
    reduced radius."""
    from tolsynth.app import pipeline

    pr = _small_problem(tmp_path, NAV_TOML)
    s = pipeline.run(pr, tmp_path / "out", quiet=True)
    out = tmp_path / "out"
    csv = pd.read_csv(out / "noise_covariance.csv")
    assert list(csv.columns) == ["trajectory", "time_s", "p_ee_m2", "p_en_m2", "p_nn_m2"]
    assert len(csv) == 2 * 901
    assert (csv.p_ee_m2 >= 0).all() and (csv.p_ee_m2 * csv.p_nn_m2 >= csv.p_en_m2**2 - 1e-9).all()
    w = s["worst_case"]
    assert w["max_error_m"] == pytest.approx(w["constant_m"] + w["noise_m"], rel=1e-12)
    assert w["confidence"] == 0.95
    # independent: every epoch's exact box maximum plus c_p √λmax of the csv
    c_p = nz.confidence_factor(0.95)
    a, b, c = csv.p_ee_m2.to_numpy(), csv.p_en_m2.to_numpy(), csv.p_nn_m2.to_numpy()
    lam = 0.5 * (a + c) + np.sqrt(0.25 * (a - c) ** 2 + b * b)
    sel = (csv.trajectory == w["trajectory"]) & (np.abs(csv.time_s - w["time_s"]) < 1e-6)
    assert c_p * math.sqrt(lam[sel.to_numpy()][0]) == pytest.approx(w["noise_m"], rel=1e-9)
    assert w["meets_tolerance"] == (w["max_error_m"] <= 1000.0)
    budget = pd.read_csv(out / "budget.csv")
    assert {"source", "variance_worst_m2", "share_worst", "rms_worst_m", "radius_m"} <= set(
        budget.columns)
    srcs = set(budget.source)
    assert {"gyro_arw", "accel_vrw", "nu0_1", "df0_1", "total (RSS)", "CEP (50 %)"} <= srcs
    parts = budget[budget.kind.isin(["constant", "random"])]
    tot = budget[budget.source == "total (RSS)"].iloc[0]
    assert parts.variance_worst_m2.sum() == pytest.approx(tot.variance_worst_m2, rel=1e-12)
    assert s["budget"]["r99_m"] > s["budget"]["r95_m"] > s["budget"]["cep_m"] > 0
    xlsx = pd.read_excel(out / "tolerances.xlsx", sheet_name="budget")
    assert list(xlsx.source) == list(budget.source)
    # the ball of the reduced radius is smaller than without noise, and guaranteed
    s0 = pipeline.run(_small_problem(tmp_path, NAV_TOML, confidence=None), tmp_path / "out0",
                      quiet=True)
    assert s["ball"]["radius"] < s0["ball"]["radius"]
    assert s["certificates"]["ball"]["guaranteed"]
    assert "noise_m" not in s0["worst_case"]
    assert json.loads((out / "summary.json").read_text())["noise"]["c_p"] == pytest.approx(c_p)


def test_noise_alone_exceeding_the_tolerance_is_answered(tmp_path) -> None:
    """A solve answers (the verdicts say no constant tolerance can meet it); the
    requirement object itself still refuses to build rows against a negative radius."""
    from tolsynth.app import pipeline
    from tolsynth.app.inputs import build_requirements
    from tolsynth.core import maps as mp
    from tolsynth.synth.requirements import build_rows

    pr = _small_problem(tmp_path, {"gyro_arw": "0.3 deg/sqrt(h)"}, confidence=0.99)
    s = pipeline.run(pr, tmp_path / "out", quiet=True)
    assert (tmp_path / "out" / "summary.json").exists()
    msg = s["verdicts"]["ball"]["text"]
    assert "random errors alone exceed the tolerance" in msg and "flight 'synthetic_00" in msg
    assert "at t = " in msg and "\n" not in msg and not s["verdicts"]["ball"]["ok"]
    assert not s["verdicts"]["worst_case"]["ok"]
    from tolsynth.app import noisestage
    from tolsynth.app.inputs import load_flights

    trajs = [t.until(900.0) for t in load_flights(pr, True)]
    maps = mp.compute_maps_many(trajs, pr.error_model(), "ground", progress=False)
    noise, reqs, _ = noisestage.load(pr, trajs, maps, build_requirements(pr), None)
    with pytest.raises(InfeasibleError) as exc:
        build_rows(mp.MapSet.stack(maps, 900.0, 10.0), reqs)
    assert "random errors alone exceed the tolerance" in str(exc.value)


# ----------------------------------------------------------------------------- joint box

def test_joint_box_guaranteed_by_brute_force() -> None:
    """Joint log-volume box over the 6 biases and 3 noise levels (accel bias instability
    fixed): every epoch checked independently (all 64 vertices of the constant box, the
    eigenvalues of Σ q_j P_ij), the relaxation's bound within 1e-6 of the objective, and the
    constant box smaller than the constant-only one (the noise costs tolerance)."""
    from tolsynth.core import maps as mp
    from tolsynth.synth import joint
    from tolsynth.synth.requirements import CircularTolerance

    nm = nz.NoiseModel(**NAV, alignment_s=300.0)
    trajs = [generate_member(4, k, duration_s=900.0, dt=1.0) for k in (0, 1)]
    model = ErrorModel.named("biases")
    maps = mp.compute_maps_many(trajs, model)
    covs = cv.covariance_many(trajs, nm)
    ms = mp.MapSet.stack(maps, 900.0)
    kw = dict(href_si=model.validity_caps(), caps_si=np.full(6, np.inf), groups=[[0, 1, 2]])
    free = ("gyro_arw", "accel_vrw", "gyro_bias_instability")
    caps = {"gyro_arw": 0.03 * DEG / 60, "accel_vrw": 0.3 / 60}
    jb = joint.joint_box(ms, CircularTolerance(1000.0), covs, nm, 0.99, noise_free=free,
                         noise_caps=caps, noise_fixed={"accel_bias_instability": 5e-4}, **kw)
    assert jb.guaranteed and jb.free_noise == free
    assert jb.objective_upper - jb.objective < 1e-6
    assert jb.sigma_si[3] == pytest.approx(5e-4)
    h, sig = jb.halfwidth_si, jb.sigma_si
    assert h[0] == pytest.approx(h[1]) == pytest.approx(h[2])
    signs = np.array(np.meshgrid(*[[-1.0, 1.0]] * 6)).reshape(6, -1).T   # (64, 6)
    c_p = nz.confidence_factor(0.99)
    q = nm.with_sigma(np.repeat(sig, 3) * np.where(nm.sigma > 0, 1.0, 0.0)).q
    worst = 0.0
    for mk, cvr in zip(maps, covs, strict=True):
        const = np.linalg.norm(np.einsum("nim,vm->nvi", mk.F, signs * h), axis=2).max(axis=1)
        lam = np.linalg.eigvalsh(np.einsum("j,njab->nab", q, cvr.parts))[:, -1]
        worst = max(worst, float(np.max((const + c_p * np.sqrt(lam))[1:] / 1000.0)))
    assert 1.0 - 1e-6 < worst <= 1.0 + 1e-9
    j0 = joint.joint_box(ms, CircularTolerance(1000.0), covs, nm, 0.99,
                         noise_fixed={s: 0.0 for s in nz.SOURCES}, **kw)
    assert j0.guaranteed and np.all(h < j0.halfwidth_si)


@pytest.mark.slow
def test_joint_box_in_the_pipeline(tmp_path) -> None:
    """[box] naming noise sources: summary.json joint_box, joint_box.csv."""
    from tolsynth.app import pipeline

    pr = _small_problem(tmp_path, NAV_TOML, confidence=0.99)
    d = copy.deepcopy(pr.data)
    d["box"] = {"objective": "logvolume",
                "caps": {"nu0": "0.1 deg/h", "df0": "1000 ug", "gyro_arw": "0.03 deg/sqrt(h)",
                         "accel_vrw": "0.3 m/s/sqrt(h)"},
                "fixed": {"accel_bias_instability": "50 ug"}}
    pr = Problem.from_dict(d, source=str(tmp_path / "p.toml"), base_dir=tmp_path)
    assert pr.noise_box["caps"]["gyro_arw"] == pytest.approx(0.03 * DEG / 60)
    s = pipeline.run(pr, tmp_path / "out", quiet=True)
    j = s["joint_box"]
    assert j["guaranteed"] and j["noise_free"] == ["gyro_arw", "accel_vrw"]
    assert j["nonlinear_check"] == "passed" and 0.99 < j["nonlinear_ratio_max"] <= 1.01
    assert j["gap"] < 1e-6 and j["ratio_to_constant_only_geomean"] < 1.0
    assert j["noise_sigma_si"]["accel_bias_instability"] == pytest.approx(50e-6 * units.G0)
    table = pd.read_csv(tmp_path / "out" / "joint_box.csv")
    assert set(table.parameter) >= {"nu0_1", "df0_3", "gyro_arw", "accel_bias_instability"}


def test_noise_box_keys_need_confidence() -> None:
    d = _problem({"gyro_arw": "0.002 deg/sqrt(h)"})
    d["box"]["caps"]["gyro_arw"] = "0.01 deg/sqrt(h)"
    with pytest.raises(ProblemError, match=r"\[box\]: noise sources in \[box\]"):
        Problem.from_dict(d, source="p.toml")
    d["tolerance"]["confidence"] = 0.9
    d["box"]["caps"]["gyro_arw"] = "0.01 deg/h"
    with pytest.raises(ProblemError, match=r"\[box\] caps.gyro_arw: unknown unit"):
        Problem.from_dict(d, source="p.toml")


def test_zero_noise_sample_changes_nothing(short_flight) -> None:
    """The INS with an all-zero noise sample flies exactly as without noise."""
    model = ErrorModel.named("biases")
    z = np.array([[1e-8, -2e-8, 0.5e-8, 3e-4, -1e-4, 2e-4]])
    zero = nz.SensorNoise(np.zeros((1, short_flight.n - 1, 3)),
                          np.zeros((1, short_flight.n - 1, 3)), np.zeros((1, 3)),
                          np.zeros((1, 3)))
    a = ins.fly(short_flight, model, z)
    b = ins.fly(short_flight, model, z, noise=zero)
    np.testing.assert_array_equal(a.pos_err, b.pos_err)


def test_console_lines() -> None:
    from tolsynth.app import noisestage

    lines = noisestage.summary_lines({
        "noise": {"max_sigma_m": 12.0, "max_sigma_trajectory": "f", "max_sigma_time_s": 60.0,
                  "confidence": 0.99, "c_p": 3.0349},
        "worst_case": {"confidence": 0.99, "max_error_m": 30.0, "constant_m": 10.0,
                       "noise_m": 20.0}})
    assert lines[0].startswith("  random errors: largest 1-sigma 12.0 m")
    assert "30.0 m = 10.0 m constant + 20.0 m random" in lines[1]


def test_report_has_the_noise_section(tmp_path) -> None:
    """report.html shows the random part, the confidence bound's split and the budget, with
    the numbers of summary.json."""
    from dataclasses import replace

    from tolsynth.app import pipeline

    pr = _small_problem(tmp_path, NAV_TOML)
    pr = replace(pr, output=replace(pr.output, report=True))
    s = pipeline.run(pr, tmp_path / "out", quiet=True, report=True)
    html = (tmp_path / "out" / "report.html").read_text()
    assert 'id="noise"' in html and "Random sensor errors" in html
    w, b = s["worst_case"], s["budget"]
    assert f"{w['max_error_m']:.1f} = {w['constant_m']:.1f} constant + {w['noise_m']:.1f}" in html
    assert f"{b['total_rms_m']:.1f}" in html and f"{b['r99_m']:.1f}" in html
    assert "total (RSS)" in html              # the budget table itself

"""Velocity, tilt and azimuth tolerances at a confidence level: their covariance blocks
against closed forms at rest and a Monte-Carlo of the nonlinear INS with noise, the reduced
tolerance R − c·σ, and a solve whose worst case at confidence is recomputed independently
(brute force over the spec box's vertices plus the random radius)."""

from __future__ import annotations

import copy
import itertools
import json
import math

import numpy as np
import pytest
from scipy.stats import chi2, norm

from tolsynth.app.problem import DEMO, Problem
from tolsynth.core import covariance as cv
from tolsynth.core import earth, units
from tolsynth.core import maps as mp
from tolsynth.core import noise as nz
from tolsynth.core.errormodel import ErrorModel
from tolsynth.errors import InputError, ProblemError
from tolsynth.sim import ins
from tolsynth.sim.flights import generate_member, generate_static
from tolsynth.synth import confidence as cf
from tolsynth.synth.requirements import AttitudeTolerance, VelocityTolerance

DEG = math.pi / 180.0
KINDS = ("position", "velocity", "tilt", "azimuth")

NAV = dict(gyro_arw=np.full(3, 0.003 * DEG / 60), accel_vrw=np.full(3, 0.03 / 60),
           gyro_bi_sigma=np.full(3, 0.01 * DEG / 3600), gyro_bi_tau=np.full(3, 300.0),
           accel_bi_sigma=np.full(3, 50e-6 * units.G0), accel_bi_tau=np.full(3, 200.0))


# ----------------------------------------------------------------------------- closed forms

@pytest.fixture(scope="module")
def rest():
    """A level static trajectory (body x, z horizontal, y up), unit white noise of every
    channel, no alignment; g and the Schuler frequency ω there."""
    tr = generate_static(3000.0, 1.0, lat_deg=45.0)
    nm = nz.NoiseModel(gyro_arw=np.ones(3), accel_vrw=np.ones(3))
    c = cv.covariance_many([tr], nm, alignment="none", outputs=KINDS)[0]
    g = float(earth.gravity(tr.lat[0], tr.alt[0]))
    re, rn = earth.principal_radii(tr.lat[:1], tr.alt[:1])
    return c, g, math.sqrt(g / math.sqrt(re[0] * rn[0]))


def _half_trace(p: np.ndarray) -> np.ndarray:
    return 0.5 * np.trace(p, axis1=-2, axis2=-1)


def test_velocity_and_tilt_at_rest_follow_the_schuler_loop(rest) -> None:
    """Unit q of the horizontal accelerometers: per-axis velocity variance
    t/2 + sin 2ωt/(4ω) (δv = ∫ cos ω(t − s) dw); of the horizontal gyros: the same for the
    tilts and g²/ω² (t/2 − sin 2ωt/(4ω)) for the velocity. Earth-rate couplings (Ω/ω ≈ 0.06
    enters squared over a Schuler period) allow 0.6 % as for the position closed forms."""
    c, g, w = rest
    t = c.t
    k = np.array([60, 300, 1000, 2000, 3000])
    ix = [nz.COMPONENTS.index(n) for n in ("accel_vrw_1", "accel_vrw_3")]
    ig = [nz.COMPONENTS.index(n) for n in ("gyro_arw_1", "gyro_arw_3")]
    vel = c.outputs["velocity"]
    cosine = t / 2 + np.sin(2 * w * t) / (4 * w)
    sine = g**2 / w**2 * (t / 2 - np.sin(2 * w * t) / (4 * w))
    assert _half_trace(vel[:, ix].sum(1))[60] == pytest.approx(60.0, rel=2e-3)   # q t early
    assert np.max(np.abs(_half_trace(vel[:, ix].sum(1))[k] / cosine[k] - 1)) < 6e-3
    assert np.max(np.abs(_half_trace(vel[:, ig].sum(1))[k] / sine[k] - 1)) < 6e-3
    tilt = c.outputs["tilt"]
    assert np.max(np.abs(_half_trace(tilt[:, ig].sum(1))[k] / cosine[k] - 1)) < 6e-3
    # the vertical gyro (body y at rest) drives the azimuth as a random walk, q t
    az = c.outputs["azimuth"][:, nz.COMPONENTS.index("gyro_arw_2"), 0, 0]
    assert az[300] == pytest.approx(300.0, rel=2e-3)


def test_position_block_unchanged_and_only_the_asked_blocks_kept() -> None:
    tr = generate_member(3, 1, duration_s=300.0, dt=1.0)
    nm = nz.NoiseModel(**NAV)
    alone = cv.covariance_many([tr], nm)[0]
    full = cv.covariance_many([tr], nm, outputs=("position", "azimuth", "velocity"))[0]
    assert np.array_equal(alone.parts, full.parts)                     # bit-identical
    assert alone.outputs == {} and sorted(full.outputs) == ["azimuth", "velocity"]
    assert full.outputs["velocity"].shape == (tr.n, 12, 2, 2)
    assert full.outputs["azimuth"].shape == (tr.n, 12, 1, 1)
    with pytest.raises(InputError, match="tilt covariance was not propagated"):
        full.lambda_max(kind="tilt")
    with pytest.raises(InputError, match="unknown output 'heading'"):
        cv.covariance_many([tr], nm, outputs=("heading",))


def test_vectorised_over_flights_equals_one_by_one() -> None:
    a = generate_member(3, 1, duration_s=400.0, dt=1.0)
    b = generate_member(3, 2, duration_s=300.0, dt=1.0)
    nm = nz.NoiseModel(**NAV)
    both = cv.covariance_many([a, b], nm, outputs=KINDS, chunk=64)
    for one, tr in zip(both, (a, b), strict=True):
        alone = cv.covariance_many([tr], nm, outputs=KINDS)[0]
        for kind in KINDS[1:]:
            ref = alone.outputs[kind]
            np.testing.assert_allclose(one.outputs[kind], ref, rtol=1e-12,
                                       atol=1e-12 * np.abs(ref).max())


# ----------------------------------------------------------------------------- Monte Carlo

@pytest.fixture(scope="module")
def flown():
    """400 nonlinear-INS runs of a 10-min manoeuvring flight with all four noise sources
    (ground alignment), and the propagated covariance of every output."""
    tr = generate_member(3, 0, duration_s=600.0, dt=1.0)
    nm = nz.NoiseModel(**NAV, alignment_s=300.0)
    c = cv.covariance_many([tr], nm, alignment="ground", outputs=KINDS)[0]
    sample = nz.sample_noise(nm, tr.time, 400, np.random.default_rng(31))
    res = ins.fly(tr, ErrorModel.named("gyro_drifts"), np.zeros((400, 3)), alignment="ground",
                  noise=sample)
    return c, {"velocity": res.vel_err, "tilt": res.att_err[..., :2],
               "azimuth": res.att_err[..., 2:3]}


@pytest.mark.parametrize("kind", ["velocity", "tilt", "azimuth"])
def test_covariance_blocks_match_the_nonlinear_ins(flown, kind: str) -> None:
    """Trace and λ_max of each block against the runs' second moments, within 4 standard
    errors estimated from the runs' own fourth moments (as for the position)."""
    c, runs = flown
    P = c.covariance(kind)
    e = runs[kind]
    n = e.shape[0]
    for i in (60, 200, 400, 600):
        x = e[:, i]
        r2 = np.sum(x * x, axis=1)
        assert abs(r2.mean() - np.trace(P[i])) < 4 * r2.std() / math.sqrt(n), (kind, i)
        lam, vec = np.linalg.eigh(P[i])
        proj = (x @ vec[:, -1]) ** 2
        assert abs(proj.mean() - lam[-1]) < 4 * proj.std() / math.sqrt(n), (kind, i)


def test_radii_contain_p_of_the_runs(flown) -> None:
    """r = c_p √λmax (velocity, tilt) and Φ⁻¹((1+p)/2) σ (azimuth, exact in 1-D) hold ≥ p of
    the runs less 3 binomial standard errors; the azimuth's is not conservative: its
    coverage is p within 3 binomial standard errors."""
    c, runs = flown
    for p in (0.9, 0.99):
        radius = cf.noise_radius([c], p)
        for kind in ("velocity", "tilt", "azimuth"):
            r = radius.tables[kind][c.trajectory][1]
            err = np.linalg.norm(runs[kind], axis=-1)
            se = math.sqrt(p * (1 - p) / err.shape[0])
            for i in (120, 300, 600):
                inside = np.mean(err[:, i] <= r[i])
                assert inside >= p - 3 * se, (kind, p, i, inside)
                if kind == "azimuth":
                    assert inside <= p + 3 * se, (p, i, inside)


@pytest.mark.parametrize("equations", ["paper", "complete"])
def test_blocks_match_a_monte_carlo_of_the_linear_model(equations: str) -> None:
    """The discrete noise model (white + Gauss–Markov channels, :func:`nz.sample_noise`)
    pushed through the maps' own transitions x ← M x + Gd u and output rows T x, 3000 runs:
    the sample second moments of every output kind against the propagated blocks, trace
    and λ_max within 4 standard errors (from the runs' fourth moments). The paper's ΔV
    mixes in position and azimuth: its block is T X Tᵀ of the full state."""
    tr = generate_member(3, 0, duration_s=300.0, dt=1.0)
    nm = nz.NoiseModel(**NAV)
    c = cv.covariance_many([tr], nm, alignment="none", equations=equations, outputs=KINDS)[0]
    eq, step, omit = mp._validate_options("none", None, equations)
    kin, dt = mp._stacked_kinematics([tr], eq)
    m, gd = cv._transitions(kin, dt, 0, tr.n - 1, eq, step, omit, ErrorModel(cv._BIAS_MODEL))
    t_out = mp._output_transform(kin, eq, 7)[:, 0]                       # (n, 7, 7)
    runs = 3000
    sample = nz.sample_noise(nm, tr.time, runs, np.random.default_rng(41))
    u = np.concatenate([sample.accel, sample.gyro], axis=-1)             # (runs, n − 1, 6)
    x = np.zeros((runs, 7))
    outs = {}
    check = (60, 150, 300)
    for k in range(tr.n - 1):
        x = x @ m[k, 0].T + u[:, k] @ gd[k, 0].T
        if k + 1 in check:
            outs[k + 1] = x @ t_out[k + 1].T
    for kind, rows in cv.OUTPUT_ROWS.items():
        P = c.covariance(kind)
        for i in check:
            e = outs[i][:, list(rows)]
            r2 = np.sum(e * e, axis=1)
            assert abs(r2.mean() - np.trace(P[i])) < 4 * r2.std() / math.sqrt(runs), (kind, i)
            lam, vec = np.linalg.eigh(P[i])
            proj = (e @ vec[:, -1]) ** 2
            assert abs(proj.mean() - lam[-1]) < 4 * proj.std() / math.sqrt(runs), (kind, i)


@pytest.mark.parametrize("equations", ["paper", "complete"])
def test_a_frozen_bias_gives_the_outer_products_of_the_maps(equations: str) -> None:
    """A Gauss–Markov bias with τ → ∞ is a constant bias b ~ N(0, 1): its covariance part
    must be M_j M_jᵀ with M_j the velocity / attitude map column of that sensor channel,
    computed by the maps' own code (compute_maps_many, alignment none). Exact but for
    round-off and Δt/τ = 2e-12: this checks the output transform T X Tᵀ (the paper's ΔV
    takes in position and azimuth, the complete model's β₃ the position)."""
    tr = generate_member(2, 1, duration_s=1800.0, dt=2.0)
    nm = nz.NoiseModel(gyro_bi_sigma=np.ones(3), gyro_bi_tau=np.full(3, 1e12),
                       accel_bi_sigma=np.ones(3), accel_bi_tau=np.full(3, 1e12))
    c = cv.covariance_many([tr], nm, alignment="none", equations=equations, outputs=KINDS)[0]
    maps = mp.compute_maps_many([tr], ErrorModel(cv._BIAS_MODEL), "none", equations=equations)[0]
    cols = {"position": maps.F, "velocity": maps.V, "tilt": maps.A[:, :2],
            "azimuth": maps.A[:, 2:]}
    re, _ = earth.principal_radii(tr.lat, tr.alt)
    f = np.abs(np.tan(tr.lat)) / re                     # β₃ = φ_U − tan φ Δr_E / R (complete)
    for j in np.flatnonzero(nm.markov):
        for kind, mk in cols.items():
            col = mk[:, :, nm.channels[j]]                                 # (n, d)
            ref = col[:, :, None] * col[:, None, :]
            got = c.parts[:, j] if kind == "position" else c.outputs[kind][:, j]
            # round-off: 900 steps of M X Mᵀ mixing states 10¹⁰ apart in scale leave ~1e-8
            # of a block's largest value; the transform's own terms are 2e-4 … 5e-4 of it
            atol = 1e-6 * np.abs(ref).max()
            if kind == "azimuth":
                # T X Tᵀ of β₃ cancels its two terms φ_U ≈ tan φ Δr_E / R (an accelerometer
                # bias moves β₃ 10⁻⁶ of its tilt): round-off is eps-relative to the terms,
                # (f ‖F_j‖ + |β₃|)², not to the result; 1e-12 of it allows 10⁴ eps
                scale = f * np.linalg.norm(maps.F[:, :, nm.channels[j]], axis=1) + np.abs(col[:, 0])
                atol = 1e-12 * scale[:, None, None] ** 2 + atol
            np.testing.assert_array_less(np.abs(got - ref), 1e-6 * np.abs(ref) + atol + 1e-300,
                                         err_msg=f"{kind} {nz.COMPONENTS[j]}")


# ----------------------------------------------------------------------------- reduced tolerance

def test_factors() -> None:
    """c_p from the χ²₂ quantile, the azimuth's from the normal one."""
    for p in (0.5, 0.95, 0.99):
        assert cf.kind_factor("velocity", p) == pytest.approx(math.sqrt(chi2.ppf(p, 2)), rel=1e-12)
        assert cf.kind_factor("azimuth", p) == pytest.approx(norm.ppf(0.5 + p / 2), rel=1e-12)


def test_reduced_tolerance_is_r_minus_c_sigma() -> None:
    """The rows of velocity / tilt / azimuth at confidence p carry R − c·σ with σ from the
    propagated blocks (eigenvalues by numpy, factors from scipy), and G scaled by R/(R − cσ)."""
    tr = generate_member(3, 1, duration_s=300.0, dt=1.0)
    nm = nz.NoiseModel(**NAV)
    c = cv.covariance_many([tr], nm, outputs=KINDS)[0]
    ms = mp.MapSet.stack(mp.compute_maps_many([tr], ErrorModel.named("biases")), None, 10.0)
    p, vmax, tilt, az = 0.95, 2.0, 200 * units.ARCSEC, 3600 * units.ARCSEC
    radius = cf.noise_radius([c], p)
    reqs = cf.with_confidence([VelocityTolerance(vmax), AttitudeTolerance(tilt, az)], radius)
    idx = np.flatnonzero(mp.select_epochs(c.t, None, 10.0))
    c2 = math.sqrt(chi2.ppf(p, 2))
    sig_v = np.sqrt(np.linalg.eigvalsh(c.covariance("velocity")[idx])[:, -1])
    sig_t = np.sqrt(np.linalg.eigvalsh(c.covariance("tilt")[idx])[:, -1])
    sig_a = np.sqrt(c.covariance("azimuth")[idx, 0, 0])
    rv = reqs[0].rows(ms)
    np.testing.assert_allclose(rv.tol, vmax - c2 * sig_v, rtol=1e-12)
    base = VelocityTolerance(vmax).rows(ms)
    np.testing.assert_allclose(rv.G, base.G * (vmax / rv.tol)[:, None, None], rtol=1e-12)
    ra = reqs[1].rows(ms)
    np.testing.assert_allclose(ra.tol[ra.block == 0], tilt - c2 * sig_t, rtol=1e-12)
    np.testing.assert_allclose(ra.tol[ra.block == 1], az - norm.ppf(0.5 + p / 2) * sig_a,
                               rtol=1e-12)
    with pytest.raises(InputError, match="velocity error was not propagated"):
        cf.with_confidence([VelocityTolerance(vmax)], cf.noise_radius(
            cv.covariance_many([tr], nm), p))


# ----------------------------------------------------------------------------- pipeline

def _problem_dict(tmp_path, velocity_mps: float, noise: dict, confidence: float = 0.95,
                  **extra) -> dict:
    return {
        "title": "velocity at confidence",
        "trajectories": {"synthetic": {"count": 2, "seed": 4, "duration_s": 600.0}},
        "model": {"parameters": "biases", "alignment": "ground"},
        "tolerance": {"kind": "circular", "radius_m": 5000.0, "horizon_s": 600.0,
                      "stride_s": 10.0, "velocity_mps": velocity_mps,
                      "confidence": confidence, **extra},
        "noise": noise,
        "ball": {},
        "worst_case": {"spec": {"nu0": "0.01 deg/h", "df0": "50 ug"}},
        "output": {"dir": str(tmp_path / "out"), "plots": False, "report": False,
                   "verify": False},
    }


NAV_TOML = {"gyro_arw": "0.003 deg/sqrt(h)", "accel_vrw": "0.03 m/s/sqrt(h)",
            "gyro_bias_instability": {"sigma": "0.01 deg/h", "tau_s": 300},
            "accel_bias_instability": {"sigma": "50 ug", "tau_s": 200}}


def test_velocity_worst_case_at_confidence(tmp_path) -> None:
    """worst_case.requirements.velocity = max_i (exact constant part + c_p √λmax(P_V,i)) / V
    over every epoch 0 < t ≤ horizon:
    the constant part by brute force over the 2⁶ vertices of the spec box, the radius from
    eigenvalues of the propagated velocity covariance."""
    from tolsynth.app import pipeline
    from tolsynth.app.inputs import load_flights, si_vector

    vmax = 3.0
    pr = Problem.from_dict(_problem_dict(tmp_path, vmax, NAV_TOML),
                           source=str(tmp_path / "p.toml"), base_dir=tmp_path)
    s = pipeline.run(pr, tmp_path / "out", quiet=True)
    v = s["worst_case"]["requirements"]["velocity"]
    # independent recomputation
    trajs = [t.until(600.0) for t in load_flights(pr, True)]
    model = pr.error_model()
    maps = mp.compute_maps_many(trajs, model, "ground")
    covs = cv.covariance_many(trajs, pr.noise, "ground", outputs=("velocity",))
    h = si_vector(model, pr.worst_case.spec)
    verts = np.array(list(itertools.product((-1.0, 1.0), repeat=model.m))) * h   # (64, m)
    c_p = math.sqrt(chi2.ppf(0.95, 2))
    best = (-1.0, None)
    for mp_k, c in zip(maps, covs, strict=True):
        keep = (mp_k.t > 0) & (mp_k.t <= 600.0)              # the worst case: every epoch
        const = np.linalg.norm(np.einsum("nrm,vm->nvr", mp_k.V[keep], verts), axis=2).max(1)
        r = c_p * np.sqrt(np.linalg.eigvalsh(c.covariance("velocity")[keep])[:, -1])
        i = int(np.argmax(const + r))
        if const[i] + r[i] > best[0]:
            best = (const[i] + r[i], (const[i], r[i], c.trajectory, float(mp_k.t[keep][i])))
    bound, (const, r, traj, t) = best
    assert v["unit"] == "m/s" and v["tolerance"] == vmax and v["confidence"] == 0.95
    assert v["max_error"] == pytest.approx(bound, rel=1e-9)
    assert v["constant_part"] == pytest.approx(const, rel=1e-9)
    assert v["random_part"] == pytest.approx(r, rel=1e-9)
    assert v["reduced_tolerance"] == pytest.approx(vmax - r, rel=1e-9)
    assert (v["trajectory"], v["time_s"]) == (traj, t)
    assert v["ratio_to_tolerance"] == pytest.approx(bound / vmax, rel=1e-9)
    assert v["meets"] == (bound <= vmax)
    assert sum(d["contribution"] for d in v["drivers"]) == pytest.approx(const, rel=1e-9)
    # the position entry keeps its own bound, the listing says the confidence of each kind
    assert s["worst_case"]["requirements"]["position"]["unit"] == "m"
    kinds = {q["kind"]: q["confidence"] for q in s["problem"]["requirements"]}
    assert kinds == {"position": 0.95, "velocity": 0.95}
    text = s["verdicts"]["worst_case velocity"]["text"]
    assert "at 95 %" in text and "m/s constant +" in text and "velocity tolerance" in text


def test_random_velocity_alone_above_the_tolerance_is_answered(tmp_path) -> None:
    """Exit 0; ball: "no constant-error tolerance can meet this" naming the velocity; the
    random part of the summary against an independent c_p √λmax(P_V)."""
    from tolsynth.app import cli

    d = _problem_dict(tmp_path, 0.05, {"accel_vrw": "0.3 m/s/sqrt(h)"})
    (tmp_path / "p.toml").write_text(Problem.from_dict(d, source="p.toml").to_toml())
    code = cli.main(["solve", str(tmp_path / "p.toml"), "--out", str(tmp_path / "out"),
                     "--quiet", "--no-plots"])
    assert code == 0
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    alone = s["noise"]["random_alone"]
    assert alone["exceeds"] is True and alone["kind"] == "velocity" and alone["unit"] == "m/s"
    assert alone["requirements"]["position"]["exceeds"] is False
    ball = s["verdicts"]["ball"]
    assert not ball["ok"] and "\n" not in ball["text"]
    assert ball["text"].startswith("no constant-error tolerance can meet this: the random "
                                   "errors alone exceed the velocity tolerance at confidence "
                                   "0.95: 2.45·√λmax(P_velocity) = ")
    assert ">= 0.05 m/s on flight 'synthetic_0" in ball["text"]
    assert s["ball"]["answered"] is False
    v = s["worst_case"]["requirements"]["velocity"]
    assert v["meets"] is False and v["random_alone"]["random"] == pytest.approx(
        alone["random"], rel=1e-12)
    assert not s["verdicts"]["worst_case"]["ok"] and s["worst_case"]["meets_tolerance"] is False
    # the position's own bound at confidence stays judged on its own (far below R = 5 km)
    pos = s["worst_case"]["requirements"]["position"]
    assert pos["ratio_to_tolerance"] < 1 and pos["meets"] is True


def test_velocity_and_attitude_with_confidence_are_accepted() -> None:
    d = copy.deepcopy(DEMO)
    d["noise"] = {"gyro_arw": "0.002 deg/sqrt(h)"}
    d["tolerance"].update(confidence=0.9, velocity_mps=5.0, tilt_arcsec=60.0,
                          azimuth_arcmin=5.0)
    p = Problem.from_dict(d, source="p.toml")
    assert p.tolerance.confidence == 0.9 and p.tolerance.velocity_mps == 5.0
    d["box"] = {"shape": {"gyro_arw": "0.002 deg/sqrt(h)"}}
    with pytest.raises(ProblemError) as exc:
        Problem.from_dict(d, source="p.toml")
    msg = str(exc.value)
    assert msg.startswith("p.toml: [box]") and "position tolerances only" in msg
    assert "\n" not in msg

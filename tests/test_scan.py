"""The streamed scan's candidate epochs: they span every direction of κ the rows
span, so a first solve on them is bounded whenever the in-memory one is; the streamed
ellipsoid equals the in-memory one to solver accuracy, certified on every epoch."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from tolsynth.app import pipeline
from tolsynth.app.problem import DEMO, Problem
from tolsynth.compute.reduce import scan, span_rows
from tolsynth.synth.checks import GUARANTEE_TOL
from tolsynth.synth.requirements import CircularTolerance, build_rows

DURATION = 900.0


def _ellipsoid_problem(compute: dict | None = None) -> Problem:
    """2 synthetic flights of 900 s, 2 km, stride 10 s, the ellipsoid only."""
    d = copy.deepcopy(DEMO)
    for k in ("ball", "box", "worst_case", "tighten"):
        d.pop(k, None)
    d["ellipsoid"] = {}
    d["trajectories"] = {"synthetic": {"count": 2, "seed": 1, "duration_s": DURATION,
                                       "dt_s": 1.0}}
    d["tolerance"].update(horizon_s=DURATION, stride_s=10.0)
    d["output"] = {"plots": False, "report": False, "verify": False}
    if compute is not None:
        d["compute"] = compute
    return Problem.from_dict(d, source="<scan test>")


def _all_rows():
    from tolsynth.app.fleet import flight_source
    from tolsynth.compute.source import _stack

    src = flight_source(_ellipsoid_problem())
    ms = _stack(src.maps(range(src.n), outputs="position"), DURATION)
    return src, ms, build_rows(ms, [CircularTolerance(2000.0, DURATION)])


def _scaled_rank(G: np.ndarray) -> int:
    cn = np.sqrt(np.max(np.einsum("krj,krj->kj", G, G), axis=0))
    A = (G / np.where(cn > 0, cn, 1.0)).reshape(-1, G.shape[2])
    s = np.linalg.svd(A, compute_uv=False)
    return int(np.sum(s > 1e-9 * s[0]))


def test_span_rows_completes_the_span_and_no_more() -> None:
    """Greedy completion reaches the rank of all rows; a direction no row constrains stays
    free (the solver then refuses as on all rows)."""
    rng = np.random.default_rng(3)
    m = 6
    G = rng.normal(size=(40, 2, m)) * np.array([1e-6, 1.0, 1e3, 1.0, 1.0, 1.0])
    have = np.array([0])                                      # rank 2
    add = span_rows(G, have)
    assert _scaled_rank(G[np.r_[have, add]]) == m and len(add) == 2   # 2 rows per epoch
    assert len(span_rows(G, np.arange(40))) == 0
    G0 = G.copy()
    G0[:, :, 4] = G0[:, :, 3]                                 # κ₃ − κ₄ unconstrained
    add = span_rows(G0, have)
    assert _scaled_rank(G0[np.r_[have, add]]) == _scaled_rank(G0) == m - 1


def test_scan_candidates_span_kappa() -> None:
    """The candidates of the scan (σ₁ peaks, single-parameter maxima, span completion)
    constrain every direction of κ: their stacked rows have rank m."""
    src, ms, rows = _all_rows()
    part = scan(src.chunk(range(src.n)), [], 4)
    chosen = set(zip(part.candidates.flight.tolist(), part.candidates.t.tolist(),
                     strict=True))
    keep = np.array([(int(f), float(t)) in chosen
                     for f, t in zip(ms.traj, ms.t, strict=True)])
    G = rows.G[keep[rows.epoch]]
    assert _scaled_rank(G) == _scaled_rank(rows.G) == ms.model.m
    # each parameter's single-parameter limit (its largest column norm) is a candidate
    col = np.einsum("krj,krj->kj", rows.G, rows.G)
    best = set(zip(np.asarray(ms.traj)[rows.epoch[np.argmax(col, axis=0)]].tolist(),
                   np.asarray(ms.t)[rows.epoch[np.argmax(col, axis=0)]].tolist(), strict=True))
    assert best <= chosen


@pytest.fixture(scope="module")
def ellipsoids(tmp_path_factory):
    out = tmp_path_factory.mktemp("ell")
    mem = pipeline.run(_ellipsoid_problem(), out / "mem", quiet=True)
    stream = pipeline.run(_ellipsoid_problem({"engine": "local", "chunk_flights": 1}),
                          out / "stream", quiet=True)
    return mem, stream


def test_streamed_ellipsoid_equals_in_memory(ellipsoids) -> None:
    """The former defect: with [compute] the first solve on the candidates was refused
    as unbounded. Now both solves are certified on every epoch and their volumes agree to
    the solvers' accuracy (each certificate's relative volume gap)."""
    mem, stream = (e["ellipsoid"] for e in ellipsoids)
    _, ms, rows = _all_rows()
    for e in (mem, stream):
        assert e["guaranteed"] and e["certificate"]["status"] == "optimal"
        X = np.asarray(e["shape_dimensionless"], float)
        # independent exact check of every epoch: λ_max(G_k X G_kᵀ) by eigvalsh
        lam = np.linalg.eigvalsh(np.einsum("kri,ij,ksj->krs", rows.G, X, rows.G))[:, -1]
        assert lam.max() <= 1.0 + GUARANTEE_TOL
        caps = ms.model.validity_caps() * ms.model.scale
        assert np.all(np.sqrt(np.diag(X)) <= caps * (1.0 + GUARANTEE_TOL))
    assert stream["all_epochs_check"]["epochs"] == len(ms)
    assert stream["all_epochs_check"]["candidate_epochs"] < len(ms) / 10
    gap = max(mem["gap"], stream["gap"], 1e-9)
    assert stream["geo_mean_radius"] == pytest.approx(mem["geo_mean_radius"], rel=gap)
    assert stream["geo_mean_radius"] <= mem["geo_mean_upper"] * (1.0 + 1e-9)
    assert mem["geo_mean_radius"] <= stream["geo_mean_upper"] * (1.0 + 1e-9)


def _box_problem(compute: dict) -> Problem:
    """3 synthetic flights of 1200 s, 2 km, the ball and the uniform box."""
    d = copy.deepcopy(DEMO)
    for k in ("worst_case", "tighten"):
        d.pop(k, None)
    d["box"]["objective"] = ["uniform"]
    d["trajectories"] = {"synthetic": {"count": 3, "seed": 1, "duration_s": 1200.0,
                                       "dt_s": 1.0}}
    d["tolerance"]["horizon_s"] = 1200.0
    d["output"] = {"plots": False, "report": False, "verify": False}
    d["compute"] = compute
    return Problem.from_dict(d, source="<scan test>")


def test_resolve_certified_from_the_check(tmp_path, monkeypatch) -> None:
    """The scan misses the binding epochs of the box and the ball (removed from its
    candidates): the first check finds them; the re-solved box and ball are certified
    from that check (near epochs exactly, every other row by ratio(h') ≤ max_j(h'_j/h_j)
    · ratio(h)) with no second pass over every epoch — the same results, bit for bit, as
    with the second pass, and an independent exact check of every epoch agrees."""
    import tolsynth.app.fleet as fleet
    import tolsynth.compute.tasks as engine_tasks
    from tolsynth.app.fleet import flight_source
    from tolsynth.compute import reduce
    from tolsynth.compute.source import _stack

    comp = {"engine": "local", "chunk_flights": 2}
    ref = pipeline.run(_box_problem(comp), tmp_path / "ref", quiet=True)
    src = flight_source(_box_problem(comp))
    ms = _stack(src.maps(range(src.n), outputs="position"), 1200.0)
    rows = build_rows(ms, [CircularTolerance(2000.0, 1200.0)])
    scale = ms.model.scale
    h = np.array(list(ref["box"]["halfwidth_si"].values())) * scale
    ep = rows.epoch[(rows.box_ratio(h)[0] >= 1.0 - 1e-9)
                    | (rows.sigma()[0] * ref["ball"]["radius"] >= 1.0 - 1e-9)]
    drop = set(zip(np.asarray(ms.traj)[ep].tolist(), np.asarray(ms.t)[ep].tolist(),
                   strict=True))
    real = reduce.scan

    def scan_missing(ch, probes, per_flight, all_epochs, stride_counts=None):
        part = real(ch, probes, per_flight, all_epochs, stride_counts)
        c = part.candidates
        k = np.array([(f, t) not in drop for f, t in zip(c.flight.tolist(), c.t.tolist(),
                                                          strict=True)], bool)
        part.candidates = reduce.EpochMaps(c.flight[k], c.t[k], c.F[k], c.V[k], c.A[k])
        return part

    monkeypatch.setattr(engine_tasks, "scan", scan_missing)
    new = pipeline.run(_box_problem(comp), tmp_path / "new", quiet=True)
    monkeypatch.setattr(fleet.FleetRun, "_certify_from_check", lambda *a, **k: False)
    old = pipeline.run(_box_problem(comp), tmp_path / "old", quiet=True)
    for name in ("box", "ball"):
        an, ao = new[name]["all_epochs_check"], old[name]["all_epochs_check"]
        assert an["rounds"] == ao["rounds"] == 1 and "certified_from_check" in an
        assert an["checks"] == 1 and ao["checks"] == 2
    assert new["compute"]["rounds"] == old["compute"]["rounds"] - 1
    assert new["ball"]["radius"] == old["ball"]["radius"] == ref["ball"]["radius"]
    bn = new["box"]
    assert bn["halfwidth_si"] == old["box"]["halfwidth_si"] and bn["guaranteed"]
    hn = np.array(list(bn["halfwidth_si"].values())) * scale
    exact = rows.box_ratio(hn)[0].max()                # independent: every epoch
    assert exact <= 1.0 + GUARANTEE_TOL
    assert bn["all_epochs_check"]["max_violation"] == pytest.approx(exact - 1.0, abs=1e-12)


@pytest.mark.parametrize("with_bounds", [True, False])
def test_rest_bound_holds_on_every_other_row(with_bounds) -> None:
    """check()'s near epochs and rest bound, with and without the block bounds: for boxes
    h' near h (grown on some axes, shrunk on others) and a larger ball, the bound of
    :func:`rest_bound` is at least the exact ratio (brute force) on every row outside the
    near epochs, and the near epochs are every epoch above 1/(1 + margin)."""
    import dataclasses

    from tolsynth.compute.reduce import NEAR_MARGIN, check, rest_bound

    src, ms, rows = _all_rows()
    ch = src.chunk(range(src.n))
    if not with_bounds:
        ch = dataclasses.replace(ch, bounds=None)
    col = np.sqrt(np.einsum("krj,krj->kj", ch.rows.G, ch.rows.G)).max(axis=0)
    h = 0.6 / (col * ch.rows.m)                          # a box with ratios ≈ 0.5–1
    h *= 1.0 / ch.rows.box_ratio(h)[0].max() * 1.005      # max ratio 1.005
    r_all = 1.0 / ch.rows.sigma()[0].max() * 1.003
    probes = [("box", h), ("ball", r_all)]
    part = check(ch, probes, 200, GUARANTEE_TOL)
    rng = np.random.default_rng(5)
    key = np.c_[np.asarray(ch.row_flight, float), np.asarray(ch.mapset.t)[ch.rows.epoch]]
    for i, (kind, _) in enumerate(probes):
        near = set(zip(part.near[i][0].tolist(), part.near[i][1].tolist(), strict=True))
        in_near = np.array([(int(f), float(t)) in near for f, t in key])
        exact_old = (ch.rows.box_ratio(h)[0] if kind == "box"
                     else ch.rows.sigma()[0] * r_all)
        assert np.all(in_near | (exact_old <= 1.0 / (1.0 + NEAR_MARGIN)))
        assert 0 < in_near.sum() < len(in_near)
        for _ in range(4):
            if kind == "box":
                new = ("box", h * rng.uniform(0.97, 1.02, size=h.shape))
                exact = ch.rows.box_ratio(new[1])[0]
            else:
                new = ("ball", r_all * rng.uniform(0.97, 1.02))
                exact = ch.rows.sigma()[0] * new[1]
            b = rest_bound(probes[i], new, part.rest_max[i], part.rest_col[i])
            assert exact[~in_near].max() <= b * (1.0 + 1e-12)

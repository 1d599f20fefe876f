"""End-to-end verification with the nonlinear strapdown INS (ground truth): the box found by
the solver keeps random vertices inside R up to the linearisation error, and its worst vertex
touches R (paper Fig. 3 for a box)."""

from __future__ import annotations

import numpy as np

from tolsynth.core.errormodel import ErrorModel
from tolsynth.core.maps import MapSet, compute_maps
from tolsynth.sim import ins
from tolsynth.sim.flights import generate_flight
from tolsynth.synth import solve
from tolsynth.synth.requirements import CircularTolerance, build_rows

#: The linear maps agree with finite differences of the INS to ≤ 2 % in FᵀF and ≤ 1 % in
#: σ₁ (tests/test_ins.py); an error magnitude ||F z|| is then right to about 1 %. Allow 2 %.
LINEARISATION = 0.02


def test_box_vertices_through_nonlinear_ins() -> None:
    model = ErrorModel.named("standard21")
    radius, horizon = 1000.0, 1800.0
    coarse = generate_flight(np.random.default_rng(21), duration_s=horizon, dt=1.0, lat_deg=48.0)
    fine = generate_flight(np.random.default_rng(21), duration_s=horizon, dt=0.1, lat_deg=48.0)
    assert np.abs(fine.lat[::10] - coarse.lat).max() < 1e-9          # the same flight
    ms = MapSet.stack([compute_maps(coarse, model)], horizon)
    req = CircularTolerance(radius, horizon)
    box = solve.box(ms, req, objective="uniform")
    assert box.certificate.guaranteed
    h = np.asarray(box.halfwidth_kappa)
    rows = build_rows(ms, [req])
    ratio, vertex = rows.box_ratio(h)
    worst = vertex[int(np.argmax(ratio))]
    rng = np.random.default_rng(0)
    signs = rng.choice([-1.0, 1.0], size=(12, model.m))
    kappa = np.vstack([worst, signs * h])
    z = kappa / model.scale
    _, err = ins.error_history(fine, model, z, alignment="ground")
    err = err[:, ::10]                                        # the 1-s epochs
    predicted = np.linalg.norm(np.einsum("nim,km->kni", ms.F, z), axis=-1)
    # every vertex stays within R up to the linearisation error; the worst one touches R
    assert err.max() <= radius * (1.0 + LINEARISATION)
    assert err[0].max() >= radius * (1.0 - LINEARISATION)
    assert np.abs(err - predicted).max() <= LINEARISATION * radius
    print(f"worst vertex: INS {err[0].max():.1f} m, linear {predicted[0].max():.1f} m; "
          f"random vertices: INS max {err[1:].max():.1f} m; max |INS - linear| "
          f"{np.abs(err - predicted).max():.1f} m for R = {radius:.0f} m")

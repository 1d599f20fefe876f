"""One implementation each: R(t), objective names without cvxpy, epoch selection, name
resolution, the 2-D section (issue 8, "Logic written several times")."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from tolsynth.app.problem import ToleranceSpec
from tolsynth.synth.requirements import interpolate_tolerance

TABLE = ((0.0, 100.0), (600.0, 200.0), (1200.0, 150.0), (3000.0, 900.0))


def _hand_loop(table, t_s: float) -> float:
    """The former hand loop of ``ToleranceSpec.radius_at`` (reference)."""
    ts = [p[0] for p in table]
    rs = [p[1] for p in table]
    if t_s <= ts[0]:
        return rs[0]
    for k in range(1, len(ts)):
        if t_s <= ts[k]:
            w = (t_s - ts[k - 1]) / (ts[k] - ts[k - 1])
            return rs[k - 1] + w * (rs[k] - rs[k - 1])
    return rs[-1]


@pytest.mark.parametrize("table", [TABLE, TABLE[:1], TABLE[:2]])
def test_radius_at_is_interpolate_tolerance(table) -> None:
    spec = ToleranceSpec("circular", None, 3600.0, 10.0, radius_table=table)
    ts = np.concatenate([[-100.0, 0.0, 1e-9], np.linspace(0, 4000, 97),
                         [p[0] for p in table], [3000.0 + 1e-9, 1e6]])
    for t in ts:
        ref = _hand_loop(table, float(t))
        assert spec.radius_at(float(t)) == pytest.approx(ref, rel=1e-14, abs=1e-12)
        assert float(interpolate_tolerance(np.array(table), t)) == pytest.approx(
            ref, rel=1e-14, abs=1e-12)


def test_problem_parsing_does_not_import_cvxpy() -> None:
    code = ("import sys, tolsynth.app.problem as p, tolsynth.synth.objectives as o; "
            "assert 'cvxpy' not in sys.modules, 'cvxpy imported'; "
            "assert p.OBJECTIVES == o.objective_names() == ('uniform', 'logvolume')")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_section_2d_is_the_former_plot_section() -> None:
    from tolsynth.synth import solve
    from tolsynth.synth.requirements import section_2d

    assert solve.section_2d is section_2d
    rng = np.random.default_rng(2)
    G = rng.normal(size=(30, 2, 4))
    G[:, :, 3] = 0.0                                            # κ_3 unconstrained
    ang = np.linspace(0.0, 2.0 * np.pi, 361)
    d = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    for a, b in [(0, 1), (1, 2), (0, 3)]:
        nr = np.linalg.norm(np.einsum("krc,ac->akr", G[:, :, [a, b]], d), axis=2).max(axis=1)
        ref = d / np.where(nr > 0, nr, np.nan)[:, None]          # the former plots formula
        sec = section_2d(G, a, b)
        fin = np.isfinite(ref)
        np.testing.assert_allclose(sec[fin], ref[fin], rtol=1e-12)
        assert np.all(~np.isfinite(sec[~fin]) | (d[~fin] == 0))

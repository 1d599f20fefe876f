"""Box objectives are registered classes: the registry lists them, an unknown name is
refused naming the registered ones, and a new objective is one class + its registration."""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest

from tolsynth.errors import InputError
from tolsynth.synth import objectives, solve
from tolsynth.synth.requirements import CircularTolerance

from .test_solve import FIVE, RHO, R, brute_box_ratio, make_mapset


def test_registry_lists_the_objectives() -> None:
    assert objectives.objective_names() == ("uniform", "logvolume")
    with pytest.raises(InputError, match="'uniform' or 'logvolume'"):
        solve.box(make_mapset(FIVE, E=40), CircularTolerance(R), objective="nonsense")


def test_new_objective_is_one_class_and_its_registration() -> None:
    @objectives.register_objective
    class MaxMin(objectives.LogVolume):
        """Maximise the smallest scaled half-width."""

        name = "maxmin"

        def expression(self, y, var):
            return cp.min(y[self._weighted(var)])

        def value(self, y, var):
            return float(np.min(y[self._weighted(var)]))

    try:
        ms = make_mapset(FIVE, E=60, seed=5)
        res = solve.box(ms, CircularTolerance(R), objective="maxmin",
                        default_cap_factor=None, validity_caps=False)
        assert res.objective == "maxmin" and res.certificate.guaranteed
        h = res.halfwidth_kappa
        assert brute_box_ratio(ms, h, RHO) <= 1 + 1e-9            # independent: 2^5 vertices
        # variables in units of the single-parameter limits c_j: max min_j y_j is the uniform
        # scale of the box with shape c (box(c·min y) ⊂ box(c∘y)), by brute force
        c = RHO / np.sqrt(np.max(np.einsum("erj,erj->ej", ms.N, ms.N), axis=0))
        t_star = 1.0 / brute_box_ratio(ms, c, RHO)
        assert res.objective_value == pytest.approx(t_star, rel=1e-6)
        assert np.min(h / c) == pytest.approx(t_star, rel=1e-6)
    finally:
        objectives.OBJECTIVES.pop("maxmin", None)

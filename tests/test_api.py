"""The Python API of a solve script: results as DataFrames, spreadsheets and plots."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from tolsynth import ErrorModel, MapSet, compute_maps_many
from tolsynth.sim.flights import generate_set
from tolsynth.synth import solve
from tolsynth.synth.requirements import CircularTolerance


def test_ten_line_script(tmp_path) -> None:
    flights = generate_set(2, seed=1, duration_s=900.0)
    model = ErrorModel.named("biases")
    maps = MapSet.stack(compute_maps_many(flights, model), horizon_s=900.0, stride_s=10.0)
    req = CircularTolerance(500.0)
    results = {"ball": solve.ball(maps, req), "box": solve.box(maps, req),
               "worst_case": solve.worst_case(maps, req, np.full(6, 1e-9)),
               "ellipsoid": solve.ellipsoid(maps, req)}
    for name, res in results.items():
        df = res.to_pandas()
        assert list(df["parameter"]) == list(model.names)
        path = res.to_excel(tmp_path / f"{name}.xlsx")
        back = pd.read_excel(path)
        pd.testing.assert_frame_equal(back, df, check_dtype=False)
        ax = res.plot()
        assert ax.has_data()
        ax.figure.savefig(tmp_path / f"{name}.png")
        assert (tmp_path / f"{name}.png").stat().st_size > 1000
    # the box drawn is the box solved, the ball's per-trajectory radii are the bars
    assert results["box"].certificate.guaranteed
    heights = [p.get_height() for p in results["ball"].plot().patches]
    per = results["ball"].per_trajectory
    np.testing.assert_allclose(heights, [per[n]["radius"] for n in per])

"""Result objects of the guaranteed-set solvers, tables (pandas / CSV / XLSX) and summaries.

Every result carries the problem that produced it (``mapset``, ``requirement``, ``options``)
and a :class:`Certificate`. Tables have one row per parameter with unit-bearing column names
(``*_si`` in SI units given by ``si_unit``, ``*_nav`` in ``nav_unit``, ``*_dimensionless`` = κ
of paper eq. 3.1).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from tolsynth.synth.certificate import Certificate, _f, certificate_sheet
from tolsynth.synth.paramtable import (
    SI_UNIT,
    _g,
    _KappaResult,
    _requirement_entry,
    _short_repr,
    _values_text,
    _where,
    parameter_table,
)

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = ["SI_UNIT", "Certificate", "parameter_table", "BallResult", "BoxResult",
           "WorstCaseResult", "EllipsoidResult", "tolerance_sheet", "certificate_sheet",
           "write_tables", "SolverResult"]


class _Result(_KappaResult):
    """A result with its ``.plot()`` (:mod:`tolsynth.viz.plots`, imported when used)."""

    def _plot(self, fn: str, ax: Axes | None = None):
        from tolsynth.viz import plots

        return getattr(plots, fn)(self, ax=ax)


@dataclass(eq=False)
class BallResult(_Result):
    """Largest ball |κ| ≤ r inside the guaranteed set (paper §3–4).

    Attributes
    ----------
    radius : float
        Closed form r = ρ*/max σ₁(N_i) (κ-space, dimensionless).
    radius_cvx, radius_difference : float or None
        The CVXPY free-centre cross-check and radius_cvx − radius (None without it).
    tangent_kappa : ndarray, shape (m,)
        The tangent point r v₁ at the maximising epoch (sign: largest-magnitude component
        positive), κ.
    trajectory, time_s, epoch
        Where the ball touches: the flight's name, the time in s and the MapSet epoch.
    per_trajectory : dict
        {flight: {radius, time_s, epoch}} of each flight alone.
    certificate : Certificate
        What was proved.
    mapset : MapSet
        The maps the result was solved on.
    requirement : Requirement or list of Requirement
        The requirement(s) it satisfies.
    options : dict
        The solver options that produced it (the certification re-solves with them).
    """

    radius: float
    radius_cvx: float | None
    radius_difference: float | None
    tangent_kappa: np.ndarray
    trajectory: str
    time_s: float
    epoch: int
    per_trajectory: dict
    certificate: Certificate
    mapset: Any = None
    requirement: Any = None
    options: dict = field(default_factory=dict)
    kind = "ball"
    _table = ("tangent_kappa", "tangent")

    @property
    def tangent_si(self) -> np.ndarray:
        """The tangent point z* (m,) in SI units — the worst combination of small errors."""
        return self._si(self.tangent_kappa)

    @property
    def tangent_nav(self) -> np.ndarray:
        """The tangent point in navigation units (deg/h, µg, ppm, arcsec)."""
        return self._nav(self.tangent_kappa)

    def summary(self) -> dict:
        """The summary.json ``ball`` entry.

        Returns
        -------
        dict
            JSON-able, as in ``tolsynth/schema/summary.schema.json``.
        """
        return {"radius": _f(self.radius), "radius_cvx": _f(self.radius_cvx),
                "radius_difference": _f(self.radius_difference),
                "worst_point_si": self._named(self.tangent_si),
                "worst_point_dimensionless": [_f(v) for v in self.tangent_kappa],
                "trajectory": self.trajectory, "time_s": _f(self.time_s),
                "per_trajectory": {k: {kk: (int(vv) if kk == "epoch" else _f(vv))
                                       for kk, vv in v.items()}
                                   for k, v in self.per_trajectory.items()},
                "certificate": self.certificate.to_dict()}

    def plot(self, ax: Axes | None = None) -> Axes:
        """Plot the per-flight ball radii with the overall one (:mod:`tolsynth.viz.plots`).

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Axes to draw into (default: a new figure).

        Returns
        -------
        matplotlib.axes.Axes
            The axes drawn into.
        """
        return self._plot("plot_ball", ax)

    def __repr__(self) -> str:
        where = _where(self.trajectory, self.time_s)
        return _short_repr("BallResult", [
            f"radius={_g(self.radius)} (dimensionless)", f"guaranteed={self.guaranteed}",
            f"max_violation={_g(self.certificate.max_violation)}"],
            [f"tangent at {where}" if where else "",
             _values_text(self, self.tangent_kappa, "coordinates of the tangent point")])


@dataclass(eq=False)
class BoxResult(_Result):
    """Axis-aligned box |κ_j| ≤ h_j inside the guaranteed set (exact via sign patterns).

    Attributes
    ----------
    halfwidth_kappa : ndarray, shape (m,)
        The reported, exactly feasible half-widths (κ).
    upper_kappa : ndarray, shape (m,)
        The relaxation's optimum (κ).
    objective : str
        The objective's name.
    objective_value, objective_upper : float
        Its value at the reported box and the relaxation bound (uniform: scale t;
        logvolume: weighted geometric mean of the free half-widths in their scaled units).
    uniform_closed_form : float or None
        t from the closed form (uniform objective without fixed values).
    scale_t : float or None
        The scale t of a scaling objective (uniform), else None.
    certificate : Certificate
        What was proved.
    binding : pandas.DataFrame or None
        Active cones of the last reduced problem, largest dual first (columns ``row``,
        ``epoch``, ``trajectory``, ``time_s`` in s, ``dual``, ``block``).
    worst_trajectory, worst_time_s
        Flight and time in s of the row the box binds on.
    mapset : MapSet
        The maps the result was solved on.
    requirement : Requirement or list of Requirement
        The requirement(s) it satisfies.
    options : dict
        The solver options that produced it (the certification re-solves with them).
    """

    halfwidth_kappa: np.ndarray
    upper_kappa: np.ndarray
    objective: str
    objective_value: float
    objective_upper: float
    uniform_closed_form: float | None
    scale_t: float | None
    certificate: Certificate
    binding: pd.DataFrame | None = None
    worst_trajectory: str = ""
    worst_time_s: float = float("nan")
    mapset: Any = None
    requirement: Any = None
    options: dict = field(default_factory=dict)
    kind = "box"
    _table = ("halfwidth_kappa", "halfwidth")

    @property
    def halfwidth_si(self) -> np.ndarray:
        """Half-widths of the box (m,) in SI units: the guaranteed per-sensor tolerances."""
        return self._si(self.halfwidth_kappa)

    @property
    def halfwidth_nav(self) -> np.ndarray:
        """Half-widths in navigation units."""
        return self._nav(self.halfwidth_kappa)

    def summary(self) -> dict:
        """The summary.json ``box_<objective>`` entry.

        Returns
        -------
        dict
            JSON-able, as in ``tolsynth/schema/summary.schema.json``.
        """
        c = self.certificate
        return {"objective": self.objective,
                "halfwidth_si": self._named(self.halfwidth_si),
                "halfwidth_dimensionless": self._named(self.halfwidth_kappa),
                "halfwidth_nav": self._named(self.halfwidth_nav),
                "nav_unit": {p.name: p.display_unit for p in self.mapset.model.params},
                "objective_value": _f(self.objective_value),
                "objective_upper": _f(self.objective_upper),
                "uniform_closed_form": _f(self.uniform_closed_form),
                "uniform_relative_difference": (
                    _f((self.scale_t - self.uniform_closed_form) / self.uniform_closed_form)
                    if self.uniform_closed_form and self.scale_t is not None else None),
                "scale_t": _f(self.scale_t),
                "gap": _f(c.gap), "max_violation": _f(c.max_violation),
                "guaranteed": bool(c.guaranteed),
                "worst_trajectory": self.worst_trajectory, "worst_time_s": _f(self.worst_time_s),
                "certificate": c.to_dict()}

    def plot(self, ax: Axes | None = None) -> Axes:
        """Plot the half-widths per parameter, κ on a log scale (:mod:`tolsynth.viz.plots`).

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Axes to draw into (default: a new figure).

        Returns
        -------
        matplotlib.axes.Axes
            The axes drawn into.
        """
        return self._plot("plot_box", ax)

    def __repr__(self) -> str:
        where = _where(self.worst_trajectory, self.worst_time_s)
        return _short_repr(type(self).__name__, [
            f"objective={self.objective!r}", f"guaranteed={self.guaranteed}",
            f"gap={self.certificate.gap:.2g}",
            f"max_violation={_g(self.certificate.max_violation)}"],
            [f"binds at {where}" if where else "",
             _values_text(self, self.halfwidth_kappa, "half-widths")])


@dataclass(eq=False)
class WorstCaseResult(_Result):
    """Exact worst error of a spec (box, ball or point) over all epochs and trajectories.

    Attributes
    ----------
    spec_kind : str
        'box', 'ball' or 'point'.
    max_ratio : float
        Max over the rows of error / the row's tolerance: R(t) itself, or at a confidence
        level the reduced radius R_i − c_p √λ_max(P_i) (summary.json ``max_ratio``;
        ``ratio_to_tolerance`` there is set by :mod:`tolsynth.app.noisestage` with one).
    max_error, error_unit, block
        The physical error at that row, its unit (m, m/s or rad) and the row's block.
    max_error_m : float
        The largest position error in m (position rows only; NaN if there are none).
    combination_kappa : ndarray, shape (m,)
        The maximising κ (a vertex of a box spec).
    trajectory, time_s, epoch
        Where the maximum is: the flight's name, the time in s and the MapSet epoch.
    curves : dict
        Arrays along the maximising flight: ``time_s``, ``error_m`` (circular position
        error of the combination), ``error_axis1_m``, ``error_axis2_m``, ``envelope_m`` (max
        over the spec at each epoch), and on the block's epochs ``block_time_s``,
        ``tolerance`` and ``ratio`` (the combination's error/tolerance).
    certificate : Certificate
        What was proved (``guaranteed``: the spec meets the tolerance).
    bound_upper : float or None
        An upper bound (≥ true max, in ``error_unit``) when only a grid bound exists.
    spec_kappa : ndarray or None
        The half-widths (m,) of a box spec in κ (None for a ball or point).
    mapset : MapSet
        The maps the result was solved on.
    requirement : Requirement or list of Requirement
        The requirement(s) it satisfies.
    options : dict
        The solver options that produced it (the certification re-solves with them).
    requirements : dict
        {kind: answer} per requirement in its own unit
        (:func:`tolsynth.synth.reqanswers.requirement_answers`).
    """

    spec_kind: str
    max_ratio: float
    max_error: float
    error_unit: str
    block: str
    max_error_m: float
    combination_kappa: np.ndarray
    trajectory: str
    time_s: float
    epoch: int
    curves: dict
    certificate: Certificate
    bound_upper: float | None = None
    spec_kappa: np.ndarray | None = None
    mapset: Any = None
    requirement: Any = None
    options: dict = field(default_factory=dict)
    requirements: dict = field(default_factory=dict)
    kind = "worst_case"
    _table = ("combination_kappa", "combination")

    @property
    def combination_si(self) -> np.ndarray:
        """The maximising combination (a vertex of the spec box) in SI units."""
        return self._si(self.combination_kappa)

    def to_pandas(self) -> pd.DataFrame:
        """One row per parameter: the maximising combination and the spec half-width.

        Returns
        -------
        pandas.DataFrame
            m rows; the combination in κ, SI and navigation units, and the spec columns.
        """
        df = super().to_pandas()
        if self.spec_kappa is not None and self.spec_kind == "box":
            spec = parameter_table(self.mapset.model, self.spec_kappa, "spec_halfwidth")
            for c in ("spec_halfwidth_si", "spec_halfwidth_nav", "spec_halfwidth_dimensionless"):
                df[c] = spec[c]
        return df

    def summary(self) -> dict:
        """The summary.json ``worst_case`` entry.

        Returns
        -------
        dict
            JSON-able, as in ``tolsynth/schema/summary.schema.json``.
        """
        return {"spec_kind": self.spec_kind, "max_error_m": _f(self.max_error_m),
                "max_ratio": _f(self.max_ratio), "max_error": _f(self.max_error),
                "error_unit": self.error_unit, "block": self.block,
                "trajectory": self.trajectory, "time_s": _f(self.time_s),
                "combination_si": self._named(self.combination_si),
                "combination_dimensionless": [_f(v) for v in self.combination_kappa],
                "bound_upper": _f(self.bound_upper),
                "meets_tolerance": bool(self.certificate.guaranteed),
                "ratio_to_tolerance": _f(self.max_ratio),
                "requirements": {k: _requirement_entry(v) for k, v in
                                 self.requirements.items()},
                "binding_requirement": next((k for k, v in self.requirements.items()
                                             if v.get("binds")), None),
                "certificate": self.certificate.to_dict()}

    @property
    def meets_tolerance(self) -> bool:
        """True when the spec meets the tolerance on every epoch of every flight (and for
        the nonlinear INS): the certificate's ``guaranteed`` (summary.json
        ``worst_case.meets_tolerance``)."""
        return bool(self.certificate.guaranteed)

    def plot(self, ax: Axes | None = None) -> Axes:
        """Plot the error against time of the maximising combination (:mod:`tolsynth.viz.plots`).

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Axes to draw into (default: a new figure).

        Returns
        -------
        matplotlib.axes.Axes
            The axes drawn into.
        """
        return self._plot("plot_worst_case", ax)

    def __repr__(self) -> str:
        where = _where(self.trajectory, self.time_s)
        return _short_repr("WorstCaseResult", [
            f"spec_kind={self.spec_kind!r}", f"meets_tolerance={self.meets_tolerance}",
            f"max_error_m={_g(self.max_error_m)}", f"ratio_to_tolerance={_g(self.max_ratio)}"],
            [f"at {where}" if where else "",
             _values_text(self, self.combination_kappa, "values of the worst combination")])


@dataclass(eq=False)
class EllipsoidResult(_Result):
    """Max-volume centred ellipsoid {B u : ||u|| ≤ 1} ⊂ guaranteed set, κ-space.

    Attributes
    ----------
    shape_kappa : ndarray, shape (m, m)
        X = B Bᵀ.
    semi_axes : ndarray, shape (m,)
        The semi-axes (κ).
    axes : ndarray, shape (m, m)
        Columns = the principal directions (κ).
    geo_mean_radius : float
        det(B)^{1/m}.
    geo_mean_upper : float
        The relaxation bound of it.
    certificate : Certificate
        What was proved.
    mapset : MapSet
        The maps the result was solved on.
    requirement : Requirement or list of Requirement
        The requirement(s) it satisfies.
    options : dict
        The solver options that produced it (the certification re-solves with them).
    """

    shape_kappa: np.ndarray
    semi_axes: np.ndarray
    axes: np.ndarray
    geo_mean_radius: float
    geo_mean_upper: float
    certificate: Certificate
    mapset: Any = None
    requirement: Any = None
    options: dict = field(default_factory=dict)
    kind = "ellipsoid"
    _table = ("extent_kappa", "extent")

    @property
    def B(self) -> np.ndarray:
        """The ellipsoid's matrix B = X^{1/2} (m, m) in κ: E = {B u : ||u|| ≤ 1}."""
        w, U = np.linalg.eigh(self.shape_kappa)
        return (U * np.sqrt(np.maximum(w, 0.0))) @ U.T

    @property
    def extent_kappa(self) -> np.ndarray:
        """The ellipsoid's extent along each parameter axis, sqrt(X_jj) (m,) in κ (its
        table, :meth:`to_pandas`)."""
        return np.sqrt(np.maximum(np.diag(self.shape_kappa), 0.0))

    def summary(self) -> dict:
        """The summary.json ``ellipsoid`` entry.

        Returns
        -------
        dict
            JSON-able, as in ``tolsynth/schema/summary.schema.json``.
        """
        return {"shape_dimensionless": [[_f(v) for v in row] for row in self.shape_kappa],
                "params": list(self.mapset.model.names),
                "geo_mean_radius": _f(self.geo_mean_radius),
                "geo_mean_upper": _f(self.geo_mean_upper),
                "semi_axes_dimensionless": [_f(v) for v in self.semi_axes],
                "extent_si": self._named(self._si(self.extent_kappa)),
                "gap": _f(self.certificate.gap),
                "max_violation": _f(self.certificate.max_violation),
                "guaranteed": bool(self.certificate.guaranteed),
                "certificate": self.certificate.to_dict()}

    def plot(self, ax: Axes | None = None) -> Axes:
        """Plot the semi-axes, largest first, on a log scale (:mod:`tolsynth.viz.plots`).

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Axes to draw into (default: a new figure).

        Returns
        -------
        matplotlib.axes.Axes
            The axes drawn into.
        """
        return self._plot("plot_ellipsoid", ax)

    def __repr__(self) -> str:
        axes = np.asarray(self.semi_axes, float)
        span = (f"{axes.size} semi-axes (dimensionless) from {axes.min():.4g} to "
                f"{axes.max():.4g}" if axes.size else "")
        return _short_repr("EllipsoidResult", [
            f"geo_mean_radius={_g(self.geo_mean_radius)} (dimensionless)",
            f"guaranteed={self.guaranteed}", f"gap={self.certificate.gap:.2g}",
            f"max_violation={_g(self.certificate.max_violation)}"], [span])


def tolerance_sheet(results: dict) -> pd.DataFrame | None:
    """The sheet a requirement engineer sends on: one row per parameter.

    The guaranteed half-width of every box result (± value, navigation unit), the reference
    spec of the worst case and whether each box is guaranteed.

    Parameters
    ----------
    results : dict
        {problem name: result} of the pipeline (any :data:`SolverResult`).

    Returns
    -------
    pandas.DataFrame or None
        m rows (``parameter``, ``group``, ``description``, ``nav_unit`` and one column per
        box and spec); None when there is no box.
    """
    boxes = {n: r for n, r in results.items() if isinstance(r, BoxResult)}
    if not boxes:
        return None
    model = next(iter(boxes.values())).mapset.model
    df = pd.DataFrame({"parameter": list(model.names),
                       "group": [p.group for p in model.params],
                       "description": [p.description for p in model.params],
                       "nav_unit": [p.display_unit for p in model.params]})
    for name, r in boxes.items():
        ok = "guaranteed" if r.certificate.guaranteed else "NOT guaranteed"
        df[f"{name} ± [nav_unit] ({ok})"] = r.halfwidth_nav
    for r in results.values():
        if isinstance(r, WorstCaseResult) and r.spec_kappa is not None and np.ndim(
                r.spec_kappa) == 1:
            verdict = "meets" if r.certificate.guaranteed else "exceeds"
            df[f"spec ± [nav_unit] ({verdict} the tolerance: {r.max_error_m:.6g} m)"] = (
                model.to_display(np.asarray(r.spec_kappa) / model.scale))
    return df


def write_tables(results: dict, out_dir: str | Path, *, xlsx: bool = True) -> tuple[Path, Path]:
    """Write ``tolerances.csv`` (all problems, a ``problem`` column) and ``tolerances.xlsx``.

    The workbook: a front sheet ``tolerances`` (the guaranteed per-parameter tolerances in
    navigation units, :func:`tolerance_sheet`), one sheet per problem (column names carry
    the units: ``*_si`` with ``si_unit``, ``*_nav`` with ``nav_unit``, ``*_dimensionless``)
    and a sheet ``certificates``.

    Parameters
    ----------
    results : dict
        {problem name: result} of the pipeline (any :data:`SolverResult`).
    out_dir : str or Path
        Directory to write into (created if missing).
    xlsx : bool
        False: the CSV only (the pipeline writes the workbook with
        :func:`tolsynth.synth.sheets.write_workbook`).

    Returns
    -------
    tuple of Path
        The CSV and the workbook paths (the latter not written when ``xlsx`` is False).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    frames = {}
    for name, res in results.items():
        df = res.to_pandas().copy()
        df.insert(0, "problem", str(name))
        frames[str(name)] = df
    csv_path, xlsx_path = out / "tolerances.csv", out / "tolerances.xlsx"
    pd.concat(list(frames.values()), ignore_index=True).to_csv(csv_path, index=False)
    if not xlsx:
        return csv_path, xlsx_path
    front = tolerance_sheet(results)
    with pd.ExcelWriter(xlsx_path, engine="openpyxl") as xw:
        if front is not None:
            front.to_excel(xw, sheet_name="tolerances", index=False)
        for name, df in frames.items():
            sheet = "".join(ch for ch in name if ch not in "[]:*?/\\")[:31] or "problem"
            df.to_excel(xw, sheet_name=sheet, index=False)
        certificate_sheet(results).to_excel(xw, sheet_name="certificates", index=False)
        for ws in xw.book.worksheets:
            for col in ws.columns:
                width = max(len(str(c.value)) if c.value is not None else 0 for c in col)
                ws.column_dimensions[col[0].column_letter].width = min(max(10, width + 2), 60)
    return csv_path, xlsx_path


#: Any solver result (the type the checks, the certification and the outputs accept).
SolverResult = BallResult | BoxResult | WorstCaseResult | EllipsoidResult

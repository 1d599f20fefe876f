"""Result objects of the guaranteed-set solvers, tables (pandas / CSV / XLSX) and summaries.

Every result carries the problem that produced it (``mapset``, ``requirement``, ``options``)
and a :class:`Certificate`. Tables have one row per parameter with unit-bearing column names
(``*_si`` in SI units given by ``si_unit``, ``*_nav`` in ``nav_unit``, ``*_dimensionless`` = κ
of paper eq. 3.1).
"""

from __future__ import annotations

import math
import textwrap
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from tolsynth.core.errormodel import ErrorModel


SI_UNIT = {"rate": "rad/s", "acceleration": "m/s^2", "ratio": "1", "angle": "rad",
           "rate_per_g": "rad/s/(m/s^2)"}


def _f(x: Any) -> Any:
    """JSON-safe float (None for NaN/inf)."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


@dataclass
class Certificate:
    """What was proved and how well.

    ``status`` solver status of the last reduced problem; ``primal_objective`` /
    ``dual_objective`` Clarabel's objectives of that conic problem (minimisation form) and
    ``duality_gap`` = |p − d| / max(1, |p|); ``gap`` = (upper − lower)/|upper| of the
    constraint-generation bounds in objective terms; ``max_violation`` = max over ALL
    epochs of (error/tolerance − 1) for the reported result, from the exact NumPy check;
    ``guaranteed`` True only if that full check passed and the linearisation holds at the
    result's extreme points (:mod:`tolsynth.synth.linearity`): ``within_validity`` (inside the
    linear model's validity limits), ``nonlinear_check`` ('passed', 'failed' or 'not run':
    the extreme points flown through the nonlinear INS), ``nonlinear_ratio_max`` (the
    INS's max error/tolerance there) and ``linearisation_tolerance`` (the linear model's
    measured accuracy the INS is allowed beyond the tolerance). ``epochs_covered`` the number
    of distinct epochs the exact check covered, ``stride_s`` the epoch grid it used [s] (None:
    every epoch up to the horizon) and ``coverage`` a one-line description of those epochs;
    :func:`tolsynth.synth.certify.certify` extends a stride-grid certificate to every epoch.
    """

    status: str
    primal_objective: float | None = None
    dual_objective: float | None = None
    duality_gap: float | None = None
    gap: float = 0.0
    max_violation: float = 0.0
    rounds: int = 0
    active_epochs: int = 0
    active_cones: int = 0
    n_epochs: int = 0
    guaranteed: bool = False
    timings: dict = field(default_factory=dict)
    within_validity: bool | None = None
    nonlinear_check: str = "not run"
    nonlinear_ratio_max: float | None = None
    linearisation_tolerance: float | None = None
    epochs_covered: int | None = None
    stride_s: float | None = None
    coverage: str = ""

    def to_dict(self) -> dict:
        """The certificate as summary.json ``certificates`` holds it.

        Returns
        -------
        dict
            Every field, floats rounded for JSON (None for a missing value).
        """
        d = asdict(self)
        for k in ("primal_objective", "dual_objective", "duality_gap", "gap", "max_violation",
                  "nonlinear_ratio_max", "linearisation_tolerance", "stride_s"):
            d[k] = _f(d[k])
        d["timings"] = {k: _f(v) for k, v in self.timings.items()}
        return d


def parameter_table(model: ErrorModel, kappa: np.ndarray, prefix: str) -> pd.DataFrame:
    """One row per parameter: value in κ, SI and navigation units (column names carry units)."""
    kappa = np.asarray(kappa, float)
    si = kappa / model.scale
    return pd.DataFrame({
        "parameter": list(model.names),
        "group": [p.group for p in model.params],
        f"{prefix}_si": si,
        "si_unit": [SI_UNIT[p.dimension] for p in model.params],
        f"{prefix}_nav": model.to_display(si),
        "nav_unit": [p.display_unit for p in model.params],
        f"{prefix}_dimensionless": kappa,
    })


def _g(x: Any) -> str:
    """A number in 4 significant digits ('nan' for None)."""
    return "nan" if x is None else f"{float(x):.4g}"


def _where(trajectory: Any, time_s: Any) -> str:
    """'binds at synthetic_000 t=3600 s' ('' when unknown)."""
    if not trajectory or time_s is None or not math.isfinite(float(time_s)):
        return ""
    return f"{trajectory} t={float(time_s):.0f} s"


def _values_text(result: Any, kappa: Any, what: str, shown: int = 4) -> str:
    """'21 half-widths: nu0_1=0.0104 deg/h, nu0_2=…, …' in navigation units (at most
    ``shown`` values; '' without a map set)."""
    ms = getattr(result, "mapset", None)
    if ms is None or kappa is None:
        return ""
    items = [f"{p.name}={v:.4g} {p.display_unit}"
             for p, v in zip(ms.model.params, result._nav(kappa), strict=True)]
    more = ", …" if len(items) > shown else ""
    return f"{len(items)} {what}: " + ", ".join(items[:shown]) + more


def _short_repr(name: str, head: list[str], tail: list[str]) -> str:
    """``Name(a=1, b=2, …; tail)`` wrapped to lines of ≤ 100 characters (≤ 5 lines)."""
    text = f"{name}(" + ", ".join(head) + ("; " + "; ".join(t for t in tail if t)
                                           if any(tail) else "") + ")"
    lines = textwrap.wrap(text, 100, subsequent_indent="    ", break_long_words=False)
    return "\n".join(lines[:5])


class _Result:
    """What every result has: the certificate's answer, and a parameter table of one κ
    vector (m,) in κ, SI and navigation units (:func:`parameter_table`)."""

    kind = "result"
    #: The result's table: (attribute holding its κ vector, column-name prefix).
    _table: tuple[str, str] = ("", "")

    def _si(self, kappa: Any) -> np.ndarray:
        """κ (m,) → SI units (m,)."""
        return np.asarray(kappa, float) / self.mapset.model.scale

    def _nav(self, kappa: Any) -> np.ndarray:
        """κ (m,) → navigation units (m,) (deg/h, µg, ppm, arcsec)."""
        return self.mapset.model.to_display(self._si(kappa))

    def _named(self, values: Any) -> dict[str, float | None]:
        """{parameter name: JSON-safe value} of a vector (m,) (summary.json entries)."""
        return {n: _f(v) for n, v in zip(self.mapset.model.names, values, strict=True)}

    def to_pandas(self) -> pd.DataFrame:
        """One row per parameter: the result's κ vector (``tangent``, ``halfwidth``,
        ``combination`` or ``extent``) in κ, SI and navigation units."""
        field_name, prefix = self._table
        return parameter_table(self.mapset.model, getattr(self, field_name), prefix)

    @property
    def guaranteed(self) -> bool:
        """The certificate's answer: the result holds on every epoch of every flight and
        for the nonlinear INS (:class:`Certificate` ``guaranteed``)."""
        cert = getattr(self, "certificate", None)
        return bool(cert is not None and cert.guaranteed)

    def _plot(self, fn: str, ax: Axes | None = None):
        from tolsynth.viz import plots

        return getattr(plots, fn)(self, ax=ax)

    def to_excel(self, path: str | Path, sheet_name: str | None = None) -> Path:
        """Write :meth:`to_pandas` to an .xlsx file (one sheet)."""
        path = Path(path)
        self.to_pandas().to_excel(path, sheet_name=sheet_name or self.kind, index=False)
        return path


@dataclass(eq=False)
class BallResult(_Result):
    """Largest ball |κ| ≤ r inside the guaranteed set (paper §3–4).

    ``radius`` closed form r = ρ*/max σ₁(N_i) (κ-space); ``radius_cvx`` the CVXPY free-centre
    cross-check and ``radius_difference`` = radius_cvx − radius; ``tangent_kappa`` = r v₁ at
    the maximising epoch (sign: largest-magnitude component positive).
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
        """Plot the tangent point per parameter (:mod:`tolsynth.viz.plots`)."""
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

    ``halfwidth_kappa`` the reported, exactly feasible half-widths (κ); ``upper_kappa`` the
    relaxation's optimum; ``objective`` the objective name; ``objective_value`` /
    ``objective_upper`` its value at the reported box / the relaxation bound (uniform: scale
    t; logvolume: weighted geometric mean of the free half-widths in their scaled units);
    ``uniform_closed_form`` t from the closed form (uniform objective without fixed values).
    ``binding`` DataFrame of active cones (row, epoch, trajectory, time_s, dual).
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
        """Plot the half-widths (:mod:`tolsynth.viz.plots`)."""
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

    ``max_ratio`` max over the rows of (error / the row's tolerance): the tolerance the
    constant errors are checked against — R(t) itself, or at a confidence level the reduced
    radius R_i − c_p √λ_max(P_i) (summary.json ``max_ratio``); summary.json
    ``ratio_to_tolerance`` is max (error at the confidence level, constant + random) / R(t),
    equal to ``max_ratio`` without a confidence level (set by
    :mod:`tolsynth.app.noisestage` with one). ``max_error`` the physical error at that row in
    ``error_unit``; ``requirements`` {kind: answer} per requirement in its own unit
    (:func:`tolsynth.synth.reqanswers.requirement_answers`); ``max_error_m`` the largest position error [m] (position rows only; NaN
    if the requirement has none); ``combination_kappa`` the maximising κ; ``curves`` dict of
    arrays along the maximising trajectory: ``time_s``, ``error_m`` (circular position error
    of the combination), ``error_axis1_m``, ``error_axis2_m``, ``envelope_m`` (max over the
    spec at each epoch), ``tolerance`` (the block's tolerance), ``ratio`` (combination's
    error/tolerance on the block). ``bound_upper`` (≥ true max) when only a grid bound exists.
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
        """Plot the maximising combination (:mod:`tolsynth.viz.plots`)."""
        return self._plot("plot_worst_case", ax)

    def __repr__(self) -> str:
        where = _where(self.trajectory, self.time_s)
        return _short_repr("WorstCaseResult", [
            f"spec_kind={self.spec_kind!r}", f"meets_tolerance={self.meets_tolerance}",
            f"max_error_m={_g(self.max_error_m)}", f"ratio_to_tolerance={_g(self.max_ratio)}"],
            [f"at {where}" if where else "",
             _values_text(self, self.combination_kappa, "values of the worst combination")])


def _requirement_entry(v: dict) -> dict:
    """summary.json ``worst_case.requirements[kind]`` (JSON-safe, without the row index)."""
    out = {k: (_f(x) if isinstance(x, float) else x) for k, x in v.items() if k != "row"}
    out["drivers"] = [{"parameter": d["parameter"], "contribution": _f(d["contribution"]),
                       "share_percent": _f(d["share_percent"])} for d in v.get("drivers", [])]
    return out


@dataclass(eq=False)
class EllipsoidResult(_Result):
    """Max-volume centred ellipsoid {B u : ||u|| ≤ 1} ⊂ guaranteed set, κ-space.

    ``shape_kappa`` X = B Bᵀ (m, m); ``semi_axes`` (m,) and ``axes`` (m, m) columns = principal
    directions (κ); ``geo_mean_radius`` = det(B)^{1/m}; ``geo_mean_upper`` the relaxation bound.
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
        """Plot the semi-axes (:mod:`tolsynth.viz.plots`)."""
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
    """The sheet a requirement engineer sends on: one row per parameter, the guaranteed
    half-width of every box result (± value, navigation unit), the reference spec of the
    worst case and whether each box is guaranteed. ``None`` when there is no box."""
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


def certificate_sheet(results: dict) -> pd.DataFrame:
    """One row per problem: the certificate (status, gap, exact-check violation, …)."""
    rows = []
    for name, r in results.items():
        c = getattr(r, "certificate", None)
        if c is None:
            continue
        d = c.to_dict()
        d.pop("timings", None)
        if "nonlinear_check" in d:      # what the raw value means, beside it
            from tolsynth.synth.linearity import NONLINEAR_LABEL, nonlinear_text

            words = {NONLINEAR_LABEL: nonlinear_text(d["nonlinear_check"])}
            k = list(d).index("nonlinear_check") + 1
            d = dict(list(d.items())[:k] + list(words.items()) + list(d.items())[k:])
        rows.append({"problem": str(name), **d})
    return pd.DataFrame(rows)


def write_tables(results: dict, out_dir: str | Path, *, xlsx: bool = True) -> tuple[Path, Path]:
    """Write ``tolerances.csv`` (all problems, a ``problem`` column) and ``tolerances.xlsx``:
    a front sheet ``tolerances`` (the guaranteed per-parameter tolerances in navigation
    units, :func:`tolerance_sheet`), one sheet per problem (column names carry the units:
    ``*_si`` with ``si_unit``, ``*_nav`` with ``nav_unit``, ``*_dimensionless``) and a sheet
    ``certificates``. Returns the two paths. ``xlsx=False``: the CSV only (the pipeline
    writes the workbook with :func:`tolsynth.synth.sheets.write_workbook`)."""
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

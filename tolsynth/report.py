"""Static offline ``report.html``: the problem, the guaranteed tolerances, certificates,
verification through the nonlinear INS and the figures of :mod:`tolsynth.plots`.

The page has no scripts and no network references. Figures are referenced as relative
PNG files next to it (default) or embedded as base64 (``embed=True``, one self-contained
file). Computation stays out: everything comes from the summary dict and the result tables
written by :func:`tolsynth.pipeline.run`.
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pandas as pd

CSS = """
body{font-family:-apple-system,Segoe UI,Helvetica,Arial,sans-serif;margin:0;color:#1d2733;
background:#f6f7f9}
main{max-width:1100px;margin:0 auto;padding:24px 28px 60px;background:#fff}
h1{font-size:1.55em;margin:0 0 4px} h2{font-size:1.2em;margin-top:34px;border-bottom:2px solid
#dde3ea;padding-bottom:4px} h3{font-size:1.02em;margin-top:20px}
.sub{color:#5b6b7c;font-size:.9em} .cards{display:flex;flex-wrap:wrap;gap:12px;margin:18px 0}
.card{flex:1 1 200px;border:1px solid #dde3ea;border-radius:8px;padding:10px 14px;background:#fbfcfd}
.card .v{font-size:1.35em;font-weight:600} .card .k{color:#5b6b7c;font-size:.82em}
.ok{color:#17803d;font-weight:600} .bad{color:#b42318;font-weight:600}
table{border-collapse:collapse;font-size:.84em;margin:8px 0 14px}
th,td{border:1px solid #dde3ea;padding:3px 8px;text-align:right}
th{background:#eef2f6} td:first-child,th:first-child{text-align:left}
pre{background:#f3f5f8;border:1px solid #dde3ea;padding:10px;font-size:.8em;overflow:auto}
figure{margin:14px 0} figure img{max-width:100%;border:1px solid #e5e9ee}
figcaption{color:#5b6b7c;font-size:.85em} nav a{margin-right:12px;font-size:.9em}
"""

FIGURE_CAPTIONS = {
    "error_vs_time": "Circular position error of the worst combinations vs time: linear model "
                     "(solid) and the nonlinear strapdown INS flown with the same errors "
                     "(dashed), with the tolerance (paper Fig. 3).",
    "cylinders": "The guaranteed set of the 3-parameter model as an intersection of elliptic "
                 "cylinders ||N_i κ|| ≤ ρ* (paper Fig. 1): 3-D wireframes of a few epochs "
                 "and the cross-sections by the coordinate planes.",
    "projection": "Monte-Carlo points of the guaranteed set projected on a plane of two "
                  "parameters, with the boxes and the largest ball (paper Fig. 2).",
    "radii": "Dimensionless radius of the largest ball per trajectory (paper Table 2).",
    "sources": "Most significant error sources: each parameter's signed contribution to the "
               "worst error along its direction.",
    "tolerances": "Box half-widths relative to the reference spec (log scale; 1 = the spec).",
}


def _e(x: Any) -> str:
    return html.escape(str(x))


def _num(x: Any, fmt: str = ".6g") -> str:
    if x is None:
        return "—"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int | float):
        if isinstance(x, float) and not math.isfinite(x):
            return "—"
        return format(x, fmt)
    return _e(x)


def _kv(rows: list[tuple[str, Any]]) -> str:
    body = "".join(f"<tr><th>{_e(k)}</th><td>{v if isinstance(v, _Raw) else _num(v)}</td></tr>"
                   for k, v in rows)
    return f"<table>{body}</table>"


class _Raw(str):
    """Already-escaped HTML."""


def _frame(df: pd.DataFrame, cols: list[str] | None = None) -> str:
    if cols:
        df = df[[c for c in cols if c in df.columns]]
    return df.to_html(index=False, border=0, float_format=lambda v: f"{v:.6g}", escape=True,
                      na_rep="—")


def _figure(name: str, files: Mapping[str, str], out: Path, embed: bool) -> str:
    if name not in files:
        return ""
    fn = files[name]
    src = fn
    if embed:
        data = base64.b64encode((out / fn).read_bytes()).decode("ascii")
        src = f"data:image/png;base64,{data}"
    cap = FIGURE_CAPTIONS.get(name, name)
    return (f'<figure id="fig-{_e(name)}"><img src="{_e(src)}" alt="{_e(name)}">'
            f"<figcaption>{_e(cap)}</figcaption></figure>")


def _cert(c: Mapping[str, Any] | None) -> str:
    if not c:
        return ""
    ok = c.get("guaranteed")
    badge = ('<span class="ok">guaranteed (full exact check passed)</span>' if ok else
             '<span class="bad">NOT guaranteed</span>') if ok is not None else ""
    return _kv([("certificate", _Raw(badge)), ("solver status", c.get("status")),
                ("optimality gap", c.get("gap")), ("max violation (relative)",
                                                    c.get("max_violation")),
                ("duality gap", c.get("duality_gap")), ("rounds", c.get("rounds")),
                ("active epochs / all", f"{c.get('active_epochs')} / {c.get('n_epochs')}")])


def write_report(summary: Mapping[str, Any], tables: Mapping[str, pd.DataFrame],
                 out_dir: str | Path, *, embed: bool = False,
                 filename: str = "report.html") -> Path:
    """Write ``out_dir/report.html`` from a pipeline summary and the result tables.

    ``tables``: {result name: result.to_pandas()} (e.g. 'ball', 'box_uniform', 'worst_case').
    ``embed``: put the PNGs into the page as base64 instead of referencing the files.
    """
    out = Path(out_dir)
    figs: Mapping[str, str] = summary.get("figures", {}) or {}
    p = summary.get("problem", {})
    tol = p.get("tolerance", {})
    R = tol.get("radius_m")
    parts: list[str] = []
    nav = ['<nav><a href="#problem">Problem</a>']
    cards: list[tuple[str, str]] = []

    # ---- headline cards ----------------------------------------------------------------
    if "ball" in summary:
        cards.append(("largest ball radius (dimensionless)", _num(summary["ball"]["radius"])))
    for name, s in summary.items():
        if name.startswith("box_") and isinstance(s, dict):
            ok = s.get("guaranteed")
            cards.append((f"box ({name[4:]}): {'guaranteed' if ok else 'NOT guaranteed'}",
                          f"gap {_num(s.get('gap'), '.2g')}"))
    if "worst_case" in summary:
        w = summary["worst_case"]
        exceeds = R is not None and w.get("max_error_m") is not None and w["max_error_m"] > R
        cards.append(("worst error of the spec" + (" (exceeds R)" if exceeds else " (within R)"),
                      f"{_num(w.get('max_error_m'), '.1f')} m"))
    card_html = "".join(f'<div class="card"><div class="v">{v}</div><div class="k">{_e(k)}'
                        f"</div></div>" for k, v in cards)

    # ---- problem ------------------------------------------------------------------------
    tol_txt = (f"{tol.get('kind')} ≤ {_num(R)} m" if R is not None
               else f"{tol.get('kind')} R(t) table {tol.get('radius_table')}")
    parts.append('<h2 id="problem">Problem</h2>')
    parts.append(_kv([
        ("source", p.get("source")), ("trajectories", p.get("n_trajectories")),
        ("epochs (all trajectories, after stride)", p.get("n_epochs")),
        ("parameters (m)", len(p.get("model", []))),
        ("tolerance", tol_txt), ("horizon [s]", tol.get("horizon_s")),
        ("stride [s]", tol.get("stride_s")), ("ρ* = R / R*", p.get("rho_star")),
    ]))
    parts.append("<details><summary>problem file (TOML)</summary><pre>"
                 f"{_e(p.get('toml', ''))}</pre></details>")

    # ---- ball -----------------------------------------------------------------------------
    if "ball" in summary:
        b = summary["ball"]
        nav.append('<a href="#ball">Ball</a>')
        parts.append('<h2 id="ball">Largest ball (paper §3–4)</h2>')
        parts.append("<p>r = ρ*/max<sub>i</sub> σ₁(N<sub>i</sub>); the tangent point r·v₁ at the "
                     "maximising epoch is the worst combination of small errors.</p>")
        parts.append(_kv([("radius (dimensionless)", b.get("radius")),
                          ("CVXPY cross-check radius", b.get("radius_cvx")),
                          ("tangent trajectory", b.get("trajectory")),
                          ("tangent time [s]", b.get("time_s"))]))
        if "ball" in tables:
            parts.append("<h3>Tangent point (worst combination of small errors)</h3>")
            parts.append(_frame(tables["ball"], ["parameter", "group", "tangent_nav", "nav_unit",
                                                 "tangent_si", "si_unit",
                                                 "tangent_dimensionless"]))
        parts.append(_figure("radii", figs, out, embed))
        parts.append(_cert(b.get("certificate")))

    # ---- boxes ----------------------------------------------------------------------------
    boxes = [n for n in summary if n.startswith("box_") and isinstance(summary[n], dict)]
    if boxes:
        nav.append('<a href="#box">Box</a>')
        parts.append('<h2 id="box">Largest box: independent per-sensor tolerances</h2>')
        parts.append("<p>box ⊂ Z exactly, via the sign patterns of the 2-D zonotopes "
                     "N<sub>i</sub>·box (NOTES §4); every reported box passed the full exact "
                     "check over all epochs of all trajectories when marked guaranteed.</p>")
        merged = None
        for n in boxes:
            if n not in tables:
                continue
            df = tables[n][["parameter", "group", "halfwidth_nav", "nav_unit"]].rename(
                columns={"halfwidth_nav": f"{n[4:]} half-width"})
            merged = df if merged is None else merged.merge(
                df.drop(columns=["group", "nav_unit"]), on="parameter")
        if merged is not None:
            if "worst_case" in tables and "spec_halfwidth_nav" in tables["worst_case"]:
                merged["spec (worst_case)"] = tables["worst_case"]["spec_halfwidth_nav"].values
            parts.append(_frame(merged))
        parts.append(_figure("tolerances", figs, out, embed))
        for n in boxes:
            s = summary[n]
            parts.append(f"<h3>{_e(n[4:])} objective</h3>")
            parts.append(_kv([("objective value", s.get("objective_value")),
                              ("relaxation bound", s.get("objective_upper")),
                              ("closed form (uniform)", s.get("uniform_closed_form")),
                              ("binding trajectory", s.get("worst_trajectory")),
                              ("binding time [s]", s.get("worst_time_s"))]))
            parts.append(_cert(s.get("certificate")))

    # ---- worst case -----------------------------------------------------------------------
    if "worst_case" in summary:
        w = summary["worst_case"]
        nav.append('<a href="#worst">Worst case</a>')
        parts.append('<h2 id="worst">Worst case of the given spec</h2>')
        parts.append(_kv([("max circular error [m]", w.get("max_error_m")),
                          ("tolerance R [m]", R),
                          ("max error / tolerance", w.get("max_ratio")),
                          ("trajectory", w.get("trajectory")), ("time [s]", w.get("time_s"))]))
        if "worst_case" in tables:
            parts.append(_frame(tables["worst_case"],
                                ["parameter", "group", "combination_nav", "nav_unit",
                                 "spec_halfwidth_nav", "combination_si", "si_unit"]))
        parts.append(_figure("sources", figs, out, embed))

    if "ellipsoid" in summary:
        e = summary["ellipsoid"]
        nav.append('<a href="#ellipsoid">Ellipsoid</a>')
        parts.append('<h2 id="ellipsoid">Max-volume ellipsoid</h2>')
        parts.append(_kv([("geometric-mean radius", e.get("geo_mean_radius")),
                          ("relaxation bound", e.get("geo_mean_upper"))]))
        if "ellipsoid" in tables:
            parts.append(_frame(tables["ellipsoid"]))
        parts.append(_cert(e.get("certificate")))

    # ---- verification and figures ---------------------------------------------------------
    nav.append('<a href="#verify">Verification</a>')
    parts.append('<h2 id="verify">Verification through the nonlinear INS (paper Fig. 3)</h2>')
    ver = summary.get("verify")
    if ver:
        parts.append("<p>Each combination is flown through the full nonlinear strapdown INS "
                     "(self-aligned at rest from its corrupted sensors, altitude aided) on its "
                     "trajectory. The error caused by the combination is the difference of that "
                     "run and a run with zero instrument errors flown in the same batch; the "
                     "zero-error run's own drift (integration, IMU sampling) is listed as "
                     "<code>ins_zero_error_drift_m</code>.</p>")
        df = pd.DataFrame([{"combination": k, **v} for k, v in ver.items()
                           if k != "extreme_points"])
        if len(df):
            parts.append(_frame(df))
        ext = ver.get("extreme_points", {})
        if ext:
            parts.append("<h3>Extreme points of every result (validity of the linearisation)"
                         "</h3><p>A result is guaranteed only if the nonlinear INS stays within "
                         "the tolerance (to the linear model's measured accuracy, "
                         "<code>linearisation_tolerance</code>) at all of them and they lie "
                         "inside the linear model's validity limits.</p>")
            rows = [{"result": task, "point": p["point"], "trajectory": p["trajectory"],
                     "linear max error/tolerance": p["linear_ratio_max"],
                     "INS max error/tolerance": p["ins_ratio_max"],
                     "INS max circular error [m]": p["ins_max_error_m"],
                     "verdict": chk["nonlinear_check"]}
                    for task, chk in ext.items() for p in chk["points"]]
            parts.append(_frame(pd.DataFrame(rows)))
    else:
        parts.append("<p>Not flown (output.verify = false).</p>")
    parts.append(_figure("error_vs_time", figs, out, embed))
    if any(k in figs for k in ("cylinders", "projection")):
        nav.append('<a href="#set">Guaranteed set</a>')
        parts.append('<h2 id="set">The guaranteed set</h2>')
        parts.append(_figure("cylinders", figs, out, embed))
        parts.append(_figure("projection", figs, out, embed))

    # ---- timings & versions ---------------------------------------------------------------
    nav.append('<a href="#run">Run</a>')
    parts.append('<h2 id="run">Run</h2>')
    parts.append("<h3>Timings [s]</h3>" + _kv(list(summary.get("timings", {}).items())))
    parts.append("<h3>Versions</h3>" + _kv(list(summary.get("versions", {}).items())))
    nav.append("</nav>")

    when = _dt.datetime.now().strftime("%Y-%m-%d %H:%M")
    page = (f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
            f"<title>{_e(p.get('title', 'tolsynth report'))}</title><style>{CSS}</style></head>"
            f"<body><main><h1>{_e(p.get('title', 'tolsynth report'))}</h1>"
            f"<div class='sub'>tolsynth report · {when} · guaranteed strapdown-INS "
            f"instrument-error tolerances</div>{''.join(nav)}<div class='cards'>{card_html}"
            f"</div>{''.join(parts)}</main></body></html>")
    path = out / filename
    path.write_text(page, encoding="utf-8")
    return path

"""The result sections of ``report.html``: the problem, the largest ball, the boxes, the
worst case of the spec (every requirement in its own unit), what to tighten and the
max-volume ellipsoid.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import pandas as pd

from tolsynth.core import units
from tolsynth.synth.verdicts import certificate_of, verdicts
from tolsynth.viz.reportformat import _cert, _e, _frame, _kv, _num
from tolsynth.viz.reportpage import (
    Section,
    _Page,
    _radius_text,
    _tolerance_text,
    _unanswered,
    _verdict_badge,
)


def _problem_section(page: _Page) -> Section:
    p, tol = page.summary.get("problem", {}), page.tolerance
    html_ = ('<h2 id="problem">Problem</h2>' + _kv([
        ("source", p.get("source")), ("trajectories", p.get("n_trajectories")),
        ("epochs (all trajectories, after stride)", p.get("n_epochs")),
        ("parameters (m)", len(p.get("model", []))),
        ("tolerance", _tolerance_text(tol)),
        *[(f"requirement: {r.get('kind')}", r.get("text")) for r in p.get("requirements", [])],
        ("horizon [s]", tol.get("horizon_s")),
        ("stride [s]", tol.get("stride_s")), ("tolerance R", _radius_text(tol)),
        ("ρ* = R / R* (dimensionless)", p.get("rho_star")),
    ]) + "<details><summary>problem file (TOML)</summary><pre>"
        f"{_e(p.get('toml', ''))}</pre></details>")
    return "problem", "Problem", html_


def _ball_section(page: _Page) -> Section:
    if "ball" not in page.summary:
        return None
    if (gone := _unanswered(page, ["ball"], "ball", "Largest ball")) is not None:
        return gone
    b = page.summary["ball"]
    parts = ['<h2 id="ball">Largest ball (paper §3–4)</h2>',
             "<p>r = ρ*/max<sub>i</sub> σ₁(N<sub>i</sub>); the tangent point r·v₁ at the "
             "maximising epoch is the worst combination of small errors.</p>",
             _kv([("radius (dimensionless)", b.get("radius")),
                  ("CVXPY cross-check radius", b.get("radius_cvx")),
                  ("tangent trajectory", b.get("trajectory")),
                  ("tangent time [s]", b.get("time_s"))])]
    if "ball" in page.tables:
        parts.append("<h3>Tangent point (worst combination of small errors)</h3>")
        parts.append(_frame(page.tables["ball"], ["parameter", "group", "tangent_nav",
                                                  "nav_unit", "tangent_si", "si_unit",
                                                  "tangent_dimensionless"]))
    parts.append(_cert(certificate_of(page.summary, "ball")))
    return "ball", "Ball", "".join(parts)


def _box_table(page: _Page, boxes: list[str]) -> str:
    """Half-widths of every box side by side (and the worst case's spec)."""
    merged = None
    for n in boxes:
        if n not in page.tables:
            continue
        df = page.tables[n][["parameter", "group", "halfwidth_nav", "nav_unit"]].rename(
            columns={"halfwidth_nav": f"{n[4:]} half-width"})
        merged = df if merged is None else merged.merge(
            df.drop(columns=["group", "nav_unit"]), on="parameter")
    if merged is None:
        return ""
    wc = page.tables.get("worst_case")
    if wc is not None and "spec_halfwidth_nav" in wc:
        merged["spec (worst_case)"] = wc["spec_halfwidth_nav"].values
    return _frame(merged)


def _box_section(page: _Page) -> Section:
    boxes = page.box_names()
    if not boxes:
        return None
    if (gone := _unanswered(page, boxes, "box", "Largest box")) is not None:
        return gone
    parts = ['<h2 id="box">Largest box: independent per-sensor tolerances</h2>',
             "<p>box ⊂ Z exactly, via the sign patterns of the 2-D zonotopes "
             "N<sub>i</sub>·box; every reported box passed the full exact "
             "check over all epochs of all trajectories when marked guaranteed.</p>",
             _box_table(page, boxes), page.figure("tolerances")]
    for n in boxes:
        s = page.summary[n]
        parts.append(f"<h3>{_e(n[4:])} objective</h3>")
        parts.append(_kv([("objective value", s.get("objective_value")),
                          ("relaxation bound", s.get("objective_upper")),
                          ("closed form (uniform)", s.get("uniform_closed_form")),
                          ("binding trajectory", s.get("worst_trajectory")),
                          ("binding time [s]", s.get("worst_time_s"))]))
        parts.append(_cert(certificate_of(page.summary, n)))
    return "box", "Box", "".join(parts)


def _worst_case_section(page: _Page) -> Section:
    if "worst_case" not in page.summary:
        return None
    w = page.summary["worst_case"]
    verdict = next(v for v in verdicts(page.summary) if v.name == "worst_case")
    R = page.tolerance.get("radius_m")
    parts = ['<h2 id="worst">Worst case of the given spec</h2>',
             _kv([("verdict (certificate)", _verdict_badge(verdict)),
                  ("max circular error [m]", w.get("max_error_m")),
                  ("tolerance R [m]", R if R is not None else _tolerance_text(page.tolerance)),
                  ("max error / tolerance", w.get("max_ratio")),
                  ("binding requirement", w.get("binding_requirement") or w.get("block")),
                  ("trajectory", w.get("trajectory")), ("time [s]", w.get("time_s"))])]
    if w.get("requirements"):
        parts.append("<h3>Every requirement, in its own unit</h3>")
        parts.append(_frame(requirement_frame(w["requirements"])))
    if "worst_case" in page.tables:
        parts.append(_frame(page.tables["worst_case"],
                            ["parameter", "group", "combination_nav", "nav_unit",
                             "spec_halfwidth_nav", "combination_si", "si_unit"]))
    parts.append(page.figure("sources"))
    parts.append(_cert(certificate_of(page.summary, "worst_case")))
    return "worst", "Worst case", "".join(parts)


def requirement_frame(reqs: Mapping[str, Any]) -> pd.DataFrame:
    """One row per requirement of the worst case (summary ``worst_case.requirements``): the
    spec's worst error and the tolerance there in the requirement's unit, the ratio, the
    verdict, where it binds and its three largest drivers (same unit)."""
    rows = []
    for key, e in reqs.items():
        unit = e.get("unit", "")
        rows.append({
            "requirement": key, "unit": unit, "worst error": e.get("max_error"),
            "tolerance": e.get("tolerance"),
            "error / tolerance": e.get("ratio_to_tolerance"),
            "verdict": "meets" if e.get("meets") else "does NOT meet",
            "binds": "yes" if e.get("binds") else "",
            "trajectory": e.get("trajectory"), "time [s]": e.get("time_s"),
            "drivers": ", ".join(f"{d['parameter']} {d['contribution']:.3g} {unit}"
                                 for d in (e.get("drivers") or [])[:3])})
    return pd.DataFrame(rows)


def _tighten_section(page: _Page) -> Section:
    """[tighten]: required tolerances against the spec, and the sensitivity ranking."""
    s = page.summary
    if "tighten" not in s and "ranking" not in s:
        return None
    if (gone := _unanswered(page, ["tighten"], "tighten", "What to tighten")) is not None:
        return gone
    parts = ['<h2 id="tighten">What to tighten</h2>']
    if "tighten" in s:
        t = s["tighten"]
        v = next(x for x in verdicts(s) if x.name == "tighten")
        parts.append("<p>The largest log-volume box inside the guaranteed set with every "
                     "half-width at or below its spec value: the smallest tightening of the "
                     "spec that meets the requirement.</p>")
        parts.append(_kv([("verdict", _verdict_badge(v)),
                          ("binding trajectory", t.get("trajectory")),
                          ("binding time [s]", t.get("time_s")),
                          ("kept at spec", ", ".join(t.get("keep", [])) or "—")]))
        unit = t.get("nav_unit", {})
        rows = [{"parameter": p, "unit": units.unit_text(unit.get(p, "")),
                 "required": t["halfwidth_nav"].get(p),
                 "factor (spec / required)": t["factor"].get(p)}
                for p in t.get("halfwidth_nav", {})]
        parts.append(_frame(pd.DataFrame(rows)))
        parts.append(_cert(certificate_of(s, "tighten")))
    if "ranking" in s:
        rk = s["ranking"]
        parts.append(f"<h3>Which parameters drive the worst case of the spec "
                     f"({_e(rk.get('trajectory'))}, t = {_num(rk.get('time_s'), '.0f')} s, "
                     f"{_num(rk.get('worst_error_m'), '.1f')} m)</h3>"
                     "<p>contribution = each parameter's share [m] of the worst error along "
                     "its direction (the shares sum to it); alone = the largest error the "
                     "parameter causes alone at its spec value.</p>")
        df = pd.DataFrame(rk.get("rows", [])).rename(columns={
            "contribution_m": "contribution [m]", "share_percent": "share [%]",
            "alone_max_m": "alone [m]"})
        parts.append(_frame(df))
    return "tighten", "Tighten", "".join(parts)


def _ellipsoid_section(page: _Page) -> Section:
    if "ellipsoid" not in page.summary:
        return None
    if (gone := _unanswered(page, ["ellipsoid"], "ellipsoid", "Max-volume ellipsoid")
            ) is not None:
        return gone
    e = page.summary["ellipsoid"]
    parts = ['<h2 id="ellipsoid">Max-volume ellipsoid</h2>',
             _kv([("geometric-mean radius", e.get("geo_mean_radius")),
                  ("relaxation bound", e.get("geo_mean_upper"))])]
    if "ellipsoid" in page.tables:
        parts.append(_frame(page.tables["ellipsoid"]))
    parts.append(_cert(certificate_of(page.summary, "ellipsoid")))
    return "ellipsoid", "Ellipsoid", "".join(parts)

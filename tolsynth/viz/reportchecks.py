"""The sections of ``report.html`` on what backs and surrounds the results: out-of-sample
risk, random sensor errors, the verification through the nonlinear INS, the figures
of the guaranteed set and the run (timings, versions).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import pandas as pd

from tolsynth.viz.reportformat import NONLINEAR_LABEL, _e, _frame, _kv, _num, nonlinear_text
from tolsynth.viz.reportpage import Section, _Page

_RISK_INTRO = (
    "<p>The results are certified on the flights of the problem. Each flight is one random "
    "constraint (all its epochs); if the flights are independent draws of one kind of "
    "flight (a mission profile; for recorded flights: the flights to come are drawn like "
    "the recorded ones), scenario theory bounds the probability ε that a <em>new</em> "
    "flight violates a result, with confidence 1 − β: a priori from the number of "
    "decision variables d (one-dimensional decisions: Campi &amp; Garatti 2008), a "
    "posteriori from the support flights k (Garatti &amp; Campi 2022, no non-degeneracy "
    "assumption), and for a fixed spec from its violating flights (Clopper–Pearson). The "
    "second table shows ε at more flights with the same k: what more flights would "
    "buy.</p>")


def _risk_section(page: _Page) -> Section:
    risk = page.summary.get("risk")
    if not isinstance(risk, Mapping):
        return None
    from tolsynth.synth.risk import RISK_NS, epsilon_table

    rows = []
    for name, c in risk.items():
        if not isinstance(c, Mapping) or "epsilon" not in c:
            continue
        rows.append({"result": name, "flights N": c["flights"],
                     "support flights k": c.get("support_flights"),
                     "violating flights": c.get("violating_flights"),
                     "method": c["method"], "ε": c["epsilon"],
                     "holds for new flights": f"≥ {100 * (1 - float(c['epsilon'])):.2f} %",
                     "support counted": c.get("support_method")})
    table = pd.DataFrame(rows)
    curve = pd.DataFrame(epsilon_table(dict(risk)))
    keep = ["result", "method", "support_flights"] + [f"N={n}" for n in RISK_NS]
    curve = curve[[c for c in keep if c in curve.columns]]
    parts = ['<h2 id="risk">Out-of-sample risk</h2>', _RISK_INTRO,
             _kv([("confidence 1 − β", f"1 − {float(risk.get('beta', 0)):.3g}"),
                  ("largest ε", risk.get("epsilon_max"))]),
             table.to_html(index=False, border=0, float_format=lambda v: f"{v:.3g}",
                           na_rep="—"),
             "<h3>ε against the number of flights (same support flights)</h3>",
             curve.to_html(index=False, border=0, float_format=lambda v: f"{v:.3g}",
                           na_rep="—")]
    if risk.get("batches"):
        parts.append("<h3>Flight batches (epsilon_target)</h3>"
                     + pd.DataFrame(risk["batches"]).to_html(index=False, border=0,
                                                             float_format=lambda v: f"{v:.3g}"))
    return "risk", "Risk", "".join(parts)


_VERIFY_INTRO = (
    "<p>Each combination is flown through the full nonlinear strapdown INS (self-aligned at "
    "rest from its corrupted sensors, altitude aided) on its trajectory. The error caused by "
    "the combination is the difference of that run and a run with zero instrument errors "
    "flown in the same batch; the zero-error run's own drift (integration, IMU sampling) is "
    "listed as <code>ins_zero_error_drift_m</code>.</p>")
_EXTREME_INTRO = (
    "<h3>Extreme points of every result (validity of the linearisation)</h3><p>A result is "
    "guaranteed only if the nonlinear INS stays within the tolerance (to the linear model's "
    "measured accuracy, <code>linearisation_tolerance</code>) at all of them and they lie "
    "inside the linear model's validity limits.</p>")


def _extreme_points_table(ext: Mapping[str, Any]) -> str:
    rows = [{"result": task, "point": p["point"], "trajectory": p["trajectory"],
             "linear max error/tolerance": p["linear_ratio_max"],
             "INS max error/tolerance": p["ins_ratio_max"],
             "INS max circular error [m]": p["ins_max_error_m"],
             NONLINEAR_LABEL: nonlinear_text(chk["nonlinear_check"])}
            for task, chk in ext.items() for p in chk["points"]]
    return _frame(pd.DataFrame(rows))


def _noise_section(page: _Page) -> Section:
    """[noise]: the random part (largest 1-σ, the confidence level), the statistical error
    budget and the joint constant + random box."""
    s = page.summary
    nz = s.get("noise")
    if not isinstance(nz, Mapping):
        return None
    parts = ['<h2 id="noise">Random sensor errors</h2>',
             "<p>Gyro angle random walk, accelerometer velocity random walk and bias "
             "instabilities (first-order Gauss–Markov), propagated as a horizontal position "
             "covariance P(t) with the same error equations as the maps (file "
             f"{_e(nz.get('file', 'noise_covariance.csv'))}).</p>"]
    rows: list[tuple[str, Any]] = [
        ("largest 1-σ of the random part [m]",
         f"{_num(nz.get('max_sigma_m'), '.1f')} ({_e(nz.get('max_sigma_trajectory'))}, "
         f"t = {_num(nz.get('max_sigma_time_s'), '.0f')} s)"),
        ("ground alignment [s]", nz.get("alignment_s"))]
    if nz.get("confidence") is not None:
        rows += [("confidence level p", nz.get("confidence")),
                 ("c_p = √(−2 ln(1−p))", _num(nz.get("c_p"), ".4f"))]
        wc = s.get("worst_case", {})
        if isinstance(wc, Mapping) and wc.get("noise_m") is not None:
            rows.append(("worst case of the spec at p [m]",
                         f"{_num(wc.get('max_error_m'), '.1f')} = "
                         f"{_num(wc.get('constant_m'), '.1f')} constant + "
                         f"{_num(wc.get('noise_m'), '.1f')} random (c_p √λmax P)"))
    parts.append(_kv(rows))
    if nz.get("confidence") is not None:
        parts.append("<p>Every result below the confidence level is solved against the "
                     "per-epoch radius R(t) − c_p √λmax(P(t)): for every constant-error "
                     "combination in the set the error stays within R with probability ≥ p at "
                     "each epoch (exact for an isotropic P, conservative otherwise).</p>")
    b = s.get("budget")
    if isinstance(b, Mapping):
        parts.append(f"<h3>Statistical error budget ({_e(b.get('trajectory'))}, t = "
                     f"{_num(b.get('time_s'), '.0f')} s; constant errors "
                     f"{_e(b.get('constant_errors', ''))})</h3>")
        if b.get("epoch_caption"):
            parts.append(f"<p>Taken {_e(b['epoch_caption'])}.</p>")
        parts.append(_kv([("RSS total [m]", _num(b.get("total_rms_m"), ".1f")),
                          ("CEP (50 %) [m]", _num(b.get("cep_m"), ".1f")),
                          ("radius 95 % [m]", _num(b.get("r95_m"), ".1f")),
                          ("radius 99 % [m]", _num(b.get("r99_m"), ".1f")),
                          ("largest source", b.get("largest_source"))]))
        table = page.tables.get("budget")
        if table is not None:
            from tolsynth.synth.budget import engineering_frame

            eng = engineering_frame(table)
            parts.append(eng.to_html(index=False, border=0, escape=True, na_rep="—",
                                     float_format=lambda v: f"{v:.3g}"))
        parts.append(page.figure("budget"))
    jb = s.get("joint_box")
    if isinstance(jb, Mapping):
        parts.append("<h3>Joint box: constant and random tolerances together</h3>")
        sig = jb.get("noise_sigma_si", {}) or {}
        parts.append(_kv([("guaranteed (exact check of every epoch)", jb.get("guaranteed")),
                          ("constant tolerances vs the box without noise (geometric mean)",
                           _num(jb.get("ratio_to_constant_only_geomean"), ".3f")),
                          ("binding", f"{_e(jb.get('worst_trajectory'))}, t = "
                                      f"{_num(jb.get('worst_time_s'), '.0f')} s"),
                          ("nonlinear INS", f"{_e(jb.get('nonlinear_check'))} (max "
                                            f"{_num(jb.get('nonlinear_ratio_max'), '.4f')} × "
                                            "tolerance)"),
                          *[(f"{k} σ (SI)", _num(v, ".4g")) for k, v in sig.items()]]))
    return "noise", "Random errors", "".join(parts)


def _verify_section(page: _Page) -> Section:
    parts = ['<h2 id="verify">Verification through the nonlinear INS (paper Fig. 3)</h2>']
    ver = page.summary.get("verify")
    if ver:
        parts.append(_VERIFY_INTRO)
        df = pd.DataFrame([{"combination": k, **v} for k, v in ver.items()
                           if k != "extreme_points"])
        if len(df):
            parts.append(_frame(df))
        ext = ver.get("extreme_points", {})
        if ext:
            parts.append(_EXTREME_INTRO + _extreme_points_table(ext))
    else:
        parts.append("<p>Not flown (output.verify = false).</p>")
    parts.append(page.figure("error_vs_time"))
    return "verify", "Verification", "".join(parts)


def _set_section(page: _Page) -> Section:
    if not any(k in page.figs for k in ("cylinders", "projection")):
        return None
    return "set", "Guaranteed set", ('<h2 id="set">The guaranteed set</h2>'
                                     + page.figure("cylinders") + page.figure("projection"))


def _run_section(page: _Page) -> Section:
    s = page.summary
    return "run", "Run", ('<h2 id="run">Run</h2>'
                          "<h3>Timings [s]</h3>" + _kv(list(s.get("timings", {}).items()))
                          + "<h3>Versions</h3>" + _kv(list(s.get("versions", {}).items())))

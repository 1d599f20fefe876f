"""Static offline ``report.html``: the problem, the guaranteed tolerances, certificates,
verification through the nonlinear INS and the figures of :mod:`tolsynth.viz.plots`.

The page has no scripts and no network references. Figures are embedded as base64
(default: the page stands alone, mailed or moved) or referenced as relative PNG files next
to it (``embed=False``). Numbers are shown with 3 significant digits (times in whole
seconds), like the workbook and ``compare``; SI columns sit in a collapsed
``<details>``. Computation stays out: everything comes from the summary dict and the result tables
written by :func:`tolsynth.app.pipeline.run`.

The page is built from the modules by concept (this module re-exports their names):
:mod:`tolsynth.viz.reportformat` (numbers, tables, certificates),
:mod:`tolsynth.viz.reportfigures` (figure embedding and captions),
:mod:`tolsynth.viz.reportpage` (what the sections share, headline and cards),
:mod:`tolsynth.viz.reportresults` (problem, ball, box, worst case, tighten, ellipsoid) and
:mod:`tolsynth.viz.reportchecks` (risk, random errors, INS verification, set, run).
"""

from __future__ import annotations

import datetime as _dt
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pandas as pd

from tolsynth.viz.reportchecks import (
    _EXTREME_INTRO,
    _RISK_INTRO,
    _VERIFY_INTRO,
    _extreme_points_table,
    _noise_section,
    _risk_section,
    _run_section,
    _set_section,
    _verify_section,
)
from tolsynth.viz.reportfigures import FIGURE_CAPTIONS, _figure
from tolsynth.viz.reportformat import (
    _UNIT_COLUMNS,
    NONLINEAR_LABEL,
    _cell,
    _cert,
    _cert_table,
    _e,
    _frame,
    _html_table,
    _is_si,
    _kv,
    _kv_value,
    _num,
    _Raw,
    nonlinear_text,
    sig3,
)
from tolsynth.viz.reportpage import (
    Section,
    _cards,
    _headline,
    _Page,
    _radius_text,
    _tolerance_text,
    _unanswered,
    _verdict_badge,
    _where,
)
from tolsynth.viz.reportresults import (
    _ball_section,
    _box_section,
    _box_table,
    _ellipsoid_section,
    _problem_section,
    _tighten_section,
    _worst_case_section,
    requirement_frame,
)

__all__ = ["write_report", "SECTIONS", "CSS", "FIGURE_CAPTIONS", "NONLINEAR_LABEL",
           "Section", "nonlinear_text", "requirement_frame", "sig3", "_EXTREME_INTRO",
           "_RISK_INTRO", "_UNIT_COLUMNS", "_VERIFY_INTRO", "_Page", "_Raw",
           "_ball_section", "_box_section", "_box_table", "_cards", "_cell", "_cert",
           "_cert_table", "_e", "_ellipsoid_section", "_extreme_points_table", "_figure",
           "_frame", "_headline", "_html_table", "_is_si", "_kv", "_kv_value",
           "_noise_section", "_num", "_problem_section", "_radius_text", "_risk_section",
           "_run_section", "_set_section", "_tighten_section", "_tolerance_text",
           "_unanswered", "_verdict_badge", "_verify_section", "_where",
           "_worst_case_section"]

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
.headline{font-size:1.15em;margin:16px 0 4px;padding:10px 14px;border-radius:8px}
.headline.ok{background:#e7f6ec} .headline.bad{background:#fdecea}
details.cert,details.si{margin:8px 0} details summary{cursor:pointer;color:#5b6b7c}
"""

#: The page's sections in order; each returns None when the summary has no such result.
SECTIONS = (_problem_section, _ball_section, _box_section, _worst_case_section,
            _tighten_section, _ellipsoid_section, _risk_section, _noise_section,
            _verify_section, _set_section, _run_section)


def write_report(summary: Mapping[str, Any], tables: Mapping[str, pd.DataFrame],
                 out_dir: str | Path, *, embed: bool = True,
                 filename: str = "report.html") -> Path:
    """Write ``out_dir/report.html`` from a pipeline summary and the result tables.

    ``tables``: {result name: result.to_pandas()} (e.g. 'ball', 'box_uniform', 'worst_case').
    ``embed``: put the PNGs into the page as base64 (default: the page stands alone);
    False references the files next to it.
    Every verdict on the page is read from the certificates (:mod:`tolsynth.synth.verdicts`).
    """
    out = Path(out_dir)
    page = _Page(summary, tables, out, embed, summary.get("figures", {}) or {})
    sections = [s for s in (f(page) for f in SECTIONS) if s is not None]
    nav = "<nav>" + "".join(f'<a href="#{a}">{_e(label)}</a>' for a, label, _ in sections) \
        + "</nav>"
    title = _e(summary.get("problem", {}).get("title", "tolsynth report"))
    when = _dt.datetime.now().strftime("%Y-%m-%d %H:%M")
    page_html = (f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
                 f"<title>{title}</title><style>{CSS}</style></head>"
                 f"<body><main><h1>{title}</h1>"
                 f"<div class='sub'>tolsynth report · {when} · guaranteed strapdown-INS "
                 f"instrument-error tolerances</div>{nav}{_headline(page)}"
                 f"<div class='cards'>{_cards(page)}</div>{page.figure('radii')}"
                 f"{''.join(h for _, _, h in sections)}</main></body></html>")
    path = out / filename
    path.write_text(page_html, encoding="utf-8")
    return path

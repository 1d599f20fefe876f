"""Numbers and tables of ``report.html``: 3 significant digits (times in whole seconds),
units as people write them (µg), key/value tables, result tables with their SI columns
in a collapsed ``<details>``, and the collapsible certificate of a result.
"""

from __future__ import annotations

import html
import math
from collections.abc import Mapping
from typing import Any

import pandas as pd

from tolsynth.core import units
from tolsynth.synth.linearity import NONLINEAR_LABEL, nonlinear_text


def _e(x: Any) -> str:
    return html.escape(str(x))


def sig3(x: float) -> str:
    """``x`` with 3 significant digits, as the workbook's number formats show it: fixed
    point for 1e-4 ≤ |x| < 1e7 (``0.00307``, ``28.3``, ``1200``), else ``2.26e-05``."""
    if x == 0 or not math.isfinite(x):
        return "0" if x == 0 else "—"
    e = math.floor(math.log10(abs(float(f"{x:.2e}"))))
    if -4 <= e < 7:
        return f"{x:.{max(0, 2 - e)}f}"
    return f"{x:.2e}"


def _num(x: Any, fmt: str | None = None) -> str:
    """A value for the page: 3 significant digits (:func:`sig3`) unless ``fmt`` is given;
    integers as they are; units as people write them (µg)."""
    if x is None:
        return "—"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int):
        return str(x)
    if isinstance(x, float):
        if not math.isfinite(x):
            return "—"
        return format(x, fmt) if fmt else sig3(x)
    return _e(units.unit_text(x) if isinstance(x, str) else x)


def _kv(rows: list[tuple[str, Any]]) -> str:
    body = "".join(f"<tr><th>{_e(k)}</th><td>{_kv_value(k, v)}</td></tr>" for k, v in rows)
    return f"<table>{body}</table>"


def _kv_value(key: str, v: Any) -> str:
    if isinstance(v, _Raw):
        return v
    if isinstance(v, float) and "[s]" in key and math.isfinite(v) and abs(v) >= 1:
        return f"{v:.0f}"
    return _num(v)


class _Raw(str):
    """Already-escaped HTML."""


_UNIT_COLUMNS = ("unit", "nav_unit", "si_unit", "value_unit", "error_unit")


def _is_si(col: Any) -> bool:
    c = str(col)
    return c.endswith("_si") or c == "si_unit" or "[SI]" in c or c.endswith("(SI)")


def _cell(col: Any, v: Any) -> Any:
    if isinstance(v, bool) or v is None:
        return v
    if isinstance(v, float):
        if not math.isfinite(v):
            return "—"
        return f"{v:.0f}" if "time" in str(col) and abs(v) >= 1 else sig3(v)
    return units.unit_text(v) if isinstance(v, str) and col in _UNIT_COLUMNS else v


def _html_table(df: pd.DataFrame) -> str:
    shown = pd.DataFrame({c: [_cell(c, v) for v in df[c]] for c in df.columns},
                         columns=df.columns)
    return shown.to_html(index=False, border=0, escape=True, na_rep="—")


def _frame(df: pd.DataFrame, cols: list[str] | None = None) -> str:
    """A table of the page: 3 significant digits, µg for ug; SI columns (``*_si``,
    ``si_unit``) moved into a collapsed ``<details>`` below it, with the key column."""
    if cols:
        df = df[[c for c in cols if c in df.columns]]
    si = [c for c in df.columns if _is_si(c)]
    if not si or len(si) == len(df.columns):
        return _html_table(df)
    key = [df.columns[0]] if not _is_si(df.columns[0]) else []
    return (_html_table(df.drop(columns=si)) + '<details class="si"><summary>SI values'
            "</summary>" + _html_table(df[key + si]) + "</details>")


def _cert(c: Mapping[str, Any] | None) -> str:
    """The certificate as a collapsible section (the verdict is shown above it)."""
    if not c:
        return ""
    ok = c.get("guaranteed")
    badge = ('<span class="ok">guaranteed (full exact check passed)</span>' if ok else
             '<span class="bad">NOT guaranteed</span>') if ok is not None else ""
    return ('<details class="cert"><summary>certificate (solver status, gap, exact check)'
            "</summary>" + _cert_table(c, badge) + "</details>")


def _cert_table(c: Mapping[str, Any], badge: str) -> str:
    return _kv([("certificate", _Raw(badge)), ("solver status", c.get("status")),
                ("optimality gap", c.get("gap")), ("max violation (relative)",
                                                    c.get("max_violation")),
                ("duality gap", c.get("duality_gap")), ("rounds", c.get("rounds")),
                ("active epochs / all", f"{c.get('active_epochs')} / {c.get('n_epochs')}"),
                (NONLINEAR_LABEL, nonlinear_text(c.get("nonlinear_check")))])



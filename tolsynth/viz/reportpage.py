"""What the sections of ``report.html`` share: the page (summary, tables, figures), the
verdict badges, the headline and the headline cards, the tolerance in words and the
section of results no constant-error tolerance can give. Every verdict is read from
the certificates (:mod:`tolsynth.synth.verdicts`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from tolsynth.synth.verdicts import Verdict, verdicts
from tolsynth.viz.reportfigures import _figure
from tolsynth.viz.reportformat import _e, _kv, _num, _Raw, sig3


@dataclass
class _Page:
    """What the sections share: the summary, its tables, the figures and where they are."""

    summary: Mapping[str, Any]
    tables: Mapping[str, pd.DataFrame]
    out: Path
    embed: bool
    figs: Mapping[str, str]

    def figure(self, name: str) -> str:
        return _figure(name, self.figs, self.out, self.embed,
                       self.summary.get("figure_captions"))

    @property
    def tolerance(self) -> Mapping[str, Any]:
        return self.summary.get("problem", {}).get("tolerance", {})

    def box_names(self) -> list[str]:
        return [n for n, s in self.summary.items()
                if n.startswith("box_") and isinstance(s, Mapping)]


#: A section: (nav anchor, nav label, HTML) or None when the summary has nothing for it.
Section = tuple[str, str, str] | None


def _verdict_badge(v: Verdict) -> _Raw:
    return _Raw(f'<span class="{"ok" if v.ok else "bad"}">{_e(v.text)}</span>')


def _where(v: Verdict) -> str:
    return (f" — binds at {v.trajectory}, t = {v.time_s:.0f} s"
            if v.trajectory is not None and v.time_s is not None else "")


def _headline(page: _Page) -> str:
    """The verdict in engineering units first: does the spec meet the tolerance (by how
    much, where, when) and what to tighten."""
    out = []
    for v in verdicts(page.summary):
        if v.name in ("worst_case", "tighten"):
            out.append(f'<p class="headline {"ok" if v.ok else "bad"}">{_e(v.headline)}</p>')
    return "".join(out)


def _cards(page: _Page) -> str:
    """Headline cards, one per verdict (from the certificates), in engineering terms: the
    spec's worst error against the tolerance, what to tighten, what each box guarantees."""
    s = page.summary
    cards: list[tuple[str, str]] = []
    for v in verdicts(s):
        if v.name not in s:                       # out-of-sample verdicts: the risk card
            continue
        if isinstance(s.get(v.name), Mapping) and s[v.name].get("answered") is False:
            cards.append((f"{v.name}: no constant-error tolerance can meet this"
                          + _where(v), "none"))
        elif v.name.startswith("box_"):
            t = s[v.name].get("scale_t")
            val = (f"{t:.3g} × the spec" if t is not None and s[v.name].get("objective")
                   == "uniform" else "guaranteed" if v.ok else "NOT guaranteed")
            cards.append((f"box ({v.name[4:]}): {'guaranteed' if v.ok else 'NOT guaranteed'}"
                          + _where(v), _e(val)))
        elif v.name == "worst_case":
            w = s["worst_case"]
            r = v.ratio
            val = (f"{_num(w.get('max_error_m'), '.1f')} m" if r is None else
                   (f"margin ×{1 / r:.3g}" if v.ok and r > 0 else f"fails by {r:.3g}×"))
            key = w.get("binding_requirement")
            e = (w.get("requirements") or {}).get(key)
            size = (f"{key}: {_num(e.get('max_error'), '.4g')} {e.get('unit')} against "
                    f"{_num(e.get('tolerance'), '.4g')} {e.get('unit')}" if e else
                    f"{_num(w.get('max_error_m'), '.1f')} m")
            cards.append(("worst error of the spec ("
                          + ("meets the tolerance" if v.ok else "does not meet the tolerance")
                          + f"): {size}" + _where(v), _e(val)))
        elif v.name == "tighten":
            tg = s["tighten"]
            n = len(tg.get("tightened", []))
            val = (f"{n} parameters, up to ×{tg.get('max_factor', 1.0):.3g}" if n else
                   "none needed")
            cards.append(("smallest tightening of the spec ("
                          + ("guaranteed" if v.ok else "NOT guaranteed") + ")" + _where(v),
                          _e(val)))
        elif v.name == "ball":
            cards.append(("largest ball: worst combination of small errors reaches R"
                          + _where(v), f"r = {_num(s['ball']['radius'])}"))
    risk = s.get("risk")
    if isinstance(risk, Mapping) and risk.get("epsilon_max") is not None:
        eps = float(risk["epsilon_max"])
        cards.append((f"new flights of this kind: every result holds for at least this "
                      f"share (confidence 1 − {float(risk.get('beta', 0)):.3g})",
                      _e(f"≥ {100 * (1 - eps):.2f} %")))
    return "".join(f'<div class="card"><div class="v">{v}</div><div class="k">{_e(k)}'
                   f"</div></div>" for k, v in cards)


def _tolerance_text(tol: Mapping[str, Any]) -> str:
    R = tol.get("radius_m")
    return (f"{tol.get('kind')} ≤ {_num(R)} m" if R is not None
            else f"{tol.get('kind')} R(t) table {tol.get('radius_table')}")


def _radius_text(tol: Mapping[str, Any]) -> str:
    """R in metres and kilometres (``300 m = 0.300 km``), or the R(t) table's range."""
    R = tol.get("radius_m")
    if isinstance(R, int | float):
        return f"{sig3(float(R))} m = {sig3(float(R) / 1000.0)} km"
    rs = [r[1] for r in tol.get("radius_table") or [] if len(r) > 1]
    return (f"R(t) from {sig3(min(rs))} m to {sig3(max(rs))} m" if rs else "—")


def _unanswered(page: _Page, names: list[str], anchor: str, title: str) -> Section:
    """The section of results no constant-error tolerance can give (summary entries with
    ``answered`` false: the random part alone reaches R): the verdict and its reason."""
    gone = [n for n in names if isinstance(page.summary.get(n), Mapping)
            and page.summary[n].get("answered") is False]
    if not gone:
        return None
    vs = {v.name: v for v in verdicts(page.summary)}
    body = "".join(f"<h3>{_e(n)}</h3>" + _kv([("verdict", _verdict_badge(vs[n]))])
                   for n in gone if n in vs)
    return anchor, title, f'<h2 id="{anchor}">{_e(title)}</h2>{body}'

"""Verdicts shown to the engineer, read from the certificates in a summary dict — never
recomputed from numbers (an R(t) table, velocity and attitude limits and the nonlinear
INS check are all in the certificate already).

One :class:`Verdict` per result: ball, boxes and ellipsoid are *guaranteed* or not; the
worst case of a spec *meets the tolerance* or not (``worst_case.meets_tolerance``, which
is the worst case's certificate ``guaranteed``). The console (:func:`tolsynth.pipeline.
format_summary`) and the report (:mod:`tolsynth.report`) both print these.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

__all__ = ["Verdict", "verdicts", "certificate_of"]

#: Result keys of summary.json that carry a certificate, in display order (boxes follow
#: the ball; ``box`` is a copy of the first box and is not repeated).
_ORDER = ("ball", "worst_case", "ellipsoid")


@dataclass(frozen=True)
class Verdict:
    """``name`` the summary.json key; ``ok`` the certificate's answer; ``text`` one line
    ('guaranteed', 'NOT guaranteed: …', 'meets the tolerance', 'does NOT meet …')."""

    name: str
    ok: bool
    text: str

    def line(self) -> str:
        """The console line (starts with ``verdict:``)."""
        return f"verdict: {self.name}: {self.text}"


def certificate_of(summary: Mapping[str, Any], name: str) -> Mapping[str, Any]:
    """The certificate of result ``name``: ``summary['certificates'][name]``, else the one
    inside the result's own entry (summaries written before the certificates table)."""
    cert = (summary.get("certificates") or {}).get(name)
    if cert is None:
        cert = (summary.get(name) or {}).get("certificate") or {}
    return cert


def _reasons(cert: Mapping[str, Any]) -> list[str]:
    """Why a certificate is not a guarantee, from its own fields."""
    out = []
    viol = cert.get("max_violation")
    if viol is not None and viol > 0:
        out.append(f"exact check exceeds the tolerance by {viol:.3g} (relative)")
    if cert.get("within_validity") is False:
        out.append("outside the linear model's validity limits")
    if cert.get("nonlinear_check") == "failed":
        r = cert.get("nonlinear_ratio_max")
        out.append("the nonlinear INS exceeds the tolerance at an extreme point"
                   + (f" ({r:.4g} × tolerance)" if r is not None else ""))
    return out


def _worst_case(summary: Mapping[str, Any]) -> Verdict:
    w = summary["worst_case"]
    cert = certificate_of(summary, "worst_case")
    meets = w.get("meets_tolerance")
    ok = bool(cert.get("guaranteed") if meets is None else meets)
    ratio = w.get("max_ratio")
    where = (f"max error/tolerance {ratio:.4g} ({w.get('block', 'position')}) at "
             f"{w.get('trajectory')} t = {w.get('time_s', float('nan')):.0f} s"
             if ratio is not None else "")
    if ok:
        return Verdict("worst_case", True, "the spec meets the tolerance"
                       + (f": {where}" if where else ""))
    why = [r for r in _reasons(cert) if not r.startswith("exact check")]
    return Verdict("worst_case", False, "the spec does NOT meet the tolerance"
                   + (f": {where}" if where else "") + "".join(f"; {r}" for r in why))


def _guarantee(summary: Mapping[str, Any], name: str) -> Verdict:
    cert = certificate_of(summary, name)
    ok = bool(cert.get("guaranteed"))
    if ok:
        return Verdict(name, True, "guaranteed (full exact check passed)")
    why = _reasons(cert) or ["the certificate does not prove it"]
    return Verdict(name, False, "NOT guaranteed: " + "; ".join(why))


def verdicts(summary: Mapping[str, Any]) -> list[Verdict]:
    """Every verdict of a summary: ball, boxes (``box_<objective>``), worst case, ellipsoid."""
    names = [n for n in summary if n.startswith("box_") and isinstance(summary[n], Mapping)]
    out = [_guarantee(summary, "ball")] if "ball" in summary else []
    out += [_guarantee(summary, n) for n in names]
    for n in _ORDER[1:]:
        if n in summary:
            out.append(_worst_case(summary) if n == "worst_case" else _guarantee(summary, n))
    return out

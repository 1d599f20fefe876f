"""Verdicts shown to the engineer, read from the certificates in a summary dict — never
recomputed from numbers (an R(t) table, velocity and attitude limits and the nonlinear
INS check are all in the certificate already).

One :class:`Verdict` per result: ball, boxes and ellipsoid are *guaranteed* or not; the
worst case of a spec *meets the tolerance* or not (``worst_case.meets_tolerance``, which
is the worst case's certificate ``guaranteed``); the tightening says which parameters must
shrink and by how much. Every verdict carries the margin as a ratio (the result's max
error / tolerance over all epochs; for the worst case "fails by 5.74×" or "margin ×2.4")
and where and when it binds (trajectory, time). The console (:func:`tolsynth.app.console.
format_summary`) and the report (:mod:`tolsynth.viz.report`) both print these.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

__all__ = ["Verdict", "verdicts", "certificate_of"]

@dataclass(frozen=True)
class Verdict:
    """The verdict on one result: is it guaranteed (or does the spec meet the tolerance)?

    Attributes
    ----------
    name : str
        The summary.json key of the result.
    ok : bool
        The certificate's answer.
    text : str
        One line ('guaranteed', 'NOT guaranteed: …', 'meets the tolerance', 'does NOT
        meet …', with the margin and where it binds).
    ratio : float or None
        Max error / tolerance over all epochs (None when unknown).
    trajectory : str or None
        The flight where it binds.
    time_s : float or None
        The time where it binds, in s.
    headline : str
        The verdict in engineering units for the report's first lines.
    """

    name: str
    ok: bool
    text: str
    ratio: float | None = None
    trajectory: str | None = None
    time_s: float | None = None
    headline: str = ""

    def line(self) -> str:
        """The console line.

        Returns
        -------
        str
            ``"verdict: <name>: <text>"``.
        """
        return f"verdict: {self.name}: {self.text}"

    def to_dict(self) -> dict[str, Any]:
        """The entry of summary.json ``verdicts`` for this result.

        Returns
        -------
        dict
            ``ok``, ``text``, ``ratio_to_tolerance``, ``trajectory``, ``time_s`` (s),
            ``headline``.
        """
        return {"ok": self.ok, "text": self.text, "ratio_to_tolerance": self.ratio,
                "trajectory": self.trajectory, "time_s": self.time_s,
                "headline": self.headline or self.text}


def _where(traj: Any, t: Any) -> str:
    return f"at {traj} t = {t:.0f} s" if traj is not None and t is not None else ""


def _quantity(x: float, unit: str, like: float | None = None) -> str:
    """``x`` in ``unit``; lengths in m or km — in km when ``x`` or ``like`` (the other
    length of a comparison) reaches 10 km, so both sides of "11.5 km against 2 km" match."""
    if unit != "m":
        return f"{x:.4g} {unit}"
    big = max(abs(x), abs(like) if like is not None else 0.0) >= 10000
    return f"{x / 1000:.4g} km" if big else f"{x:.4g} m"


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


def _length(x: float) -> str:
    """A length in m below 1 km, else in km (3 significant digits)."""
    return f"{x / 1000:.3g} km" if abs(x) >= 1000 else f"{x:.3g} m"


def _percent_of(p: float) -> str:
    return f"{100.0 * p:g} %"


def _size(key: str, e: Mapping[str, Any]) -> str:
    """The worst error of one requirement against its tolerance, in its own unit; at a
    confidence level the bound, its constant and random parts, R and the reduced radius."""
    err, tol, unit = e.get("max_error"), e.get("tolerance"), e.get("unit", "m")
    if err is None or tol is None:
        return ""
    alone = e.get("random_alone")
    what = "" if key == "position" else f"{key} "
    if e.get("random_alone_exceeds") and isinstance(alone, Mapping):
        if "random_m" in alone:
            rnd, lim = _length(alone["random_m"]), f"R = {_length(alone['tolerance_m'])}"
            const, worst = _length(e["constant_part"]), _length(err)
        else:
            rnd = _quantity(alone["random"], unit)
            lim = f"the {key} tolerance {_quantity(alone['tolerance'], unit)}"
            const, worst = _quantity(e["constant_part"], unit), _quantity(err, unit)
        return (f"the random part alone is {rnd} at {_percent_of(alone['confidence'])} "
                f"against {lim} {_where(alone['trajectory'], alone['time_s'])} (with the "
                f"spec's constant part, {const}, the worst {what}error is {worst})")
    if e.get("random_part") is not None:
        lim = "R =" if key == "position" else f"the {key} tolerance"
        return (f"worst {what}error {_quantity(err, unit, tol)} at "
                f"{_percent_of(e['confidence'])} ({_quantity(e['constant_part'], unit, tol)} "
                f"constant + {_quantity(e['random_part'], unit, tol)} random) against {lim} "
                f"{_quantity(tol, unit, err)}, of which "
                f"{_quantity(e['reduced_tolerance'], unit, tol)} is left for the constant errors")
    return (f"worst {what}error {_quantity(err, unit, tol)} against a tolerance of "
            f"{_quantity(tol, unit, err)}")


def _size_where(key: str, e: Mapping[str, Any]) -> str:
    """:func:`_size` and where the requirement binds (the random part's own epoch when it
    alone reaches R)."""
    where = "" if e.get("random_alone_exceeds") and isinstance(e.get("random_alone"),
                                                                Mapping) else _where(
        e.get("trajectory"), e.get("time_s"))
    return " ".join(x for x in (_size(key, e), where) if x)


def _requirement_verdict(key: str, e: Mapping[str, Any]) -> Verdict:
    """``worst_case <key>``: one requirement of several, in its own unit."""
    ok, r = bool(e.get("meets")), e.get("ratio_to_tolerance")
    size = _size_where(key, e)
    if ok:
        text = (f"the spec meets the {key} tolerance"
                + (f": margin ×{1 / r:.3g}" if r else "") + (f", {size}" if size else ""))
    else:
        text = (f"the spec does NOT meet the {key} tolerance"
                + (f": fails by {r:.3g}×" if r is not None else "")
                + (f", {size}" if size else ""))
    return Verdict(f"worst_case {key}", ok, text, r, e.get("trajectory"), e.get("time_s"),
                   text[0].upper() + text[1:])


def _worst_case_requirements(summary: Mapping[str, Any]) -> list[Verdict]:
    """The worst case's verdict (the binding requirement named, in its own unit) and, with
    several requirements, one verdict per requirement (``worst_case <kind>``)."""
    w = summary["worst_case"]
    reqs = w["requirements"]
    cert = certificate_of(summary, "worst_case")
    meets = w.get("meets_tolerance")
    ok = bool(cert.get("guaranteed") if meets is None else meets)
    key = w.get("binding_requirement") or max(
        reqs, key=lambda k: reqs[k].get("ratio_to_tolerance") or 0.0)
    e = reqs[key]
    r = e.get("ratio_to_tolerance")
    size = _size_where(key, e)
    binds = f"the {key} requirement binds" if len(reqs) > 1 else ""
    failing = [k for k, v in reqs.items() if not v.get("meets")]
    if ok:
        margin = f"margin ×{1 / r:.3g} (worst error {r:.3g} × tolerance)" if r else ""
        text = "the spec meets the tolerance: " + ", ".join(
            x for x in (margin, binds, size) if x)
        head = (f"The spec meets the tolerance: {_size(key, e)} ({r:.3g} × tolerance"
                + (f", {key}" if binds else "") + ")" if r is not None else
                "The spec meets the tolerance")
    else:
        fails = f"fails by {r:.3g}×" if r is not None else ""
        also = (f" (not met: {', '.join(failing)})" if len(reqs) > 1 and failing
                and failing != [key] else "")
        why = [x for x in _reasons(cert) if not x.startswith("exact check")]
        text = ("the spec does NOT meet the tolerance: " + ", ".join(
            x for x in (fails, binds, size) if x) + also + "".join(f"; {x}" for x in why))
        head = ("The spec does NOT meet the tolerance: " + ", ".join(
            x for x in (f"it {fails}" if fails else "", binds, size) if x))
    out = [Verdict("worst_case", ok, text.rstrip(": "), r, e.get("trajectory"),
                   e.get("time_s"), head)]
    if len(reqs) > 1:
        out += [_requirement_verdict(k, v) for k, v in reqs.items()]
    return out


def _worst_case(summary: Mapping[str, Any]) -> Verdict:
    """The worst case's verdict from a summary without ``worst_case.requirements``."""
    w = summary["worst_case"]
    cert = certificate_of(summary, "worst_case")
    meets = w.get("meets_tolerance")
    ok = bool(cert.get("guaranteed") if meets is None else meets)
    ratio = w.get("ratio_to_tolerance", w.get("max_ratio"))
    traj, t = w.get("trajectory"), w.get("time_s")
    err, unit = w.get("max_error"), w.get("error_unit", "m")
    block = w.get("block", "position")
    size = ""
    if ratio is not None and err is not None and ratio > 0:
        what = "" if str(block).startswith("position") else f"{block} "
        size = (f"worst {what}error {_quantity(err, unit)} against a tolerance of "
                f"{_quantity(err / ratio, unit, err)} ")
    if ratio is not None:
        margin = (f"margin ×{1 / ratio:.3g} (worst error {ratio:.3g} × tolerance)" if ok and
                  ratio > 0 else f"fails by {ratio:.3g}×" if not ok else "")
    else:
        margin = ""
    where = _where(traj, t)
    detail = ", ".join(x for x in (margin, (size + where).strip()) if x)
    if ok:
        head = (f"The spec meets the tolerance: worst error {_quantity(err, unit)}"
                f" ({ratio:.3g} × tolerance)" if err is not None and ratio is not None
                else "The spec meets the tolerance")
        return Verdict("worst_case", True, "the spec meets the tolerance"
                       + (f": {detail}" if detail else ""), ratio, traj, t, head)
    why = [r for r in _reasons(cert) if not r.startswith("exact check")]
    head = (f"The spec does NOT meet the tolerance: it fails by {ratio:.3g}× "
            f"(worst error {_quantity(err, unit, err / ratio)} against "
            f"{_quantity(err / ratio, unit, err)}"
            f"{', ' + where if where else ''})" if err is not None and ratio else
            "The spec does NOT meet the tolerance")
    return Verdict("worst_case", False, "the spec does NOT meet the tolerance"
                   + (f": {detail}" if detail else "") + "".join(f"; {r}" for r in why),
                   ratio, traj, t, head)


def _unanswered(summary: Mapping[str, Any], name: str) -> Verdict:
    """A result no constant-error tolerance can give (the random part alone reaches R)."""
    s = summary[name]
    text = f"no constant-error tolerance can meet this: {s.get('reason', '')}".rstrip(": ")
    return Verdict(name, False, text, None, s.get("trajectory"), s.get("time_s"),
                   text[0].upper() + text[1:])


def _binding(summary: Mapping[str, Any], name: str) -> tuple[Any, Any]:
    s = summary.get(name) or {}
    if "worst_trajectory" in s:
        return s.get("worst_trajectory"), s.get("worst_time_s")
    return s.get("trajectory"), s.get("time_s")


def _guarantee(summary: Mapping[str, Any], name: str) -> Verdict:
    cert = certificate_of(summary, name)
    ok = bool(cert.get("guaranteed"))
    viol = cert.get("max_violation")
    ratio = None if viol is None else 1.0 + float(viol)
    traj, t = _binding(summary, name)
    where = _where(traj, t) if name != "ellipsoid" else ""
    binds = (f"; max error/tolerance {ratio:.4f}" + (f" {where}" if where else "")
             if ratio is not None else "")
    s = summary.get(name) or {}
    if ok:
        what = ""
        if s.get("scale_t") is not None and s.get("objective") == "uniform":
            what = f"; {s['scale_t']:.3g} × the reference spec"
        return Verdict(name, True, "guaranteed (full exact check passed)" + what + binds,
                       ratio, traj, t)
    why = _reasons(cert) or ["the certificate does not prove it"]
    return Verdict(name, False, "NOT guaranteed: " + "; ".join(why) + binds, ratio, traj, t)


def _tighten(summary: Mapping[str, Any]) -> Verdict:
    """What must be tightened (``tighten.factor``) and whether that tightening is proved."""
    s = summary["tighten"]
    base = _guarantee(summary, "tighten")
    fac = {k: v for k, v in (s.get("factor") or {}).items() if v is not None}
    must = sorted(((v, k) for k, v in fac.items() if k in set(s.get("tightened", []))),
                  reverse=True)
    if not must:
        what = "the spec needs no tightening (every parameter at its spec value)"
    else:
        top = ", ".join(f"{k} ×{v:.3g}" for v, k in must[:4])
        what = (f"tighten {len(must)} of {len(fac)} parameters, by up to ×{must[0][0]:.3g} "
                f"({top}{', …' if len(must) > 4 else ''})")
    proved = "guaranteed" if base.ok else base.text
    return Verdict("tighten", base.ok, f"{what}; {proved}"
                   + (f"; binds {_where(base.trajectory, base.time_s)}"
                      if base.trajectory is not None else ""),
                   base.ratio, base.trajectory, base.time_s,
                   (f"To meet the tolerance, {what}"
                    + (" — the tightened spec is guaranteed" if base.ok else
                       " — NOT guaranteed")) if must else "No tightening needed")


def verdicts(summary: Mapping[str, Any]) -> list[Verdict]:
    """Every verdict of a summary, the engineer's questions first: worst case of the spec
    (does it meet the tolerance?), tighten (what to change), then ball, boxes
    (``box_<objective>``; ``box`` is a copy of the first and is not repeated), ellipsoid."""
    names = [n for n in summary if n.startswith("box_") and isinstance(summary[n], Mapping)]
    out: list[Verdict] = []
    if "worst_case" in summary:
        out += (_worst_case_requirements(summary) if summary["worst_case"].get("requirements")
                else [_worst_case(summary)])

    def one(name: str) -> Verdict:
        s = summary[name]
        if isinstance(s, Mapping) and s.get("answered") is False:
            return _unanswered(summary, name)
        return _tighten(summary) if name == "tighten" else _guarantee(summary, name)

    out += [one(n) for n in ("tighten", "ball", *names, "ellipsoid") if n in summary]
    return out + risk_verdicts(summary)


def _percent(eps: float) -> str:
    share = 100.0 * (1.0 - eps)
    return f"{share:.2f} %" if share < 99.99 else f"{share:.4f} %"


def risk_verdicts(summary: Mapping[str, Any]) -> list[Verdict]:
    """One verdict per result certified out of sample (summary ``risk``, ``[risk]``): the
    share of new flights it holds for, with ε, N, the support flights and the theorem.
    ``ok`` False when a fixed spec fails on some flights or ε misses ``epsilon_target``."""
    risk = summary.get("risk")
    if not isinstance(risk, Mapping):
        return []
    target = risk.get("epsilon_target")
    out = []
    for name, c in risk.items():
        if not isinstance(c, Mapping) or "epsilon" not in c:
            continue
        eps, n = float(c["epsilon"]), int(c["flights"])
        beta = float(c["beta"])
        if c["method"] == "binomial":
            v = int(c["violating_flights"])
            text = (f"a new flight stays in tolerance with probability ≥ {_percent(eps)} "
                    f"(ε = {eps:.3g}; {v} of {n} flights violate the spec; Clopper–Pearson, "
                    f"confidence 1 − {beta:.3g})")
            ok = v == 0
        else:
            text = (f"holds for ≥ {_percent(eps)} of new flights (ε = {eps:.3g}; "
                    f"{c['support_flights']} support flight(s) of {n}, "
                    f"{c['method'].replace('_', '-')}, confidence 1 − {beta:.3g})")
            ok = True
        if target is not None and eps > float(target):
            ok = False
            text += f"; misses the target ε ≤ {float(target):g}"
        if isinstance(c.get("discard"), Mapping):
            dc = c["discard"]
            text += (f"; with {dc['discarded']} flight(s) discarded: ε = "
                     f"{float(dc['epsilon']):.3g}")
        out.append(Verdict(f"{name} out of sample", ok, text, None, None, None,
                           headline=str(c.get("statement", text))))
    return out

"""The console text of ``tolsynth solve``: a short digest of a summary dict, the verdicts
first (:mod:`tolsynth.synth.verdicts`), then the drivers, the results, the random errors
(:func:`tolsynth.app.noisestage.summary_lines`), the INS checks and the timings.
"""

from __future__ import annotations

from tolsynth.app import noisestage
from tolsynth.synth.verdicts import verdicts

__all__ = ["format_summary"]


def format_summary(summary: dict) -> str:
    """Short human-readable digest of a summary dict (printed by ``tolsynth solve``).

    Parameters
    ----------
    summary
        A summary.json dict.

    Returns
    -------
    str
        Title, sizes, the verdicts (one line each, starting ``verdict:``, from the
        certificates, :mod:`tolsynth.synth.verdicts`), then the results, verification and
        timings (no trailing newline).
    """
    p = summary["problem"]
    reqs = "; ".join(r["text"] for r in p.get("requirements", []))
    lines = [f"{p['title']}",
             f"  {p['n_trajectories']} trajectories, {p['n_epochs']} epochs, "
             f"{len(p['model'])} parameters" + (f"; requirements: {reqs}" if reqs else "")]
    lines += [v.line() for v in verdicts(summary)]          # the answers first
    lines += _driver_lines(summary)
    if "ball" in summary and summary["ball"].get("answered") is not False:
        b = summary["ball"]
        lines.append(f"  ball: radius {b['radius']:.4g} (dimensionless), tangent at "
                     f"{b['trajectory']} t = {b['time_s']:.0f} s")
    for k, v in summary.items():
        if k.startswith("box_") and v.get("answered") is not False:
            lines.append(f"  {k}: objective {v.get('objective_value', float('nan')):.4g}, "
                         f"gap {v['gap']:.2g}, max violation {v['max_violation']:.2g}, "
                         f"guaranteed {v.get('guaranteed')}")
    if "worst_case" in summary:
        lines += _worst_case_lines(summary["worst_case"])
    lines += noisestage.summary_lines(summary)
    lines += _verify_lines(summary.get("verify", {}))
    lines.append("  timings [s]: " + ", ".join(f"{k} {v:.1f}" for k, v in
                                               summary.get("timings", {}).items()))
    return "\n".join(lines)


def _driver_lines(summary: dict) -> list[str]:
    """The parameters that drive the spec's worst error, in the binding requirement's own
    unit (summary ``worst_case.requirements``), else the position ranking [m]."""
    w = summary.get("worst_case") or {}
    reqs, key = w.get("requirements") or {}, w.get("binding_requirement")
    if key in reqs and reqs[key].get("drivers"):
        e = reqs[key]
        what = "" if len(reqs) == 1 else f" ({key}, which binds)"
        part = "the constant part of " if e.get("random_part") is not None else ""
        return [f"  drivers of {part}the spec's worst error{what}: " + ", ".join(
            f"{d['parameter']} {d['contribution']:.3g} {e['unit']}"
            for d in e["drivers"][:3])]
    if "ranking" in summary:
        top = summary["ranking"]["rows"][:3]
        return ["  drivers of the spec's worst error: " + ", ".join(
            f"{r['parameter']} {r['contribution_m']:.0f} m" for r in top)]
    return []


def _worst_case_lines(w: dict) -> list[str]:
    """One line per requirement: the spec's worst error in its own unit, where it binds."""
    reqs = w.get("requirements") or {}
    if not reqs:
        return [f"  worst case of the spec: {w['max_error_m']:.1f} m at {w['trajectory']} "
                f"t = {w['time_s']:.0f} s"]
    return [f"  worst case of the spec, {k}: {e['max_error']:.4g} {e['unit']} against "
            f"{e['tolerance']:.4g} {e['unit']} ({e['ratio_to_tolerance']:.3g} × tolerance) at "
            f"{e['trajectory']} t = {e['time_s']:.0f} s" for k, e in reqs.items()]


def _verify_lines(ver: dict) -> list[str]:
    from tolsynth.synth.linearity import NONLINEAR_FAILED_LABEL, NONLINEAR_LABEL

    lines = []
    for label, v in ver.items():
        if label != "extreme_points":
            lines.append(f"  verify {label}: nonlinear INS max {v['ins_max_m']:.1f} m vs "
                         f"linear {v['linear_max_m']:.1f} m")
            continue
        for task, chk in v.items():
            r = chk["nonlinear_ratio_max"]
            words = {"passed": NONLINEAR_LABEL, "failed": NONLINEAR_FAILED_LABEL,
                     "not run": "nonlinear INS not run"}
            lines.append(f"  linearisation {task}: {len(chk['points'])} extreme points, "
                         + words.get(chk["nonlinear_check"],
                                     f"nonlinear INS {chk['nonlinear_check']}")
                         + (f" (max {r:.4f} × tolerance)" if r is not None else "")
                         + ("" if chk["within_validity"] else
                            ", OUTSIDE the linear model's validity limits"))
    return lines

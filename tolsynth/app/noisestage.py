"""The random-error part of ``tolsynth solve``, called from :mod:`tolsynth.app.pipeline`.

* :func:`load` — covariance maps of the flights ([noise]) and, with ``[tolerance]
  confidence = p``, every requirement (position, velocity, tilt, azimuth) against its
  reduced tolerance R_i − r_i (r_i from the covariance of its own output,
  :mod:`tolsynth.synth.confidence`);
* :func:`answer_random_alone` / :func:`mark_not_met` — when the random part alone reaches
  R somewhere the solve still answers: the spec's worst case does not meet the tolerance,
  ball/boxes/tighten/ellipsoid are "no constant-error tolerance can meet this";
* :func:`summarise` — summary.json ``noise`` and ``budget``; with a confidence level,
  ``worst_case.max_error_m`` becomes the bound at confidence p and ``worst_case.noise_m``
  its random part (``worst_case.constant_m`` the constant part at that epoch), and every
  ``worst_case.requirements.<kind>`` the bound of its kind in its own unit;
* :func:`write` — ``noise_covariance.csv``, ``budget.csv`` and ``budget.png``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tolsynth.app.inputs import si_vector
from tolsynth.app.problem import Problem

#: Files the noise part of a solve writes (added to the pipeline's SOLVE_OUTPUTS).
NOISE_OUTPUTS = ("noise_covariance.csv", "budget.csv", "budget.png", "joint_box.csv")


@dataclass(eq=False)
class NoiseData:
    """Covariance maps (one :class:`~tolsynth.core.covariance.NoiseCovariance` per flight,
    cut at the horizon), the noise radius (None without a confidence level) and the budget."""

    covs: list
    radius: Any = None
    budget: Any = None
    joint: Any = None            # the joint box's table (DataFrame) when asked for
    budget_table: Any = None     # the budget as written to budget.csv (set by :func:`write`)
    cut: list = field(default_factory=list)      # the flights (cut at the horizon)
    #: Where the random part alone comes closest to R (:func:`tolsynth.synth.confidence.
    #: random_alone`; None without a confidence level).
    alone: Any = None
    #: {task name: reason} of the results no constant-error tolerance can give.
    unanswerable: dict = field(default_factory=dict)
    #: The requirements at the confidence level when the base ones replaced them.
    confidence_reqs: Any = None


def load(problem: Problem, cut: list, maps: list, reqs: Any, reqs_all: Any
         ) -> tuple[NoiseData | None, Any, Any]:
    """Covariance maps and the requirements at the confidence level (unchanged without one).

    Returns (noise data or None, reqs, reqs_all)."""
    if problem.noise is None:
        return None, reqs, reqs_all
    from tolsynth.core import covariance
    from tolsynth.synth import budget, confidence

    ms = problem.model
    p = problem.tolerance.confidence
    kinds = () if p is None else tuple(dict.fromkeys(
        confidence.requirement_kinds(reqs)
        + (() if reqs_all is None else confidence.requirement_kinds(reqs_all))))
    covs = covariance.covariance_many(cut, problem.noise, ms.alignment, ms.step, ms.equations,
                                      outputs=("position", *kinds))
    data = NoiseData(covs, cut=list(cut))
    spec = _budget_spec(problem)
    data.budget = budget.build_budget(maps, covs, spec)
    if p is not None:
        data.radius = confidence.noise_radius(covs, p)
        reqs = confidence.with_confidence(reqs, data.radius)
        reqs_all = (reqs if reqs_all is None else
                    confidence.with_confidence(reqs_all, data.radius))
    return data, reqs, reqs_all


def _budget_spec(problem: Problem) -> np.ndarray | None:
    """SI half-widths of the constant errors in the budget: [worst_case] spec, else [box]
    shape, else none."""
    model = problem.error_model()
    if problem.worst_case is not None:
        return si_vector(model, problem.worst_case.spec)
    if problem.box is not None and problem.box.shape:
        return si_vector(model, problem.box.shape)
    return None


def summarise(problem: Problem, data: NoiseData | None, mapset_all: Any, reqs_all: Any,
              results: dict[str, Any], summary: dict[str, Any]) -> None:
    """Adds summary.json ``noise`` and ``budget``; the confidence bound of the worst case."""
    if data is None:
        return
    from tolsynth.synth import confidence

    lam = [c.lambda_max() for c in data.covs]
    k = int(np.argmax([x.max() for x in lam]))
    nm = problem.noise
    summary["noise"] = {
        "components": list(_components()), "q_si": nm.q.tolist(),
        "alignment_s": nm.alignment_s, "confidence": problem.tolerance.confidence,
        "c_p": None if data.radius is None else data.radius.factor,
        "max_sigma_m": float(np.sqrt(lam[k].max())), "max_sigma_trajectory": data.covs[k].trajectory,
        "max_sigma_time_s": float(data.covs[k].t[int(np.argmax(lam[k]))]),
        "file": "noise_covariance.csv"}
    if data.budget is not None:
        from tolsynth.synth.budget import epoch_caption

        summary["budget"] = data.budget.summary()
        summary["budget"]["epoch_caption"] = epoch_caption(summary["budget"],
                                                           summary.get("worst_case"))
    if data.alone is not None:
        summary["noise"]["random_alone"] = dict(data.alone)
    if data.radius is not None and "worst_case" in results and "worst_case" in summary:
        res = results["worst_case"]
        if getattr(res, "spec_kappa", None) is not None:
            b = confidence.confidence_bound(mapset_all, reqs_all, res.spec_kappa, data.radius)
            _confidence_worst_case(summary["worst_case"], b, data.alone)
    for name, reason in data.unanswerable.items():
        summary[name] = {"answered": False, "reason": reason,
                         "trajectory": data.alone["trajectory"],
                         "time_s": data.alone["time_s"],
                         "certificate": _unanswered_certificate(reason)}
    if problem.noise_box is not None:
        summary["joint_box"], data.joint = _joint(problem, data, mapset_all,
                                                  data.confidence_reqs or reqs_all)
        jr = summary["joint_box"].pop("risk", None)
        if jr is not None and isinstance(summary.get("risk"), dict):
            summary["risk"]["joint_box"] = jr
            summary["risk"]["epsilon_max"] = max(summary["risk"].get("epsilon_max") or 0.0,
                                                 jr["epsilon"])


def _confidence_worst_case(w: dict, b: dict, alone: dict | None) -> None:
    """summary ``worst_case`` at the confidence level: the bound (constant + random) and,
    in ``requirements.<kind>``, the bound where it binds against R (the kind's own unit).

    ``max_ratio`` stays the constant part against the reduced radius, max_i c_i/(R_i − r_i)
    (None where the random part alone reaches R); ``ratio_to_tolerance`` becomes the bound
    against R, max_i (c_i + r_i)/R_i. Both exceed 1 exactly when the spec fails."""
    b.pop("drivers"), b.pop("binding")
    per = b.pop("requirements", {})
    w["max_error_constant_only_m"] = w.get("max_error_m")
    const_ratio = b.pop("constant_ratio_max")
    w.update(b)
    w["max_ratio"] = const_ratio if np.isfinite(const_ratio) else None
    if b["random_alone_exceeds"]:
        w["meets_tolerance"] = False
    alone_of = (alone or {}).get("requirements") or {}
    for key, entry in (w.get("requirements") or {}).items():
        if key in per:
            _requirement_at_confidence(entry, key, per[key], b["confidence"],
                                       alone_of.get(key))


def _requirement_at_confidence(entry: dict, key: str, c: dict, p: float,
                               alone: dict | None) -> None:
    """One ``worst_case.requirements`` entry at confidence p from its kind's bound ``c``
    (:func:`tolsynth.synth.confidence.confidence_bound`, SI) in the display unit."""
    from tolsynth.synth.reqanswers import DISPLAY

    unit, f = DISPLAY.get(key, (c["unit"], 1.0))
    exceeds = bool(c["random_alone_exceeds"])
    entry.update({"max_error": c["max_error"] * f, "unit": unit, "tolerance": c["tolerance"] * f,
                  "ratio_to_tolerance": c["ratio_to_tolerance"],
                  "largest_error": c["largest_error"] * f, "constant_part": c["constant"] * f,
                  "random_part": c["noise"] * f, "reduced_tolerance": c["reduced_tolerance"] * f,
                  "trajectory": c["trajectory"], "time_s": c["time_s"], "confidence": p,
                  "random_alone_exceeds": exceeds,
                  "drivers": [{k: (v if k == "parameter" else
                                   float(v) * (f if k == "contribution" else 1.0))
                               for k, v in d.items()} for d in c["drivers"]]})
    if alone is not None and not exceeds:
        # when solved against R itself (another kind's random part alone reaches its
        # tolerance) the constant part met R: the bound at confidence p must meet it too
        # (against the reduced tolerance this is implied)
        from tolsynth.synth.checks import is_guaranteed

        entry["meets"] = bool(entry.get("meets")) and is_guaranteed(c["ratio_to_tolerance"] - 1.0)
    if exceeds:
        entry["meets"] = False
        if alone is not None:
            entry["random_alone"] = {**alone, "unit": unit, "random": alone["random"] * f,
                                     "tolerance": alone["tolerance"] * f}


def _unanswered_certificate(reason: str) -> dict:
    """The certificate of a result no constant-error tolerance can give (not guaranteed)."""
    return {"status": "no tolerance: " + reason, "guaranteed": False, "max_violation": None,
            "gap": None, "within_validity": None, "nonlinear_check": "not run"}


def unanswerable_reason(alone: dict) -> str:
    """One line: why no constant-error tolerance can meet the requirement (the random part
    alone reaches R at confidence p), naming the flight and time."""
    kind = alone.get("kind", "position")
    if kind != "position":
        from tolsynth.synth.confidence import exceeds_message

        return exceeds_message(kind, alone["confidence"], alone["c_p"], alone["random"],
                               alone["tolerance"], alone["trajectory"], alone["time_s"])

    def length(x: float) -> str:
        return f"{x / 1000:.3g} km" if abs(x) >= 1000 else f"{x:.3g} m"

    return (f"the random errors alone exceed the tolerance at confidence "
            f"{alone['confidence']:g}: {alone['c_p']:.3g}·√λmax(P) = "
            f"{length(alone['random_m'])} >= R = {length(alone['tolerance_m'])} on flight "
            f"'{alone['trajectory']}' at t = {alone['time_s']:g} s")


def answer_random_alone(data: NoiseData | None, mapset_all: Any, reqs: Any, reqs_all: Any,
                        tasks: list) -> tuple[list, Any, Any]:
    """When the random part alone reaches R somewhere (:func:`tolsynth.synth.confidence.
    random_alone`), the run still answers: the worst case of the spec is computed against
    R (its constant part, exact) and reported as not meeting the tolerance; the ball, boxes,
    tighten and ellipsoid are answered "no constant-error tolerance can meet this"
    (``data.unanswerable`` {task name: reason}). Returns (the tasks still to solve, reqs,
    reqs_all) — the base requirements (against R) in that case, else unchanged."""
    if data is None or data.radius is None:
        return tasks, reqs, reqs_all
    from tolsynth.synth import confidence

    data.alone = confidence.random_alone(mapset_all, reqs_all, data.radius)
    if not data.alone["exceeds"]:
        return tasks, reqs, reqs_all
    reason = unanswerable_reason(data.alone)
    data.unanswerable = {t.name: reason for t in tasks if t.kind != "worst_case"}
    data.confidence_reqs = reqs_all
    return ([t for t in tasks if t.kind == "worst_case"], confidence.base_requirements(reqs),
            confidence.base_requirements(reqs_all))


def mark_not_met(data: NoiseData | None, results: dict[str, Any]) -> None:
    """The worst case when the random part alone reaches R: not a guarantee, whatever its
    constant part (the certificate's ``guaranteed`` False, every requirement whose random
    part alone reaches its tolerance not met; the others are judged on their bound at
    confidence p in :func:`summarise`)."""
    if data is None or data.alone is None or not data.alone["exceeds"]:
        return
    per = data.alone.get("requirements") or {}
    for res in results.values():
        res.certificate.guaranteed = False
        for key, v in getattr(res, "requirements", {}).items():
            if (per.get(key) or {}).get("exceeds", True):
                v["meets"] = False


def _joint(problem: Problem, data: NoiseData, mapset_all: Any, reqs_all: Any
           ) -> tuple[dict, Any]:
    """The joint box over constant and random tolerances (:mod:`tolsynth.synth.joint`) and
    the constant-only box of the same objective without noise; (summary entry, table)."""
    import pandas as pd

    from tolsynth.core import noise as nz
    from tolsynth.core import units
    from tolsynth.synth import joint

    model = problem.error_model()
    b, nb = problem.box, problem.noise_box
    base = next(r.base for r in reqs_all if getattr(r, "base", None) is not None
                and getattr(r.base, "kind", "") in ("circular", "square"))
    href = (si_vector(model, b.shape) if b is not None and b.shape
            else model.validity_caps())
    caps = np.full(model.m, np.inf)
    floors = np.zeros(model.m)
    fixed: dict[int, float] = {}
    groups: list[list[int]] = []
    weights = np.ones(model.m)
    if b is not None:
        for name, v in b.caps.items():
            caps[model.index(name)] = v
        for name, v in b.floors.items():
            floors[model.index(name)] = v
        fixed = {model.index(n): v for n, v in b.fixed.items()}
        groups = [[model.index(n) for n in g] for g in b.groups]
        for name, v in b.weights.items():
            weights[model.index(name)] = v
    free = tuple(s for s in nz.SOURCES if any(s in nb.get(k, {}) for k in
                                              ("shape", "caps", "floors")))
    kw = dict(href_si=href, caps_si=caps, floors_si=floors, fixed_si=fixed, groups=groups,
              weights=weights)
    p = problem.tolerance.confidence
    jb = joint.joint_box(mapset_all, base, data.covs, problem.noise, p, noise_free=free,
                         noise_caps=nb.get("caps"), noise_floors=nb.get("floors"),
                         noise_fixed=nb.get("fixed"), **kw)
    jc = joint.joint_box(mapset_all, base, data.covs, problem.noise, p,
                         noise_fixed={s: 0.0 for s in nz.SOURCES}, warm_cuts=jb, **kw)
    rows = []
    for k, prm in enumerate(model.params):
        rows.append({"parameter": prm.name, "kind": "constant",
                     "joint_nav": prm.to_display(jb.halfwidth_si[k]),
                     "constant_only_nav": prm.to_display(jc.halfwidth_si[k]),
                     "nav_unit": prm.display_unit,
                     "joint_over_constant_only": jb.halfwidth_si[k] / jc.halfwidth_si[k],
                     "spec_nav": np.nan})
    for s_i, s in enumerate(nz.SOURCES):
        unit, dim = nz.DISPLAY[s]
        spec = float(problem.noise.sigma.reshape(4, 3)[s_i].max())
        rows.append({"parameter": s, "kind": "random (variable)" if s in free else
                     "random (fixed)", "joint_nav": units.from_si(jb.sigma_si[s_i], unit, dim),
                     "constant_only_nav": 0.0, "nav_unit": unit,
                     "joint_over_constant_only": np.nan,
                     "spec_nav": units.from_si(spec, unit, dim)})
    table = pd.DataFrame(rows)
    entry = {"halfwidth_si": dict(zip(model.names, jb.halfwidth_si.tolist(), strict=True)),
             "noise_sigma_si": dict(zip(nz.SOURCES, jb.sigma_si.tolist(), strict=True)),
             "noise_free": list(jb.free_noise),
             "constant_only_halfwidth_si": dict(zip(model.names, jc.halfwidth_si.tolist(),
                                                    strict=True)),
             "ratio_to_constant_only_geomean": float(np.exp(np.mean(np.log(
                 jb.halfwidth_si / jc.halfwidth_si)))),
             "guaranteed": bool(jb.guaranteed),
             "constant_only_guaranteed": bool(jc.guaranteed),
             "max_violation": jb.max_violation, "objective": jb.objective,
             "objective_upper": jb.objective_upper,
             "gap": jb.objective_upper - jb.objective, "rounds": jb.rounds, "cuts": jb.cuts,
             "worst_trajectory": jb.worst_trajectory, "worst_time_s": jb.worst_time_s,
             "confidence": p, **_fly_joint(problem, data, jb, base),
             "timings": {"joint_s": jb.timings["total_s"],
                         "constant_only_s": jc.timings["total_s"]},
             "file": "joint_box.csv"}
    if entry["nonlinear_check"] == "failed":
        entry["guaranteed"] = False
    if problem.risk is not None:
        entry["risk"] = _joint_risk(problem, data, mapset_all, base, jb, groups, free)
    return entry, table


def _joint_risk(problem: Problem, data: NoiseData, mapset_all: Any, base: Any, jb: Any,
                groups: list[list[int]], free: tuple[str, ...]) -> dict:
    """The joint box's out-of-sample certificate: per-flight exact joint ratios, support
    flights bounded by the binding flights; d = free constant half-widths (groups once,
    fixed none) + free noise sources."""
    from tolsynth.synth import risk as rk
    from tolsynth.synth.joint import joint_ratio

    rows, r = joint_ratio(mapset_all, base, data.covs, problem.tolerance.confidence,
                          jb.halfwidth_si, jb.sigma_components)
    fr = rk.group_max(r, np.asarray(mapset_all.traj)[rows.epoch],
                      np.asarray(mapset_all.t)[rows.epoch], tuple(mapset_all.names))
    b = problem.box
    fixed = set(b.fixed) if b is not None else set()
    d = problem.error_model().m - len(fixed) - sum(max(len(g) - 1, 0) for g in groups)
    return rk.binding_certificate(fr, max(d, 1) + len(free), problem.risk.beta,
                                  not problem.trajectories.synthetic, "joint box")


def _fly_joint(problem: Problem, data: NoiseData, jb: Any, base: Any) -> dict:
    """The joint box's binding vertex (constant part) flown through the nonlinear INS,
    measured against the radius reduced by the joint noise level; within the linear model's
    1 % like the other results (``[output] verify``)."""
    if not problem.output.verify or not jb.vertex_kappa.size:
        return {"nonlinear_check": "not run"}
    from tolsynth.core import noise as nz
    from tolsynth.synth import confidence, linearity

    p = problem.tolerance.confidence
    c_p = nz.confidence_factor(p)
    q = jb.sigma_components ** 2
    table = {c.trajectory: (c.t, c_p * np.sqrt(np.maximum(c.lambda_max(q), 0.0)))
             for c in data.covs}
    req = confidence.with_confidence([base], confidence.NoiseRadius(table, p, c_p))
    out = linearity.nonlinear_ratios(data.cut[jb.worst_index], problem.error_model(),
                                     np.stack([jb.vertex_kappa, -jb.vertex_kappa]), req,
                                     problem.model.alignment, problem.tolerance.horizon_s)
    worst = float(np.max(out["ins_ratio"]))
    return {"nonlinear_check": ("passed" if worst <= 1.0 + linearity.LINEARISATION_TOLERANCE
                                else "failed"),
            "nonlinear_ratio_max": worst}


def _components() -> tuple[str, ...]:
    from tolsynth.core.noise import COMPONENTS

    return COMPONENTS


def write(data: NoiseData | None, out: Path, plots: bool) -> dict[str, str]:
    """noise_covariance.csv, budget.csv (and budget.png when ``plots``); returns figures."""
    if data is None:
        return {}
    from tolsynth.core.covariance import covariance_frame

    covariance_frame(data.covs).to_csv(out / "noise_covariance.csv", index=False)
    if data.joint is not None:
        data.joint.to_csv(out / "joint_box.csv", index=False)
    figs: dict[str, str] = {}
    if data.budget is not None:
        b = data.budget
        from tolsynth.synth.budget import engineering_frame

        frame = data.budget_table = b.frame()
        frame.to_csv(out / "budget.csv", index=False)
        k, i = b.worst
        sheet = engineering_frame(frame)
        sheet.insert(0, "trajectory", b.names[k])
        sheet.insert(1, "time [s]", float(b.t[k][i]))
        _append_sheets(out / "tolerances.xlsx", {"budget": sheet, "joint_box": data.joint})
        if plots:
            from tolsynth.viz import plots as pl

            figs["budget"] = pl.budget_stack(
                b.t[k], b.variance[k], b.sources, out / "budget.png", worst_t_s=float(b.t[k][i]),
                title=f"Statistical error budget, flight {b.names[k]}, marked: t = "
                      f"{float(b.t[k][i]):.0f} s (largest total variance)").name
    return figs


def _append_sheets(path: Path, sheets: dict[str, Any]) -> None:
    """Add the DataFrames ``sheets`` (None entries skipped) to the xlsx tolsynth wrote in this
    (staging) directory; nothing when it was not written."""
    if not path.is_file():
        return
    import pandas as pd

    with pd.ExcelWriter(path, engine="openpyxl", mode="a", if_sheet_exists="replace") as xw:
        for name, df in sheets.items():
            if df is not None:
                df.to_excel(xw, sheet_name=name, index=False)


def summary_lines(summary: dict) -> list[str]:
    """Console lines of the random-error results (for :func:`tolsynth.app.console.format_summary`)."""
    lines: list[str] = []
    n = summary.get("noise")
    if not n:
        return lines
    conf = (f", confidence {n['confidence']:g} (c_p = {n['c_p']:.3f})" if n.get("confidence")
            else "")
    lines.append(f"  random errors: largest 1-sigma {n['max_sigma_m']:.1f} m at "
                 f"{n['max_sigma_trajectory']} t = {n['max_sigma_time_s']:.0f} s{conf}")
    w = summary.get("worst_case", {})
    if "noise_m" in w:
        lines.append(f"  worst case at confidence {w['confidence']:g}: {w['max_error_m']:.1f} m "
                     f"= {w['constant_m']:.1f} m constant + {w['noise_m']:.1f} m random")
    b = summary.get("budget")
    if b:
        lines.append(f"  budget at {b['trajectory']} t = {b['time_s']:.0f} s (largest total "
                     f"variance): RSS "
                     f"{b['total_rms_m']:.1f} m, CEP {b['cep_m']:.1f} m, 95 % {b['r95_m']:.1f} m, "
                     f"99 % {b['r99_m']:.1f} m (largest: {b['largest_source']})")
    j = summary.get("joint_box")
    if j:
        lines.append(f"  joint box (constant + random): guaranteed {j['guaranteed']}, constant "
                     f"tolerances {j['ratio_to_constant_only_geomean']:.3f} x those without "
                     f"noise (geometric mean), gap {j['gap']:.2g}")
    return lines

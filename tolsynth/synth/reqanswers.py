"""Every requirement answered in its own unit: the worst case of a spec per requirement.

A problem may ask for several tolerances at once (position circular or square, possibly an
R(t) table; horizontal velocity; tilt; azimuth). Their constraint rows are concatenated
(:class:`tolsynth.synth.requirements.Rows`, one *block* per tolerance); the worst case of a
spec binds on one of them. This module answers each of them separately:

* :func:`requirement_of_block` — the requirement key of a block label: ``position``
  (circular, or both axes of a square tolerance), ``velocity``, ``tilt``, ``azimuth``;
* :func:`requirement_answers` — per key, the exact worst error of the spec on that
  requirement's rows, in its display unit (m, m/s, arcsec), its tolerance, the ratio, where it
  binds and the parameters that drive it (their shares in the same unit);
* :func:`requirements_listing` — the requirements of a problem's ``[tolerance]`` table
  (summary.json ``problem.requirements``).

The shares use the rows alone: G_k = M_k D⁻¹ / tol_k, so the error of κ at row k is
(G_k tol_k) κ in the block's SI unit, column j is parameter j's part and its projection on
the error direction is its share (the shares add up to the error).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from tolsynth.core import units

#: Requirement key of each block label of :mod:`tolsynth.synth.requirements`.
_KEY_OF_LABEL = {"position circular": "position", "position axis 1": "position",
                 "position axis 2": "position", "velocity circular": "velocity",
                 "attitude tilt": "tilt", "attitude azimuth": "azimuth"}

#: (display unit, factor from the block's SI unit) of each requirement key.
DISPLAY = {"position": ("m", 1.0), "velocity": ("m/s", 1.0),
           "tilt": ("arcsec", 1.0 / units.ARCSEC), "azimuth": ("arcsec", 1.0 / units.ARCSEC)}

#: The order requirements are listed in (summary.json, console, report).
ORDER = ("position", "velocity", "tilt", "azimuth")


def requirement_of_block(label: str) -> str:
    """The requirement key (``position``, ``velocity``, ``tilt``, ``azimuth``) of a block
    label of :class:`~tolsynth.synth.requirements.Rows` (the label itself if unknown)."""
    return _KEY_OF_LABEL.get(label, label)


def row_groups(rows: Any) -> dict[str, np.ndarray]:
    """{requirement key: row indices (n_r,)} of the rows of each requirement, in
    :data:`ORDER` (unknown keys last)."""
    key_of_block = np.array([requirement_of_block(lab) for lab in rows.labels], dtype=object)
    keys = key_of_block[np.asarray(rows.block)] if rows.K else np.zeros(0, object)
    present = list(dict.fromkeys(key_of_block.tolist()))
    present.sort(key=lambda k: ORDER.index(k) if k in ORDER else len(ORDER))
    return {k: np.flatnonzero(keys == k) for k in present if np.any(keys == k)}


def drivers_at_row(rows: Any, k: int, kappa: np.ndarray, names: list[str], factor: float
                   ) -> list[dict[str, Any]]:
    """Each parameter's share in the error of κ at row ``k``, largest first.

    Parameters
    ----------
    rows : Rows
        The constraint rows (K, 2, m).
    k : int
        The row.
    kappa : ndarray, shape (m,)
        The combination (κ-space).
    names : list of str
        Parameter names (m,).
    factor : float
        Display unit per SI unit of the block (1 for m and m/s; 1/ARCSEC for rad → arcsec).

    Returns
    -------
    list of dict
        ``parameter``, ``contribution`` (signed share along the error direction, display
        unit; they add up to the error) and ``share_percent``.
    """
    cols = np.asarray(rows.G[k]) * float(rows.tol[k]) * np.asarray(kappa, float)[None, :]
    e = cols.sum(axis=1)
    nrm = float(np.linalg.norm(e))
    contrib = (cols.T @ (e / nrm)) * factor if nrm > 0 else np.zeros(len(names))
    total = nrm * factor
    order = np.argsort(-contrib, kind="stable")
    return [{"parameter": names[j], "contribution": float(contrib[j]),
             "share_percent": float(100.0 * contrib[j] / total) if total > 0 else 0.0}
            for j in order]


def requirement_answers(rows: Any, ratio: np.ndarray, kappa_at: Callable[[int], np.ndarray],
                        mapset: Any, exact: bool, meets: Callable[[float], bool],
                        groups: dict[str, np.ndarray] | None = None) -> dict[str, dict]:
    """The worst case per requirement from the exact per-row ratios of a spec.

    Parameters
    ----------
    rows : Rows
        All constraint rows (K,).
    ratio : ndarray, shape (K,)
        Exact max error / tolerance of the spec on each row.
    kappa_at : callable
        Row k → the maximising combination κ (m,) there.
    mapset : MapSet
        The maps of the rows (flight names, times).
    exact : bool
        False when ``ratio`` is only a lower bound (the requirement cannot be proved met).
    meets : callable
        Ratio → whether it meets the tolerance (1 + the guarantee tolerance).
    groups : dict, optional
        {key: row indices} (default :func:`row_groups`).

    Returns
    -------
    dict
        {key: {``max_error`` (the error where the requirement binds, i.e. at its largest
        error/tolerance, display unit), ``unit``, ``tolerance`` (the tolerance there, display
        unit), ``ratio_to_tolerance`` (= max_error / tolerance), ``largest_error`` (max over
        the epochs of the error; differs from ``max_error`` only with an R(t) table),
        ``trajectory``, ``time_s``, ``meets``, ``binds`` (the requirement with the largest
        ratio), ``drivers``, ``row``}}.
    """
    groups = row_groups(rows) if groups is None else groups
    names = list(mapset.model.names)
    out: dict[str, dict] = {}
    for key, idx in groups.items():
        unit, factor = DISPLAY.get(key, (rows.units[int(rows.block[idx[0]])], 1.0))
        err = ratio[idx] * np.asarray(rows.tol)[idx] * factor
        k = int(idx[int(np.argmax(ratio[idx]))])
        e = int(rows.epoch[k])
        kappa = kappa_at(k)
        r = float(ratio[k])
        out[key] = {"max_error": float(r * rows.tol[k] * factor), "unit": unit,
                    "tolerance": float(rows.tol[k] * factor), "ratio_to_tolerance": r,
                    "largest_error": float(err.max()),
                    "trajectory": str(mapset.names[int(mapset.traj[e])]),
                    "time_s": float(mapset.t[e]), "meets": bool(exact and meets(r)),
                    "binds": False, "row": k,
                    "drivers": drivers_at_row(rows, k, kappa, names, factor)}
    if out:
        top = max(out, key=lambda key: out[key]["ratio_to_tolerance"])
        out[top]["binds"] = True
    return out


def binding_requirement(answers: dict[str, dict]) -> str | None:
    """The key of the requirement that binds (largest ratio), None without any."""
    return next((k for k, v in answers.items() if v.get("binds")), None)


def requirements_listing(tol: Any) -> list[dict[str, Any]]:
    """The requirements of a ``[tolerance]`` table (summary.json ``problem.requirements``).

    Parameters
    ----------
    tol : ToleranceSpec
        :class:`tolsynth.app.problem.ToleranceSpec` (R in m or an R(t) table, velocity in
        m/s, tilt/azimuth in rad).

    Returns
    -------
    list of dict
        One per requirement: ``kind`` (``position``, ``velocity``, ``tilt``, ``azimuth``:
        the keys of ``worst_case.requirements``), ``shape`` (circular, square, R(t) table,
        norm, |β₃|), ``limit`` (None for an R(t) table), ``unit`` (m, m/s, arcsec),
        ``table`` ([[t_s, R_m], ...] or None), ``horizon_s``, ``confidence`` (p or None, the same for every kind)
        and ``text`` (one line).
    """
    hz = tol.horizon_s
    upto = f" up to t = {hz:g} s" if hz is not None else " at every epoch"
    out: list[dict[str, Any]] = []
    table = [list(map(float, p)) for p in tol.radius_table] or None
    what = ("circular horizontal position error" if tol.kind == "circular" else
            "position error per horizontal axis (square)")
    if table:
        lim = (f"R(t) from a table of {len(table)} points, {table[0][1]:g} m at "
               f"{table[0][0]:g} s to {table[-1][1]:g} m at {table[-1][0]:g} s")
    else:
        lim = f"{tol.radius_m:g} m"
    conf = getattr(tol, "confidence", None)
    at = f", at confidence {conf:g}" if conf is not None else ""
    out.append({"kind": "position", "shape": tol.kind + (" (R(t) table)" if table else ""),
                "limit": None if table else float(tol.radius_m), "unit": "m", "table": table,
                "horizon_s": hz, "confidence": conf,
                "text": f"{what} ≤ {lim}{upto}" + at})
    if tol.velocity_mps is not None:
        out.append({"kind": "velocity", "shape": "circular", "limit": float(tol.velocity_mps),
                    "unit": "m/s", "table": None, "horizon_s": hz, "confidence": conf,
                    "text": f"horizontal velocity error ‖δV‖ ≤ {tol.velocity_mps:g} m/s{upto}"
                            + at})
    if tol.tilt_rad is not None:
        v = tol.tilt_rad / units.ARCSEC
        out.append({"kind": "tilt", "shape": "norm of (α₁, α₂)", "limit": float(v),
                    "unit": "arcsec", "table": None, "horizon_s": hz, "confidence": conf,
                    "text": f"tilt error ‖(α₁, α₂)‖ ≤ {v:.4g} arcsec{upto}" + at})
    if tol.azimuth_rad is not None:
        v = tol.azimuth_rad / units.ARCSEC
        out.append({"kind": "azimuth", "shape": "|β₃|", "limit": float(v), "unit": "arcsec",
                    "table": None, "horizon_s": hz, "confidence": conf,
                    "text": f"azimuth error |β₃| ≤ {v:.4g} arcsec ({v / 60:.4g} arcmin){upto}"
                            + at})
    return out

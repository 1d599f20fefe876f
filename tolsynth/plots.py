"""Figures (matplotlib, Agg backend). Computation stays out: every function takes plain
arrays already computed by :mod:`tolsynth.pipeline` and writes one PNG, returning its path.

- :func:`error_vs_time` — circular error of the worst combinations vs time with the
  tolerance line, linear model and nonlinear INS overlaid (paper Fig. 3);
- :func:`cylinders` — elliptic cylinders {κ : ||N_i κ|| ≤ ρ*} of a 3-parameter model:
  3-D wireframes of a few of them and their cross-sections in the coordinate planes
  (paper Fig. 1);
- :func:`projection` — Monte-Carlo points of the guaranteed set projected on a plane of
  two parameters, with the box and the ball drawn (paper Fig. 2);
- :func:`radii_bars` — largest-ball radius per trajectory (paper Table 2);
- :func:`sources_bars` — most significant error sources of a worst combination;
- :func:`tolerance_bars` — box half-widths against a reference spec.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

DPI = 110


def _save(fig: plt.Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def error_vs_time(curves: Sequence[dict], path: str | Path, *,
                  radius_m: float | np.ndarray | None,
                  radius_t: np.ndarray | None = None, horizon_s: float | None = None,
                  title: str = "Circular position error of the worst combinations") -> Path:
    """Circular error ||δr(t)|| [km] vs time [min] (paper Fig. 3).

    ``curves``: dicts with ``label``, ``t`` (s) and ``linear`` (m) and/or ``ins`` (m, the
    nonlinear INS; may have its own ``t_ins``). ``radius_m`` scalar R or R(t) on ``radius_t``.
    """
    fig, ax = plt.subplots(figsize=(8.0, 4.6))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, c in enumerate(curves):
        col = colors[k % len(colors)]
        t = np.asarray(c["t"], float)
        if c.get("linear") is not None:
            ax.plot(t / 60.0, np.asarray(c["linear"]) / 1e3, color=col, lw=4.0, alpha=0.45,
                    label=f"{c['label']} — linear model", zorder=2)
        if c.get("ins") is not None:
            ti = np.asarray(c.get("t_ins", t), float)
            ax.plot(ti / 60.0, np.asarray(c["ins"]) / 1e3, color=col, lw=1.1, ls="--",
                    label=f"{c['label']} — nonlinear INS", zorder=3)
    if radius_m is None:
        pass
    elif radius_t is not None and np.ndim(radius_m) > 0:
        ax.plot(np.asarray(radius_t) / 60.0, np.asarray(radius_m) / 1e3, "k-", lw=1.2,
                label="tolerance R(t)")
    else:
        ax.axhline(float(radius_m) / 1e3, color="k", lw=1.2, label="tolerance R")
    if horizon_s is not None:
        ax.axvline(horizon_s / 60.0, color="0.5", lw=0.8, ls=":")
    ax.set_xlabel("time [min]")
    ax.set_ylabel("circular position error [km]")
    ax.set_title(title, fontsize=10)
    ax.set_ylim(bottom=0.0)
    ax.set_xlim(left=0.0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")
    return _save(fig, path)


def _ellipse_2d(M: np.ndarray, rho: float, n: int = 200) -> np.ndarray | None:
    """Boundary of {x ∈ R² : ||M x|| ≤ rho} for M (2, 2) (None if unbounded/degenerate)."""
    _, s, vt = np.linalg.svd(M)
    if s[-1] <= 1e-12 * max(s[0], 1e-300):
        return None
    ph = np.linspace(0.0, 2.0 * np.pi, n)
    circ = np.stack([np.cos(ph), np.sin(ph)])
    return (vt.T @ (circ * (rho / s)[:, None])).T


def cylinders(N: np.ndarray, t: np.ndarray, rho: float | np.ndarray, path: str | Path, *,
              scale: np.ndarray, unit: str = "deg/h", names: Sequence[str] = ("ν₁", "ν₂", "ν₃"),
              n_show: int = 6, title: str = "Guaranteed set: intersection of cylinders") -> Path:
    """Cylinders ||N_i κ|| ≤ ρ* of a 3-parameter model (paper Fig. 1).

    ``N`` (k, 2, 3) dimensionless maps at epochs ``t`` (k,) [s]; ``scale`` (3,) converts κ
    to display units (display = κ · scale). Left: 3-D wireframes of ``n_show`` cylinders
    (axis = null vector of N_i, cross-section ellipse with semi-axes ρ*/σ₁, ρ*/σ₂); right:
    cross-sections with the three coordinate planes, all epochs (thin) and the binding ones.
    """
    N = np.asarray(N, float)
    k = N.shape[0]
    rho_v = np.broadcast_to(np.asarray(rho, float), (k,))
    scale = np.asarray(scale, float)
    sel = np.unique(np.linspace(0, k - 1, min(n_show, k)).round().astype(int))
    fig = plt.figure(figsize=(12.0, 4.8))
    ax3 = fig.add_subplot(1, 4, (1, 2), projection="3d")
    cmap = plt.get_cmap("viridis")
    ph = np.linspace(0.0, 2.0 * np.pi, 48)
    ext = 0.0
    for i in range(k):
        s = np.linalg.svd(N[i], compute_uv=False)
        if s[0] > 0:
            ext = max(ext, rho_v[i] / s[0])
    length = 3.0 * ext if ext > 0 else 1.0
    for j, i in enumerate(sel):
        _, s, vt = np.linalg.svd(N[i])
        if s[1] <= 0:
            continue
        v1, v2, v3 = vt[0], vt[1], vt[2]
        ring = (np.outer(np.cos(ph), v1) * rho_v[i] / s[0]
                + np.outer(np.sin(ph), v2) * rho_v[i] / s[1])
        col = cmap(j / max(len(sel) - 1, 1))
        for a in np.linspace(-length, length, 5):
            pts = (ring + a * v3) * scale
            ax3.plot(pts[:, 0], pts[:, 1], pts[:, 2], color=col, lw=0.7)
        for q in range(0, len(ph), 8):
            seg = np.stack([ring[q] - length * v3, ring[q] + length * v3]) * scale
            ax3.plot(seg[:, 0], seg[:, 1], seg[:, 2], color=col, lw=0.4, alpha=0.6)
        ax3.plot([], [], color=col, label=f"t = {t[i] / 60:.0f} min")
    lim = 1.5 * ext * np.abs(scale).max() if ext > 0 else 1.0
    for setlim in (ax3.set_xlim, ax3.set_ylim, ax3.set_zlim):
        setlim(-lim, lim)
    ax3.set_xlabel(f"{names[0]} [{unit}]", fontsize=8)
    ax3.set_ylabel(f"{names[1]} [{unit}]", fontsize=8)
    ax3.set_zlabel(f"{names[2]} [{unit}]", fontsize=8)
    ax3.tick_params(labelsize=6)
    ax3.legend(fontsize=6, loc="upper left")
    ax3.set_title(title, fontsize=9)
    ax2 = fig.add_subplot(1, 4, (3, 4))
    planes = [(0, 1), (0, 2), (1, 2)]
    styles = ["-", "--", ":"]
    colors = ["C0", "C1", "C2"]
    for (a, b), ls, col in zip(planes, styles, colors, strict=True):
        best = None
        for i in range(k):
            e = _ellipse_2d(N[i][:, [a, b]], rho_v[i])
            if e is None:
                continue
            e = e * scale[[a, b]]
            ax2.plot(e[:, 0], e[:, 1], color=col, lw=0.3, alpha=0.25)
            area = np.abs(np.cross(e[:-1], e[1:]).sum())
            if best is None or area < best[0]:
                best = (area, e, i)
        if best is not None:
            ax2.plot(best[1][:, 0], best[1][:, 1], color=col, lw=1.8, ls=ls,
                     label=f"{names[a]}–{names[b]} plane (tightest: t = {t[best[2]] / 60:.0f} min)")
    ax2.set_aspect("equal", adjustable="datalim")
    ax2.set_xlabel(f"first parameter [{unit}]")
    ax2.set_ylabel(f"second parameter [{unit}]")
    ax2.set_title("Cross-sections by the coordinate planes (all epochs)", fontsize=9)
    ax2.grid(alpha=0.3)
    ax2.legend(fontsize=7)
    return _save(fig, path)


def projection(points: np.ndarray, path: str | Path, *, i: int, j: int, names: Sequence[str],
               units: Sequence[str], box: dict[str, np.ndarray] | None = None,
               ball: tuple[float, np.ndarray] | None = None, section: np.ndarray | None = None,
               title: str = "Monte-Carlo projection of the guaranteed set") -> Path:
    """Projection of sample points of Z on the (i, j) plane (paper Fig. 2).

    ``points`` (k, m) display units; ``box``: {label: half-widths (m,) display units};
    ``ball``: (radius κ, per-parameter display factor (m,)) — drawn as an ellipse with
    semi-axes r·factor; ``section`` (k, 2) display units: the exact boundary of Z ∩ the plane.
    """
    pts = np.asarray(points, float)
    fig, ax = plt.subplots(figsize=(6.4, 5.6))
    if len(pts):
        ax.scatter(pts[:, i], pts[:, j], s=2, alpha=0.35, color="0.4", lw=0,
                   label=f"points of Z (Monte Carlo, {len(pts)})")
    if section is not None:
        sec = np.asarray(section, float)
        ax.plot(sec[:, 0], sec[:, 1], color="k", lw=1.0, ls="--",
                label="exact section of Z by the plane")
    if box:
        for (lab, h), col in zip(box.items(), ("C3", "C1", "C4", "C5"), strict=False):
            hi, hj = float(h[i]), float(h[j])
            ax.plot([-hi, hi, hi, -hi, -hi], [-hj, -hj, hj, hj, -hj], color=col, lw=1.6,
                    label=f"box ({lab})")
    if ball is not None:
        r, fac = ball
        ph = np.linspace(0, 2 * np.pi, 200)
        ax.plot(r * fac[i] * np.cos(ph), r * fac[j] * np.sin(ph), color="C0", lw=1.6,
                label="largest ball")
    ax.set_xlabel(f"{names[i]} [{units[i]}]")
    ax.set_ylabel(f"{names[j]} [{units[j]}]")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper right")
    return _save(fig, path)


def radii_bars(radii: np.ndarray, labels: Sequence[str], path: str | Path, *,
               title: str = "Largest-ball radius per trajectory (dimensionless, paper Table 2)"
               ) -> Path:
    """Bar chart of the dimensionless ball radius r_k = ρ*/max_i σ₁(N_i) per trajectory."""
    r = np.asarray(radii, float)
    fig, ax = plt.subplots(figsize=(max(5.0, 0.35 * len(r) + 2.0), 3.8))
    x = np.arange(len(r))
    ax.bar(x, r * 1e5, color="C0")
    ax.axhline(r.min() * 1e5, color="C3", lw=1.0, ls="--", label="all trajectories (min)")
    ax.set_xticks(x)
    ax.set_xticklabels(labels, rotation=60, ha="right", fontsize=7)
    ax.set_ylabel("radius × 10⁵")
    ax.set_title(title, fontsize=10)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=7)
    return _save(fig, path)


def sources_bars(names: Sequence[str], contributions_m: np.ndarray, path: str | Path, *,
                 top: int = 12, title: str = "Most significant error sources") -> Path:
    """Signed contribution [m] of each parameter to the worst error (along its direction)."""
    c = np.asarray(contributions_m, float)
    order = np.argsort(-np.abs(c))[:top][::-1]
    fig, ax = plt.subplots(figsize=(7.0, 0.32 * len(order) + 1.6))
    ax.barh(np.arange(len(order)), c[order], color=["C3" if v < 0 else "C0" for v in c[order]])
    ax.set_yticks(np.arange(len(order)))
    ax.set_yticklabels([names[k] for k in order], fontsize=8)
    ax.set_xlabel("contribution to the circular error along its direction [m]")
    ax.set_title(title, fontsize=10)
    ax.grid(axis="x", alpha=0.3)
    return _save(fig, path)


def tolerance_bars(names: Sequence[str], ratios: dict[str, np.ndarray], path: str | Path, *,
                   title: str = "Box half-widths relative to the reference spec") -> Path:
    """Grouped log-scale bars: half-width / reference value per parameter, per result."""
    fig, ax = plt.subplots(figsize=(max(6.0, 0.4 * len(names) + 2.0), 4.0))
    x = np.arange(len(names))
    w = 0.8 / max(len(ratios), 1)
    for k, (lab, r) in enumerate(ratios.items()):
        ax.bar(x + (k - (len(ratios) - 1) / 2) * w, np.asarray(r, float), width=w, label=lab)
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_yscale("log")
    ax.set_xticks(x)
    ax.set_xticklabels(names, rotation=60, ha="right", fontsize=7)
    ax.set_ylabel("half-width / reference")
    ax.set_title(title, fontsize=10)
    ax.grid(axis="y", alpha=0.3, which="both")
    ax.legend(fontsize=7)
    return _save(fig, path)

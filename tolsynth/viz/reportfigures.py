"""Figures of ``report.html``: each PNG of :mod:`tolsynth.viz.plots` embedded as base64
(the page stands alone) or referenced as a relative file next to it, with its caption.
"""

from __future__ import annotations

import base64
from collections.abc import Mapping
from pathlib import Path

from tolsynth.viz.reportformat import _e

FIGURE_CAPTIONS = {
    "error_vs_time": "Circular position error of the worst combinations vs time: linear model "
                     "(solid) and the nonlinear strapdown INS flown with the same errors "
                     "(dashed), with the tolerance (paper Fig. 3); lower panel: INS minus "
                     "linear model [m].",
    "cylinders": "The guaranteed set of the 3-parameter model as an intersection of elliptic "
                 "cylinders ||N_i κ|| ≤ ρ* (paper Fig. 1): 3-D wireframes of a few epochs "
                 "and the cross-sections by the coordinate planes.",
    "projection": "Exact section of the guaranteed set by the plane of two parameters (the "
                  "others held at zero), the constraint rows that bind on it, the boxes, "
                  "the largest ball and the spec.",
    "radii": "Worst position error per flight [m] of the ball, the boxes and the spec, "
             "against the tolerance: which flights bind.",
    "sources": "Most significant error sources: each parameter's signed share [m] in the "
               "worst error along its direction, the others summed, the total and R.",
    "tolerances": "Box half-widths relative to the reference spec (log scale; 1 = the spec).",
}


def _figure(name: str, files: Mapping[str, str], out: Path, embed: bool,
            captions: Mapping[str, str] | None = None) -> str:
    """One ``<figure>``: the PNG (a file reference or embedded) and its caption — the one
    the pipeline wrote for this run (``summary["figure_captions"]``: which flights,
    parameters, tolerance), else the generic :data:`FIGURE_CAPTIONS`."""
    if name not in files:
        return ""
    fn = files[name]
    src = fn
    if embed:
        data = base64.b64encode((out / fn).read_bytes()).decode("ascii")
        src = f"data:image/png;base64,{data}"
    cap = (captions or {}).get(name) or FIGURE_CAPTIONS.get(name, name)
    return (f'<figure id="fig-{_e(name)}"><img src="{_e(src)}" alt="{_e(name)}">'
            f"<figcaption>{_e(cap)}</figcaption></figure>")

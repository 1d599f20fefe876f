"""The output transform of the maps: states of the error equations → the rows
:data:`tolsynth.core.errorequations.OUTPUTS` (position, velocity and attitude errors on the
model-frame axes), as an in-place pass (:func:`_to_outputs`) or as matrices
(:func:`_output_transform`) the recursion applies to each chunk of states by their
structural non-zeros (:func:`_apply_outputs`)."""

from __future__ import annotations

import numpy as np


def _to_outputs(x: np.ndarray, kin: dict[str, np.ndarray], equations: str) -> np.ndarray:
    """States x (…, r, m) → the rows :data:`OUTPUTS` (model-frame axes), in place; ``kin``
    sliced to the same leading shape. r = 7, or 2 (positions only)."""
    rows = x.shape[-2]
    if equations == "complete":
        l2 = kin["l"][..., :2, :2]
        x[..., 0:2, :] = l2 @ x[..., 0:2, :]
        if rows == 7:
            dr_east = np.einsum("...j,...jm->...m", kin["l"][..., :2, 0], x[..., 0:2, :])
            x[..., 2:4, :] = l2 @ x[..., 2:4, :]
            x[..., 4:6, :] = l2 @ x[..., 4:6, :]
            x[..., 6, :] -= (np.tan(kin["lat"]) / kin["re"])[..., None] * dr_east
        return x
    if rows == 7:      # paper: ΔV = δV + φ₃ × V', φ₃ = β₃ + c·Δr
        v = kin["v"]
        phi3 = x[..., 6, :] + np.einsum("...r,...rm->...m", kin["conv"], x[..., 0:2, :])
        x[..., 2, :] += v[..., 1, None] * phi3
        x[..., 3, :] -= v[..., 0, None] * phi3
    return x


def _output_transform(kin: dict[str, np.ndarray], equations: str, rows: int) -> np.ndarray:
    """The linear map of :func:`_to_outputs` as matrices T (…, rows, 7): outputs = T y for
    the states y (…, 7, m) — so that the recursion writes each epoch's outputs with one
    batched product instead of a second pass over the stored states. ``kin`` sliced to
    the leading shape (…) of the epochs."""
    lead = kin["c"].shape[:-2]
    t = np.zeros(lead + (7, 7))
    idx = np.arange(7)
    t[..., idx, idx] = 1.0
    if equations == "complete":
        lm = kin["l"]
        l00, l01, l10, l11 = lm[..., 0, 0], lm[..., 0, 1], lm[..., 1, 0], lm[..., 1, 1]
        for r in (0, 2, 4):             # Δr, ΔV, (α₁, α₂): rotated ENU → model frame
            t[..., r, r], t[..., r, r + 1] = l00, l01
            t[..., r + 1, r], t[..., r + 1, r + 1] = l10, l11
        # β₃ = φ_U − tg φ Δr_E/(R_N + h), Δr_E = l₀₀ Δr'₁ + l₁₀ Δr'₂ of the rotated Δr'
        f = np.tan(kin["lat"]) / kin["re"]
        t[..., 6, 0] = -f * (l00 * l00 + l10 * l10)
        t[..., 6, 1] = -f * (l00 * l01 + l10 * l11)
    elif rows == 7:                     # paper: ΔV = δV + φ₃ × V', φ₃ = β₃ + c·Δr
        v, conv = kin["v"], kin["conv"]
        for r, vel in ((2, v[..., 1]), (3, -v[..., 0])):
            t[..., r, 0] += vel * conv[..., 0]
            t[..., r, 1] += vel * conv[..., 1]
            t[..., r, 6] += vel
    return np.ascontiguousarray(t[..., :rows, :])


def _output_columns(equations: str, rows: int) -> tuple[tuple[int, ...], ...]:
    """The columns of each row of :func:`_output_transform` that can be non-zero (its
    structure, the same at every epoch)."""
    if equations == "complete":
        cols = ((0, 1), (0, 1), (2, 3), (2, 3), (4, 5), (4, 5), (0, 1, 6))
    else:
        cols = ((0,), (1,), (0, 1, 2, 6), (0, 1, 3, 6), (4,), (5,), (6,))
    return cols[:rows]


def _apply_outputs(t: np.ndarray, y: np.ndarray, equations: str, out: np.ndarray
                   ) -> np.ndarray:
    """out = T y for the matrices T (…, rows, 7) of :func:`_output_transform` and states
    y (…, 7, m), summed over T's structural non-zeros only (:func:`_output_columns`): a
    batched product of the small matrices costs several times as much (2 × 7 by 7 × 21 per
    epoch and trajectory: 2.3 ms for 5 120 against 0.4 ms). Each sum is in the column
    order of the product."""
    tmp = np.empty(out.shape[:-2] + out.shape[-1:])
    for r, cols in enumerate(_output_columns(equations, t.shape[-2])):
        row = out[..., r, :]
        np.multiply(t[..., r, cols[0], None], y[..., cols[0], :], out=row)
        for c in cols[1:]:
            row += np.multiply(t[..., r, c, None], y[..., c, :], out=tmp)
    return out

"""Discretisation of the error equations: the transitions (M_i, Gd_i) of the recursion
y_{i+1} = M_i y_i + Gd_i z (paper 2.2–2.4) — Euler and Heun steps of any equations
(:func:`_discrete`, structured for the paper's equations in :func:`_paper_transitions`) and
the strapdown-increment step of the complete model (:func:`_discrete_increments`) — with the
reused work arrays of the builder threads (:class:`_Workspace`)."""

from __future__ import annotations

import threading

import numpy as np

from tolsynth.core.errorequations import (
    STEPS,
    _forcing,
    _matrices_complete_bl,
    _matrices_paper,
    _paper_entries,
    _paper_forcing_channels,
    _sensor_columns,
)
from tolsynth.core.errormodel import ErrorModel
from tolsynth.errors import InputError


class _Workspace:
    """Work arrays of the transition builders, one set per thread, reused from chunk to
    chunk (allocating fresh ones per chunk costs their first-touch page faults every
    time); dropped with the workspace at the end of :func:`compute_maps_many`."""

    def __init__(self) -> None:
        self._sets: dict[int, dict[str, np.ndarray]] = {}

    def get(self, name: str, shape: tuple[int, ...], zeroed: bool = False) -> np.ndarray:
        """A work array of ``shape`` (a view of the first rows of a reused one). ``zeroed``:
        zero when first allocated — for callers that overwrite the same positions each
        time and rely on zeros elsewhere."""
        bufs = self._sets.setdefault(threading.get_ident(), {})
        arr = bufs.get(name)
        if arr is None or arr.shape[1:] != shape[1:] or arr.shape[0] < shape[0]:
            arr = np.zeros(shape) if zeroed else np.empty(shape)
            bufs[name] = arr
        return arr[: shape[0]]

    def get_first(self, name: str, shape: tuple[int, ...], zeroed: bool = False) -> np.ndarray:
        """As :meth:`get` for arrays whose batch is last: ``shape`` = (r, c, L, …) with the
        number of epochs L third (a view of the first L of a reused one)."""
        bufs = self._sets.setdefault(threading.get_ident(), {})
        arr = bufs.get(name)
        if (arr is None or arr.shape[:2] != shape[:2] or arr.shape[3:] != shape[3:]
                or arr.shape[2] < shape[2]):
            arr = np.zeros(shape) if zeroed else np.empty(shape)
            bufs[name] = arr
        return arr[:, :, : shape[2]]

    def get_last(self, name: str, shape: tuple[int, ...], zeroed: bool = False) -> np.ndarray:
        """As :meth:`get` for arrays whose batch is last: ``shape`` = (…, L, K) with the
        number of epochs L second to last (a view of the first L of a reused one)."""
        bufs = self._sets.setdefault(threading.get_ident(), {})
        arr = bufs.get(name)
        if (arr is None or arr.shape[:-2] != shape[:-2] or arr.shape[-1] != shape[-1]
                or arr.shape[-2] < shape[-2]):
            arr = np.zeros(shape) if zeroed else np.empty(shape)
            bufs[name] = arr
        return arr[..., : shape[-2], :]


def _discrete(a: np.ndarray, s: np.ndarray, channel: np.ndarray, signal: np.ndarray,
              dt: np.ndarray, step: str) -> tuple[np.ndarray, np.ndarray]:
    """Transitions (M_i, Gd_i) of y_{i+1} = M_i y_i + Gd_i z. ``a``, ``s``, ``signal`` have a
    leading epoch axis of length L+1, ``dt`` (L, ...) the steps; results have length L.

    Heun: M = I + h(A₀ + A₁)/2 + h² A₁A₀/2, Gd = h(G₀ + G₁)/2 + h² A₁G₀/2, formed in the
    6 sensor channels (A₁S₀ is 7×6) before spreading to the m parameters."""
    h = dt[..., None, None]
    eye = np.eye(a.shape[-1])
    if step == "euler":
        return eye + a[:-1] * h, _forcing(h * s[:-1], channel, signal[:-1])
    if step == "heun":
        a0, a1 = a[:-1], a[1:]
        m = eye + 0.5 * h * (a0 + a1) + 0.5 * h**2 * (a1 @ a0)
        p0 = 0.5 * h * (s[:-1] + h * (a1 @ s[:-1]))
        gd = _forcing(p0, channel, signal[:-1])
        gd += _forcing(0.5 * h * s[1:], channel, signal[1:])
        return m, gd
    raise InputError(f"unknown step '{step}' (use one of: {', '.join(STEPS)})")


def _paper_transitions(part: dict[str, np.ndarray], model: ErrorModel, dt: np.ndarray,
                       step: str, equations: str, out: tuple[np.ndarray, np.ndarray] | None = None,
                       work: _Workspace | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Transitions (M_i (L, …, 7, 7), Gd_i (L, …, 7, m)) of the paper's equations: the
    values of :func:`_discrete` on :func:`_matrices_paper`, bit-identical, with few
    temporaries: Euler M = I + h A written from the 20 non-zero entries of A
    (:func:`_paper_entries`), the forcing of both steps by :func:`_forcing`'s product.
    ``part`` holds L + 1 epochs; ``out`` (M, Gd) arrays to fill, ``work`` reused work
    arrays (:class:`_Workspace`)."""
    work = _Workspace() if work is None else work
    channel, signal = _sensor_columns(model, part["f_body"], part["omega_body"])
    lead, m = dt.shape, model.m
    mc, gd = out if out is not None else (np.empty(lead + (7, 7)), np.empty(lead + (7, m)))
    h = dt[..., None, None]
    if step == "euler":
        first = {key: val[:-1] for key, val in part.items()}
        mc.fill(0.0)
        diag = np.arange(7)
        mc[..., diag, diag] = 1.0
        for (i, j), val in _paper_entries(first).items():
            np.multiply(val, dt, out=mc[..., i, j])
        hs = work.get("hs", lead + (7, 6))
        hs.fill(0.0)
        _paper_forcing_channels(first, equations, out=hs)
        hs *= h
        return mc, _forcing(hs, channel, signal[:-1], out=gd)
    if step != "heun":
        raise InputError(f"unknown step '{step}' (use one of: {', '.join(STEPS)})")
    a, s = _matrices_paper(part, equations)
    a0, a1, s0 = a[:-1], a[1:], s[:-1]
    hh = 0.5 * h
    prod = np.matmul(a1, a0, out=work.get("prod", lead + (7, 7)))
    prod *= 0.5 * h**2
    np.add(a0, a1, out=mc)
    mc *= hh
    mc += np.eye(7)              # = I + h(A₀ + A₁)/2 + h² A₁A₀/2 in _discrete's order
    mc += prod
    p0 = np.matmul(a1, s0, out=work.get("p0", lead + (7, 6)))
    p0 *= h
    p0 += s0
    p0 *= hh                     # = h/2 (S₀ + h A₁S₀)
    _forcing(p0, channel, signal[:-1], out=gd)
    q1 = np.multiply(hh, s[1:], out=work.get("q1", lead + (7, 6)))
    gd += _forcing(q1, channel, signal[1:], out=work.get("gd1", lead + (7, m)))
    return mc, gd


def _signals_bl(part: dict[str, np.ndarray], model: ErrorModel, dt: np.ndarray,
                channel: np.ndarray, out: np.ndarray, work: _Workspace | None = None
                ) -> np.ndarray:
    """The three signal slots (slot, m, L, …) of :func:`_discrete_increments`, batch last,
    written into ``out``: the signals of :func:`_sensor_columns` at t_k and at t_{k+1}
    and over the interval (slot 2, gyro parameters only, so that
    ∫ν_z dt = Σ_k e_channel(k) · signal_k): Δt for a drift ν⁰, Θ's component of
    Δφ_k − cone (the body increment without its coning part, cone = (Δt²/12) ω_k × ω_{k+1}),
    Δt f̄ (trapezoid mean) for a g-sensitive drift; 0 for other parameters. Each
    parameter's row of a slot is copied from stacked sources (1, f_body, ω_body, 0 at the
    epochs; 0, Δt, Δt f̄, Δφ_k − cone over the intervals) in ``work``'s reused arrays."""
    work = _Workspace() if work is None else work
    lead = dt.shape
    f = np.moveaxis(part["f_body"], -1, 0)                          # (3, L + 1, …)
    w = np.moveaxis(part["omega_body"], -1, 0)
    w0, w1 = w[:, :-1], w[:, 1:]
    # sources at the epochs: row 0 = 1, rows 1–3 = f_body, rows 4–6 = ω_body, row 7 = 0
    at_epochs = work.get_first("sig_epochs", (8, 1, lead[0] + 1) + lead[1:])[:, 0]
    at_epochs[0] = 1.0
    at_epochs[1:4] = f
    at_epochs[4:7] = w
    at_epochs[7] = 0.0
    # sources over the intervals: row 0 = 0, 1 = Δt, rows 2–4 = Δt f̄, rows 5–7 = Δφ − cone
    over = work.get_first("sig_over", (8, 1) + lead)[:, 0]
    over[0] = 0.0
    over[1] = dt
    np.add(f[:, :-1], f[:, 1:], out=over[2:5])
    over[2:5] *= 0.5 * dt
    cone = dt * dt / 12.0
    inc = over[5:8]
    inc[...] = np.moveaxis(part["dphi"][:-1], -1, 0)
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        inc[i] -= cone * (w0[j] * w1[k] - w0[k] * w1[j])
    at = np.array([0 if p.source == "one" else 7 if p.source == "init" else
                   (1 if p.source == "f" else 4) + p.col for p in model.params])
    integral = np.array([0 if (channel[k] < 3 or p.source == "init") else
                         1 if p.source == "one" else (2 if p.source == "f" else 5) + p.col
                         for k, p in enumerate(model.params)])
    # row by row (``np.take`` from the sliced sources into ``out`` is 8 times slower)
    for k, (row, row_over) in enumerate(zip(at, integral, strict=True)):
        out[0, k] = at_epochs[row, :-1]
        out[1, k] = at_epochs[row, 1:]
        out[2, k] = over[row_over]
    return out


def _left_jacobian_bl(phi: np.ndarray) -> np.ndarray:
    """J_l(φ) (3, 3, …) of :func:`tolsynth.core.increments.left_jacobian` for rotation
    vectors φ (3, …), batch last: I + a [φ×] + b [φ×]² with [φ×]² = φφᵀ − |φ|² I."""
    th2 = phi[0] * phi[0] + phi[1] * phi[1] + phi[2] * phi[2]
    th = np.sqrt(th2)
    small = th < 1e-4
    ts = np.where(small, 1.0, th)
    ts2 = ts * ts
    a = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(ts)) / ts2)
    b = np.where(small, 1.0 / 6.0 - th2 / 120.0, (ts - np.sin(ts)) / (ts2 * ts))
    j = b * phi[:, None] * phi[None]
    diag = 1.0 - b * th2
    for i in range(3):
        j[i, i] += diag
    ap = a * phi
    j[0, 1] -= ap[2]
    j[0, 2] += ap[1]
    j[1, 0] += ap[2]
    j[1, 2] -= ap[0]
    j[2, 0] -= ap[1]
    j[2, 1] += ap[0]
    return j


def _gyro_transfer_bl(part: dict[str, np.ndarray], work: _Workspace | None = None
                      ) -> np.ndarray:
    """T = (I − [Δθ_k×]/2) C_k J_l(Δφ_k) (3, 3, L, …), batch last: the matrix that turns the
    error δ_k of a measured body increment into the attitude rows' forcing of
    :func:`_discrete_increments` before (I − h A_{k+1}/2)⁻¹ (``part`` holds L + 1 epochs).
    Both products are written entry by entry into reused arrays (``work``): an einsum over
    the batch-last 3 × 3 blocks costs 3–4 times as much."""
    work = _Workspace() if work is None else work
    c0 = np.moveaxis(part["c"][:-1], (-2, -1), (0, 1))              # (3, 3, L, …) view
    th = 0.5 * np.moveaxis(part["dtheta"][:-1], -1, 0)              # (3, L, …)
    shape = c0.shape
    # P = (I − [Δθ×]/2) C_k: row i of P = C_i − (Δθ/2 × C)_i, rows of C as whole arrays
    p = work.get_first("transfer_p", shape)
    tmp = np.empty(shape[1:])                      # one row of 3 × 3 blocks (small)
    for i, (j, k) in enumerate(((1, 2), (2, 0), (0, 1))):
        np.multiply(th[k], c0[j], out=p[i])                         # + th_k C_j − th_j C_k
        np.multiply(th[j], c0[k], out=tmp)
        p[i] -= tmp
        p[i] += c0[i]
    # contiguous batch last (a view would give J_l its layout: 10 times slower)
    jl = _left_jacobian_bl(np.ascontiguousarray(np.moveaxis(part["dphi"][:-1], -1, 0)))
    out = work.get_first("transfer", shape)
    for i in range(3):
        for j in range(3):
            np.multiply(p[i, 0], jl[0, j], out=out[i, j])
            out[i, j] += np.multiply(p[i, 1], jl[1, j], out=tmp[0])
            out[i, j] += np.multiply(p[i, 2], jl[2, j], out=tmp[0])
    return out


def _times_skew(t: np.ndarray, w: np.ndarray, scale: np.ndarray, out: np.ndarray
                ) -> np.ndarray:
    """scale · T [w×] (3, 3, L, …), batch last, for blocks T (3, 3, L, …) and vectors
    w (3, L, …): column j is scale (w_{j+2} T e_{j+1} − w_{j+1} T e_{j+2}) (indices mod 3),
    written into ``out``."""
    tmp = np.empty(t.shape[:1] + t.shape[2:])
    for j in range(3):
        k, m = (j + 1) % 3, (j + 2) % 3
        np.multiply(t[:, k], w[m], out=out[:, j])
        out[:, j] -= np.multiply(t[:, m], w[k], out=tmp)
        out[:, j] *= scale
    return out


def _sensor_forcing_bl(part: dict[str, np.ndarray], model: ErrorModel, dt: np.ndarray,
                       work: _Workspace) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The forcing of :func:`_discrete_increments` before (I − h A_{k+1}/2)⁻¹, batch last:
    (acc (2, m_a, L, …) in the velocity rows 2–3, their parameters' indices (m_a,), gyro
    (3, m_g, L, …) in the attitude rows 4–6, their indices (m_g,)); initial-attitude
    parameters have none.

    Accelerometer parameters: the trapezoid (Δt/2)(C_k Δf_z,k + C_{k+1} Δf_z,k+1). Gyro
    parameters: −T δ_k (:func:`_gyro_transfer_bl`) with the error of the measured body
    increment δ_k = ∫ν_z dt + (Δt²/12)(ω_k × ν_{k+1} + ν_k × ω_{k+1}) — for the parameter of
    axis j, ν = e_j times its signals (:func:`_signals_bl`: s₀ at t_k, s₁ at t_{k+1}, s₂ the
    integral): δ_k = s₂ e_j − v × e_j, v = (Δt²/12)(s₀ ω_{k+1} − s₁ ω_k)."""
    channel = _sensor_columns(model, part["f_body"][:0], part["omega_body"][:0])[0]
    live = np.array([p.source != "init" for p in model.params], dtype=bool)
    acc, gyro = np.flatnonzero(live & (channel < 3)), np.flatnonzero(live & (channel >= 3))
    lead, n_a, n_g = dt.shape, acc.size, gyro.size
    sig = _signals_bl(part, model, dt, channel,
                      work.get_last("sig", (3, model.m) + lead), work)  # (slot, m, L, …)
    # contiguous batch last, as every product below (on views: 5–8 times slower), and in
    # reused arrays (fresh temporaries of this size cost their page faults every chunk)
    c = np.ascontiguousarray(np.moveaxis(part["c"][..., 0:2, :], (-2, -1), (0, 1)))
    ca = np.take(c, channel[acc], axis=1, out=work.get("ca", (2, n_a, lead[0] + 1) + lead[1:]))
    s_0 = np.take(sig[0], acc, axis=0, out=work.get("s_0a", (n_a,) + lead))
    s_1 = np.take(sig[1], acc, axis=0, out=work.get("s_1a", (n_a,) + lead))
    pre_acc = np.multiply(ca[:, :, :-1], s_0, out=work.get("pre_acc", (2, n_a) + lead))
    tmp = np.multiply(ca[:, :, 1:], s_1, out=work.get("tmp_acc", (2, n_a) + lead))
    pre_acc += tmp
    pre_acc *= 0.5 * dt
    # −T δ_k = −s₂ T e_j + s₀ Y₁ e_j + s₁ Y₂ e_j, Y₁ = (Δt²/12) T [ω_{k+1}×] and
    # Y₂ = −(Δt²/12) T [ω_k×]: column j of three 3 × 3 blocks spread over the parameters
    # of axis j (ordered by axis, so that each axis is one slice of the result)
    t_g = _gyro_transfer_bl(part, work)                             # (3, 3, L, …)
    w = np.ascontiguousarray(np.moveaxis(part["omega_body"], -1, 0))  # (3, L + 1, …)
    cone = dt * dt / 12.0
    y_1 = _times_skew(t_g, w[:, 1:], cone, work.get_first("y_1", t_g.shape))
    y_2 = _times_skew(t_g, w[:, :-1], -cone, work.get_first("y_2", t_g.shape))
    axis = channel[gyro] - 3
    gyro = gyro[np.argsort(axis, kind="stable")]
    bounds = np.searchsorted(np.sort(axis), np.arange(4))
    pre_gyro = work.get("pre_gyro", (3, n_g) + lead)
    tmp = work.get("tmp_g", (3, n_g) + lead)
    for j in range(3):
        lo, hi = bounds[j], bounds[j + 1]
        if lo == hi:
            continue
        cols, block, prod = gyro[lo:hi], pre_gyro[:, lo:hi], tmp[:, lo:hi]
        np.multiply(t_g[:, j, None], sig[2, cols], out=block)
        np.negative(block, out=block)
        block += np.multiply(y_1[:, j, None], sig[0, cols], out=prod)
        block += np.multiply(y_2[:, j, None], sig[1, cols], out=prod)
    return pre_acc, acc, pre_gyro, gyro


def _discrete_increments(part: dict[str, np.ndarray], model: ErrorModel, dt: np.ndarray,
                         omit: frozenset[str], out: tuple[np.ndarray, np.ndarray] | None = None,
                         work: _Workspace | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Transitions (M_k, Gd_k) of the complete model over the intervals of ``part`` (L + 1
    epochs, any trailing trajectory axes; ``dt`` (L, …)), integrating strapdown increments
    as :func:`tolsynth.sim.ins.fly` does.

    Trapezoid, implicit in the end state (Crank–Nicolson: (I − h A_{k+1}/2) x_{k+1} =
    (I + h A_k/2) x_k + g_k), except where the motion within an interval is fast:

    * the attitude errors of the gyro errors enter as −(I − [Δθ_k×]/2) C_k J_l(Δφ_k) δ_k,
      δ_k the error of the measured body increment (per unit z, body axes):
      δ_k = ∫ν_z dt + (Δt²/12)(ω_k × ν_{k+1} + ν_k × ω_{k+1}) — the integral
      (:func:`_signals_bl`) plus the change of the coning term — turned into the
      navigation frame at the interval's start by J_l(Δφ_k) for the body's (inertial)
      rotation increment Δφ_k, exact for any rotation (so that a rotation of the whole IMU
      stays a pure attitude offset, as in the nonlinear mechanisation), and by half the
      frame's rotation Δθ_k (u + Ω): the trapezoid of −(u + Ω) × φ, applied to the forcing
      through (I − h A_{k+1}/2)⁻¹, accounts for the other half (this keeps the equilibria
      of ground alignment at rest exact);
    * the specific-force coupling f_n × φ enters as Δv_f,k × (φ_k + φ_{k+1})/2 with the exact
      velocity increment Δv_f,k = ∫ f_n dt;
    * accelerometer errors: trapezoid of C Δf_z (as the INS).

    Second order in Δt. M = (I − h A_{k+1}/2)⁻¹ (I + h A_k/2) and Gd = (I − h A_{k+1}/2)⁻¹ g
    in two batched products, the forcing g per parameter (:func:`_sensor_forcing_bl`, 2 or
    3 non-zero rows). ``out``: (M, Gd) arrays to fill (contiguous: the recursion's
    per-epoch steps on views of one [M | Gd] array cost 1.5 times more); ``work``: reused
    work arrays (:class:`_Workspace`).
    """
    # everything with the batch (interval, trajectory) last: contiguous per matrix entry
    work = _Workspace() if work is None else work
    lead, m = dt.shape, model.m
    a = _matrices_complete_bl(part, omit, work.get_first("a", (7, 7, lead[0] + 1) + lead[1:],
                                                         zeroed=True))  # (7, 7, L + 1, …)
    pre_acc, acc, pre_gyro, gyro = _sensor_forcing_bl(part, model, dt, work)
    # right and g batch first; the entries of g never written (rows outside a parameter's
    # 2 or 3, initial-attitude parameters) stay zero in the reused array of this pattern
    pattern = np.full(m, "0")
    pattern[acc], pattern[gyro] = "a", "g"
    right_bf = work.get("right_bf", lead + (7, 7))
    g_bf = work.get("g:" + "".join(pattern), lead + (7, m), zeroed=True)
    g_bl = np.moveaxis(g_bf, (-2, -1), (0, 1))                      # (7, m, L, …) view
    right, left = _trapezoid_sides(a, part, dt, omit, work,
                                   right_out=np.moveaxis(right_bf, (-2, -1), (0, 1)))
    g_bl[2:4, acc] = pre_acc
    g_bl[4:7, gyro] = pre_gyro
    # column 0 (δr_E) enters no other row: zero below the diagonal
    inv = _invert_upper_dominant(left, first=1, work=work,          # (7, 7, L, …)
                                 overwrite=True)                    # left: a work array
    inv_bf = work.get("inv_bf", lead + (7, 7))
    np.copyto(inv_bf, np.moveaxis(inv, (0, 1), (-2, -1)))
    if out is None:
        out = (np.empty(lead + (7, 7)), np.empty(lead + (7, m)))
    # two products straight into the (contiguous) results: one joint product [M | Gd] and
    # its copies cost a third more
    np.matmul(inv_bf, right_bf, out=out[0])
    np.matmul(inv_bf, g_bf, out=out[1])
    return out


def _trapezoid_sides(a: np.ndarray, part: dict[str, np.ndarray], dt: np.ndarray,
                     omit: frozenset[str], work: _Workspace, right_out: np.ndarray | None = None
                     ) -> tuple[np.ndarray, np.ndarray]:
    """The two sides I + h A_k/2 (``right``) and I − h A_{k+1}/2 (``left``), (7, 7, L, …)
    batch last, of the trapezoid of :func:`_discrete_increments` for A (7, 7, L + 1, …) of
    :func:`tolsynth.core.errorequations._matrices_complete_bl`, with the specific-force
    coupling f_n × φ replaced by Δv_f,k × (φ_k + φ_{k+1})/2 of the exact velocity
    increment (unless a specific-force term is omitted). Written into reused arrays (the
    values of eye ± h/2 · A, in place: the broadcast eye + array costs 20 times the
    products on this layout); ``right_out``: the array (7, 7, L, …) of ``right`` instead
    (e.g. a view of a batch-first one)."""
    half_dt = 0.5 * dt
    if right_out is None:
        right_out = work.get_first("right", a[:, :, :-1].shape)
    right = np.multiply(a[:, :, :-1], half_dt, out=right_out)
    left = np.multiply(a[:, :, 1:], -half_dt, out=work.get_first("left", a[:, :, 1:].shape))
    for i in range(7):
        right[i, i] += 1.0
        left[i, i] += 1.0
    if "f_horizontal" not in omit and "f_vertical" not in omit:
        dv = 0.5 * np.moveaxis(part["dvf"][:-1], -1, 0)            # (3, L, …)
        for r, (i, j, sign) in enumerate(((2, 5, -1), (2, 6, 1), (3, 4, 1), (3, 6, -1))):
            comp = dv[(2, 1, 2, 0)[r]]
            right[i, j] = sign * comp
            left[i, j] = -sign * comp
        right[2, 4] = right[3, 5] = left[2, 4] = left[3, 5] = 0.0
    return right, left


def _invert_upper_dominant(a: np.ndarray, first: int = 0, work: _Workspace | None = None,
                           overwrite: bool = False) -> np.ndarray:
    """Inverses (n, n, …) of a batch of matrices a (n, n, …) (batch last) whose entries
    below the diagonal are tiny against the unit diagonal (I − h A/2 of the error equations:
    the couplings into the attitude rows are of order h/R and h(u + Ω); the large ones —
    position ← velocity, velocity ← attitude — lie above the diagonal), so Gauss–Jordan
    elimination without pivoting is stable. Vectorised over the batch: a numpy batched
    ``inv``/``solve`` makes one LAPACK call per 7 × 7 system (7.0 ms for 2560 systems
    against 1.6 ms here). ``first``: the columns 0 … first − 1 are zero below the diagonal
    (their elimination steps are skipped: the same values). ``work``: reused arrays (the
    result is one of them, valid until the next call in the same thread). ``overwrite``:
    eliminate in ``a`` itself (a work array of the caller's), not in a copy."""
    n = a.shape[0]
    if work is None:
        aa, inv = (a if overwrite else a.copy()), np.zeros_like(a)
    else:
        aa = a if overwrite else work.get_first("inv_a", a.shape)
        inv = work.get_first("inv", a.shape)
        if not overwrite:
            aa[...] = a
        inv.fill(0.0)
    for j in range(n):
        inv[j, j] = 1.0
    for j in range(first, n - 1):     # column j below the pivot is never read again
        factor = aa[j + 1:, j] / aa[j, j]                            # (n − j − 1, …)
        aa[j + 1:, j + 1:] -= factor[:, None] * aa[j, j + 1:][None]
        inv[j + 1:, :j + 1] -= factor[:, None] * inv[j, :j + 1][None]
    for j in range(n - 1, -1, -1):
        inv[j] /= aa[j, j]
        if j:
            inv[:j] -= aa[:j, j][:, None] * inv[j][None]
    return inv

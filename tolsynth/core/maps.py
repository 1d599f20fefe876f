"""Per-epoch error maps F_i, N_i of the linear INS error equations (paper 1.2–2.5)."""

from __future__ import annotations

import threading
from collections.abc import Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

from tolsynth.core import attitude, earth, increments
from tolsynth.core.errormodel import ALIGNMENTS, ErrorModel, dimensionless
from tolsynth.core.trajectory import Trajectory, require_clear_of_poles, require_rest
from tolsynth.errors import InputError


@dataclass(eq=False)
class Maps:
    """Maps of one trajectory.

    ``t`` (n,) s from the trajectory's first epoch; ``F`` (n, 2, m) position error per SI
    unit of z [m per unit], model-frame axes 1, 2 (paper 2.5); ``N`` (n, 2, m) = F D⁻¹ / R*
    (dimensionless, paper 3.2); ``V`` (n, 2, m) velocity error ΔV (computed − true, model
    axes) [m/s per unit]; ``A`` (n, 3, m) attitude errors (α₁, α₂, β₃) [rad per unit]:
    tilts about model axes 1, 2 and the azimuth error relative to the geographic frame at
    the computed position (the conventions of :class:`tolsynth.sim.ins.FlightResult`).
    ``states`` (n, r, m) holds the rows :data:`OUTPUTS` = (Δr₁, Δr₂, ΔV₁, ΔV₂, α₁, α₂, β₃)
    (r = 7, or 2 when only positions were kept); F, V, A are views of it.
    """

    t: np.ndarray
    states: np.ndarray
    model: ErrorModel
    trajectory: str = "trajectory"
    options: dict = field(default_factory=dict)

    @property
    def F(self) -> np.ndarray:
        """Position-error map F_i (n, 2, m): Δr (m, model-frame E/N axes) per SI unit of z."""
        return self.states[:, 0:2, :]

    @property
    def N(self) -> np.ndarray:
        """Dimensionless map N_i = F_i D⁻¹ (n, 2, m), paper eq. (3.1)."""
        return dimensionless(self.F, self.model)

    def _full(self, what: str) -> None:
        if self.states.shape[1] < 7:
            raise InputError(f"maps of '{self.trajectory}' were built with outputs='position'; "
                             f"{what} maps need outputs='all'")

    @property
    def V(self) -> np.ndarray:
        """Velocity error ΔV (computed − true, model axes), (n, 2, m)."""
        self._full("velocity")
        return self.states[:, 2:4, :]

    @property
    def A(self) -> np.ndarray:
        """Attitude-error map (α₁, α₂, β₃) (n, 3, m), rad per SI unit of z."""
        self._full("attitude")
        return self.states[:, 4:7, :]

    @property
    def params(self) -> tuple[str, ...]:
        """Parameter names (m,), the columns of the maps."""
        return self.model.names

    @property
    def n(self) -> int:
        """Number of epochs."""
        return int(self.t.shape[0])


@dataclass(eq=False)
class MapSet:
    """Maps of many trajectories stacked along epochs (E = total number of epochs).

    ``N`` (E, 2, m) dimensionless; ``F`` (E, 2, m) m per SI unit; ``V`` (E, 2, m);
    ``A`` (E, 3, m); ``t`` (E,) s; ``traj`` (E,) int index into ``names``.
    """

    t: np.ndarray
    traj: np.ndarray
    F: np.ndarray
    V: np.ndarray
    A: np.ndarray
    model: ErrorModel
    names: tuple[str, ...]
    #: The epoch selection :meth:`stack` applied (None: not restricted).
    horizon_s: float | None = None
    stride_s: float | None = None

    @property
    def N(self) -> np.ndarray:
        """Dimensionless maps N (E, 2, m) of all stacked epochs."""
        return dimensionless(self.F, self.model)

    @property
    def m(self) -> int:
        """Number of error parameters."""
        return self.model.m

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def flights(self, keep: np.ndarray) -> MapSet:
        """The epochs of the flights where ``keep`` (n_flights,) bool is True; the names
        (and so the flight indices) stay those of this set."""
        sel = np.asarray(keep, bool)[self.traj]
        return MapSet(self.t[sel], self.traj[sel], self.F[sel], self.V[sel], self.A[sel],
                      self.model, self.names, self.horizon_s, self.stride_s)

    @classmethod
    def stack(cls, maps: Sequence[Maps], horizon_s: float | None = None,
              stride_s: float | None = None) -> MapSet:
        """Stack per-trajectory maps, keeping epochs 0 < t <= horizon on a stride grid.

        Written in 4 KiB pages (:func:`_small_pages`: the first touch of fresh huge pages
        cost 1.35 s against 0.21 s for the 152 MB of 36 flight-hours on the 2-core VM)."""
        with _small_pages():
            ts, trs, fs, vs, as_ = [], [], [], [], []
            for k, mp in enumerate(maps):
                keep = select_epochs(mp.t, horizon_s, stride_s)
                n = int(keep.sum())
                ts.append(mp.t[keep])
                trs.append(np.full(n, k))
                fs.append(mp.F[keep])
                full = mp.states.shape[1] == 7
                vs.append(mp.V[keep] if full else np.full((n, 2, mp.model.m), np.nan))
                as_.append(mp.A[keep] if full else np.full((n, 3, mp.model.m), np.nan))
            return cls(np.concatenate(ts), np.concatenate(trs), np.concatenate(fs),
                       np.concatenate(vs), np.concatenate(as_), maps[0].model,
                       tuple(mp.trajectory for mp in maps), horizon_s,
                       float(stride_s) if stride_s else None)


def select_epochs(t: np.ndarray, horizon_s: float | None = None,
                  stride_s: float | None = None) -> np.ndarray:
    """Epochs kept by a horizon and a stride grid (the one epoch selection of the package).

    Parameters
    ----------
    t : array_like, shape (n,)
        Epoch times [s] from the start of the trajectory.
    horizon_s : float, optional
        Keep t ≤ horizon_s [s] (None: no limit).
    stride_s : float, optional
        Keep only t on the grid 0, stride_s, 2 stride_s, … [s] (None or 0: every epoch).

    Returns
    -------
    ndarray of bool, shape (n,)
        True for the kept epochs.
    """
    t = np.asarray(t, float)
    keep = np.ones(t.shape, bool)
    if horizon_s is not None:
        keep &= t <= horizon_s + 1e-9
    if stride_s is not None and stride_s > 0:
        keep &= np.mod(t + 1e-6, stride_s) < 2e-6 + 1e-9 * stride_s
    return keep


#: State of the paper's horizontal error equations (2.1): y = (Δr₁, Δr₂, δV₁, δV₂, α₁, α₂, β₃).
STATE = ("dr_1", "dr_2", "dV_1", "dV_2", "alpha_1", "alpha_2", "beta_3")
#: State of the complete model (ENU): x = (δr_E, δr_N, δV_E, δV_N, φ_E, φ_N, φ_U).
STATE_COMPLETE = ("dr_E", "dr_N", "dV_E", "dV_N", "phi_E", "phi_N", "phi_U")
#: Rows of :attr:`Maps.states` for every choice of equations (model-frame axes).
OUTPUTS = ("dr_1", "dr_2", "DV_1", "DV_2", "alpha_1", "alpha_2", "beta_3")
#: Discrete steps: ``increments`` (default of the complete model: strapdown increments,
#: :func:`_discrete_increments`), ``heun`` (default of the paper's equations: second-order
#: trapezoidal transition) and ``euler`` (the paper's 2.2).
STEPS = ("increments", "heun", "euler")
#: ``complete`` (default): the tangent-linear model of the nonlinear strapdown mechanisation
#: of :mod:`tolsynth.sim.ins`; ``paper``: the paper's equations (1.2) with the misprints fixed
#: (corrections E1–E4; ``corrected`` is the earlier name of it); ``printed``: (1.2) as printed.
EQUATIONS = ("complete", "paper", "printed")
EQUATION_ALIASES = {"corrected": "paper"}


def resolve_equations(equations: str) -> str:
    """The canonical name of an equations option (``corrected`` → ``paper``)."""
    name = EQUATION_ALIASES.get(equations, equations)
    if name not in EQUATIONS:
        raise InputError(f"unknown equations '{equations}' (use one of: {', '.join(EQUATIONS)}; "
                         f"'corrected' = 'paper')")
    return name


def _printed_c(traj: Trajectory) -> np.ndarray:
    """C' with the paper's misprint E1 (sin γ missing in elements (1,3) and (2,3))."""
    psi = traj.heading + traj.wander()
    st, cg = np.sin(traj.pitch), np.cos(traj.roll)
    sp, cp = np.sin(psi), np.cos(psi)
    c = attitude.body_to_enu(psi, traj.pitch, traj.roll)   # body → model (ψ_g = ψ + ε)
    c[:, 0, 2] = cp * cg + sp * st
    c[:, 1, 2] = -sp * cg + cp * st
    return c


def _kinematics(traj: Trajectory, equations: str) -> dict[str, np.ndarray]:
    """Per-epoch quantities (n leading) of the chosen equations (:data:`EQUATIONS`)."""
    if equations == "complete":
        return _kinematics_complete(traj)
    return _kinematics_paper(traj, equations)


def _kinematics_paper(traj: Trajectory, equations: str) -> dict[str, np.ndarray]:
    """Per-epoch quantities of the paper's error equations (n leading): C', V', u', ω', g,
    model-axis curvatures k₁ = 1/R₁, k₂ = 1/R₂, and the sensor signals."""
    eps = traj.wander()
    c = traj.c_body_to_model() if equations == "paper" else _printed_c(traj)
    r_east, r_north = earth.principal_radii(traj.lat, traj.alt)
    ce, se = np.cos(eps), np.sin(eps)
    return {
        "c": c, "v": traj.v_model(), "u": traj.earth_rate_model(), "w": traj.omega_model(),
        "g": earth.gravity(traj.lat, traj.alt),
        # curvature of the model axes' normal sections (diagonal of the rotated tensor)
        "k1": ce**2 / r_east + se**2 / r_north,
        "k2": se**2 / r_east + ce**2 / r_north,
        # φ₃ − β₃ = tg φ Δr_E / (R_E + h), Δr_E = cos ε Δr₁ − sin ε Δr₂
        "conv": (np.tan(traj.lat) / r_east)[:, None] * np.stack([ce, -se], axis=-1),
        "f_body": traj.f_body, "omega_body": traj.omega_body,
    }


#: Terms of the complete tangent-linear model that :func:`compute_maps` can leave out
#: (``omit_terms``), to measure what each coupling is worth (benchmarks/map_couplings.py).
COMPLETE_TERMS = ("f_horizontal", "f_vertical", "v_up", "coriolis", "earth_rate_errors",
                  "transport_rate_errors", "radius_derivatives")


def _kinematics_complete(traj: Trajectory) -> dict[str, np.ndarray]:
    """Per-epoch quantities of the complete model (ENU, n leading): C (body → ENU), V (n, 3),
    f_n = C f_body, latitude, R_N + h, R_M + h and dR_N/dφ, dR_M/dφ, the ENU → model rotation,
    the sensor signals and the exact increments of each interval (body rotation Δφ_k and
    velocity due to specific force Δv_f,k, :func:`tolsynth.core.increments.true_increments`)."""
    c = traj.c_body_to_enu()
    s2 = np.sin(traj.lat) ** 2
    d = 1.0 - earth.E2 * s2
    sc = np.sin(traj.lat) * np.cos(traj.lat)
    r_east, r_north = earth.principal_radii(traj.lat, traj.alt)
    dphi, dvf, dtheta = increments.true_increments_and_frame(traj, c)
    pad = np.zeros((1, 3))
    return {
        "c": c, "v": traj.v_enu, "f_n": np.einsum("nij,nj->ni", c, traj.f_body),
        # exact increments of interval k → k+1 in row k (last row: zero)
        "dphi": np.concatenate([dphi, pad]), "dvf": np.concatenate([dvf, pad]),
        "dtheta": np.concatenate([dtheta, pad]),
        "lat": traj.lat, "re": r_east, "rm": r_north,
        "dre": earth.A * earth.E2 * sc / d**1.5,
        "drm": 3.0 * earth.A * (1.0 - earth.E2) * earth.E2 * sc / d**2.5,
        "g": earth.gravity(traj.lat, traj.alt),
        "l": traj.enu_to_model(),
        "f_body": traj.f_body, "omega_body": traj.omega_body,
    }


def _matrices_complete(kin: dict[str, np.ndarray], omit: frozenset[str] = frozenset()
                       ) -> tuple[np.ndarray, np.ndarray]:
    """A (…, 7, 7) and the sensor-channel forcing S (…, 7, 6) of the complete tangent-linear
    model of the strapdown mechanisation of :mod:`tolsynth.sim.ins` (ENU, altitude aided).

    State x = (δr_E, δr_N, δV_E, δV_N, φ_E, φ_N, φ_U): horizontal position error [m] at the
    true point, velocity error (computed − true) [m/s], attitude error φ of the computed
    frame (C_c = (I − [φ×]) C) [rad]. With δh = δV_U = 0 (aided vertical channel)::

        δṙ_N = δV_N + ḣ δr_N/(R_M+h)
        δṙ_E = δV_E + (ḣ/(R_N+h) + φ̇ q) δr_E − V_E q δr_N/(R_M+h),  q = R_N'/(R_N+h) − tg φ
        δV̇   = [f_n ×] φ + C Δf_z − (2u + Ω) × δV − (2δu + δΩ) × V      (E, N rows)
        φ̇    = −(u + Ω) × φ + δu + δΩ − C ν_z

    with f_n = C f_body the specific force in ENU (all three components), V = (V_E, V_N, V_U),
    δu, δΩ the Earth and transport rates' changes with the computed latitude and velocity
    (WGS-84 radii and their latitude derivatives R_N', R_M'). ``omit`` leaves out named
    couplings (:data:`COMPLETE_TERMS`) for the measurement of what each is worth.
    A is built by :func:`_matrices_complete_bl` (batch last) and moved to batch first.
    """
    a = np.ascontiguousarray(np.moveaxis(_matrices_complete_bl(kin, omit), (0, 1), (-2, -1)))
    c = kin["c"]
    s = np.zeros(c.shape[:-2] + (7, 6))
    s[..., 2:4, 0:3] = c[..., 0:2, :]                         # Δf = C Δf_z (E, N)
    s[..., 4:7, 3:6] = -c                                     # −C ν_z
    return a, s


def _matrices_complete_bl(kin: dict[str, np.ndarray], omit: frozenset[str] = frozenset()
                          ) -> np.ndarray:
    """A of :func:`_matrices_complete` with the batch last: (7, 7, …) — every entry written
    as one contiguous array (the fast layout for the strapdown-increment step)."""
    lat, re, rm = kin["lat"], kin["re"], kin["rm"]
    v, f_n = kin["v"], kin["f_n"]
    ve, vn, vu = v[..., 0], v[..., 1], (np.zeros_like(lat) if "v_up" in omit else v[..., 2])
    fe, fn, fu = f_n[..., 0], f_n[..., 1], f_n[..., 2]
    if "f_horizontal" in omit:
        fe, fn = np.zeros_like(lat), np.zeros_like(lat)
    if "f_vertical" in omit:
        fu = kin["g"]
    sl, cl = np.sin(lat), np.cos(lat)
    tl = sl / cl
    zero = np.zeros_like(lat)
    dre, drm = (zero, zero) if "radius_derivatives" in omit else (kin["dre"], kin["drm"])
    rate = earth.RATE
    # u + Ω (w) and 2u + Ω (c) in ENU
    om_e, om_n, om_u = -vn / rm, ve / re, ve * tl / re
    w_e, w_n, w_u = om_e, rate * cl + om_n, rate * sl + om_u
    c_u = 2.0 * rate * sl + om_u
    # partials of u and Ω along columns 1 (δr_N), 2 (δV_E), 3 (δV_N): p[i][col]
    pu = [[zero] * 3, [zero] * 3, [zero] * 3]
    if "earth_rate_errors" not in omit:
        pu[1][0] = -rate * sl / rm
        pu[2][0] = rate * cl / rm
    po = [[zero] * 3, [zero] * 3, [zero] * 3]
    if "transport_rate_errors" not in omit:
        po[0] = [vn * drm / rm**3, zero, -1.0 / rm]
        po[1] = [-ve * dre / (re**2 * rm), 1.0 / re, zero]
        po[2] = [ve * (1.0 / (cl**2 * re) - tl * dre / re**2) / rm, tl / re, zero]
    a = np.zeros((7, 7) + lat.shape)
    q = dre / re - tl
    a[0, 2] = 1.0
    a[0, 0] = vu / re + vn / rm * q
    a[0, 1] = -ve * q / rm
    a[1, 3] = 1.0
    a[1, 1] = vu / rm
    for col in range(3):       # V × (2δu + δΩ), rows E, N
        w0, w1, w2 = (2.0 * pu[i][col] + po[i][col] for i in range(3))
        a[2, col + 1] = -vu * w1 + vn * w2
        a[3, col + 1] = vu * w0 - ve * w2
        for i in range(3):     # δu + δΩ into the attitude rows
            a[4 + i, col + 1] = pu[i][col] + po[i][col]
    a[2, 5], a[2, 6], a[3, 4], a[3, 6] = -fu, fn, fu, -fe        # f_n × φ
    if "coriolis" not in omit:                                     # −(2u + Ω) × δV
        a[2, 3] += c_u
        a[3, 2] -= c_u
    a[4, 5], a[4, 6], a[5, 4] = w_u, -w_n, -w_u                    # −(u + Ω) × φ
    a[5, 6], a[6, 4], a[6, 5] = w_e, w_n, -w_e
    return a


def _sensor_columns(model: ErrorModel, f_body: np.ndarray, omega_body: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Sensor channel (m,) of each parameter — 0–2 accelerometer axes, 3–5 gyro axes — and
    its signal (..., m): 1 (bias), f_body[col] or ω_body[col]; 0 for initial-attitude ones."""
    channel = np.array([p.row + (3 if p.sensor == "gyro" else 0) for p in model.params])
    signal = np.ones(f_body.shape[:-1] + (model.m,))
    for k, p in enumerate(model.params):
        if p.source == "f":
            signal[..., k] = f_body[..., p.col]
        elif p.source == "w":
            signal[..., k] = omega_body[..., p.col]
        elif p.source == "init":
            signal[..., k] = 0.0
    return channel, signal


def _matrices(kin: dict[str, np.ndarray], equations: str,
              omit: frozenset[str] = frozenset()) -> tuple[np.ndarray, np.ndarray]:
    """A (…, 7, 7) and S (…, 7, 6) of the chosen equations (:data:`EQUATIONS`)."""
    if equations == "complete":
        return _matrices_complete(kin, omit)
    return _matrices_paper(kin, equations)


def _paper_entries(kin: dict[str, np.ndarray]) -> dict[tuple[int, int], np.ndarray | float]:
    """The non-zero entries A[i, j] of the paper's equations (1.2) (any leading shape of
    ``kin``): the one definition behind :func:`_matrices_paper` and the structured steps
    of :func:`_paper_transitions` (20 of the 49 entries; the unit couplings as floats)."""
    v, u, w, g, k1, k2 = (kin[k] for k in ("v", "u", "w", "g", "k1", "k2"))
    return {
        (0, 2): 1.0, (0, 6): v[..., 1], (1, 3): 1.0, (1, 6): -v[..., 0],
        (2, 5): -g, (2, 3): 2.0 * u[..., 2], (3, 4): g, (3, 2): -2.0 * u[..., 2],
        (4, 3): -k2, (4, 0): -u[..., 2] * k1, (4, 5): w[..., 2], (4, 6): -u[..., 1],
        (5, 2): k1, (5, 1): -u[..., 2] * k2, (5, 4): -w[..., 2], (5, 6): u[..., 0],
        (6, 0): w[..., 0] * k1, (6, 1): w[..., 1] * k2, (6, 4): w[..., 1], (6, 5): -w[..., 0],
    }


def _paper_forcing_channels(kin: dict[str, np.ndarray], equations: str,
                            out: np.ndarray | None = None) -> np.ndarray:
    """The sensor-channel forcing S (…, 7, 6) of the paper's equations (written into
    ``out`` if given, which must be zero outside the rows 2–6)."""
    c, v = kin["c"], kin["v"]
    sign = 1.0 if equations == "paper" else -1.0  # misprint E2
    s = np.zeros(c.shape[:-2] + (7, 6)) if out is None else out
    # accelerometer channels: Δf = C' Δf_z enters δV̇₁, δV̇₂
    s[..., 2, 0:3] = c[..., 0, :]
    s[..., 3, 0:3] = c[..., 1, :]
    # gyro channels: ν = −C' ν_z enters α̇, β̇ and, through ν₃, δV̇ (E2)
    s[..., 4:7, 3:6] = -c
    s[..., 2, 3:6] = sign * v[..., 1, None] * c[..., 2, :]
    s[..., 3, 3:6] = -sign * v[..., 0, None] * c[..., 2, :]
    return s


def _matrices_paper(kin: dict[str, np.ndarray], equations: str) -> tuple[np.ndarray, np.ndarray]:
    """A (..., 7, 7) and the sensor-channel forcing S (..., 7, 6) from kinematics with any
    leading shape: ẏ = A y + S (Δf_z, ν_z). G = S J with the sparse sensor Jacobian J, so
    column k of G is S[:, channel_k] · signal_k (:func:`_sensor_columns`)."""
    g = kin["g"]
    a = np.zeros(g.shape + (7, 7))
    for (i, j), val in _paper_entries(kin).items():
        a[..., i, j] = val
    return a, _paper_forcing_channels(kin, equations)


def _forcing(s: np.ndarray, channel: np.ndarray, signal: np.ndarray,
             out: np.ndarray | None = None) -> np.ndarray:
    """G (..., 7, m) = S[:, channel] · signal: the columns of S picked by the product with
    the 0/1 matrix E (6, m) (E[channel_k, k] = 1; exact, for finite S: each sum has one
    non-zero term), then scaled by the signals — the values of
    ``np.take(S, channel, axis=-1) * signal``, in less than half its time. ``out``: G's
    array."""
    pick = np.zeros((s.shape[-1], signal.shape[-1]))
    pick[channel, np.arange(signal.shape[-1])] = 1.0
    out = np.matmul(s, pick, out=out)
    return np.multiply(out, signal[..., None, :], out=out)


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

    def get_first(self, name: str, shape: tuple[int, ...]) -> np.ndarray:
        """As :meth:`get` for arrays whose batch is last: ``shape`` = (r, c, L, …) with the
        number of epochs L third (a view of the first L of a reused one); not zeroed."""
        bufs = self._sets.setdefault(threading.get_ident(), {})
        arr = bufs.get(name)
        if (arr is None or arr.shape[:2] != shape[:2] or arr.shape[3:] != shape[3:]
                or arr.shape[2] < shape[2]):
            arr = np.empty(shape)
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


def system_matrices(traj: Trajectory, model: ErrorModel, equations: str = "complete"
                    ) -> tuple[np.ndarray, np.ndarray]:
    """A (n, 7, 7) and G (n, 7, m) of ẏ = A y + G z along the trajectory.

    ``equations='complete'`` (default): x = :data:`STATE_COMPLETE`, see
    :func:`_matrices_complete`. ``'paper'``: y = (Δr₁, Δr₂, δV₁, δV₂, α₁, α₂, β₃), the
    paper's (1.2) with the misprints fixed (corrections E1–E4): δV̇₁ = −g α₂ + 2u'₃ δV₂ − V'₂ ν₃ + Δf₁, δV̇₂ = g α₁ − 2u'₃ δV₁ + V'₁ ν₃ + Δf₂,
    ν = −C'ν_z, Δf = C'Δf_z; ``'printed'`` reproduces (1.2) as printed (E1, E2).
    """
    equations = resolve_equations(equations)
    kin = _kinematics(traj, equations)
    a, s = _matrices(kin, equations)
    channel, signal = _sensor_columns(model, kin["f_body"], kin["omega_body"])
    return a, _forcing(s, channel, signal)


def initial_state(traj: Trajectory, model: ErrorModel, alignment: str = "ground",
                  equations: str = "complete") -> np.ndarray:
    """Initial state (7, m) per unit z: alignment errors plus initial-attitude parameters.

    Rows 4–6 are the attitude errors at t = 0 (α₁, α₂, β₃ = φ_E, φ_N, φ_U: the model frame is
    ENU at t = 0); position and velocity errors start at zero.
    ``ground``: self-alignment at rest from the corrupted sensors at t = 0 (the *total*
    errors, E4). ``complete``: the linearised TRIAD of :func:`tolsynth.sim.ins.triad_alignment`
    with the true f_n, ω_n at t = 0 (:func:`_triad_errors`); ``paper``: (1.4) corrected,
    α₁ = −Δf₂/g, α₂ = Δf₁/g, β₃ = ν₁/(u cos φ) + Δf₁ tg φ / g with ν = −C'ν_z (E3) — the
    same at rest; ``printed``: biases only and the printed sign of the gyro entries.
    ``none``: perfect initial attitude.
    """
    equations = resolve_equations(equations)
    b = np.zeros((7, model.m))
    b[4:7] = model.initial_attitude_columns()
    if alignment == "none":
        return b
    if alignment != "ground":
        raise InputError(f"unknown alignment '{alignment}' (use one of: {', '.join(ALIGNMENTS)})")
    require_rest(traj)
    jf, jw = model.sensor_jacobians(traj.f_body[:1], traj.omega_body[:1])
    if equations == "complete":
        b[4:7] += _triad_errors(traj, jf[0], jw[0])
    else:
        b[4:7] += _paper_alignment(traj, model, jf[0], jw[0], equations)
    return b


def _triad_errors(traj: Trajectory, jf: np.ndarray, jw: np.ndarray) -> np.ndarray:
    """φ(0) (3, m) of TRIAD self-alignment (up = f'/|f'|, north = horizontal part of ω') per
    unit z, linearised about the true sensors at t = 0; ``jf``, ``jw`` (3, m) the sensor
    Jacobians there. With δf = C Δf_z, δω = C ν_z in ENU:
    φ_E = −δf_N/|f|, φ_N = δf_E/|f|, φ_U = −(δω_E − ω_U φ_N)/ω_N."""
    c0 = traj.c_body_to_enu()[0]
    df, dw = c0 @ jf, c0 @ jw
    f_abs = float(np.linalg.norm(traj.f_body[0]))
    w_n = c0 @ traj.omega_body[0]
    phi = np.empty((3, jf.shape[1]))
    phi[0] = -df[1] / f_abs
    phi[1] = df[0] / f_abs
    phi[2] = -(dw[0] - w_n[2] * phi[1]) / w_n[1]
    return phi


def _paper_alignment(traj: Trajectory, model: ErrorModel, jf: np.ndarray, jw: np.ndarray,
                     equations: str) -> np.ndarray:
    """(α₁, α₂, β₃)(0) (3, m) of the paper's (1.4), corrected (E3, E4) or as printed."""
    first = traj._take(slice(0, 1))
    c = first.c_body_to_model()[0] if equations == "paper" else _printed_c(first)[0]
    if equations == "printed":
        bias = np.array([p.source == "one" for p in model.params], dtype=float)
        jf, jw = jf * bias, jw * bias
    df = c @ jf
    nu = -(c @ jw)
    g = float(earth.gravity(traj.lat[0], traj.alt[0]))
    u_h = earth.RATE * np.cos(traj.lat[0])
    gyro_sign = 1.0 if equations == "paper" else -1.0  # misprint E3
    return np.stack([-df[1] / g, df[0] / g,
                     gyro_sign * nu[0] / u_h + df[0] * np.tan(traj.lat[0]) / g])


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
                channel: np.ndarray, out: np.ndarray) -> np.ndarray:
    """The three signal slots (slot, m, L, …) of :func:`_discrete_increments`, batch last,
    written into ``out``: the signals of :func:`_sensor_columns` at t_k and at t_{k+1}
    and over the interval (slot 2, gyro parameters only, so that
    ∫ν_z dt = Σ_k e_channel(k) · signal_k): Δt for a drift ν⁰, Θ's component of
    Δφ_k − cone (the body increment without its coning part, cone = (Δt²/12) ω_k × ω_{k+1}),
    Δt f̄ (trapezoid mean) for a g-sensitive drift; 0 for other parameters."""
    f = np.moveaxis(part["f_body"], -1, 0)                          # (3, L + 1, …)
    w = np.moveaxis(part["omega_body"], -1, 0)
    w0, w1 = w[:, :-1], w[:, 1:]
    f_mean = 0.5 * (f[:, :-1] + f[:, 1:]) * dt
    cone = dt * dt / 12.0
    increment = np.moveaxis(part["dphi"][:-1], -1, 0) - cone * np.stack(
        [w0[1] * w1[2] - w0[2] * w1[1], w0[2] * w1[0] - w0[0] * w1[2],
         w0[0] * w1[1] - w0[1] * w1[0]])
    for k, prm in enumerate(model.params):
        for slot, sl in enumerate((slice(None, -1), slice(1, None))):
            if prm.source == "f":
                out[slot, k] = f[prm.col, sl]
            elif prm.source == "w":
                out[slot, k] = w[prm.col, sl]
            else:
                out[slot, k] = 0.0 if prm.source == "init" else 1.0
        if channel[k] < 3 or prm.source == "init":
            out[2, k] = 0.0
        elif prm.source == "one":
            out[2, k] = dt
        else:
            out[2, k] = (f_mean if prm.source == "f" else increment)[prm.col]
    return out


def _cross_bl(p: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Columns of P [w×] (r, 3, …) for P (r, 3, …) and w (3, …), batch last."""
    return np.stack([p[:, 1] * w[2] - p[:, 2] * w[1], p[:, 2] * w[0] - p[:, 0] * w[2],
                     p[:, 0] * w[1] - p[:, 1] * w[0]], axis=1)


def _left_jacobian_bl(phi: np.ndarray) -> np.ndarray:
    """J_l(φ) (3, 3, …) of :func:`tolsynth.core.increments.left_jacobian` for rotation
    vectors φ (3, …), batch last: I + a [φ×] + b [φ×]² with [φ×]² = φφᵀ − |φ|² I."""
    th2 = phi[0] * phi[0] + phi[1] * phi[1] + phi[2] * phi[2]
    th = np.sqrt(th2)
    small = th < 1e-4
    ts = np.where(small, 1.0, th)
    a = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(ts)) / ts**2)
    b = np.where(small, 1.0 / 6.0 - th2 / 120.0, (ts - np.sin(ts)) / ts**3)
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


def _channel_forcing(part: dict[str, np.ndarray], inv: np.ndarray, dt: np.ndarray,
                     chan: np.ndarray) -> np.ndarray:
    """Forcing (slot, channel, row, L, …) of the six sensor channels in the three signal
    slots of :func:`_discrete_increments`, through (I − h A_{k+1}/2)⁻¹ = ``inv`` (7, 7, L, …),
    written into ``chan`` (3, 6, 7, L, …), batch last throughout (entries of the 3 × 3
    products as whole arrays; slot 2 of the accelerometer channels is not written).

    Accelerometer channels 0–2 drive the velocity rows (2, 3) at t_k and t_{k+1} by
    (Δt/2) C; gyro channels 3–5 the attitude rows (4–6) through Q = inv[:, 4:7] T,
    T = (I − [Δθ_k×]/2) C_k J_l(Δφ_k): the coning changes (Δt²/12) Q [ω_{k+1}×] at t_k and
    −(Δt²/12) Q [ω_k×] at t_{k+1}, and −Q over the interval."""
    c = np.moveaxis(part["c"], (-2, -1), (0, 1))                    # (3, 3, L + 1, …)
    w = np.moveaxis(part["omega_body"], -1, 0)                      # (3, L + 1, …)
    th = 0.5 * np.moveaxis(part["dtheta"][:-1], -1, 0)              # (3, L, …)
    c0 = c[:, :, :-1]
    # P = (I − [Δθ×]/2) C_k, rows of C as whole arrays (3, L, …)
    p = np.stack([c0[0] + th[2] * c0[1] - th[1] * c0[2],
                  c0[1] - th[2] * c0[0] + th[0] * c0[2],
                  c0[2] + th[1] * c0[0] - th[0] * c0[1]])
    jl = _left_jacobian_bl(np.moveaxis(part["dphi"][:-1], -1, 0))
    t = p[:, 0, None] * jl[0] + p[:, 1, None] * jl[1] + p[:, 2, None] * jl[2]   # (3, 3, …)
    q = inv[:, 4, None] * t[0] + inv[:, 5, None] * t[1] + inv[:, 6, None] * t[2]  # (7, 3, …)
    cone = dt * dt / 12.0
    np.multiply(cone, _cross_bl(q, w[:, 1:]), out=np.moveaxis(chan[0, 3:6], 0, 1))
    np.multiply(-cone, _cross_bl(q, w[:, :-1]), out=np.moveaxis(chan[1, 3:6], 0, 1))
    np.negative(q, out=np.moveaxis(chan[2, 3:6], 0, 1))
    half = 0.5 * dt
    for slot, sl in enumerate((slice(None, -1), slice(1, None))):
        for ch in range(3):
            np.multiply(inv[:, 2] * c[0, ch, sl] + inv[:, 3] * c[1, ch, sl], half,
                        out=chan[slot, ch])
    return chan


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

    Second order in Δt. The forcing is formed in the 6 sensor channels (three signal slots:
    at t_k, at t_{k+1}, over the interval) before it is spread to the m parameters.
    """
    # everything with the batch (interval, trajectory) last: contiguous per matrix entry
    a = _matrices_complete_bl(part, omit)                           # (7, 7, L + 1, …)
    work = _Workspace() if work is None else work
    # I ± h A/2 written into reused arrays (the values of eye ± h/2 · A, in place: the
    # broadcast eye + array costs 20 times the products on this layout)
    half_dt = 0.5 * dt
    right = np.multiply(a[:, :, :-1], half_dt, out=work.get_first("right", a[:, :, :-1].shape))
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
    # column 0 (δr_E) enters no other row: zero below the diagonal
    inv = _invert_upper_dominant(left, first=1, work=work)          # (7, 7, L, …)
    m_t = np.einsum("ik...,kj...->...ji", inv, right)               # (L, …, 7, 7) = Mᵀ
    # (slot, ch, row, …); the entries never written below (slot 2 of the accelerometer
    # channels) stay zero in the reused array
    chan = work.get_last("chan", (3, 6, 7) + dt.shape, zeroed=True)
    _channel_forcing(part, inv, dt, chan)
    channel = _sensor_columns(model, part["f_body"][:0], part["omega_body"][:0])[0]
    sig = _signals_bl(part, model, dt, channel,
                      work.get_last("sig", (3, model.m) + dt.shape))  # (slot, m, L, …)
    gd = work.get_last("gd", (model.m, 7) + dt.shape)               # (m, 7, L, …)
    for k, ch in enumerate(channel):
        np.multiply(chan[0, ch], sig[0, k], out=gd[k])
        gd[k] += chan[1, ch] * sig[1, k]
        if ch >= 3:            # the interval slot carries gyro parameters only
            gd[k] += chan[2, ch] * sig[2, k]
    # contiguous in the recurrence's layout (this runs in a builder thread, the recurrence
    # does not wait for it)
    if out is None:
        return (np.ascontiguousarray(np.swapaxes(m_t, -1, -2)),
                np.ascontiguousarray(np.moveaxis(gd, (0, 1), (-1, -2))))
    out[0][...] = np.swapaxes(m_t, -1, -2)
    out[1][...] = np.moveaxis(gd, (0, 1), (-1, -2))
    return out


def _invert_upper_dominant(a: np.ndarray, first: int = 0, work: _Workspace | None = None
                           ) -> np.ndarray:
    """Inverses (n, n, …) of a batch of matrices a (n, n, …) (batch last) whose entries
    below the diagonal are tiny against the unit diagonal (I − h A/2 of the error equations:
    the couplings into the attitude rows are of order h/R and h(u + Ω); the large ones —
    position ← velocity, velocity ← attitude — lie above the diagonal), so Gauss–Jordan
    elimination without pivoting is stable. Vectorised over the batch: a numpy batched
    ``inv``/``solve`` makes one LAPACK call per 7 × 7 system (7.0 ms for 2560 systems
    against 1.6 ms here). ``first``: the columns 0 … first − 1 are zero below the diagonal
    (their elimination steps are skipped: the same values). ``work``: reused arrays (the
    result is one of them, valid until the next call in the same thread)."""
    n = a.shape[0]
    if work is None:
        aa, inv = a.copy(), np.zeros_like(a)
    else:
        aa = work.get_first("inv_a", a.shape)
        inv = work.get_first("inv", a.shape)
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


def default_step(equations: str) -> str:
    """``increments`` for the complete model, ``heun`` for the paper's equations."""
    return "increments" if resolve_equations(equations) == "complete" else "heun"


def _validate_options(alignment: str, step: str | None, equations: str,
                      omit_terms: Sequence[str] = ()) -> tuple[str, str, frozenset[str]]:
    """Checks the options; returns the canonical equations, step and omitted terms."""
    if alignment not in ALIGNMENTS:
        raise InputError(f"unknown alignment '{alignment}' (use one of: {', '.join(ALIGNMENTS)})")
    equations = resolve_equations(equations)
    step = default_step(equations) if step is None else step
    if step not in STEPS:
        raise InputError(f"unknown step '{step}' (use one of: {', '.join(STEPS)})")
    if step == "increments" and equations != "complete":
        raise InputError(f"step 'increments' integrates the complete model; equations "
                         f"'{equations}' use 'heun' or 'euler'")
    omit = frozenset(omit_terms)
    bad = sorted(omit - set(COMPLETE_TERMS))
    if bad or (omit and equations != "complete"):
        raise InputError(f"omit_terms {bad or sorted(omit)}: only terms of the complete model "
                         f"can be omitted ({', '.join(COMPLETE_TERMS)})")
    return equations, step, omit


def compute_maps(traj: Trajectory, model: ErrorModel, alignment: str = "ground",
                 step: str | None = None, equations: str = "complete", outputs: str = "all",
                 omit_terms: Sequence[str] = ()) -> Maps:
    """Maps of one trajectory (see :func:`compute_maps_many`)."""
    return compute_maps_many([traj], model, alignment, step, equations, outputs=outputs,
                             omit_terms=omit_terms)[0]


def _stacked_kinematics(trajs: Sequence[Trajectory], equations: str
                        ) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Kinematics of all trajectories, (n_max, K, ...), padded by repeating the last epoch;
    and the steps dt (n_max − 1, K), zero on padding (so M = I, Gd = 0 there).

    Each trajectory's kinematics are written into the stack as soon as they are computed
    (two threads) and then dropped, so the stack is never held twice; a chunk of epochs of
    it is a contiguous view (no copy per chunk of the recursion)."""
    return _pack_kinematics(trajs, equations, trajectory_major=False)


def _packed_kinematics(trajs: Sequence[Trajectory], equations: str
                       ) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Kinematics of all trajectories, trajectory-major (K, n_max, ...), padded by repeating
    the last epoch, and the steps dt (n_max − 1, K), zero on padding. Each trajectory's
    kinematics are copied into the pack (one contiguous block per key) as soon as they are
    computed (two threads) and dropped; :func:`_epoch_chunk` turns epochs of it into the
    epoch-major arrays of a chunk."""
    return _pack_kinematics(trajs, equations, trajectory_major=True)


def _pack_kinematics(trajs: Sequence[Trajectory], equations: str, trajectory_major: bool
                     ) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """:func:`_packed_kinematics` (``trajectory_major``) or :func:`_stacked_kinematics`."""
    n_max, K = max(t.n for t in trajs), len(trajs)
    dt = np.zeros((n_max - 1, K))
    for k, t in enumerate(trajs):
        dt[: t.n - 1, k] = np.diff(t.time)
    out: dict[str, np.ndarray] = {}
    lock = threading.Lock()

    def pack(k: int) -> None:
        kin = _kinematics(trajs[k], equations)
        with lock:
            if not out:
                for key, x in kin.items():
                    lead = (K, n_max) if trajectory_major else (n_max, K)
                    out[key] = np.empty(lead + x.shape[1:])
        for key, x in kin.items():
            arr, n = out[key], x.shape[0]
            view = arr[k] if trajectory_major else arr[:, k]
            view[:n] = x
            if n < n_max:
                view[n:] = x[-1]

    with ThreadPoolExecutor(max_workers=2) as pool:
        list(pool.map(pack, range(K)))
    return out, dt


def _epoch_chunk(packed: dict[str, np.ndarray], lo: int, hi: int) -> dict[str, np.ndarray]:
    """Epochs lo … hi − 1 of :func:`_packed_kinematics`, epoch-major (hi − lo, K, ...) and
    contiguous: one transposing copy per key."""
    return {key: np.ascontiguousarray(np.swapaxes(val[:, lo:hi], 0, 1))
            for key, val in packed.items()}


try:                                    # NumPy ≥ 2
    from numpy._core.multiarray import _set_madvise_hugepage
except ImportError:                     # pragma: no cover - NumPy 1.x
    try:
        from numpy.core.multiarray import _set_madvise_hugepage
    except ImportError:
        _set_madvise_hugepage = None
_PAGES_LOCK = threading.Lock()
_PAGES_STATE: dict[str, object] = {"users": 0, "previous": None}


@contextmanager
def _small_pages() -> Iterator[None]:
    """NumPy's transparent-huge-page advice off while the maps are built (restored after;
    reference-counted for concurrent calls). The maps' arrays are written once, right
    after they are allocated, so their first touch is what costs: measured on the 2-core
    VM of benchmarks/bench_maps.py, faulting in 462 MiB of ``states`` took 1.2–4.4 s with
    huge pages and 0.22–0.29 s with 4 KiB pages, and the whole 10 Hz paper/Euler run
    (40 flights × 1 h) went from 9.4–10.0 s to 3.9–5.3 s with the transitions built
    serially. Results are unaffected (only the kernel's page size of the buffers)."""
    if _set_madvise_hugepage is None:
        yield
        return
    with _PAGES_LOCK:
        if _PAGES_STATE["users"] == 0:
            _PAGES_STATE["previous"] = _set_madvise_hugepage(False)
        _PAGES_STATE["users"] += 1
    try:
        yield
    finally:
        with _PAGES_LOCK:
            _PAGES_STATE["users"] -= 1
            if _PAGES_STATE["users"] == 0:
                _set_madvise_hugepage(bool(_PAGES_STATE["previous"]))


#: Epochs per chunk of transitions by step (40 flights × 600 s at 10 Hz, CPU: the
#: increments step 2.33 s at 64, 2.09 s at 128, 2.20 s at 192 epochs; Euler 0.87 s at 64,
#: 1.00 s at 128).
DEFAULT_CHUNK = {"increments": 128, "heun": 64, "euler": 64}

#: Threads that build the transitions of the next chunks while the recursion runs over the
#: current one (0: build them in the calling thread; the results do not depend on it).
BUILDER_THREADS = 2


def compute_maps_many(trajs: Sequence[Trajectory], model: ErrorModel, alignment: str = "ground",
                      step: str | None = None, equations: str = "complete",
                      chunk: int | None = None, progress: bool = False, outputs: str = "all",
                      omit_terms: Sequence[str] = ()) -> list[Maps]:
    """Per-epoch maps F_i (paper 2.5), velocity and attitude maps for many trajectories.

    ``equations``: ``'complete'`` (default) — the tangent-linear model of the nonlinear
    strapdown INS (:func:`_matrices_complete`), right in every direction of z; ``'paper'``
    (alias ``'corrected'``) — the paper's (1.2) with its misprints fixed; ``'printed'``.
    ``omit_terms`` (complete model only, for measurements) leaves out couplings by name
    (:data:`COMPLETE_TERMS`).

    The recursion y_{i+1} = M_i y_i + Gd_i z, y₀ = B z (paper 2.2–2.4) runs once over epochs
    with all K trajectories stacked (padded to the longest; M = I on padding), so the Python
    loop is over epochs only and each step is one batched (K, 7, 7) @ (K, 7, m) product; the
    matrices are built vectorised over (epochs of a chunk) × trajectories.
    ``step``: ``None`` → :func:`default_step`; ``'increments'`` (complete model,
    :func:`_discrete_increments`); ``'heun'``, the second-order trapezoidal transition
    M = I + h(A_i + A_{i+1})/2 + h² A_{i+1} A_i / 2; ``'euler'``, the paper's (2.2).
    ``outputs='position'`` keeps only Δr (2/7 of the memory), ``'all'`` keeps y entirely.
    ``chunk``: epochs per block of transitions (results do not depend on it; None:
    :data:`DEFAULT_CHUNK` of the step — small enough for the allocator to reuse the
    builders' temporaries: at 10 Hz, 40 × 1 h, the increments step had 1.7 M page faults
    and 3.3 s of system time at 256, 0.25 M and 0.6 s at 64). The transitions are built in :data:`BUILDER_THREADS` threads ahead of the
    recursion, into reused buffers (:func:`_paper_transitions`, :func:`_discrete_increments`),
    with NumPy's huge-page advice off (:func:`_small_pages`).
    """
    for traj in trajs:                  # the ENU error equations are singular at a pole
        require_clear_of_poles(traj)
    with _small_pages():
        return _compute_maps_many(trajs, model, alignment, step, equations, chunk, progress,
                                  outputs, omit_terms)


def _compute_maps_many(trajs: Sequence[Trajectory], model: ErrorModel, alignment: str,
                       step: str | None, equations: str, chunk: int | None, progress: bool,
                       outputs: str, omit_terms: Sequence[str]) -> list[Maps]:
    """The body of :func:`compute_maps_many` (under :func:`_small_pages`)."""
    equations, step, omit = _validate_options(alignment, step, equations, omit_terms)
    chunk = DEFAULT_CHUNK[step] if chunk is None else int(chunk)
    if not trajs:
        raise InputError("no trajectories given")
    if outputs not in ("all", "position"):
        raise InputError(f"unknown outputs '{outputs}' (use 'all' or 'position')")
    k_traj, m = len(trajs), model.m
    y = np.stack([initial_state(t, model, alignment, equations) for t in trajs])  # (K,7,m)
    kin, dt = _packed_kinematics(trajs, equations)
    n_max = dt.shape[0] + 1
    rows = 7 if outputs == "all" else 2
    states = np.empty((n_max, k_traj, rows, m))    # outputs (rows kept) per epoch, trajectory
    plain = equations != "complete" and rows == 2   # outputs = the first two states
    if plain:
        states[0] = y[:, :rows]
    else:
        np.matmul(_output_transform({key: val[:, 0] for key, val in kin.items()}, equations,
                                    rows), y, out=states[0])
    buf = np.empty_like(y)
    bar = None
    if progress:
        from tolsynth.progress import progress as _progress
        bar = _progress(n_max - 1, "maps", unit="epochs")
    ahead = BUILDER_THREADS    # chunks built ahead (0: built in this thread, serially)
    work = _Workspace()
    # the chunks' (M, Gd) arrays, reused in turn: chunk j fills slot j mod (ahead + 2) — the
    # chunk in the recursion, the ``ahead`` ones being built and the previous one (whose
    # last Gd row holds the state y the next chunk starts from) are always distinct slots
    slots: list[tuple[np.ndarray, np.ndarray] | None] = [None] * (ahead + 2)

    def transitions(j: int, start: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        stop = min(n_max - 1, start + chunk)
        part = _epoch_chunk(kin, start, stop + 1)
        out = None if plain else _output_transform({key: val[1:] for key, val in part.items()},
                                                   equations, rows)
        if slots[j % len(slots)] is None:
            lead = (min(chunk, n_max - 1), k_traj)
            slots[j % len(slots)] = (np.empty(lead + (7, 7)), np.empty(lead + (7, m)))
        buf_m, buf_g = slots[j % len(slots)]
        bufs = (buf_m[: stop - start], buf_g[: stop - start])
        if step == "increments":
            return (*_discrete_increments(part, model, dt[start:stop], omit, bufs, work), out)
        if equations != "complete":
            return (*_paper_transitions(part, model, dt[start:stop], step, equations, bufs,
                                        work), out)
        a, s = _matrices(part, equations, omit)
        channel, signal = _sensor_columns(model, part["f_body"], part["omega_body"])
        return (*_discrete(a, s, channel, signal, dt[start:stop], step), out)

    # the transitions of the next chunks are built in other threads (NumPy releases the
    # GIL in the array work) while this one runs the recursion over the current chunk
    starts = list(range(0, n_max - 1, chunk))
    with ThreadPoolExecutor(max_workers=max(ahead, 1)) as pool:
        pending = [pool.submit(transitions, j, st) for j, st in enumerate(starts[:ahead])]
        for j, start in enumerate(starts):
            mc, gc, tc = pending.pop(0).result() if ahead else transitions(j, start)
            if ahead and j + ahead < len(starts):
                pending.append(pool.submit(transitions, j + ahead, starts[j + ahead]))
            # y_{i+1} = M_i y_i + Gd_i written over Gd_i: two NumPy calls per epoch, and
            # the chunk's states are y = gc afterwards (outputs taken in one batched call)
            for i in range(mc.shape[0]):
                np.matmul(mc[i], y, out=buf)
                y = np.add(buf, gc[i], out=gc[i])
            rows_out = states[start + 1:start + 1 + mc.shape[0]]
            if tc is None:
                rows_out[...] = gc[:, :, :rows]
            else:
                np.matmul(tc, gc, out=rows_out)                       # = _to_outputs(y)
            if bar is not None:
                bar.update(mc.shape[0])
    if bar is not None:
        bar.close()
    options = {"alignment": alignment, "step": step, "equations": equations}
    if omit:
        options["omit_terms"] = sorted(omit)
    return [Maps(t.time - t.time[0], states[: t.n, k], model, t.name, dict(options))
            for k, t in enumerate(trajs)]

"""Per-epoch error maps F_i, N_i of the linear INS error equations (paper 1.2–2.5)."""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from . import attitude, earth
from .errormodel import ErrorModel
from .errors import InputError
from .trajectory import Trajectory, require_rest


def dimensionless(F: np.ndarray, model: ErrorModel) -> np.ndarray:
    """N = F D⁻¹ / R* (paper 3.2): position maps (…, r, m) in metres per SI unit → the
    dimensionless maps of κ = D z (paper 3.1)."""
    return F / (earth.R_STAR * model.scale)


@dataclass(eq=False)
class Maps:
    """Maps of one trajectory.

    ``t`` (n,) s from the trajectory's first epoch; ``F`` (n, 2, m) position error per SI
    unit of z [m per unit], model-frame axes 1, 2 (paper 2.5); ``N`` (n, 2, m) = F D⁻¹ / R*
    (dimensionless, paper 3.2); ``V`` (n, 2, m) velocity error (computed − true, model axes)
    [m/s per unit]; ``A`` (n, 3, m) attitude errors (α₁, α₂, β₃) [rad per unit].
    ``states`` (n, r, m) holds rows of y = (Δr₁, Δr₂, δV₁, δV₂, α₁, α₂, β₃) (r = 7, or 2
    when only positions were kept); F, V, A are views/derived from it. ``v_model`` (n, 3)
    is V' and ``convergence`` (n, 2) the row c with φ₃ = β₃ + c·Δr, the azimuth error of
    the computed frame (meridian convergence of a position error: tg φ Δr_E / (R_E + h)).
    """

    t: np.ndarray
    states: np.ndarray
    v_model: np.ndarray
    convergence: np.ndarray
    model: ErrorModel
    trajectory: str = "trajectory"
    options: dict = field(default_factory=dict)

    @property
    def F(self) -> np.ndarray:
        return self.states[:, 0:2, :]

    @property
    def N(self) -> np.ndarray:
        return dimensionless(self.F, self.model)

    def _full(self, what: str) -> None:
        if self.states.shape[1] < 7:
            raise InputError(f"maps of '{self.trajectory}' were built with outputs='position'; "
                             f"{what} maps need outputs='all'")

    @property
    def V(self) -> np.ndarray:
        """Velocity error ΔV = δV + φ₃ × V' (computed − true, model axes), (n, 2, m)."""
        self._full("velocity")
        y, v = self.states, self.v_model
        phi3 = y[:, 6] + np.einsum("nr,nrm->nm", self.convergence, y[:, 0:2])
        return np.stack([y[:, 2] + v[:, 1, None] * phi3,
                         y[:, 3] - v[:, 0, None] * phi3], axis=1)

    @property
    def A(self) -> np.ndarray:
        self._full("attitude")
        return self.states[:, 4:7, :]

    @property
    def params(self) -> tuple[str, ...]:
        return self.model.names

    @property
    def n(self) -> int:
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

    @property
    def N(self) -> np.ndarray:
        return dimensionless(self.F, self.model)

    @property
    def m(self) -> int:
        return self.model.m

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @classmethod
    def stack(cls, maps: Sequence[Maps], horizon_s: float | None = None,
              stride_s: float | None = None) -> MapSet:
        """Stack per-trajectory maps, keeping epochs 0 < t <= horizon on a stride grid."""
        ts, trs, fs, vs, as_ = [], [], [], [], []
        for k, mp in enumerate(maps):
            keep = np.ones(mp.t.shape, bool)
            if horizon_s is not None:
                keep &= mp.t <= horizon_s + 1e-9
            if stride_s is not None and stride_s > 0:
                phase = np.mod(mp.t + 1e-6, stride_s)
                keep &= phase < 2e-6 + 1e-9 * stride_s
            ts.append(mp.t[keep])
            trs.append(np.full(int(keep.sum()), k))
            fs.append(mp.F[keep])
            full = mp.states.shape[1] == 7
            vs.append(mp.V[keep] if full else np.full((int(keep.sum()), 2, mp.model.m), np.nan))
            as_.append(mp.A[keep] if full else np.full((int(keep.sum()), 3, mp.model.m), np.nan))
        return cls(np.concatenate(ts), np.concatenate(trs), np.concatenate(fs),
                   np.concatenate(vs), np.concatenate(as_), maps[0].model,
                   tuple(mp.trajectory for mp in maps))


#: State of the horizontal error equations (paper 2.1): y = (Δr₁, Δr₂, δV₁, δV₂, α₁, α₂, β₃).
STATE = ("dr_1", "dr_2", "dV_1", "dV_2", "alpha_1", "alpha_2", "beta_3")
STEPS = ("heun", "euler")
EQUATIONS = ("corrected", "printed")
ALIGNMENTS = ("ground", "none")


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
    """Per-epoch quantities of the error equations (n leading): C', V', u', ω', g,
    model-axis curvatures k₁ = 1/R₁, k₂ = 1/R₂, and the sensor signals."""
    eps = traj.wander()
    c = traj.c_body_to_model() if equations == "corrected" else _printed_c(traj)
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


def _matrices(kin: dict[str, np.ndarray], equations: str) -> tuple[np.ndarray, np.ndarray]:
    """A (..., 7, 7) and the sensor-channel forcing S (..., 7, 6) from kinematics with any
    leading shape: ẏ = A y + S (Δf_z, ν_z). G = S J with the sparse sensor Jacobian J, so
    column k of G is S[:, channel_k] · signal_k (:func:`_sensor_columns`)."""
    c, v, u, w, g, k1, k2 = (kin[k] for k in ("c", "v", "u", "w", "g", "k1", "k2"))
    a = np.zeros(g.shape + (7, 7))
    a[..., 0, 2] = 1.0
    a[..., 0, 6] = v[..., 1]
    a[..., 1, 3] = 1.0
    a[..., 1, 6] = -v[..., 0]
    a[..., 2, 5] = -g
    a[..., 2, 3] = 2.0 * u[..., 2]
    a[..., 3, 4] = g
    a[..., 3, 2] = -2.0 * u[..., 2]
    a[..., 4, 3] = -k2
    a[..., 4, 0] = -u[..., 2] * k1
    a[..., 4, 5] = w[..., 2]
    a[..., 4, 6] = -u[..., 1]
    a[..., 5, 2] = k1
    a[..., 5, 1] = -u[..., 2] * k2
    a[..., 5, 4] = -w[..., 2]
    a[..., 5, 6] = u[..., 0]
    a[..., 6, 0] = w[..., 0] * k1
    a[..., 6, 1] = w[..., 1] * k2
    a[..., 6, 4] = w[..., 1]
    a[..., 6, 5] = -w[..., 0]
    sign = 1.0 if equations == "corrected" else -1.0  # misprint E2
    s = np.zeros(g.shape + (7, 6))
    # accelerometer channels: Δf = C' Δf_z enters δV̇₁, δV̇₂
    s[..., 2, 0:3] = c[..., 0, :]
    s[..., 3, 0:3] = c[..., 1, :]
    # gyro channels: ν = −C' ν_z enters α̇, β̇ and, through ν₃, δV̇ (E2)
    s[..., 4:7, 3:6] = -c
    s[..., 2, 3:6] = sign * v[..., 1, None] * c[..., 2, :]
    s[..., 3, 3:6] = -sign * v[..., 0, None] * c[..., 2, :]
    return a, s


def _forcing(s: np.ndarray, channel: np.ndarray, signal: np.ndarray) -> np.ndarray:
    """G (..., 7, m) = S[:, channel] · signal."""
    out = np.take(s, channel, axis=-1)
    out *= signal[..., None, :]
    return out


def system_matrices(traj: Trajectory, model: ErrorModel, equations: str = "corrected"
                    ) -> tuple[np.ndarray, np.ndarray]:
    """A (n, 7, 7) and G (n, 7, m) of ẏ = A y + G z along the trajectory (paper 1.2).

    y = (Δr₁, Δr₂, δV₁, δV₂, α₁, α₂, β₃); ``equations='corrected'`` is the verified model
    (NOTES §3): δV̇₁ = −g α₂ + 2u'₃ δV₂ − V'₂ ν₃ + Δf₁, δV̇₂ = g α₁ − 2u'₃ δV₁ + V'₁ ν₃ + Δf₂,
    ν = −C'ν_z, Δf = C'Δf_z; ``'printed'`` reproduces (1.2) as printed (E1, E2).
    """
    kin = _kinematics(traj, equations)
    a, s = _matrices(kin, equations)
    channel, signal = _sensor_columns(model, kin["f_body"], kin["omega_body"])
    return a, _forcing(s, channel, signal)


def initial_state(traj: Trajectory, model: ErrorModel, alignment: str = "ground",
                  equations: str = "corrected") -> np.ndarray:
    """y₀ = B z (7, m): alignment errors (paper 1.4) plus initial-attitude parameters.

    ``ground``: self-alignment at rest with the *total* sensor errors at t = 0 (E4):
    α₁ = −Δf₂/g, α₂ = Δf₁/g, β₃ = ν₁/(u cos φ) + Δf₁ tg φ / g with ν = −C'ν_z (E3).
    ``printed``: biases only and the printed sign of the gyro entries.
    ``none``: perfect initial attitude.
    """
    b = np.zeros((7, model.m))
    b[4:7] = model.initial_attitude_columns()
    if alignment == "none":
        return b
    if alignment != "ground":
        raise InputError(f"unknown alignment '{alignment}' (use one of: {', '.join(ALIGNMENTS)})")
    require_rest(traj)
    first = traj._take(slice(0, 1))
    c = first.c_body_to_model()[0] if equations == "corrected" else _printed_c(first)[0]
    jf, jw = model.sensor_jacobians(traj.f_body[:1], traj.omega_body[:1])
    jf, jw = jf[0], jw[0]
    if equations == "printed":
        bias = np.array([p.source == "one" for p in model.params], dtype=float)
        jf, jw = jf * bias, jw * bias
    df = c @ jf
    nu = -(c @ jw)
    g = float(earth.gravity(traj.lat[0], traj.alt[0]))
    u_h = earth.RATE * np.cos(traj.lat[0])
    gyro_sign = 1.0 if equations == "corrected" else -1.0  # misprint E3
    b[4] += -df[1] / g
    b[5] += df[0] / g
    b[6] += gyro_sign * nu[0] / u_h + df[0] * np.tan(traj.lat[0]) / g
    return b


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


def _validate_options(alignment: str, step: str, equations: str) -> None:
    if alignment not in ALIGNMENTS:
        raise InputError(f"unknown alignment '{alignment}' (use one of: {', '.join(ALIGNMENTS)})")
    if step not in STEPS:
        raise InputError(f"unknown step '{step}' (use one of: {', '.join(STEPS)})")
    if equations not in EQUATIONS:
        raise InputError(f"unknown equations '{equations}' (use one of: {', '.join(EQUATIONS)})")


def compute_maps(traj: Trajectory, model: ErrorModel, alignment: str = "ground",
                 step: str = "heun", equations: str = "corrected", outputs: str = "all") -> Maps:
    """Maps of one trajectory (see :func:`compute_maps_many`)."""
    return compute_maps_many([traj], model, alignment, step, equations, outputs=outputs)[0]


def _stacked_kinematics(trajs: Sequence[Trajectory], equations: str
                        ) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Kinematics of all trajectories, (n_max, K, ...), padded by repeating the last epoch;
    and the steps dt (n_max − 1, K), zero on padding (so M = I, Gd = 0 there)."""
    n_max = max(t.n for t in trajs)
    with ThreadPoolExecutor(max_workers=2) as pool:
        kins = list(pool.map(lambda t: _kinematics(t, equations), trajs))
    stacked = {}
    for key in kins[0]:
        arr = np.empty((n_max, len(trajs)) + kins[0][key].shape[1:])
        for k, kin in enumerate(kins):
            n = kin[key].shape[0]
            arr[:n, k] = kin[key]
            arr[n:, k] = kin[key][-1]
        stacked[key] = arr
    dt = np.zeros((n_max - 1, len(trajs)))
    for k, t in enumerate(trajs):
        dt[: t.n - 1, k] = np.diff(t.time)
    return stacked, dt


def compute_maps_many(trajs: Sequence[Trajectory], model: ErrorModel, alignment: str = "ground",
                      step: str = "heun", equations: str = "corrected",
                      chunk: int = 256, progress: bool = False, outputs: str = "all"
                      ) -> list[Maps]:
    """Per-epoch maps F_i (paper 2.5), velocity and attitude maps for many trajectories.

    The recursion y_{i+1} = M_i y_i + Gd_i z, y₀ = B z (paper 2.2–2.4) runs once over epochs
    with all K trajectories stacked (padded to the longest; M = I on padding), so the Python
    loop is over epochs only and each step is one batched (K, 7, 7) @ (K, 7, m) product; the
    matrices are built vectorised over (epochs of a chunk) × trajectories.
    ``step='heun'`` (default) is the second-order trapezoidal transition
    M = I + h(A_i + A_{i+1})/2 + h² A_{i+1} A_i / 2; ``'euler'`` is the paper's (2.2).
    ``outputs='position'`` keeps only Δr (2/7 of the memory), ``'all'`` keeps y entirely.
    """
    _validate_options(alignment, step, equations)
    if not trajs:
        raise InputError("no trajectories given")
    if outputs not in ("all", "position"):
        raise InputError(f"unknown outputs '{outputs}' (use 'all' or 'position')")
    k_traj, m = len(trajs), model.m
    y = np.stack([initial_state(t, model, alignment, equations) for t in trajs])  # (K,7,m)
    kin, dt = _stacked_kinematics(trajs, equations)
    n_max = dt.shape[0] + 1
    rows = 7 if outputs == "all" else 2
    states = np.empty((n_max, k_traj, rows, m))    # y_i (rows kept) for every epoch, trajectory
    states[0] = y[:, :rows]
    buf = np.empty_like(y)
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=n_max - 1, desc="maps", unit="epoch", leave=False)
    def transitions(start: int) -> tuple[np.ndarray, np.ndarray]:
        stop = min(n_max - 1, start + chunk)
        part = {key: val[start:stop + 1] for key, val in kin.items()}
        a, s = _matrices(part, equations)
        channel, signal = _sensor_columns(model, part["f_body"], part["omega_body"])
        return _discrete(a, s, channel, signal, dt[start:stop], step)

    # the transitions of the next chunk are built in a second thread (NumPy releases the
    # GIL in the array work) while this one runs the recursion over the current chunk
    starts = list(range(0, n_max - 1, chunk))
    with ThreadPoolExecutor(max_workers=1) as pool:
        pending = pool.submit(transitions, starts[0]) if starts else None
        for j, start in enumerate(starts):
            mc, gc = pending.result()
            if j + 1 < len(starts):
                pending = pool.submit(transitions, starts[j + 1])
            for i in range(mc.shape[0]):
                np.matmul(mc[i], y, out=buf)
                np.add(buf, gc[i], out=y)
                states[start + i + 1] = y[:, :rows]
            if bar is not None:
                bar.update(mc.shape[0])
    if bar is not None:
        bar.close()
    return [Maps(t.time - t.time[0], states[: t.n, k], kin["v"][: t.n, k],
                 kin["conv"][: t.n, k], model, t.name,
                 {"alignment": alignment, "step": step, "equations": equations})
            for k, t in enumerate(trajs)]

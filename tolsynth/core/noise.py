"""Random sensor errors: the noise model, its discretisation and sample paths.

The covariance maps P_i built from it are in :mod:`tolsynth.core.covariance`.

Noise model (per sensor axis, body axes x, y, z; the same on all three axes unless given
per axis), SI inside:

* gyro angle random walk (ARW): white rate noise of density N_g [rad/√s] (q = N_g² rad²/s);
* accelerometer velocity random walk (VRW): white acceleration noise N_a [m/s/√s];
* bias instability of both: first-order Gauss–Markov b with standard deviation σ and
  correlation time τ, ḃ = −b/τ + w, stationary at the start (E b² = σ² at every time).

Discretisation (the one the INS of :mod:`tolsynth.sim.ins` flies with ``noise=``): every
random error is held constant over each integration interval [t_k, t_{k+1}] (zero-order
hold), white noise with variance q/Δt_k per interval (so that its integral has variance
q Δt_k, exactly as the continuous process), a Gauss–Markov bias as the exact AR(1)
b_{k+1} = e^{−Δt/τ} b_k + w_k, var w_k = σ²(1 − e^{−2Δt/τ}). A random error held over an
interval enters the error state exactly as a constant bias of that interval does, so the
covariance recursion uses the SAME transitions (M_k, Gd_k) as the constant-error maps F_i
(:func:`tolsynth.core.maps.compute_maps_many`, state x = (δr_E, δr_N, δV_E, δV_N, φ_E, φ_N,
φ_U)), with Gd_k the columns of the six bias parameters (ν⁰, Δf⁰)::

    white (channel c):   P_{k+1} = M_k P_k M_kᵀ + (q/Δt_k) g_k g_kᵀ,         g_k = Gd_k e_c
    Gauss–Markov:        P_{k+1} = M P Mᵀ + M C g ᵀ + g (M C)ᵀ + σ² g gᵀ,
                         C_{k+1} = e^{−Δt/τ} (M_k C_k + σ² g_k),               C = E[x b]

This is exact for the zero-order-hold process; against continuous white noise the
difference is O((‖A‖Δt)²) relative (measured in ``tests/test_noise.py``).

Decomposition: the recursion is linear in the noise variances, so P_i = Σ_j q_j P_ij with
one component j per (source, axis) — 12 components, :data:`COMPONENTS` — each propagated
with unit variance; q_j = N² (white) or σ² (Gauss–Markov).

Ground self-alignment with noise: the INS averages its sensors over an alignment period
T_a at rest *before* t = 0 (``alignment_s``, default 300 s) and aligns by TRIAD on the
averages. A constant error averages to itself (the constant-error alignment of
:func:`tolsynth.core.maps.initial_state` is unchanged); the average of white noise has
variance q/T_a and is independent of the noise after t = 0; the average b̄ of a
Gauss–Markov bias over the N = T_a/Δt₀ intervals before t = 0 has (exact for the AR(1),
φ = e^{−Δt₀/τ}) var b̄ = σ²/N² [N + 2 Σ_{d=1}^{N−1} (N − d) φ^d] and
cov(b̄, b₀) = σ²/N Σ_{j=1}^{N} φ^j with the bias b₀ of the first interval after t = 0.
So φ(0) = T (ā, ḡ), T the linearised TRIAD of the bias columns. ``alignment = "none"``
starts from the true attitude (P₀ = 0).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tolsynth.core import units
from tolsynth.errors import ProblemError, UnitError

#: Noise sources (the [noise] keys), in the order of :data:`COMPONENTS`.
SOURCES = ("gyro_arw", "accel_vrw", "gyro_bias_instability", "accel_bias_instability")
#: Sensor channel of each source's axis 1 (0–2 accelerometers, 3–5 gyros, as the maps).
_CHANNEL0 = {"gyro_arw": 3, "accel_vrw": 0, "gyro_bias_instability": 3,
             "accel_bias_instability": 0}
#: Components j of the decomposition P_i = Σ_j q_j P_ij: (source, axis 1..3).
COMPONENTS = tuple(f"{s}_{a}" for s in SOURCES for a in (1, 2, 3))
#: Units of q_j (the variance weights) per source, SI.
Q_UNITS = {"gyro_arw": "rad^2/s", "accel_vrw": "m^2/s^3", "gyro_bias_instability": "rad^2/s^2",
           "accel_bias_instability": "m^2/s^4"}
#: Navigation display unit of each source's σ_j = √q_j.
DISPLAY = {"gyro_arw": ("deg/sqrt(h)", "arw"), "accel_vrw": ("m/s/sqrt(h)", "vrw"),
           "gyro_bias_instability": ("deg/h", "rate"),
           "accel_bias_instability": ("ug", "acceleration")}
#: Default alignment period [s] at rest before t = 0 (ground self-alignment).
DEFAULT_ALIGNMENT_S = 300.0
#: Largest plausible density/σ (SI) per source: beyond this it is a typo, not a sensor.
_MAX_SI = {"gyro_arw": 1.0, "accel_vrw": 10.0, "gyro_bias_instability": 1.0,
           "accel_bias_instability": 100.0}


@dataclass(frozen=True)
class NoiseModel:
    """Random sensor errors per body axis (SI).

    Attributes
    ----------
    gyro_arw
        Gyro angle random walk density per axis x, y, z, shape (3,), in rad/√s.
    accel_vrw
        Accelerometer velocity random walk density, shape (3,), in m/s/√s.
    gyro_bi_sigma
        Gyro bias instability (Gauss–Markov) standard deviation, shape (3,), in rad/s.
    gyro_bi_tau
        Its correlation time, shape (3,), in s (default 3600 s).
    accel_bi_sigma
        Accelerometer bias instability standard deviation, shape (3,), in m/s².
    accel_bi_tau
        Its correlation time, shape (3,), in s (default 3600 s).
    alignment_s
        The averaging period of ground self-alignment at rest before t = 0, in s.
    """

    gyro_arw: np.ndarray = field(default_factory=lambda: np.zeros(3))
    accel_vrw: np.ndarray = field(default_factory=lambda: np.zeros(3))
    gyro_bi_sigma: np.ndarray = field(default_factory=lambda: np.zeros(3))
    gyro_bi_tau: np.ndarray = field(default_factory=lambda: np.full(3, 3600.0))
    accel_bi_sigma: np.ndarray = field(default_factory=lambda: np.zeros(3))
    accel_bi_tau: np.ndarray = field(default_factory=lambda: np.full(3, 3600.0))
    alignment_s: float = DEFAULT_ALIGNMENT_S

    @property
    def sigma(self) -> np.ndarray:
        """σ_j (12,) of :data:`COMPONENTS`: densities (white) and σ (Gauss–Markov), SI."""
        return np.concatenate([self.gyro_arw, self.accel_vrw, self.gyro_bi_sigma,
                               self.accel_bi_sigma]).astype(float)

    @property
    def q(self) -> np.ndarray:
        """Variance weights q_j = σ_j² (12,) of :data:`COMPONENTS` (units :data:`Q_UNITS`)."""
        return self.sigma ** 2

    @property
    def tau(self) -> np.ndarray:
        """Correlation times (12,) [s]: inf for the white components."""
        return np.concatenate([np.full(6, np.inf), self.gyro_bi_tau, self.accel_bi_tau])

    @property
    def channels(self) -> np.ndarray:
        """Sensor channel (12,) of each component (0–2 accelerometer, 3–5 gyro axes)."""
        return np.array([_CHANNEL0[s] + a for s in SOURCES for a in range(3)])

    @property
    def markov(self) -> np.ndarray:
        """True (12,) for the Gauss–Markov components."""
        return np.isfinite(self.tau)

    def with_sigma(self, sigma: np.ndarray) -> NoiseModel:
        """The same model with the σ_j replaced (correlation times and alignment kept).

        Parameters
        ----------
        sigma
            New σ_j of :data:`COMPONENTS`, shape (12,), SI (as :attr:`sigma`).

        Returns
        -------
        NoiseModel
            A new model.
        """
        s = np.asarray(sigma, float)
        return NoiseModel(s[0:3], s[3:6], s[6:9], self.gyro_bi_tau, s[9:12],
                          self.accel_bi_tau, self.alignment_s)


def _per_axis(value: Any, dimension: str, where: str) -> np.ndarray:
    """"value unit" or a list of 3 of them → (3,) SI, each ≥ 0."""
    items = value if isinstance(value, list) else [value] * 3
    if len(items) != 3:
        raise ProblemError(f"{where}: give one value or a list of 3 (axes x, y, z), "
                           f"got {len(items)}")
    out = np.empty(3)
    for k, item in enumerate(items):
        try:
            out[k] = units.parse_quantity(item, dimension, where=where)
        except UnitError as exc:
            raise ProblemError(str(exc)) from None
        if out[k] < 0:
            raise ProblemError(f"{where}: must be >= 0, got {item!r}")
    return out


def _tau(value: Any, where: str) -> np.ndarray:
    items = value if isinstance(value, list) else [value] * 3
    if len(items) != 3:
        raise ProblemError(f"{where}: give one value or a list of 3 (axes x, y, z)")
    out = np.empty(3)
    for k, item in enumerate(items):
        if isinstance(item, str):
            try:
                item = units.parse_time(item, where=where)
            except UnitError as exc:
                raise ProblemError(str(exc)) from None
        if isinstance(item, bool) or not isinstance(item, int | float) or not (
                np.isfinite(item) and item > 0):
            raise ProblemError(f"{where}: must be a correlation time > 0 [s], got {item!r}")
        out[k] = float(item)
    return out


#: Keys of the [noise] table.
KEYS = ("gyro_arw", "accel_vrw", "gyro_bias_instability", "accel_bias_instability",
        "alignment_s")


def parse_noise(table: Mapping[str, Any], where: str) -> NoiseModel:
    """The [noise] table → :class:`NoiseModel`.

    Parameters
    ----------
    table
        The parsed [noise] table: keys of :data:`KEYS`, values "value unit" strings (or a
        list of 3, one per axis); bias instabilities as ``{sigma = ..., tau_s = ...}``.
    where
        Prefix of error messages, e.g. ``"problems/x.toml: [noise]"``.

    Returns
    -------
    NoiseModel
        The model, SI.

    Raises
    ------
    ProblemError
        One line naming the key and the unit: unknown key, bad unit, negative or
        implausibly large value, or every value zero.
    """
    for key in table:
        if key not in KEYS:
            raise ProblemError(f"{where} {key}: unknown key (allowed: {', '.join(KEYS)})")
    kw: dict[str, Any] = {}
    for key, dim, attr in (("gyro_arw", "arw", "gyro_arw"), ("accel_vrw", "vrw", "accel_vrw")):
        if key in table:
            kw[attr] = _per_axis(table[key], dim, f"{where} {key}")
    for key, dim, pre in (("gyro_bias_instability", "rate", "gyro_bi"),
                          ("accel_bias_instability", "acceleration", "accel_bi")):
        if key not in table:
            continue
        t = table[key]
        if not isinstance(t, dict) or set(t) - {"sigma", "tau_s"} or "sigma" not in t \
                or "tau_s" not in t:
            raise ProblemError(f"{where} {key}: must be a table {{sigma = \"value unit\", "
                               f"tau_s = seconds}}, got {t!r}")
        kw[f"{pre}_sigma"] = _per_axis(t["sigma"], dim, f"{where} {key}.sigma")
        kw[f"{pre}_tau"] = _tau(t["tau_s"], f"{where} {key}.tau_s")
    if "alignment_s" in table:
        kw["alignment_s"] = float(_tau(table["alignment_s"], f"{where} alignment_s")[0])
    model = NoiseModel(**kw)
    for j, s in enumerate(model.sigma):
        src = SOURCES[j // 3]
        if s > _MAX_SI[src]:
            raise ProblemError(f"{where} {src}: {s:g} SI is implausibly large for a sensor "
                               f"(limit {_MAX_SI[src]:g} SI)")
    if not np.any(model.sigma > 0):
        raise ProblemError(f"{where}: every noise value is zero (give at least one of "
                           f"{', '.join(SOURCES)})")
    return model


# ----------------------------------------------------------------------------- alignment

def gm_average_moments(phi: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Moments of the mean b̄ of N AR(1) samples b_{−N} … b_{−1} and the next sample b₀.

    Unit stationary variance, b_{k+1} = φ b_k + w. Exact:
    var b̄ = (N + 2 Σ_{d<N} (N − d) φ^d)/N², cov(b̄, b₀) = Σ_{j=1}^{N} φ^j / N.

    Parameters
    ----------
    phi
        AR(1) coefficients φ = e^{−Δt/τ}, any shape (...,), dimensionless.
    n
        Number N of samples averaged (≥ 1).

    Returns
    -------
    var, cov : np.ndarray
        var b̄ and cov(b̄, b₀), each of the shape (...,) of ``phi``, per unit variance.
    """
    phi = np.asarray(phi, float)
    one = np.abs(1.0 - phi) < 1e-12
    om = np.where(one, 1.0, 1.0 - phi)
    pn = phi ** n
    s1 = np.where(one, float(n), phi * (1.0 - pn) / om)                       # Σ_{1..N} φ^j
    s2 = np.where(one, n * (n - 1) / 2.0, phi * (n * om - (1.0 - pn)) / om**2)  # Σ (N−d) φ^d
    return (n + 2.0 * s2) / n**2, s1 / n


# ----------------------------------------------------------------------------- sampling

@dataclass(eq=False)
class SensorNoise:
    """One sample path of the random sensor errors for K runs (body axes, SI).

    Attributes
    ----------
    accel
        Accelerometer errors held over each interval from t_k to t_{k+1} (zero-order
        hold), shape (K, n − 1, 3), in m/s².
    gyro
        Gyro errors, likewise, shape (K, n − 1, 3), in rad/s.
    accel_align
        Average accelerometer error over the alignment period before t = 0, shape (K, 3),
        in m/s².
    gyro_align
        Average gyro error over the alignment period, shape (K, 3), in rad/s.
    """

    accel: np.ndarray
    gyro: np.ndarray
    accel_align: np.ndarray
    gyro_align: np.ndarray


def sample_noise(noise: NoiseModel, time: np.ndarray, k_runs: int, rng: np.random.Generator
                 ) -> SensorNoise:
    """Sample path(s) of the noise model on the intervals of ``time`` for K runs.

    White noise: independent N(0, q/Δt_k) per interval. Gauss–Markov: the AR(1) started
    stationary at −T_a, stepped with Δt₀ over the alignment period and with Δt_k after t = 0.
    The alignment averages are those of the N = round(T_a/Δt₀) intervals before t = 0.

    Parameters
    ----------
    noise
        The noise model (SI).
    time
        Sample times, shape (n,), in s, increasing.
    k_runs
        Number K of independent runs.
    rng
        Random generator (the only source of randomness).

    Returns
    -------
    SensorNoise
        Errors of shape (K, n − 1, 3) per interval and (K, 3) alignment averages, SI.
    """
    time = np.asarray(time, float)
    dt = np.diff(time)
    dt0 = float(dt[0])
    n_al = max(1, int(round(noise.alignment_s / dt0)))
    q_w = np.concatenate([noise.accel_vrw, noise.gyro_arw]) ** 2             # (6,)
    sig = np.concatenate([noise.accel_bi_sigma, noise.gyro_bi_sigma])         # (6,)
    tau = np.concatenate([noise.accel_bi_tau, noise.gyro_bi_tau])
    all_dt = np.concatenate([np.full(n_al, dt0), dt])                        # (N + n − 1,)
    white = rng.standard_normal((k_runs, all_dt.size, 6)) * np.sqrt(q_w / all_dt[:, None])
    phi = np.exp(-all_dt[:, None] / tau[None, :])                            # (N + n − 1, 6)
    drive = rng.standard_normal((k_runs, all_dt.size, 6)) * sig * np.sqrt(1.0 - phi**2)
    b = np.empty((k_runs, all_dt.size, 6))
    b[:, 0] = rng.standard_normal((k_runs, 6)) * sig
    for k in range(1, all_dt.size):
        b[:, k] = phi[k - 1] * b[:, k - 1] + drive[:, k - 1]
    total = white + b
    align = total[:, :n_al].mean(axis=1)
    nav = total[:, n_al:]
    return SensorNoise(nav[..., 0:3], nav[..., 3:6], align[:, 0:3], align[:, 3:6])


def confidence_factor(p: float) -> float:
    """c_p = √(−2 ln(1 − p)): P(‖u‖ ≤ c_p) = p for u ~ N(0, I₂) (‖u‖² is χ²₂).

    Parameters
    ----------
    p
        Probability, 0 ≤ p < 1.

    Returns
    -------
    float
        The radius c_p in standard deviations.
    """
    return float(np.sqrt(-2.0 * np.log1p(-p)))

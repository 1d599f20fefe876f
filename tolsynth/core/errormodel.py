"""Instrument-error models: named constant parameters, groups, display units (paper eq. 1.1).

    Δf_z = Δf⁰ + Γ f'_z,     ν_z = ν⁰ + Θ ω'_z

with Γ filled as in (1.1) (Γ₁₂ = Γ₁₃ = Γ₃₂ = 0). A model is an ordered list of
:class:`Parameter`; the parameter vector z (SI) is linear in the sensor errors, so a model
is fully described by the Jacobians ``dΔf_z/dz`` and ``dν_z/dz`` along a trajectory,
shape ``(n_epochs, 3, m)`` each (:meth:`ErrorModel.sensor_jacobians`).

Models: ``standard21`` (paper), ``gyro_drifts`` (3 drifts, paper §4), ``biases`` (6),
``standard21+gsens`` (24: an extension with g-sensitive gyro drift ν_z,i += K_i f_z,i),
any list of parameter names, and the initial attitude errors ``alpha0_1, alpha0_2,
beta0_3`` (extra constant parameters that enter the initial navigation errors directly).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from tolsynth.core import earth, units
from tolsynth.errors import InputError

#: Initial alignment of the INS: "ground" (self-aligned at rest from its own corrupted
#: sensors, correction E4 of the paper's equations) or "none" (initial errors zero). Used by the maps and the INS.
ALIGNMENTS = ("ground", "none")


@dataclass(frozen=True)
class Parameter:
    """One constant instrument-error parameter.

    Attributes
    ----------
    name
        Catalogue name, e.g. ``'nu0_1'``, ``'Gamma_21'``.
    group
        Group name (a problem-file key of :data:`GROUPS`), e.g. ``'nu0'``.
    dimension
        Physical dimension, a key of :data:`tolsynth.core.units.SCALE`: ``'rate'``,
        ``'acceleration'``, ``'ratio'``, ``'angle'`` or ``'rate_per_g'``.
    display_unit
        Navigation unit of tables and problem files (``'deg/h'``, ``'ug'``, ``'ppm'``,
        ``'arcsec'``, ``'deg/h/g'``).
    sensor
        ``'acc'``, ``'gyro'`` or ``'initial'``.
    row
        The sensor axis (0..2) it corrupts; for ``'initial'`` the attitude error
        (0: α₁, 1: α₂, 2: β₃).
    source
        ``'one'`` (bias), ``'f'`` (∝ specific force component ``col``), ``'w'`` (∝ angular
        rate component ``col``) or ``'init'`` (initial attitude error ``row``).
    col
        Body axis (0..2) of the specific force or rate it multiplies (0 when unused).
    description
        Plain-words description for tables and reports.
    """

    name: str
    group: str
    dimension: str
    display_unit: str
    sensor: str
    row: int
    source: str
    col: int
    description: str

    @property
    def scale(self) -> float:
        """Dimensionless scale D_jj of paper eq. 3.1 (κ_j = D_jj z_j)."""
        return units.SCALE[self.dimension]

    def to_display(self, value_si: float) -> float:
        """The SI value in this parameter's display (navigation) unit.

        Parameters
        ----------
        value_si
            Value in SI (rad/s, m/s², 1, rad or rad/s per m/s²).

        Returns
        -------
        float
            The value in :attr:`display_unit`.
        """
        return units.from_si(value_si, self.display_unit, self.dimension)


def _standard() -> list[Parameter]:
    p: list[Parameter] = []
    for i in range(3):
        p.append(Parameter(f"nu0_{i + 1}", "nu0", "rate", "deg/h", "gyro", i, "one", 0,
                           f"gyro bias (drift), axis {'xyz'[i]}"))
    for i in range(3):
        p.append(Parameter(f"df0_{i + 1}", "df0", "acceleration", "ug", "acc", i, "one", 0,
                           f"accelerometer bias, axis {'xyz'[i]}"))
    for i, j in [(1, 1), (2, 1), (2, 2), (2, 3), (3, 1), (3, 3)]:
        diag = i == j
        p.append(Parameter(
            f"Gamma_{i}{j}", "Gamma_scale" if diag else "Gamma_misalignment",
            "ratio" if diag else "angle", "ppm" if diag else "arcsec", "acc", i - 1, "f", j - 1,
            "accelerometer scale-factor error" if diag else "accelerometer misalignment"))
    for i in range(1, 4):
        for j in range(1, 4):
            diag = i == j
            p.append(Parameter(
                f"Theta_{i}{j}", "Theta_scale" if diag else "Theta_misalignment",
                "ratio" if diag else "angle", "ppm" if diag else "arcsec", "gyro", i - 1, "w",
                j - 1, "gyro scale-factor error" if diag else "gyro misalignment"))
    return p


def _extra() -> list[Parameter]:
    p = [Parameter(f"Kg_{i + 1}", "gsens", "rate_per_g", "deg/h/g", "gyro", i, "f", i,
                   f"g-sensitive gyro drift, axis {'xyz'[i]}") for i in range(3)]
    for i, nm in enumerate(["alpha0_1", "alpha0_2", "beta0_3"]):
        p.append(Parameter(nm, "attitude0", "angle", "arcsec", "initial", i, "init", 0,
                           ["initial tilt error about axis 1 (East)",
                            "initial tilt error about axis 2 (North)",
                            "initial azimuth error"][i]))
    return p


#: Limits of the linear model's validity per parameter kind (SI): the largest |z_j| at
#: which the second-order (even) part of the nonlinear INS's response stays near 1 % of
#: the first-order part or below on manoeuvring 1-h flights (benchmarks/validity_caps.py
#: measures it: at these values ≤ 0.72 % for drifts, ≤ 0.21 % for accelerometer biases,
#: ≤ 0.37 % for scale factors, ≤ 1.13 % for misalignments). Every solver keeps its results inside
#: them (:meth:`ErrorModel.validity_caps`); a spec beyond them is flagged.
VALIDITY_LIMITS_SI: dict[str, float] = {
    "gyro_bias": np.radians(0.1) / 3600.0,     # 0.1 deg/h
    "gsens": np.radians(0.1) / 3600.0 / 9.80665,  # 0.1 deg/h/g
    "accel_bias": 1e-3 * 9.80665,              # 1 mg
    "scale_factor": 1e-3,                      # 1000 ppm
    "misalignment": 1e-3,                      # 1 mrad ≈ 206″
    "initial_attitude": 1e-3,                  # 1 mrad ≈ 206″
}


def validity_kind(p: Parameter) -> str:
    """The key of :data:`VALIDITY_LIMITS_SI` for a parameter.

    Parameters
    ----------
    p
        A catalogue parameter.

    Returns
    -------
    str
        ``'gyro_bias'``, ``'accel_bias'``, ``'gsens'``, ``'scale_factor'``,
        ``'misalignment'`` or ``'initial_attitude'``.
    """
    if p.sensor == "initial":
        return "initial_attitude"
    if p.source == "one":
        return "gyro_bias" if p.sensor == "gyro" else "accel_bias"
    if p.group == "gsens":
        return "gsens"
    return "scale_factor" if p.row == p.col else "misalignment"


#: All known parameters by name.
CATALOGUE: dict[str, Parameter] = {p.name: p for p in _standard() + _extra()}
STANDARD21: tuple[str, ...] = tuple(p.name for p in _standard())

#: Named models → parameter names.
MODELS: dict[str, tuple[str, ...]] = {
    "standard21": STANDARD21,
    "gyro_drifts": ("nu0_1", "nu0_2", "nu0_3"),
    "biases": ("nu0_1", "nu0_2", "nu0_3", "df0_1", "df0_2", "df0_3"),
    "standard21+gsens": STANDARD21 + ("Kg_1", "Kg_2", "Kg_3"),
    "standard21+attitude0": STANDARD21 + ("alpha0_1", "alpha0_2", "beta0_3"),
}

#: Group names (problem-file keys) → member names (in catalogue order).
GROUPS: dict[str, tuple[str, ...]] = {}
for _p in CATALOGUE.values():
    GROUPS.setdefault(_p.group, ())
    GROUPS[_p.group] = GROUPS[_p.group] + (_p.name,)


def dimensionless(F: np.ndarray, model: ErrorModel) -> np.ndarray:
    """N = F D⁻¹ / R* (paper 3.2): position maps → the dimensionless maps of κ = D z (3.1).

    Parameters
    ----------
    F
        Position maps, shape (..., r, m), in metres per SI unit of each parameter.
    model
        The model of the m columns (gives D).

    Returns
    -------
    np.ndarray
        Dimensionless maps, shape (..., r, m) like ``F``.
    """
    return F / (earth.R_STAR * model.scale)


class ErrorModel:
    """An ordered set of parameters z = (z_1 … z_m), SI units.

    Parameters
    ----------
    names
        Catalogue parameter names, in the order of z; an empty, unknown or repeated name
        raises a one-line InputError.
    label
        The model's name (``'standard21'`` …) or None for an ad-hoc list.

    Attributes
    ----------
    params : tuple of Parameter
        The parameters, in the order of z.
    label
        As given.
    """

    def __init__(self, names: Iterable[str], label: str | None = None) -> None:
        names = list(names)
        if not names:
            raise InputError("error model: no parameters given")
        unknown = [n for n in names if n not in CATALOGUE]
        if unknown:
            raise InputError(f"error model: unknown parameter '{unknown[0]}' (known: "
                             f"{', '.join(CATALOGUE)})")
        if len(set(names)) != len(names):
            dup = next(n for n in names if names.count(n) > 1)
            raise InputError(f"error model: parameter '{dup}' listed twice")
        self.params: tuple[Parameter, ...] = tuple(CATALOGUE[n] for n in names)
        self.label = label

    @classmethod
    def named(cls, spec: str | Sequence[str]) -> ErrorModel:
        """A model by name or by its list of parameter names.

        Parameters
        ----------
        spec
            ``'standard21'``, ``'gyro_drifts'``, ``'biases'``, ``'standard21+gsens'`` … (a key
            of ``MODELS``) or a list of parameter names of the catalogue.

        Returns
        -------
        ErrorModel
            The model; unknown names raise a one-line InputError.
        """
        if isinstance(spec, str):
            if spec not in MODELS:
                raise InputError(f"error model: unknown model '{spec}' (known: "
                                 f"{', '.join(MODELS)}, or a list of parameter names)")
            return cls(MODELS[spec], label=spec)
        return cls(spec)

    def __repr__(self) -> str:
        if self.label:
            return f"ErrorModel.named({self.label!r})"
        return f"ErrorModel({list(self.names)!r})"

    def __len__(self) -> int:
        return len(self.params)

    @property
    def names(self) -> tuple[str, ...]:
        """Parameter names (m,), in the order of z."""
        return tuple(p.name for p in self.params)

    @property
    def m(self) -> int:
        """Number of parameters m."""
        return len(self.params)

    @property
    def scale(self) -> np.ndarray:
        """Diagonal of D (paper eq. 3.1), shape (m,)."""
        return np.array([p.scale for p in self.params])

    def index(self, name: str) -> int:
        """Position of a parameter in z.

        Parameters
        ----------
        name
            Parameter name, e.g. ``'nu0_1'``.

        Returns
        -------
        int
            Its index in z (0 … m − 1); a one-line InputError listing the names if absent.
        """
        try:
            return self.names.index(name)
        except ValueError:
            raise InputError(f"parameter '{name}' is not in the model "
                             f"({', '.join(self.names)})") from None

    def group_members(self, group: str) -> list[int]:
        """Indices of a group's members present in this model (or of a single parameter).

        Parameters
        ----------
        group
            A group name (``'nu0'``, ``'Gamma_scale'`` …) or one parameter name.

        Returns
        -------
        list of int
            Indices into z, in model order.
        """
        if group in self.names:
            return [self.index(group)]
        if group not in GROUPS:
            raise InputError(f"unknown parameter or group '{group}' (groups: "
                             f"{', '.join(GROUPS)})")
        idx = [i for i, n in enumerate(self.names) if n in GROUPS[group]]
        if not idx:
            raise InputError(f"group '{group}' has no member in the model")
        return idx

    def sensor_jacobians(self, f_body: np.ndarray, omega_body: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray]:
        """The sensor-error Jacobians with respect to z.

        Initial-attitude parameters have zero columns here (see :mod:`tolsynth.core.maps`).

        Parameters
        ----------
        f_body
            Specific force in body axes, shape (..., 3), m/s².
        omega_body
            Absolute angular rate in body axes, shape (..., 3), rad/s.

        Returns
        -------
        jf, jw : np.ndarray
            dΔf_z/dz and dν_z/dz, each shape ``f_body.shape[:-1] + (3, m)``, in SI per SI
            unit of z (m/s² and rad/s per unit of each parameter).
        """
        f_body = np.asarray(f_body, dtype=float)
        omega_body = np.asarray(omega_body, dtype=float)
        shape = f_body.shape[:-1] + (3, self.m)
        jf = np.zeros(shape)
        jw = np.zeros(shape)
        for k, p in enumerate(self.params):
            if p.sensor == "initial":
                continue
            target = jf if p.sensor == "acc" else jw
            if p.source == "one":
                target[..., p.row, k] = 1.0
            elif p.source == "f":
                target[..., p.row, k] = f_body[..., p.col]
            elif p.source == "w":
                target[..., p.row, k] = omega_body[..., p.col]
        return jf, jw

    def sensor_errors(self, z: np.ndarray, f_body: np.ndarray, omega_body: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
        """The accelerometer and gyro errors (Δf_z, ν_z) caused by parameter vector(s) z.

        Parameters
        ----------
        z
            Parameters in SI, shape (m,) or (k, m).
        f_body
            Specific force in body axes, shape (..., 3), m/s².
        omega_body
            Absolute angular rate in body axes, shape (..., 3), rad/s.

        Returns
        -------
        df, nu : np.ndarray
            Δf_z (m/s²) and ν_z (rad/s), each shape ``f_body.shape``, or
            (k,) + ``f_body.shape`` for z of shape (k, m).
        """
        jf, jw = self.sensor_jacobians(f_body, omega_body)
        z = np.asarray(z, dtype=float)
        return (np.einsum("...im,km->k...i", jf, np.atleast_2d(z)).reshape(z.shape[:-1] + f_body.shape),
                np.einsum("...im,km->k...i", jw, np.atleast_2d(z)).reshape(z.shape[:-1] + f_body.shape))

    def validity_caps(self) -> np.ndarray:
        """The linear model's validity limit of each parameter (:data:`VALIDITY_LIMITS_SI`).

        Returns
        -------
        np.ndarray
            Shape (m,), SI (rad/s, m/s², 1 or rad).
        """
        return np.array([VALIDITY_LIMITS_SI[validity_kind(p)] for p in self.params])

    def initial_attitude_columns(self) -> np.ndarray:
        """The direct contribution of 'initial' parameters to (α₁, α₂, β₃)(0).

        Returns
        -------
        np.ndarray
            Shape (3, m), rad per rad (ones where a parameter is an initial attitude error).
        """
        b = np.zeros((3, self.m))
        for k, p in enumerate(self.params):
            if p.sensor == "initial":
                b[p.row, k] = 1.0
        return b

    def to_display(self, z_si: np.ndarray) -> np.ndarray:
        """Convert z from SI to each parameter's display unit.

        Parameters
        ----------
        z_si
            Parameters, shape (m,), SI.

        Returns
        -------
        np.ndarray
            Shape (m,), in the display units (deg/h, µg, ppm, arcsec).
        """
        return np.array([p.to_display(v) for p, v in zip(self.params, z_si, strict=True)])

    def from_display(self, z_disp: np.ndarray) -> np.ndarray:
        """Convert z from each parameter's display unit to SI.

        Parameters
        ----------
        z_disp
            Parameters, shape (m,), in the display units (deg/h, µg, ppm, arcsec).

        Returns
        -------
        np.ndarray
            Shape (m,), SI.
        """
        return np.array([units.to_si(v, p.display_unit, p.dimension)
                         for p, v in zip(self.params, z_disp, strict=True)])

"""Flying a trajectory through the nonlinear strapdown INS: :func:`fly`, :func:`fly_many`,
:func:`error_history` and their :class:`FlightResult`.

The sensors are corrupted by :mod:`tolsynth.sim.inssensors`, integrated by
:mod:`tolsynth.sim.insincrements` (default) or :mod:`tolsynth.sim.insrk4`, and the
computed states compared with the true ones (error conventions in
:mod:`tolsynth.sim.ins`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tolsynth.core import attitude, earth
from tolsynth.core.errormodel import ALIGNMENTS, ErrorModel
from tolsynth.core.noise import SensorNoise
from tolsynth.core.trajectory import Trajectory
from tolsynth.errors import InputError
from tolsynth.sim.insincrements import (
    _fly_increments,
    _IncrementInputs,
    _increments_inputs,
    _increments_loop,
)
from tolsynth.sim.insrk4 import _fly_rk4
from tolsynth.sim.inssensors import _as_batch, _setup


@dataclass(eq=False)
class FlightResult:
    """Output of :func:`fly` for K runs over n epochs (SI, radians).

    The computed states of the INS and their errors (computed − true; conventions in
    :mod:`tolsynth.sim.ins`).

    Attributes
    ----------
    time
        Epoch times from the first epoch, shape (n,), in s.
    lat, lon
        Computed latitude and longitude, shape (K, n), in rad.
    alt
        Altitude (aided: the true one), shape (n,), in m.
    v_enu
        Computed velocity, ENU components, shape (K, n, 3), in m/s (V_U aided).
    c_body_to_enu
        Computed attitude, body → computed ENU frame, shape (K, n, 3, 3).
    pos_err_enu
        Horizontal position error (east, north), shape (K, n, 2), in m.
    pos_err
        The same in model-frame axes, shape (K, n, 2), in m.
    circular_error
        Horizontal distance of the computed from the true point, shape (K, n), in m.
    vel_err
        Velocity error ΔV, model-frame axes 1, 2, shape (K, n, 2), in m/s.
    att_err
        The paper's attitude errors (α₁, α₂, β₃), shape (K, n, 3), in rad.
    phi_err
        Total attitude error φ in model-frame axes, shape (K, n, 3), in rad.
    z
        The constant instrument errors of the runs, shape (K, m), SI.
    model
        The error model of z's m columns.
    trajectory
        Name of the flown trajectory.
    options
        The options of the run (``alignment``, ``substeps``, ``interp``).
    """

    time: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    alt: np.ndarray
    v_enu: np.ndarray
    c_body_to_enu: np.ndarray
    pos_err_enu: np.ndarray
    pos_err: np.ndarray
    circular_error: np.ndarray
    vel_err: np.ndarray
    att_err: np.ndarray
    phi_err: np.ndarray
    z: np.ndarray
    model: ErrorModel
    trajectory: str = "trajectory"
    options: dict = field(default_factory=dict)

    @property
    def K(self) -> int:  # noqa: N802 - the paper's/brief's symbol
        """Number of runs K (rows of ``z``)."""
        return int(self.lat.shape[0])

    def euler(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The computed attitude as Euler angles.

        Returns
        -------
        heading, pitch, roll : np.ndarray
            Each of shape (K, n), in rad (heading clockwise from North).
        """
        return attitude.euler_from_body_to_enu(self.c_body_to_enu)


INTERPOLATIONS = ("increments", "cubic", "linear")


def fly(traj: Trajectory, model: ErrorModel, z: np.ndarray, alignment: str = "ground",
        substeps: int = 1, interp: str = "increments", noise: SensorNoise | None = None
        ) -> FlightResult:
    """Fly the trajectory with a strapdown INS whose sensors carry the constant errors z.

    ``noise`` (increments scheme only): random sensor errors of the K runs, a
    :class:`tolsynth.core.noise.SensorNoise` sample (:func:`tolsynth.core.noise.sample_noise`
    with an explicit ``rng``), held constant over each interval (zero-order hold) and
    averaged over the alignment period for ground self-alignment.

    ``z`` SI, shape (m,) or (K, m) (K runs integrated together); the result always has a
    leading K axis. ``interp`` 'increments' (default: exact increments from the trajectory's
    kinematics, :mod:`tolsynth.sim.ins`) or RK4 on 'cubic' / 'linear' interpolation of the IMU
    samples between epochs (see :func:`_interp_weights`) with ``substeps`` RK4 steps per
    epoch interval (ignored by 'increments').
    See :mod:`tolsynth.sim.ins` for the equations and error conventions.

    Parameters
    ----------
    traj
        The flight; its ``f_body``, ``omega_body`` are the true IMU.
    model
        The error model: the m parameters of z.
    z
        Constant instrument errors, SI, shape (m,) or (K, m).
    alignment
        ``'ground'`` (TRIAD self-alignment at rest from the corrupted sensors; the flight
        must start at rest) or ``'none'`` (perfect initial attitude).
    substeps
        RK4 steps per epoch interval of ``'cubic'`` / ``'linear'`` (a positive integer).
    interp
        ``'increments'``, ``'cubic'`` or ``'linear'`` (:data:`INTERPOLATIONS`).
    noise
        Random sensor errors of the K runs (``'increments'`` only), or None.

    Returns
    -------
    FlightResult
        The K runs (K = 1 for z of shape (m,)), every array with a leading K axis.

    Raises
    ------
    InputError
        An unknown ``interp`` or ``alignment``, ``substeps`` < 1, ``z`` not of shape (m,)
        or (K, m), a ``noise`` sample of the wrong shape or with another scheme.
    AlignmentError
        ``'ground'`` for a flight that does not start at rest.
    """
    if interp not in INTERPOLATIONS:
        raise InputError(f"unknown interp '{interp}' (use one of: {', '.join(INTERPOLATIONS)})")
    if alignment not in ALIGNMENTS:
        raise InputError(f"unknown alignment '{alignment}' (use one of: {', '.join(ALIGNMENTS)})")
    if int(substeps) < 1:
        raise InputError(f"substeps must be a positive integer, got {substeps}")
    substeps = int(substeps)
    zb = _as_batch(model, z)
    c_true, c0, df, dw, f_m, w_m = _setup(traj, model, zb, alignment, noise, interp)
    if interp == "increments":
        out_lat, out_lon, out_vh, out_c = _fly_increments(traj, c_true, c0, df, dw, model, zb,
                                                          noise)
    else:
        out_lat, out_lon, out_vh, out_c = _fly_rk4(traj, c0, f_m, w_m, substeps, interp)
    return _finish(traj, model, zb, out_lat, out_lon, out_vh, out_c, c_true,
                   {"alignment": alignment, "substeps": substeps, "interp": interp})


def fly_many(trajs: list[Trajectory], model: ErrorModel, zs: list[np.ndarray],
             alignment: str = "ground") -> list[FlightResult]:
    """:func:`fly` (increments scheme, no noise) of several trajectories, each with its own
    batch of constant instrument errors z, in ONE epoch loop per number of epochs.

    ``zs[t]`` SI, shape (m,) or (K_t, m), the runs of ``trajs[t]``. The trajectories of the
    same number of epochs n are integrated together (their K_1 + K_2 + … runs stacked: the
    Python loop over epochs, which dominates the cost of a few runs, is paid once instead of
    once per trajectory); every run sees only its own trajectory's increments, so each
    result equals ``fly(trajs[t], model, zs[t], alignment)`` exactly (same operations per
    run; tests/test_ins.py).

    Parameters
    ----------
    trajs
        The flights.
    model
        The error model: the m parameters of z.
    zs
        One batch of constant instrument errors per flight, SI, each of shape (m,) or
        (K_t, m).
    alignment
        ``'ground'`` or ``'none'`` (as :func:`fly`).

    Returns
    -------
    list of FlightResult
        One per trajectory, in order, with K_t runs each.

    Raises
    ------
    InputError
        An unknown ``alignment`` or a ``z`` of the wrong shape; its subclass
        :class:`~tolsynth.errors.AlignmentError` for ``'ground'`` and a flight that does not
        start at rest.
    ValueError
        ``zs`` and ``trajs`` of different lengths.
    """
    if alignment not in ALIGNMENTS:
        raise InputError(f"unknown alignment '{alignment}' (use one of: {', '.join(ALIGNMENTS)})")
    if len(zs) != len(trajs):
        raise ValueError(f"fly_many: {len(trajs)} trajectories but {len(zs)} error batches")
    zbs = [_as_batch(model, z) for z in zs]
    setups = [_setup(t, model, zb, alignment, None, "increments")
              for t, zb in zip(trajs, zbs, strict=True)]
    by_n: dict[int, list[int]] = {}
    for k, t in enumerate(trajs):
        by_n.setdefault(t.n, []).append(k)
    results: list[FlightResult | None] = [None] * len(trajs)
    opts = {"alignment": alignment, "substeps": 1, "interp": "increments"}
    for idx in by_n.values():
        parts = []
        for k in idx:
            c_true, c0, df, dw, _, _ = setups[k]
            parts.append(_increments_inputs(trajs[k], c_true, c0, df, dw, model, zbs[k]))
        out = _increments_loop(_IncrementInputs.concatenate(parts))
        start = 0
        for k in idx:
            sl = slice(start, start + zbs[k].shape[0])
            start = sl.stop
            results[k] = _finish(trajs[k], model, zbs[k], out[0][:, sl], out[1][:, sl],
                                 out[2][:, sl], out[3][:, sl], setups[k][0], dict(opts))
    return [r for r in results if r is not None]


def _finish(traj: Trajectory, model: ErrorModel, zb: np.ndarray, out_lat: np.ndarray,
            out_lon: np.ndarray, out_vh: np.ndarray, out_c: np.ndarray, c_true: np.ndarray,
            options: dict) -> FlightResult:
    """The per-epoch states (n, K, …) of the loop as a :class:`FlightResult`."""
    k_runs, n = zb.shape[0], traj.n
    lat_k = out_lat.T.copy()
    lon_k = out_lon.T.copy()
    v_enu = np.concatenate([np.swapaxes(out_vh, 0, 1),
                            np.broadcast_to(traj.v_enu[None, :, 2:3], (k_runs, n, 1))], axis=-1)
    c_k = np.swapaxes(out_c, 0, 1).copy()
    return _result(traj, model, zb, lat_k, lon_k, v_enu, c_k, c_true, options)


def _result(traj: Trajectory, model: ErrorModel, zb: np.ndarray, lat: np.ndarray,
            lon: np.ndarray, v_enu: np.ndarray, c: np.ndarray, c_true: np.ndarray,
            options: dict) -> FlightResult:
    off = earth.horizontal_offset_enu(traj.lat[None], traj.lon[None], traj.alt[None],
                                      lat, lon, traj.alt[None])       # (K, n, 3)
    pos_enu = off[..., :2]
    l2 = traj.enu_to_model()[:, :2, :2]                               # (n, 2, 2)
    pos_model = np.einsum("nij,knj->kni", l2, pos_enu)
    dv = v_enu[..., :2] - traj.v_enu[None, :, :2]
    vel_model = np.einsum("nij,knj->kni", l2, dv)
    m_rel = np.einsum("nij,knlj->knil", c_true, c)                   # C_true C_compᵀ
    anti = 0.5 * (m_rel - np.swapaxes(m_rel, -1, -2))
    phi_enu = np.stack([anti[..., 2, 1], anti[..., 0, 2], anti[..., 1, 0]], axis=-1)
    att_model = np.einsum("nij,knj->kni", traj.enu_to_model(), phi_enu)
    r_east, _ = earth.principal_radii(traj.lat, traj.alt)
    paper = att_model.copy()
    paper[..., 2] -= np.tan(traj.lat) / r_east * pos_enu[..., 0]
    return FlightResult(
        time=traj.time - traj.time[0], lat=lat, lon=lon, alt=traj.alt.copy(), v_enu=v_enu,
        c_body_to_enu=c, pos_err_enu=pos_enu, pos_err=pos_model,
        circular_error=np.linalg.norm(pos_enu, axis=-1), vel_err=vel_model, att_err=paper,
        phi_err=att_model,
        z=zb, model=model, trajectory=traj.name, options=options)


def error_history(traj: Trajectory, model: ErrorModel, z: np.ndarray,
                  alignment: str = "ground", substeps: int = 1, interp: str = "increments",
                  subtract_nominal: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Fly one error combination z and return the circular error over time.

    Parameters
    ----------
    traj
        The flight.
    model
        The error model: the m parameters of z.
    z
        Constant instrument errors, SI, shape (m,) or a batch (K, m).
    alignment, substeps, interp
        As :func:`fly`.
    subtract_nominal
        True (default): fly z = 0 in the same batch and return ||Δr(z) − Δr(0)||, the
        error caused by the instrument errors alone, without the error-free run's own
        drift (round-off with the default 'increments'; km per hour on 1-s manoeuvring
        flights with 'cubic' interpolation of the IMU samples, see
        :mod:`tolsynth.sim.ins`). False: the raw computed − true circular error.

    Returns
    -------
    t : np.ndarray
        Epoch times from the first epoch, shape (n,), in s.
    circular_error : np.ndarray
        Horizontal position error, shape (n,) for z of shape (m,), (K, n) for a batch, in m.

    Raises
    ------
    InputError
        As :func:`fly`.
    """
    zb = _as_batch(model, z)
    if subtract_nominal:
        res = fly(traj, model, np.vstack([zb, np.zeros(model.m)]), alignment, substeps, interp)
        ce = np.linalg.norm(res.pos_err_enu[:-1] - res.pos_err_enu[-1:], axis=-1)
    else:
        ce = fly(traj, model, zb, alignment, substeps, interp).circular_error
    return traj.time - traj.time[0], (ce[0] if np.ndim(z) == 1 else ce)

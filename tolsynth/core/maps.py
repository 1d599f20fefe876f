"""Per-epoch error maps F_i, N_i of the linear INS error equations (paper 1.2–2.5).

The public entry (:func:`compute_maps_many`, :func:`compute_maps`) and a facade over the
modules by concept (every other name of this module is re-exported from them):

- :mod:`tolsynth.core.mapset` — the containers :class:`Maps` and :class:`MapSet`, and
  :func:`select_epochs`;
- :mod:`tolsynth.core.errorequations` — the continuous error equations: state and output
  rows, the options (equations, steps, omitted terms), the kinematics, A and the sensor
  forcing of the complete model and of the paper's equations, :func:`system_matrices`;
- :mod:`tolsynth.core.initialstate` — :func:`initial_state` (alignment errors at rest);
- :mod:`tolsynth.core.mapoutputs` — states → the output rows (model-frame axes);
- :mod:`tolsynth.core.transitions` — the discretisation (Euler, Heun, strapdown increments);
- :mod:`tolsynth.core.maprecursion` — the packed kinematics and the recursion over epochs;
- :mod:`tolsynth.core.pagesize` — NumPy's huge-page advice off while the maps are built.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from tolsynth.core.errorequations import (
    COMPLETE_TERMS,
    EQUATION_ALIASES,
    EQUATIONS,
    OUTPUTS,
    STATE,
    STATE_COMPLETE,
    STEPS,
    _forcing,
    _kinematics,
    _kinematics_complete,
    _kinematics_paper,
    _matrices,
    _matrices_complete,
    _matrices_complete_bl,
    _matrices_paper,
    _paper_entries,
    _paper_forcing_channels,
    _printed_c,
    _sensor_columns,
    _validate_options,
    default_step,
    resolve_equations,
    system_matrices,
)
from tolsynth.core.errormodel import ALIGNMENTS, ErrorModel
from tolsynth.core.initialstate import _paper_alignment, _triad_errors, initial_state
from tolsynth.core.mapoutputs import (
    _apply_outputs,
    _output_columns,
    _output_transform,
    _to_outputs,
)
from tolsynth.core.maprecursion import (
    _ChunkTransitions,
    _epoch_chunk,
    _initial_outputs,
    _pack_kinematics,
    _packed_kinematics,
    _recursion,
    _stacked_kinematics,
)
from tolsynth.core.mapset import Maps, MapSet, select_epochs
from tolsynth.core.pagesize import _PAGES_LOCK, _PAGES_STATE, _set_madvise_hugepage, _small_pages
from tolsynth.core.trajectory import Trajectory, require_clear_of_poles
from tolsynth.core.transitions import (
    _discrete,
    _discrete_increments,
    _gyro_transfer_bl,
    _invert_upper_dominant,
    _left_jacobian_bl,
    _paper_transitions,
    _sensor_forcing_bl,
    _signals_bl,
    _trapezoid_sides,
    _Workspace,
)
from tolsynth.errors import InputError

__all__ = ["Maps", "MapSet", "select_epochs", "compute_maps", "compute_maps_many", "ALIGNMENTS",
           "initial_state", "system_matrices", "resolve_equations", "default_step",
           "STATE", "STATE_COMPLETE", "OUTPUTS", "STEPS", "EQUATIONS", "EQUATION_ALIASES",
           "COMPLETE_TERMS", "DEFAULT_CHUNK", "BUILDER_THREADS",
           "_forcing", "_kinematics", "_kinematics_complete", "_kinematics_paper", "_matrices",
           "_matrices_complete", "_matrices_complete_bl", "_matrices_paper", "_paper_entries",
           "_paper_forcing_channels", "_printed_c", "_sensor_columns", "_validate_options",
           "_paper_alignment", "_triad_errors", "_output_transform", "_to_outputs",
           "_apply_outputs", "_output_columns",
           "_ChunkTransitions", "_epoch_chunk", "_initial_outputs", "_pack_kinematics",
           "_packed_kinematics", "_recursion", "_stacked_kinematics", "_PAGES_LOCK",
           "_PAGES_STATE", "_set_madvise_hugepage", "_small_pages", "_discrete",
           "_discrete_increments", "_gyro_transfer_bl", "_invert_upper_dominant",
           "_left_jacobian_bl", "_paper_transitions", "_sensor_forcing_bl", "_signals_bl",
           "_trapezoid_sides", "_Workspace"]


def compute_maps(traj: Trajectory, model: ErrorModel, alignment: str = "ground",
                 step: str | None = None, equations: str = "complete", outputs: str = "all",
                 omit_terms: Sequence[str] = ()) -> Maps:
    """Maps of one trajectory: :func:`compute_maps_many` of ``[traj]``.

    Parameters
    ----------
    traj
        The flight (at rest at its start for ``alignment='ground'``).
    model
        The error model: the m parameters z, SI.
    alignment
        ``'ground'`` (self-alignment at rest) or ``'none'`` (perfect initial attitude).
    step
        Discretisation (:data:`STEPS`; None: :func:`default_step` of ``equations``).
    equations
        ``'complete'``, ``'paper'`` (alias ``'corrected'``) or ``'printed'``
        (:data:`EQUATIONS`).
    outputs
        ``'all'`` (position, velocity and attitude rows) or ``'position'`` (Δr only).
    omit_terms
        Couplings of the complete model to leave out (:data:`COMPLETE_TERMS`).

    Returns
    -------
    Maps
        The maps of ``traj``, states of shape (n, 7, m), or (n, 2, m) with
        ``outputs='position'``.

    Raises
    ------
    InputError
        As :func:`compute_maps_many`.
    """
    return compute_maps_many([traj], model, alignment, step, equations, outputs=outputs,
                             omit_terms=omit_terms)[0]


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
                      omit_terms: Sequence[str] = (), builders: int | None = None
                      ) -> list[Maps]:
    """Per-epoch maps F_i (paper 2.5), velocity and attitude maps for many trajectories.

    The recursion y_{i+1} = M_i y_i + Gd_i z, y₀ = B z (paper 2.2–2.4) runs once over epochs
    with all K trajectories stacked (padded to the longest; M = I on padding), so the Python
    loop is over epochs only and each step is one batched (K, 7, 7) @ (K, 7, m) product; the
    matrices are built vectorised over (epochs of a chunk) × trajectories. The transitions
    are built in :data:`BUILDER_THREADS` threads ahead of the recursion, into reused buffers
    (:func:`_paper_transitions`, :func:`_discrete_increments`), with NumPy's huge-page
    advice off (:func:`_small_pages`).

    Parameters
    ----------
    trajs
        The flights (at least one; each clear of the poles, and at rest at its start for
        ``alignment='ground'``).
    model
        The error model: the m parameters z, SI.
    alignment
        ``'ground'`` (self-alignment at rest from the corrupted sensors, the initial state
        of :func:`initial_state`) or ``'none'`` (perfect initial attitude).
    step
        None → :func:`default_step`; ``'increments'`` (complete model only,
        :func:`_discrete_increments`); ``'heun'``, the second-order trapezoidal transition
        M = I + h(A_i + A_{i+1})/2 + h² A_{i+1} A_i / 2; ``'euler'``, the paper's (2.2).
    equations
        ``'complete'`` (default) — the tangent-linear model of the nonlinear strapdown INS
        (:func:`_matrices_complete`), right in every direction of z; ``'paper'`` (alias
        ``'corrected'``) — the paper's (1.2) with its misprints fixed; ``'printed'``.
    chunk
        Epochs per block of transitions (results do not depend on it; None:
        :data:`DEFAULT_CHUNK` of the step — small enough for the allocator to reuse the
        builders' temporaries: at 10 Hz, 40 × 1 h, the increments step had 1.7 M page
        faults and 3.3 s of system time at 256, 0.25 M and 0.6 s at 64).
    progress
        Show a progress bar over the epochs.
    outputs
        ``'all'`` keeps every row of y; ``'position'`` keeps only Δr (2/7 of the memory).
    omit_terms
        Complete model only, for measurements: couplings left out by name
        (:data:`COMPLETE_TERMS`).
    builders
        Threads that build the transitions ahead of the recursion (None:
        :data:`BUILDER_THREADS`; 0: built in the calling thread, and the trajectories'
        kinematics packed there too instead of in 2 threads). Results do not depend on
        it. Where every core already runs a process (the workers of an engine), 0 costs
        least: 16 airliner flights × 1 h took 0.68 CPU-s serially and 0.78–0.81 CPU-s with
        2 builders, for 0.49–0.52 s wall either way on 2 free cores.

    Returns
    -------
    list of Maps
        One per trajectory, in order: ``t`` (n,) s from its first epoch and ``states``
        (n, 7, m), or (n, 2, m) with ``outputs='position'`` — Δr in m, ΔV in m/s and the
        attitude errors in rad, per SI unit of z, model-frame axes.

    Raises
    ------
    InputError
        No trajectories; an unknown ``alignment``, ``step``, ``equations``, ``outputs`` or
        omitted term; ``'increments'`` with the paper's equations. Its subclasses
        :class:`~tolsynth.errors.TrajectoryError` (a flight too close to a pole for its
        sampling) and :class:`~tolsynth.errors.AlignmentError` (``'ground'`` for a flight
        that does not start at rest).
    """
    for traj in trajs:                  # the ENU error equations are singular at a pole
        require_clear_of_poles(traj)
    with _small_pages():
        return _compute_maps_many(trajs, model, alignment, step, equations, chunk, progress,
                                  outputs, omit_terms,
                                  BUILDER_THREADS if builders is None else int(builders))


def _compute_maps_many(trajs: Sequence[Trajectory], model: ErrorModel, alignment: str,
                       step: str | None, equations: str, chunk: int | None, progress: bool,
                       outputs: str, omit_terms: Sequence[str], ahead: int) -> list[Maps]:
    """The body of :func:`compute_maps_many` (under :func:`_small_pages`): the options
    checked, the initial states and packed kinematics, the recursion over epochs
    (:func:`tolsynth.core.maprecursion._recursion`, ``ahead`` builder threads),
    the outputs cut into one :class:`Maps` per trajectory."""
    equations, step, omit = _validate_options(alignment, step, equations, omit_terms)
    chunk = DEFAULT_CHUNK[step] if chunk is None else int(chunk)
    if not trajs:
        raise InputError("no trajectories given")
    if outputs not in ("all", "position"):
        raise InputError(f"unknown outputs '{outputs}' (use 'all' or 'position')")
    y = np.stack([initial_state(t, model, alignment, equations) for t in trajs])  # (K,7,m)
    kin, dt = _packed_kinematics(trajs, equations, threads=2 if ahead else 0)
    rows = 7 if outputs == "all" else 2
    # outputs (rows kept) per epoch, trajectory
    states = _initial_outputs(y, kin, equations, rows, dt.shape[0] + 1)
    build = _ChunkTransitions(kin, dt, model, step, equations, omit, rows, chunk, ahead + 2)
    _recursion(states, y, build, ahead, progress)
    options = {"alignment": alignment, "step": step, "equations": equations}
    if omit:
        options["omit_terms"] = sorted(omit)
    return [Maps(t.time - t.time[0], states[: t.n, k], model, t.name, dict(options))
            for k, t in enumerate(trajs)]

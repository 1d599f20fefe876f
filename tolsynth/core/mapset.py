"""The containers of error maps: :class:`Maps` (one trajectory) and :class:`MapSet` (many
trajectories stacked along epochs), and the one epoch selection of the package
(:func:`select_epochs`). The maps themselves are computed by
:func:`tolsynth.core.maps.compute_maps_many`."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from tolsynth.core.errormodel import ErrorModel, dimensionless
from tolsynth.core.pagesize import _small_pages
from tolsynth.errors import InputError


@dataclass(eq=False)
class Maps:
    """Maps of one trajectory (built by :func:`tolsynth.core.maps.compute_maps_many`).

    The position, velocity and attitude errors at every epoch per SI unit of each error
    parameter z_j, in model-frame axes; :attr:`F`, :attr:`V`, :attr:`A` are views of
    ``states`` and :attr:`N` = F D⁻¹ / R* (dimensionless, paper 3.2).

    Attributes
    ----------
    t
        Epoch times from the trajectory's first epoch, shape (n,), in s.
    states
        The output rows :data:`~tolsynth.core.errorequations.OUTPUTS` = (Δr₁, Δr₂, ΔV₁,
        ΔV₂, α₁, α₂, β₃) per SI unit of z, shape (n, r, m): r = 7, or r = 2 (Δr only) when
        the maps were built with ``outputs='position'``. Δr in m, ΔV (computed − true) in
        m/s, the attitude errors in rad (tilts about model axes 1, 2 and the azimuth error
        relative to the geographic frame at the computed position, the conventions of
        :class:`tolsynth.sim.ins.FlightResult`).
    model
        The error model of the m columns (names, scales D).
    trajectory
        Name of the trajectory.
    options
        The options the maps were built with (``alignment``, ``step``, ``equations`` and,
        if any, ``omit_terms``).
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
    """Maps of many trajectories stacked along epochs (E = total number of epochs kept).

    Built by :meth:`stack`; :attr:`N` gives the dimensionless maps (E, 2, m).

    Attributes
    ----------
    t
        Epoch times from the first epoch of each epoch's own trajectory, shape (E,), in s.
    traj
        Index into ``names`` of each epoch's trajectory, shape (E,), int.
    F
        Position-error maps Δr per SI unit of z, model-frame axes 1, 2, shape (E, 2, m),
        in m per unit.
    V
        Velocity-error maps ΔV (computed − true), shape (E, 2, m), in m/s per unit; NaN for
        trajectories whose maps kept positions only.
    A
        Attitude-error maps (α₁, α₂, β₃), shape (E, 3, m), in rad per unit; NaN like ``V``.
    model
        The error model of the m columns.
    names
        Trajectory names, one per flight (the flight index is the position in it).
    horizon_s
        The horizon :meth:`stack` kept epochs up to, in s (None: not restricted).
    stride_s
        The stride grid :meth:`stack` kept epochs on, in s (None: every epoch).
    """

    t: np.ndarray
    traj: np.ndarray
    F: np.ndarray
    V: np.ndarray
    A: np.ndarray
    model: ErrorModel
    names: tuple[str, ...]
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
        """The epochs of a subset of the flights.

        Parameters
        ----------
        keep
            True for the flights to keep, shape (n_flights,) with n_flights =
            ``len(names)``, bool.

        Returns
        -------
        MapSet
            The kept flights' epochs, in their order here; ``names`` (and so the flight
            indices ``traj``) and the epoch selection stay those of this set.
        """
        sel = np.asarray(keep, bool)[self.traj]
        return MapSet(self.t[sel], self.traj[sel], self.F[sel], self.V[sel], self.A[sel],
                      self.model, self.names, self.horizon_s, self.stride_s)

    @classmethod
    def stack(cls, maps: Sequence[Maps], horizon_s: float | None = None,
              stride_s: float | None = None) -> MapSet:
        """Stack per-trajectory maps, keeping the epochs :func:`select_epochs` selects.

        Written in 4 KiB pages (:func:`~tolsynth.core.pagesize._small_pages`: the first
        touch of fresh huge pages cost 1.35 s against 0.21 s for the 152 MB of 36
        flight-hours on the 2-core VM).

        Parameters
        ----------
        maps
            Maps of the trajectories, all of the same error model (that of ``maps[0]`` is
            kept); at least one.
        horizon_s
            Keep epochs with t ≤ horizon_s, in s from each trajectory's first epoch (None:
            no limit).
        stride_s
            Keep only epochs on the grid 0, stride_s, 2 stride_s, … s (None or 0: every
            epoch).

        Returns
        -------
        MapSet
            The kept epochs of every trajectory, in order (``traj`` = index in ``maps``);
            ``V`` and ``A`` NaN for maps built with ``outputs='position'``.
        """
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

"""What an ADS-B import did: :class:`ImportReport` (counts per cleaning step, the
segments, the fit figures, notes) and the alignment assumption recorded with the trajectory."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

ALIGNMENT_NOTE = (
    "ADS-B recording starts airborne: no stationary self-alignment is possible; "
    "alignment='none' assumes a perfect initial attitude (and zero initial position/velocity "
    "errors) at the segment start")


@dataclass
class ImportReport:
    """What :func:`import_adsb` did: counts per cleaning step, segments, fit figures.

    Times are in s from the recording's first fix unless said otherwise.

    Attributes
    ----------
    source
        The recording's path (or ``<DataFrame>``).
    n_rows
        Rows read.
    counts
        {cleaning step: rows removed or changed by it}.
    segments
        Candidate segments (start_s, end_s, n_fixes).
    chosen_segment
        Index of the kept segment in ``segments`` (−1 before the choice).
    first_fix_unix_s
        POSIX time of the first fix, in s (the origin of ``time``).
    t_start_s, t_end_s
        First and last epoch of the trajectory, in s.
    n_fixes_used
        Fixes the final fit used (outliers excluded).
    n_epochs
        Epochs of the output grid.
    track_rms_m, track_max_m
        RMS and largest horizontal distance of the fit from the fixes, in m.
    altitude_rms_m
        RMS altitude residual of the fit at the fixes, in m.
    speed_rms_mps
        RMS groundspeed residual of the fit at the fixes, in m/s.
    roll_range_deg, pitch_range_deg
        (min, max) of roll and pitch of the trajectory, in degrees.
    roll_limited, pitch_limited
        Epochs where the soft roll or pitch limit acted.
    altitude_source
        The altitude column used (``'geoaltitude'`` or ``'altitude'``).
    sampling_s
        Median interval between the kept airborne fixes, in s.
    interp_check_rms_m, interp_check_max_m
        Sparse feeds: refit without every second fix, error at the fixes left out, in m.
    bridge_checks
        Sparse feeds: intervals checked for bridging (start_s, length_s, mismatch_m, tol_m).
    frozen_spans
        Stretches whose position stood still while the groundspeed said it moved
        (start_s, end_s, median groundspeed in kt); their fixes are dropped and the
        recording split there (:mod:`tolsynth.io.frozen`).
    notes
        Plain-text notes on assumptions (time origin, attitude, alignment).
    """

    source: str
    n_rows: int = 0
    counts: dict[str, int] = field(default_factory=dict)
    #: candidate segments (start_s, end_s, n_fixes), seconds from the first fix
    segments: list[tuple[float, float, int]] = field(default_factory=list)
    chosen_segment: int = -1
    first_fix_unix_s: float = float("nan")
    t_start_s: float = float("nan")
    t_end_s: float = float("nan")
    n_fixes_used: int = 0
    n_epochs: int = 0
    track_rms_m: float = float("nan")
    track_max_m: float = float("nan")
    altitude_rms_m: float = float("nan")
    speed_rms_mps: float = float("nan")
    roll_range_deg: tuple[float, float] = (float("nan"), float("nan"))
    pitch_range_deg: tuple[float, float] = (float("nan"), float("nan"))
    roll_limited: int = 0
    pitch_limited: int = 0
    altitude_source: str = "altitude"
    #: median interval between the kept airborne fixes (s)
    sampling_s: float = float("nan")
    #: sparse feeds: refit without every second fix, error at the fixes left out (m)
    interp_check_rms_m: float = float("nan")
    interp_check_max_m: float = float("nan")
    #: sparse feeds: intervals checked for bridging (start_s, length_s, mismatch_m, tol_m)
    bridge_checks: list[tuple[float, float, float, float]] = field(default_factory=list)
    #: stretches whose position stood still while the groundspeed said it moved
    #: (start_s, end_s, median groundspeed kt), seconds from the first fix; their fixes are
    #: dropped and the recording split there (:mod:`tolsynth.io.frozen`)
    frozen_spans: list[tuple[float, float, float]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def frozen_text(self) -> str:
        """The frozen stretches as a phrase for error messages.

        Returns
        -------
        str
            ``''`` without frozen stretches, else a parenthesised phrase (with a leading
            space) naming each stretch as ``a-b s at v kt``.
        """
        if not self.frozen_spans:
            return ""
        spans = ", ".join(f"{a:.0f}-{b:.0f} s at {kt:.0f} kt" for a, b, kt in self.frozen_spans)
        return f" (positions frozen while the groundspeed says the aircraft moves: {spans})"

    @property
    def duration_s(self) -> float:
        """Duration of the kept segment [s]."""
        return self.t_end_s - self.t_start_s

    def add(self, step: str, count: int) -> None:
        """Count ``count`` more fixes (or events) dropped or changed by ``step``.

        Parameters
        ----------
        step
            Name of the cleaning step (a key of ``counts``).
        count
            Number to add (≥ 0).
        """
        self.counts[step] = self.counts.get(step, 0) + int(count)

    def as_dict(self) -> dict:
        """The report as a JSON-able dict (for the trajectory file's metadata).

        Returns
        -------
        dict
            Every attribute by name, plus ``duration_s``.
        """
        d = asdict(self)
        d["duration_s"] = self.duration_s
        return d

    def summary(self) -> str:
        """One line: kept segment, its duration and the non-zero counts per step.

        Returns
        -------
        str
            The line (no newline), starting with the source.
        """
        steps = ", ".join(f"{k}={v}" for k, v in self.counts.items() if v)
        return (f"{self.source}: {self.n_rows} rows; removed/changed: {steps or 'none'}; "
                f"{len(self.segments)} segment(s), kept #{self.chosen_segment} "
                f"{self.t_start_s:.0f}-{self.t_end_s:.0f} s ({self.duration_s / 60:.1f} min, "
                f"{self.n_fixes_used} fixes → {self.n_epochs} epochs); track RMS "
                f"{self.track_rms_m:.1f} m; roll {self.roll_range_deg[0]:.1f}..."
                f"{self.roll_range_deg[1]:.1f} deg")

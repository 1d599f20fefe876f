"""The ADS-B import: read → clean times → clean fixes → split segments → fit track →
states → report (:func:`import_adsb`), and its CSV back end (:func:`import_adsb_to_csv`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from tolsynth.core.trajectory import (
    Trajectory,
    is_parquet,
    require_parquet_engine,
    write_trajectory,
)
from tolsynth.io.adsb.clean import _clean_fixes, _clean_times, _Fixes, _local_en
from tolsynth.io.adsb.constants import MIN_DURATION_S
from tolsynth.io.adsb.fit import _Fit, _fit_track
from tolsynth.io.adsb.read import _read_input
from tolsynth.io.adsb.report import ALIGNMENT_NOTE, ImportReport
from tolsynth.io.adsb.segments import _Segment, _split_segments
from tolsynth.io.adsb.states import _states_from_fit


def import_adsb(path: str | Path | pd.DataFrame, **options: object
                ) -> Trajectory | tuple[Trajectory, ImportReport]:
    """ADS-B recording → :class:`Trajectory` (radians, SI, 1 s grid by default).

    Non-finite and absurd values are counted and dropped by the cleaning steps, so NumPy's
    floating-point warnings about them are silenced (the report says what was dropped).

    Parameters
    ----------
    path
        The recording file (JSON, gzipped JSON, CSV or Parquet) or a DataFrame of it.
        Units: latitude/longitude deg, altitude/geoaltitude ft, groundspeed kt, track deg
        (clockwise from North), vertical_rate ft/min.
    **options
        Keywords of :func:`_import_adsb`: ``name``, ``grid_s`` (s), ``max_duration_s``,
        ``max_gap_s``, ``altitude`` (``'auto'``, ``'geoaltitude'``, ``'altitude'``), the
        fit's σ values, ``roll_limit_deg``, ``prepend_rest_s``, ``turn_model``,
        ``return_report`` ….

    Returns
    -------
    Trajectory or tuple of (Trajectory, ImportReport)
        The trajectory (``time`` in s from the recording's first fix), with its report
        when ``return_report=True``.

    Raises
    ------
    TrajectoryError
        One line, for a recording that cannot give a sane trajectory.
    """
    with np.errstate(all="ignore"):
        return _import_adsb(path, **options)  # type: ignore[arg-type]


def _report(df: pd.DataFrame, fx: _Fixes, sg: _Segment, ft: _Fit, st: dict[str, np.ndarray],
            rep: ImportReport, prepend_rest_s: float) -> dict:
    """Stage "report": the fit figures and closing notes into ``rep``; returns the
    trajectory's ``meta`` (with ``rep.as_dict()`` and callsign/icao24 when present)."""
    seg, ok, s_mat, d1, xn, xe, xh = sg.seg, ft.ok, ft.s_mat, ft.d1, ft.xn, ft.xe, ft.xh
    lat, gs, time, roll, pitch = fx.lat, fx.gs, st["time"], st["roll"], st["pitch"]
    fit_n, fit_e = (s_mat @ xn)[ok], (s_mat @ xe)[ok]
    yn, ye, _, _ = _local_en(lat[seg], fx.lon[seg], ft.lat0, ft.lon0)
    d_h = np.hypot(fit_n - yn[ok], fit_e - ye[ok])
    rep.track_rms_m = float(np.sqrt(np.mean(d_h**2)))
    rep.track_max_m = float(np.max(d_h))
    rep.altitude_rms_m = float(np.sqrt(np.mean(((s_mat @ xh) - ft.h_fix)[ok] ** 2)))
    sv = s_mat @ d1
    rep.speed_rms_mps = float(np.sqrt(np.mean(
        (np.hypot((sv @ xn) * ft.r_n / ft.kn, (sv @ xe) * ft.r_e * np.cos(lat[seg]) / ft.ke)
         - gs[seg])[ok] ** 2)))
    rep.t_start_s, rep.t_end_s = float(time[0]) + 0.0, float(time[-1]) + 0.0
    rep.n_fixes_used = int(ok.sum())
    rep.n_epochs = int(time.size)
    rep.roll_range_deg = (float(np.degrees(roll.min())), float(np.degrees(roll.max())))
    rep.pitch_range_deg = (float(np.degrees(pitch.min())), float(np.degrees(pitch.max())))
    rep.notes.append("time_s counts from the recording's first fix; tolsynth.core.maps takes the "
                     "first row as epoch 0")
    rep.notes.append("heading = course over ground (no wind), pitch = flight-path angle, "
                     "roll = coordinated turn")

    meta = {
        "alignment_default": "ground" if prepend_rest_s > 0 else "none",
        "alignment_note": ("stationary segment synthesised before the first fix (recording "
                           "starts at rest on the ground)" if prepend_rest_s > 0
                           else ALIGNMENT_NOTE),
        "time_origin": "first fix of the recording",
        "first_fix_unix_s": rep.first_fix_unix_s,
        "adsb_report": rep.as_dict(),
    }
    rep.notes.append(f"alignment: use '{meta['alignment_default']}' — {meta['alignment_note']}")
    for key in ("callsign", "icao24"):
        if key in df.columns and df[key].notna().any():
            meta[key] = str(df[key].dropna().iloc[0]).strip()
    return meta


def _import_adsb(path: str | Path | pd.DataFrame, *, name: str | None = None,
                grid_s: float = 1.0, max_duration_s: float | None = None,
                min_duration_s: float = MIN_DURATION_S, max_gap_s: float = 60.0, fill_s: float = 30.0,
                edge_s: float = 20.0,
                ground_speed_kt: float = 50.0, ground_alt_ft: float | None = 0.0,
                ground_margin_ft: float = 150.0,
                altitude: str = "auto", sigma_pos_m: float = 30.0, sigma_vel_mps: float = 1.0,
                sigma_alt_m: float = 8.0, sigma_vrate_mps: float = 0.5,
                sigma_jerk_mps3: float = 0.5, sigma_vjerk_mps3: float = 0.2,
                teleport_m: float = 1500.0, outlier_m: float = 400.0,
                roll_limit_deg: float = 65.0, pitch_limit_deg: float = 75.0,
                prepend_rest_s: float = 0.0, rest_speed_kt: float = 3.0,
                turn_model: str = "auto",
                return_report: bool = False) -> Trajectory | tuple[Trajectory, ImportReport]:
    """ADS-B recording → :class:`Trajectory` (radians, SI, 1 s grid by default).

    Units of the recording: latitude/longitude deg, altitude/geoaltitude ft, groundspeed kt,
    track deg (clockwise from North), vertical_rate ft/min. ``altitude='auto'`` uses
    ``geoaltitude`` when ≥ 90 % of it is present, else barometric ``altitude``.
    ``max_duration_s`` trims the kept segment (from its start). ``time`` counts seconds from
    the recording's first fix. Raises :class:`TrajectoryError` (one line) for a recording that
    cannot give a sane trajectory. With ``return_report`` returns ``(traj, ImportReport)``.

    Stages: read → clean times → clean fixes → split segments → fit track → states →
    report; each refuses what it cannot handle and counts what it drops in the report.
    """
    src, df, stem, rep = _read_input(path, name)
    df, t = _clean_times(df, src, rep)
    fx = _clean_fixes(df, t, src, rep, altitude=altitude, fill_s=fill_s,
                      ground_speed_kt=ground_speed_kt, ground_alt_ft=ground_alt_ft,
                      ground_margin_ft=ground_margin_ft, prepend_rest_s=prepend_rest_s,
                      rest_speed_kt=rest_speed_kt)
    sg = _split_segments(fx, src, rep, max_gap_s=max_gap_s, edge_s=edge_s,
                         turn_model=turn_model, teleport_m=teleport_m,
                         min_duration_s=min_duration_s, max_duration_s=max_duration_s)
    ft = _fit_track(fx, sg, src, rep, grid_s=grid_s, sigma_pos_m=sigma_pos_m,
                    sigma_vel_mps=sigma_vel_mps, sigma_alt_m=sigma_alt_m,
                    sigma_vrate_mps=sigma_vrate_mps, sigma_jerk_mps3=sigma_jerk_mps3,
                    sigma_vjerk_mps3=sigma_vjerk_mps3, outlier_m=outlier_m,
                    turn_model=turn_model)
    st = _states_from_fit(fx, sg, ft, src, rep, grid_s=grid_s, roll_limit_deg=roll_limit_deg,
                          pitch_limit_deg=pitch_limit_deg, prepend_rest_s=prepend_rest_s)
    meta = _report(df, fx, sg, ft, st, rep, prepend_rest_s)
    st["lon"] = (st["lon"] + np.pi) % (2.0 * np.pi) - np.pi     # contract range [-180, 180)
    traj = Trajectory(**st, name=stem, source=src, imu_source="kinematics", meta=meta)
    return (traj, rep) if return_report else traj


def import_adsb_to_csv(path: str | Path, out_csv: str | Path, **options: object
                       ) -> ImportReport:
    """CLI back end of ``tolsynth import-adsb RECORDING --out TRAJ.csv``.

    The output is checked before the recording is read (never the recording itself, never a
    file tolsynth did not write unless ``overwrite=True``) and written atomically.

    Parameters
    ----------
    path
        The recording file.
    out_csv
        The trajectory file to write (``.csv`` or ``.parquet``).
    **options
        ``overwrite`` (bool) and the keywords of :func:`import_adsb`.

    Returns
    -------
    ImportReport
        What the import did.

    Raises
    ------
    OutputError
        The target may not be written.
    TrajectoryError
        The recording cannot give a trajectory.
    """
    from tolsynth.errors import OutputError
    from tolsynth.outputs import check_target, owned

    overwrite = bool(options.pop("overwrite", False))
    outp = check_target(out_csv, kind="file", inputs=[path])
    if is_parquet(outp):
        require_parquet_engine(f"--out {out_csv}")
    if outp.exists() and not overwrite and not owned(outp.parent, outp.name, check_hash=True):
        raise OutputError(f"--out {out_csv}: the file exists and was not written by tolsynth "
                          "(or was changed since); refusing to overwrite it (remove it, choose "
                          "another name or add --overwrite)")
    traj, rep = import_adsb(path, return_report=True, **options)  # type: ignore[arg-type]
    write_trajectory(traj, out_csv, command="import-adsb", inputs=(path,))
    return rep

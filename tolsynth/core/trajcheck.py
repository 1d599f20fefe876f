"""The contract's columns and the validation of a trajectory frame (the checks of
:mod:`tolsynth.core.trajectory`'s docstring; :func:`~tolsynth.core.trajdata.trajectory_from_frame`
runs them in order).

Part of :mod:`tolsynth.core.trajectory` (which re-exports every name).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from tolsynth.core import earth
from tolsynth.core.trajimu import imu_from_kinematics
from tolsynth.errors import TrajectoryError

if TYPE_CHECKING:               # pandas is imported where used (start-up time)
    import pandas as pd

#: Required columns (contract).
COLUMNS: tuple[str, ...] = ("time_s", "lat_deg", "lon_deg", "alt_m", "ve_mps", "vn_mps",
                            "vu_mps", "heading_deg", "pitch_deg", "roll_deg")
#: Optional IMU columns, body axes (x forward, y up, z right wing): specific force [m/s²]
#: and absolute angular rate (including the Earth rate) [rad/s].
IMU_COLUMNS: tuple[str, ...] = ("fx_mps2", "fy_mps2", "fz_mps2", "wx_radps", "wy_radps",
                                "wz_radps")
MIN_ROWS = 2
GAP_FACTOR = 5.0
GAP_MAX_S = 60.0
WINDOW_S = 60.0
WINDOW_REL = 0.05
WINDOW_ABS_M = 200.0
#: Physical plausibility (:func:`check_plausible`, one place for every trajectory file):
#: altitude [m], speed [m/s], vertical speed [m/s], acceleration from the velocities
#: [m/s²], heading [deg], |specific force| [m/s²], |angular rate| [rad/s], and the
#: specific force at rest as a fraction of g.
ALT_RANGE_M = (-500.0, 100_000.0)
MAX_SPEED_MPS = 1500.0
MAX_VSPEED_MPS = 500.0
MAX_ACCEL_MPS2 = 200.0
HEADING_RANGE_DEG = (-360.0, 720.0)
MAX_SPECIFIC_FORCE_MPS2 = 200.0
MAX_RATE_RADPS = 10.0
REST_F_TOLERANCE = 0.1
#: Thresholds of :func:`is_at_rest`.
REST_SPEED_MPS = 0.05
REST_RATE_RADPS = 5.0 * math.pi / 180.0 / 3600.0


def _check_header(df: pd.DataFrame, src: str) -> list[str]:
    """Items 1–2 of the validation on the header (columns stripped): rows present, no column
    twice, every contract column, IMU columns all or none. Returns the IMU columns present."""
    if df.shape[0] == 0:
        raise TrajectoryError("no data rows (only a header)", source=src)
    cols = set(df.columns)
    for c in df.columns:
        base, _, num = str(c).rpartition(".")
        if num.isdigit() and base in cols and base in COLUMNS + IMU_COLUMNS:
            raise TrajectoryError("column appears twice in the header; keep one", source=src,
                                  column=base)
    if len(set(df.columns)) != len(df.columns):
        dup = next(c for c in df.columns if list(df.columns).count(c) > 1)
        raise TrajectoryError("column appears twice in the header; keep one", source=src,
                              column=str(dup))
    for col in COLUMNS:
        if col not in cols:
            raise TrajectoryError(f"missing column in the header (required: {', '.join(COLUMNS)})",
                                  source=src, column=col)
    present = [c for c in IMU_COLUMNS if c in cols]
    if present and len(present) < len(IMU_COLUMNS):
        missing = [c for c in IMU_COLUMNS if c not in cols]
        raise TrajectoryError(f"IMU columns present only partially (have {', '.join(present)}; "
                              f"all six or none are needed)", source=src, column=missing[0])
    return present


def _check_times(t: np.ndarray) -> tuple[str, int, str] | None:
    """Item 4: time strictly increasing, no gap over min(GAP_FACTOR × median step,
    GAP_MAX_S). Returns (message, row index, column) of the first offence, or None."""
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0.0)
    if bad.size:
        i = int(bad[0]) + 1
        what = "duplicated" if dt[bad[0]] == 0.0 else "decreasing"
        return (f"time {t[i]:g} s is not after the previous row's {t[i - 1]:g} s ({what} time)",
                i, "time_s")
    med = float(np.median(dt))
    limit = min(GAP_FACTOR * med, GAP_MAX_S)
    bad = np.flatnonzero(dt > limit)
    if bad.size:
        i = int(bad[0]) + 1
        return (f"gap of {dt[bad[0]]:g} s before this row (limit {limit:g} s = "
                f"min({GAP_FACTOR:g} × median step {med:g} s, {GAP_MAX_S:g} s))", i, "time_s")
    return None


def _check_ranges(vals: dict[str, np.ndarray]) -> tuple[str, int, str] | None:
    """Item 5: latitude, longitude, pitch and roll within their ranges (degrees)."""
    for col, lo, hi, closed_hi in (("lat_deg", -90.0, 90.0, True),
                                   ("lon_deg", -180.0, 360.0, False),
                                   ("pitch_deg", -90.0, 90.0, True),
                                   ("roll_deg", -180.0, 180.0, True)):
        x = vals[col]
        out = (x < lo) | ((x > hi) if closed_hi else (x >= hi))
        if out.any():
            i = int(np.flatnonzero(out)[0])
            return (f"value {x[i]:g} out of [{lo:g}, {hi:g}{']' if closed_hi else ')'} degrees",
                    i, col)
    return None


# ====================================================================== validation helpers
def check_plausible(vals: dict[str, np.ndarray], present: bool
                    ) -> tuple[str, int, str] | None:
    """Physical plausibility of a trajectory's columns (degrees, metres, m/s, IMU SI).

    Altitude in :data:`ALT_RANGE_M`, heading in :data:`HEADING_RANGE_DEG`; at most: speed
    :data:`MAX_SPEED_MPS`, vertical speed :data:`MAX_VSPEED_MPS`, acceleration between rows
    :data:`MAX_ACCEL_MPS2`, IMU |f| :data:`MAX_SPECIFIC_FORCE_MPS2`, |ω| :data:`MAX_RATE_RADPS`;
    at rest (speed < :data:`REST_SPEED_MPS`, two rows) |f| = g within :data:`REST_F_TOLERANCE`.

    Parameters
    ----------
    vals
        Column → values (n,), file units: :data:`COLUMNS`, if ``present`` :data:`IMU_COLUMNS`.
    present
        Whether the IMU columns are there (and checked).

    Returns
    -------
    tuple of (str, int, str) or None
        (message, data-row index from 0, column) of the first offence, or None.
    """
    def first(mask: np.ndarray) -> int:
        return int(np.flatnonzero(mask)[0])

    alt = vals["alt_m"]
    lo, hi = ALT_RANGE_M
    bad = (alt < lo) | (alt > hi)
    if bad.any():
        i = first(bad)
        return (f"altitude {alt[i]:g} m out of [{lo:g}, {hi:g}] m (below the Earth's surface "
                "or above any aircraft)", i, "alt_m")
    v = np.stack([vals["ve_mps"], vals["vn_mps"], vals["vu_mps"]], axis=-1)
    with np.errstate(over="ignore"):
        speed = np.linalg.norm(v, axis=1)
    if (speed > MAX_SPEED_MPS).any():
        i = first(speed > MAX_SPEED_MPS)
        return (f"speed {speed[i]:.4g} m/s exceeds {MAX_SPEED_MPS:g} m/s (not an aircraft)"
                + _speed_unit_hint(vals), i, "ve_mps/vn_mps/vu_mps")
    if (np.abs(v[:, 2]) > MAX_VSPEED_MPS).any():
        i = first(np.abs(v[:, 2]) > MAX_VSPEED_MPS)
        return (f"vertical speed {v[i, 2]:.4g} m/s exceeds ±{MAX_VSPEED_MPS:g} m/s"
                + _speed_unit_hint(vals), i, "vu_mps")
    t = vals["time_s"]
    if t.size > 1:
        m = earth.ecef_to_enu_matrix(np.radians(vals["lat_deg"]), np.radians(vals["lon_deg"]))
        v_e = np.einsum("nji,nj->ni", m, v)       # ECEF: ENU axes flip across a pole
        acc = np.linalg.norm(np.diff(v_e, axis=0), axis=1) / np.diff(t)
        if (acc > MAX_ACCEL_MPS2).any():
            i = first(acc > MAX_ACCEL_MPS2) + 1
            return (f"acceleration {acc[i - 1]:.4g} m/s² from the previous row exceeds "
                    f"{MAX_ACCEL_MPS2:g} m/s² (≈ 20 g)", i, "ve_mps/vn_mps/vu_mps")
    hd = vals["heading_deg"]
    lo, hi = HEADING_RANGE_DEG
    if ((hd < lo) | (hd > hi)).any():
        i = first((hd < lo) | (hd > hi))
        return f"value {hd[i]:g} out of [{lo:g}, {hi:g}] degrees", i, "heading_deg"
    if not present:
        return None
    f = np.stack([vals[c] for c in IMU_COLUMNS[:3]], axis=-1)
    w = np.stack([vals[c] for c in IMU_COLUMNS[3:]], axis=-1)
    with np.errstate(over="ignore"):                        # 1e300 → inf: refused below
        fn, wn = np.linalg.norm(f, axis=1), np.linalg.norm(w, axis=1)
    if (fn > MAX_SPECIFIC_FORCE_MPS2).any():
        i = first(fn > MAX_SPECIFIC_FORCE_MPS2)
        return (f"specific force |f| = {fn[i]:.4g} m/s² exceeds {MAX_SPECIFIC_FORCE_MPS2:g} "
                "m/s² (≈ 20 g)", i, "fx_mps2/fy_mps2/fz_mps2")
    if (wn > MAX_RATE_RADPS).any():
        i = first(wn > MAX_RATE_RADPS)
        return (f"angular rate |ω| = {wn[i]:.4g} rad/s exceeds {MAX_RATE_RADPS:g} rad/s", i,
                "wx_radps/wy_radps/wz_radps")
    g = earth.gravity(np.radians(vals["lat_deg"]), alt)
    rest = speed < REST_SPEED_MPS
    rest[:-1] &= rest[1:]
    bad = rest & (np.abs(fn - g) > REST_F_TOLERANCE * g)
    if bad.any():
        i = first(bad)
        return (f"specific force |f| = {fn[i]:.4g} m/s² at rest (speed {speed[i]:.3g} m/s); "
                f"at rest it must be g = {g[i]:.4g} m/s² within {REST_F_TOLERANCE:.0%} "
                "(free fall or wrong units?)", i, "fx_mps2/fy_mps2/fz_mps2")
    return None



#: Unit mix-ups :func:`_speed_unit_hint` recognises: (horizontal, vertical) unit and their
#: factors to m/s, most common first (ADS-B and flight-data exports: kt and ft/min).
_SPEED_MIXUPS = tuple((h, fh, u, fu) for h, fh in (("m/s", 1.0), ("kt", 1852.0 / 3600.0),
                                                    ("ft/s", 0.3048), ("km/h", 1.0 / 3.6))
                      for u, fu in (("m/s", 1.0), ("ft/min", 0.3048 / 60.0),
                                    ("kt", 1852.0 / 3600.0), ("ft/s", 0.3048))
                      if (h, u) != ("m/s", "m/s"))


def _measured_factors(vals: dict[str, np.ndarray]) -> tuple[float, float]:
    """(horizontal, vertical) factor by which the positions say the velocity columns must
    be multiplied: distance between the rows over ∫ speed dt (trapezoid), NaN where there is
    too little motion to tell (< 1 km along, < 100 m of climb)."""
    t, v = vals["time_s"], np.stack([vals[c] for c in ("ve_mps", "vn_mps", "vu_mps")], -1)
    dt = np.diff(t)
    ecef = earth.lla_to_ecef(np.radians(vals["lat_deg"]), np.radians(vals["lon_deg"]),
                             vals["alt_m"])
    moved = float(np.sum(np.linalg.norm(np.diff(ecef, axis=0), axis=1)))
    vh = np.hypot(v[:, 0], v[:, 1])
    along = float(np.sum(0.5 * (vh[1:] + vh[:-1]) * dt))
    climb = float(np.sum(np.abs(np.diff(vals["alt_m"]))))
    rate = float(np.sum(np.abs(0.5 * (v[1:, 2] + v[:-1, 2]) * dt)))
    return (moved / along if moved > 1e3 and along > 0 else math.nan,
            climb / rate if climb > 100.0 and rate > 0 else math.nan)


def _speed_unit_hint(vals: dict[str, np.ndarray]) -> str:
    """" — are the velocity columns in kt and ft/min? …" when reading them in such units
    (:data:`_SPEED_MIXUPS`) makes every row a plausible aircraft speed and agrees with the
    positions (:func:`_measured_factors`, within 10 %, where measurable); else ""."""
    v = np.stack([vals[c] for c in ("ve_mps", "vn_mps", "vu_mps")], -1)
    vh, vu = np.hypot(v[:, 0], v[:, 1]), np.abs(v[:, 2])
    kh, ku = _measured_factors(vals) if v.shape[0] > 1 else (math.nan, math.nan)

    def agrees(k: float, f: float) -> bool:
        return math.isnan(k) or abs(k / f - 1.0) < 0.1

    for (h, fh, u, fu), fa in ((m, fa) for m in _SPEED_MIXUPS for fa in (1.0, 0.3048)):
        if (agrees(kh, fh) and agrees(ku * fa, fu)      # fa: the altitude in m or in ft
                and np.all(np.hypot(vh * fh, vu * fu) <= MAX_SPEED_MPS)
                and np.all(vu * fu <= MAX_VSPEED_MPS)):
            which = [f"{c}={h}" for c in ("ve_mps", "vn_mps") if h != "m/s"]
            which += ["vu_mps=" + u] if u != "m/s" else []
            feet = fa != 1.0 and not math.isnan(ku)
            words = " and ".join(dict.fromkeys(x for x in (h, u) if x != "m/s"))
            return (f" — are the velocity columns in {words}{' and the altitude in feet' if feet else ''}? "
                    f"convert them, e.g. `tolsynth import-traj FILE --out TRAJ.csv --units "
                    f"{','.join(which + (['alt_m=ft'] if feet else []))}`")
    return ""


#: Given IMU columns against the IMU the kinematics imply (:func:`imu_from_kinematics`):
#: the median difference over the flight may not exceed these (0.1 g, ≈ 1.1 deg/s). Real
#: IMUs and exact synthetic ones agree far better (the derived IMU reproduces the maps to
#: < 0.1 %); a median beyond them means wrong units (ft/s², deg/s), axes or signs, or a
#: specific force that does not belong to the motion (free fall in flight).
IMU_MOTION_F_MPS2 = 0.1 * 9.80665
IMU_MOTION_W_RADPS = 0.02
IMU_MOTION_MIN_ROWS = 20
#: Accepted least-squares scale of the given IMU signal against the implied one.
IMU_MOTION_SCALE = (0.8, 1.25)


def _check_imu_motion(t: np.ndarray, lat: np.ndarray, lon: np.ndarray, alt: np.ndarray,
                      v: np.ndarray, heading: np.ndarray, pitch: np.ndarray, roll: np.ndarray,
                      f_body: np.ndarray, omega_body: np.ndarray
                      ) -> tuple[str, int, str] | None:
    """(message, row index, columns) when the given IMU does not belong to the motion."""
    if t.size < IMU_MOTION_MIN_ROWS:
        return None
    f_kin, w_kin = imu_from_kinematics(t, lat, lon, alt, v, heading, pitch, roll)
    for given, kin, limit, floor, unit, cols in (
            (f_body, f_kin, IMU_MOTION_F_MPS2, 1.0, "m/s²", "fx_mps2/fy_mps2/fz_mps2"),
            (omega_body, w_kin, IMU_MOTION_W_RADPS, 0.005, "rad/s",
             "wx_radps/wy_radps/wz_radps")):
        diff = np.linalg.norm(given - kin, axis=1)
        med = float(np.median(diff))
        if med > limit:
            i = int(np.argmax(diff))
            return (f"IMU columns do not match the motion: median |given − implied by the "
                    f"positions, velocities and attitude| = {med:.3g} {unit} (> {limit:.3g} "
                    f"{unit}; wrong units, axes or signs?), largest here", i, cols)
        # the scale of the given signal against the implied one (least squares), where the
        # motion makes it measurable: catches deg/s for rad/s in a mostly straight flight
        big = np.linalg.norm(kin, axis=1) > floor
        if big.sum() >= IMU_MOTION_MIN_ROWS:
            scale = float(np.sum(given[big] * kin[big]) / np.sum(kin[big] * kin[big]))
            if not IMU_MOTION_SCALE[0] <= scale <= IMU_MOTION_SCALE[1]:
                i = int(np.flatnonzero(big)[0])
                return (f"IMU columns do not match the motion: they are {scale:.3g} × the "
                        f"signal implied by the positions, velocities and attitude where it "
                        f"exceeds {floor:g} {unit} (wrong units or signs?)", i, cols)
    return None


_NAN_WORDS = {"nan", "-nan", "+nan", "na", "n/a", "nat", "null", "none", "<na>"}


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


def _line(i: int, line_offset: int | None) -> str:
    return "" if line_offset is None else f" (file line {i + 1 + line_offset})"


def _numeric(series: pd.Series, col: str, src: str, line_offset: int | None) -> np.ndarray:
    """Column → finite float array; refuses empty, non-numeric, NaN and infinite values."""
    if series.dtype.kind in "fiu":
        x = series.to_numpy(dtype=float)
        text = None
    else:
        import pandas as pd

        text = series.astype(str).str.strip()
        x = pd.to_numeric(text, errors="coerce").to_numpy(dtype=float)
    bad = ~np.isfinite(x)
    if not bad.any():
        return x
    i = int(np.flatnonzero(bad)[0])
    if text is not None and np.isnan(x[i]):
        s = str(text.iloc[i])
        if len(s) > 40:                # a cell that swallowed a row (stray quote): its start
            s = s[:37] + "..."
        if s == "":
            msg = "empty value"
        elif s.lower() in _NAN_WORDS:
            msg = f"value {s!r} is NaN (not a number)"
        else:
            msg = f"non-numeric value {s!r}"
    elif np.isnan(x[i]):
        msg = "value is NaN (missing)"
    else:
        msg = f"value {x[i]} is not finite"
    raise TrajectoryError(msg + _line(i, line_offset), source=src, row=i + 1, column=col)


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def _slope_corr(y: np.ndarray, x: np.ndarray) -> tuple[float, float]:
    xc, yc = x - x.mean(), y - y.mean()
    sxx, syy = float(xc @ xc), float(yc @ yc)
    if sxx <= 0.0 or syy <= 0.0:
        return 0.0, 0.0
    sxy = float(xc @ yc)
    return sxy / sxx, sxy / math.sqrt(sxx * syy)


def _check_radians(t: np.ndarray, lat: np.ndarray, alt: np.ndarray, v: np.ndarray,
                   heading: np.ndarray, pitch: np.ndarray, roll: np.ndarray
                   ) -> tuple[int, str, str] | None:
    """Evidence that angle columns hold radians (see the module docstring, item 6).

    Returns (row index, column, message) of the first offending row, or None.
    """
    vh = np.hypot(v[:, 0], v[:, 1])
    moving = vh > 5.0
    if moving.sum() >= 10 and np.all(np.abs(heading) <= 2.0 * np.pi + 1e-9):
        track = np.arctan2(v[:, 0], v[:, 1])
        d_deg = np.abs(_wrap(np.radians(heading) - track))[moving]
        d_rad = np.abs(_wrap(heading - track))[moving]
        if np.median(d_rad) < np.radians(10.0) and np.median(d_deg) > np.radians(30.0):
            idx = np.flatnonzero(moving)
            k = int(idx[np.flatnonzero((d_deg > np.radians(30.0)) & (d_rad < np.radians(10.0)))[0]])
            return k, "heading_deg", (
                f"heading looks like radians: {heading[k]:g} agrees with the velocity track "
                f"angle {np.degrees(track[k]):.1f} deg only if read as radians "
                f"(median mismatch {np.degrees(np.median(d_deg)):.0f} deg as degrees, "
                f"{np.degrees(np.median(d_rad)):.1f} deg as radians); convert to degrees")
    fast = vh > 30.0
    if fast.sum() >= 10:
        fpa = np.arctan2(v[:, 2], vh)
        found = _follows_in_radians(pitch, fpa, fast, np.pi / 2, np.radians(1.0), "pitch_deg",
                                    "pitch", "the flight-path angle atan2(vu, vh)")
        if found:
            return found
        track = np.unwrap(np.arctan2(v[:, 0], v[:, 1]))
        bank = np.arctan(vh * np.gradient(track, t) / earth.gravity(lat, alt))
        return _follows_in_radians(roll, bank, fast, np.pi, np.radians(5.0), "roll_deg",
                                   "roll", "the coordinated-turn bank atan(V·dtrack/dt / g)")
    return None


def _follows_in_radians(angle: np.ndarray, ref: np.ndarray, mask: np.ndarray, limit: float,
                        min_spread: float, column: str, what: str, ref_text: str
                        ) -> tuple[int, str, str] | None:
    """An angle column that tracks a kinematic reference angle ``ref`` (radians) with slope
    0.5–2 and correlation > 0.8 holds radians (degrees would give a slope ≈ 57)."""
    if not (np.all(np.abs(angle) <= limit) and np.std(ref[mask]) > min_spread):
        return None
    slope, corr = _slope_corr(angle[mask], ref[mask])
    if not (0.5 <= slope <= 2.0 and corr > 0.8):
        return None
    return _first_mismatch(angle, ref, mask), column, (
        f"{what} looks like radians: it follows {ref_text} in radians (slope {slope:.2f}, "
        f"correlation {corr:.2f}; degrees would give slope ≈ 57); convert to degrees")


def _first_mismatch(x: np.ndarray, ref: np.ndarray, mask: np.ndarray) -> int:
    worse = mask & (np.abs(np.radians(x) - ref) > np.abs(x - ref)) & (np.abs(ref) > np.radians(1.0))
    idx = np.flatnonzero(worse)
    return int(idx[0]) if idx.size else int(np.flatnonzero(mask)[0])


def _check_positions(t: np.ndarray, lat: np.ndarray, lon: np.ndarray, alt: np.ndarray,
                     v: np.ndarray) -> tuple[int, str] | None:
    """Positions vs integrated velocities over trailing windows of WINDOW_S (item 7)."""
    dt = np.diff(t)[:, None]
    # integrate in ECEF: the local ENU axes turn with the position (fast near the poles, and
    # across a pole East and North flip), ECEF does not
    v_e = np.einsum("nji,nj->ni", earth.ecef_to_enu_matrix(lat, lon), v)
    s = np.concatenate([np.zeros((1, 3)), np.cumsum(0.5 * (v_e[1:] + v_e[:-1]) * dt, axis=0)])
    ecef = earth.lla_to_ecef(lat, lon, alt)
    speed = np.linalg.norm(v, axis=1)
    path = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * dt[:, 0])])
    j = np.arange(1, t.shape[0])
    i = np.searchsorted(t, t[j] - WINDOW_S - 1e-9, side="left")
    i = np.minimum(i, j - 1)
    d_pos = ecef[j] - ecef[i]
    mis = np.linalg.norm(d_pos - (s[j] - s[i]), axis=1)
    lim = WINDOW_REL * (path[j] - path[i]) + WINDOW_ABS_M
    bad = np.flatnonzero(mis > lim)
    if not bad.size:
        return None
    b = int(bad[0])
    k, k0 = int(j[b]), int(i[b])
    return k, (f"position disagrees with the integrated velocities: {mis[b]:.0f} m off over "
               f"{t[k] - t[k0]:g} s from row {k0 + 1} (limit {WINDOW_REL * 100:g}% of "
               f"{path[k] - path[k0]:.0f} m + {WINDOW_ABS_M:g} m)")

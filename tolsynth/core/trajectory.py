"""Trajectory: time, position, velocity, attitude and body-frame IMU along a flight.

Arrays (n = number of epochs): ``time`` (n,) s; ``lat``, ``lon`` (n,) rad; ``alt`` (n,) m;
``v_enu`` (n, 3) m/s; ``heading``, ``pitch``, ``roll`` (n,) rad; ``f_body`` (n, 3) m/s²
specific force and ``omega_body`` (n, 3) rad/s absolute angular rate, body axes
(x forward, y up, z right wing).

File format (contract): CSV or Parquet with the columns :data:`COLUMNS`
(degrees, metres, m/s) and optionally all six :data:`IMU_COLUMNS`. Without IMU columns the
IMU is derived from the kinematics (:func:`imu_from_kinematics`, ``imu_source='kinematics'``).
A Parquet file may also hold many flights (column ``flight``): :mod:`tolsynth.core.trajset`
lists them and reads each alone with the same validation (:func:`trajectory_from_frame`).

Row numbers in error messages are **data-row numbers counted from 1** (the first line after
the header is row 1); for CSV files the message also gives the file line (row + 1).
Nothing is silently fixed: every check below refuses the file with a one-line
:class:`~tolsynth.errors.TrajectoryError`.

The code is split by concept (this module re-exports every name): :mod:`~tolsynth.core.trajdata`
(the :class:`Trajectory`, built from a frame; at-rest and pole checks),
:mod:`~tolsynth.core.trajimu` (the IMU from the kinematics), :mod:`~tolsynth.core.trajcheck`
(the columns and the validation below) and :mod:`~tolsynth.core.trajio` (reading and
writing files).

Validation (in this order):

1. the file exists, is readable, is not empty and has at least :data:`MIN_ROWS` data rows;
2. all :data:`COLUMNS` are present; IMU columns are either all present or all absent;
3. every used value is numeric and finite (empty cells, NaN, inf are refused);
4. time strictly increases; no step exceeds ``GAP_FACTOR`` × the median step or
   ``GAP_MAX_S`` s;
5. latitude in [−90, 90], longitude in [−180, 360), |pitch| <= 90, |roll| <= 180 degrees;
6. angles that are evidently in radians (:func:`_check_radians`): refused only on clear
   evidence from the velocities, never from the ranges alone (a flight that holds its
   heading within a few degrees is fine):

   * heading: at >= 10 epochs with horizontal speed > 5 m/s, the values taken as radians
     agree with the track angle atan2(v_E, v_N) (median difference < 10°) while taken as
     degrees they do not (median difference > 30°), and all |heading| <= 2π;
   * pitch: at >= 10 epochs with horizontal speed > 30 m/s where the flight-path angle
     atan2(v_U, v_H) varies (std > 1°), the pitch values regress on the flight-path angle
     in radians with slope in [0.5, 2] and correlation > 0.8 (as degrees the slope
     would be ≈ 57), and all |pitch| <= π/2;
   * roll: the same regression against the coordinated-turn bank atan(V_H ψ̇_track / g)
     (std > 5°), all |roll| <= π;
7. positions agree with velocities: over every window of ``WINDOW_S`` = 60 s ending at a
   row, the displacement between the positions and the integral of the velocities
   (trapezoid), both in ECEF (so the turning of the local axes near the poles and across
   them is accounted for), differ by at most ``WINDOW_REL`` × path length +
   ``WINDOW_ABS_M`` (5 % + 200 m); the first row whose window fails is named;
8. physical plausibility (:func:`check_plausible`, before 6–7): altitude in [−500 m, 100 km],
   speed <= 1500 m/s, vertical speed <= 500 m/s, acceleration <= 200 m/s², heading in
   [−360, 720] degrees; with IMU columns |f| <= 200 m/s², |ω| <= 10 rad/s and |f| = g ± 10 %
   at rest; a column named twice in the header is refused.
"""

from __future__ import annotations

from tolsynth.core.trajcheck import (  # noqa: F401  (re-exported)
    _NAN_WORDS,
    _SPEED_MIXUPS,
    ALT_RANGE_M,
    COLUMNS,
    GAP_FACTOR,
    GAP_MAX_S,
    HEADING_RANGE_DEG,
    IMU_COLUMNS,
    IMU_MOTION_F_MPS2,
    IMU_MOTION_MIN_ROWS,
    IMU_MOTION_SCALE,
    IMU_MOTION_W_RADPS,
    MAX_ACCEL_MPS2,
    MAX_RATE_RADPS,
    MAX_SPECIFIC_FORCE_MPS2,
    MAX_SPEED_MPS,
    MAX_VSPEED_MPS,
    MIN_ROWS,
    REST_F_TOLERANCE,
    REST_RATE_RADPS,
    REST_SPEED_MPS,
    WINDOW_ABS_M,
    WINDOW_REL,
    WINDOW_S,
    _check_imu_motion,
    _check_positions,
    _check_radians,
    _first_line,
    _first_mismatch,
    _follows_in_radians,
    _line,
    _measured_factors,
    _numeric,
    _slope_corr,
    _speed_unit_hint,
    _wrap,
    check_plausible,
)
from tolsynth.core.trajdata import (  # noqa: F401  (re-exported)
    MAX_POLAR_TURN_DEG,
    Trajectory,
    _rest_deviation,
    is_at_rest,
    require_clear_of_poles,
    require_rest,
    trajectory_from_frame,
)
from tolsynth.core.trajimu import (  # noqa: F401  (re-exported)
    POLAR_LAT_DEG,
    imu_from_kinematics,
    imu_from_kinematics_ecef,
    imu_from_rates,
)
from tolsynth.core.trajio import (  # noqa: F401  (re-exported)
    FLOAT_FORMAT,
    PARQUET_ENGINES,
    _read_csv,
    _read_parquet,
    csv_bytes,
    is_parquet,
    read_trajectory,
    read_trajectory_frame,
    require_parquet_engine,
    write_trajectory,
)

__all__ = [
    "COLUMNS",
    "IMU_COLUMNS",
    "MIN_ROWS",
    "GAP_FACTOR",
    "GAP_MAX_S",
    "WINDOW_S",
    "WINDOW_REL",
    "WINDOW_ABS_M",
    "ALT_RANGE_M",
    "MAX_SPEED_MPS",
    "MAX_VSPEED_MPS",
    "MAX_ACCEL_MPS2",
    "HEADING_RANGE_DEG",
    "MAX_SPECIFIC_FORCE_MPS2",
    "MAX_RATE_RADPS",
    "REST_F_TOLERANCE",
    "REST_SPEED_MPS",
    "REST_RATE_RADPS",
    "POLAR_LAT_DEG",
    "FLOAT_FORMAT",
    "Trajectory",
    "imu_from_rates",
    "imu_from_kinematics",
    "imu_from_kinematics_ecef",
    "is_at_rest",
    "require_rest",
    "MAX_POLAR_TURN_DEG",
    "require_clear_of_poles",
    "read_trajectory",
    "read_trajectory_frame",
    "write_trajectory",
    "PARQUET_ENGINES",
    "is_parquet",
    "require_parquet_engine",
    "csv_bytes",
    "trajectory_from_frame",
    "check_plausible",
    "IMU_MOTION_F_MPS2",
    "IMU_MOTION_W_RADPS",
    "IMU_MOTION_MIN_ROWS",
    "IMU_MOTION_SCALE",
]

"""Documented limits on the size of the work a command accepts (issue 11).

Requests are sized *before* anything is allocated; a request beyond a limit is refused with
a one-line :class:`~tolsynth.errors.SizeError` that gives the estimate and the limit.

* :data:`MAX_TOTAL_EPOCHS` = 5 000 000 flight samples in total (all flights of a set), and
  :data:`MAX_FLIGHT_EPOCHS` = 2 000 000 samples per flight: the trajectories and the maps of
  5·10⁶ epochs × 21 parameters take ≈ 7 GB with every intermediate array; above that the
  machine swaps instead of finishing.
* A synthetic flight needs at least :data:`MIN_SAMPLES` = 3 samples (``duration_s`` ≥ 3·dt_s)
  and ``dt_s`` ≥ :data:`MIN_DT_S` (1 ms).
"""

from __future__ import annotations

from tolsynth.errors import SizeError

__all__ = ["MAX_TOTAL_EPOCHS", "MAX_FLIGHT_EPOCHS", "MIN_SAMPLES", "MIN_DT_S",
           "BYTES_PER_EPOCH", "check_synthetic_size"]

MAX_TOTAL_EPOCHS = 5_000_000
MAX_FLIGHT_EPOCHS = 2_000_000
MIN_SAMPLES = 3
MIN_DT_S = 1e-3
#: Memory per epoch with the 21-parameter model (trajectory, IMU, F, N, V, A, states, rows).
BYTES_PER_EPOCH = 8 * (16 + 3 * 2 * 21 + 3 * 21 + 7 * 21 + 9)


def check_synthetic_size(count: int, duration_s: float, dt_s: float, where: str) -> int:
    """Refuse a synthetic flight set that cannot be generated in sane time and memory, before
    any allocation; returns the estimated total number of epochs."""
    if dt_s < MIN_DT_S:
        raise SizeError(f"{where}: dt_s = {dt_s:g} s is below the limit of {MIN_DT_S:g} s")
    per = duration_s / dt_s + 1.0
    total = float(count) * per
    est_gb = total * BYTES_PER_EPOCH / 1e9
    if per > MAX_FLIGHT_EPOCHS or total > MAX_TOTAL_EPOCHS:
        raise SizeError(f"{where}: {count:g} flight(s) × {per:.3g} samples = {total:.3g} epochs "
                        f"(≈ {est_gb:.3g} GB of trajectories and maps) exceeds the limit of "
                        f"{MAX_TOTAL_EPOCHS:,} epochs in total and {MAX_FLIGHT_EPOCHS:,} per "
                        "flight; use fewer or shorter flights or a larger dt_s")
    if per < MIN_SAMPLES:
        raise SizeError(f"{where}: duration_s = {duration_s:g} s gives {per:.3g} sample(s) at "
                        f"dt_s = {dt_s:g} s; a flight needs at least {MIN_SAMPLES} samples "
                        f"(duration_s >= {MIN_SAMPLES} × dt_s)")
    return int(total)

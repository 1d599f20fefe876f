"""glibc's heap reuse restored inside the engine's tasks (:func:`heap_reuse`).

A Dask nanny starts its worker with ``MALLOC_TRIM_THRESHOLD_=65536`` (the default of
``distributed.nanny.pre-spawn-environ``), so that freed memory goes back to the system.
Setting any of glibc's malloc thresholds switches off its *dynamic* mmap threshold: every
allocation over 128 KiB — every NumPy temporary of a chunk's maps — is then a fresh
``mmap`` whose pages are faulted in and zeroed on first touch, and unmapped when freed.
Measured on the 64-flight risk problem in one process (2-core VM): 11.2 s wall, 1.6 s
system time without the variable; 18.4 s wall, 8.2 s system time with it.

Inside a task allocations up to 32 MiB (the ceiling of glibc's dynamic rule) are reused
from the heap, and the heap's free top is kept up to 1 GiB. When the worker has run no
task for :data:`IDLE_S` seconds the thresholds go back to the environment's values
(glibc's defaults where the environment sets none) and ``malloc_trim(0)`` returns the free
memory, as the nanny intended — so tasks that follow one another (a pass over the chunks)
keep their pages, and an idle worker holds no more than before. Measured on a chunk of 16
generated flight-hours (scan, 1 Hz, 21 parameters; one process with the nanny's variable,
five chunks): the heap trimmed past 64 MiB within a task and returned after each one,
1 470 page faults and 5.2 ms of system time per flight-hour; kept between them and trimmed
past 1 GiB, 295 faults and 1.1 ms, and a fifth less user time (46.4 against 56.0 ms).
Without those variables in the environment, or off glibc, nothing is changed. Results are
unaffected (only where the allocator finds its memory).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import os
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, TypeVar

__all__ = ["heap_reuse", "with_heap_reuse", "THRESHOLD_VARIABLES", "IDLE_S"]

#: glibc's ``mallopt`` parameters (malloc.h) and their environment variables.
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
#: Environment variables whose presence switches off glibc's dynamic mmap threshold.
THRESHOLD_VARIABLES = ("MALLOC_TRIM_THRESHOLD_", "MALLOC_MMAP_THRESHOLD_", "MALLOC_TOP_PAD_",
                       "MALLOC_MMAP_MAX_")
#: Inside a task: mmap above 32 MiB (glibc's dynamic rule at its 64-bit ceiling), trim the
#: heap top past 1 GiB (``mallopt`` takes a C int).
_TASK_MMAP, _TASK_TRIM = 32 * 2**20, 2**30
#: Seconds without a task after which the heap goes back to the system.
IDLE_S = 1.0
#: Largest value ``mallopt`` takes (a C int).
_INT_MAX = 2**31 - 1
#: glibc's static defaults (used where the environment names none).
_DEFAULT_MMAP, _DEFAULT_TRIM = 128 * 2**10, 128 * 2**10
_LOCK = threading.Lock()
#: Tasks running, and the timer that gives the heap back once none has run for IDLE_S;
#: the task's thresholds are in effect while either is there.
_STATE: dict[str, Any] = {"users": 0, "timer": None}
F = TypeVar("F", bound=Callable[..., Any])


@functools.cache
def _libc() -> Any | None:
    """glibc's handle with ``mallopt`` and ``malloc_trim``, or None (not glibc); looked up
    once per process (``find_library`` runs ``ldconfig``)."""
    name = ctypes.util.find_library("c")
    if name is None:
        return None
    try:
        lib = ctypes.CDLL(name)
    except OSError:
        return None
    if not (hasattr(lib, "mallopt") and hasattr(lib, "malloc_trim")):
        return None
    return lib


def _env_bytes(name: str, default: int) -> int:
    """The byte count the environment gives glibc for ``name``, else ``default`` (at most
    what ``mallopt`` takes)."""
    try:
        return min(int(os.environ[name]), _INT_MAX)
    except (KeyError, ValueError):
        return default


def _static_thresholds() -> bool:
    """True when the environment has switched off glibc's dynamic mmap threshold."""
    return any(v in os.environ for v in THRESHOLD_VARIABLES)


@contextmanager
def heap_reuse() -> Iterator[None]:
    """Reuse the heap for NumPy temporaries while the block runs (module docstring).

    Reference-counted: concurrent tasks in one worker share the setting, and the
    environment's thresholds come back (with ``malloc_trim(0)``) :data:`IDLE_S` seconds
    after the last one ended, unless another task began in between. A no-op unless the
    environment sets a glibc threshold and the C library is glibc.

    Yields
    ------
    None
        Control to the block.
    """
    lib = _libc() if _static_thresholds() else None
    if lib is None:
        yield
        return
    with _LOCK:
        if _STATE["timer"] is not None:          # a task again before the heap went back
            _STATE["timer"].cancel()
            _STATE["timer"] = None
        elif _STATE["users"] == 0:
            lib.mallopt(_M_MMAP_THRESHOLD, _TASK_MMAP)
            lib.mallopt(_M_TRIM_THRESHOLD, _TASK_TRIM)
        _STATE["users"] += 1
    try:
        yield
    finally:
        with _LOCK:
            _STATE["users"] -= 1
            if _STATE["users"] == 0:
                timer = threading.Timer(IDLE_S, _give_back, args=(lib,))
                timer.daemon = True
                _STATE["timer"] = timer
                timer.start()


def _give_back(lib: Any) -> None:
    """The environment's thresholds again and the free memory returned (``malloc_trim``),
    unless a task began since this timer was started (in the timer's thread)."""
    with _LOCK:
        if _STATE["users"] or _STATE["timer"] is not threading.current_thread():
            return
        _STATE["timer"] = None
        lib.mallopt(_M_MMAP_THRESHOLD, _env_bytes("MALLOC_MMAP_THRESHOLD_", _DEFAULT_MMAP))
        lib.mallopt(_M_TRIM_THRESHOLD, _env_bytes("MALLOC_TRIM_THRESHOLD_", _DEFAULT_TRIM))
        lib.malloc_trim(0)


def with_heap_reuse(fn: F) -> F:
    """``fn`` run inside :func:`heap_reuse` (a decorator for the engine's task functions).

    Parameters
    ----------
    fn
        A task function.

    Returns
    -------
    callable
        ``fn`` wrapped, with its name and docstring.
    """
    @functools.wraps(fn)
    def run(*args: Any, **kwargs: Any) -> Any:
        with heap_reuse():
            return fn(*args, **kwargs)
    return run  # type: ignore[return-value]

"""NumPy's transparent-huge-page advice switched off while the maps are built
(:func:`_small_pages`): their arrays are written once, right after they are allocated, so
the first touch of their pages is what costs."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager

try:                                    # NumPy ≥ 2
    from numpy._core.multiarray import _set_madvise_hugepage
except ImportError:                     # pragma: no cover - NumPy 1.x
    try:
        from numpy.core.multiarray import _set_madvise_hugepage
    except ImportError:
        _set_madvise_hugepage = None
_PAGES_LOCK = threading.Lock()
_PAGES_STATE: dict[str, object] = {"users": 0, "previous": None}


@contextmanager
def _small_pages() -> Iterator[None]:
    """NumPy's transparent-huge-page advice off while the maps are built (restored after;
    reference-counted for concurrent calls). The maps' arrays are written once, right
    after they are allocated, so their first touch is what costs: measured on the 2-core
    VM of benchmarks/bench_maps.py, faulting in 462 MiB of ``states`` took 1.2–4.4 s with
    huge pages and 0.22–0.29 s with 4 KiB pages, and the whole 10 Hz paper/Euler run
    (40 flights × 1 h) went from 9.4–10.0 s to 3.9–5.3 s with the transitions built
    serially. Results are unaffected (only the kernel's page size of the buffers)."""
    if _set_madvise_hugepage is None:
        yield
        return
    with _PAGES_LOCK:
        if _PAGES_STATE["users"] == 0:
            _PAGES_STATE["previous"] = _set_madvise_hugepage(False)
        _PAGES_STATE["users"] += 1
    try:
        yield
    finally:
        with _PAGES_LOCK:
            _PAGES_STATE["users"] -= 1
            if _PAGES_STATE["users"] == 0:
                _set_madvise_hugepage(bool(_PAGES_STATE["previous"]))

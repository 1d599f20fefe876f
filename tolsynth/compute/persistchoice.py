"""Where a Dask run keeps its chunks between passes when ``persist = "auto"``
(:func:`choose_persist`): in the workers' memory, in files on their local disks, or
nowhere (made again every pass)."""

from __future__ import annotations

import os
from typing import Any

__all__ = ["choose_persist", "PERSIST_MEMORY_SHARE", "PERSIST_DISK_SHARE"]

#: ``persist = "auto"`` keeps the chunks in memory up to this share of the workers' limit.
PERSIST_MEMORY_SHARE = 0.5
#: … else in files up to this share of the free disk of the workers' local directories.
PERSIST_DISK_SHARE = 0.5


def _local_disk() -> tuple[str, int, int]:
    """(host, device, free bytes) of this worker's local directory (where chunks spill)."""
    import shutil
    import socket

    from tolsynth.compute.source import spill_dir

    where = spill_dir()
    return socket.gethostname(), int(os.stat(where).st_dev), int(shutil.disk_usage(where).free)


def choose_persist(client: Any, expected_bytes: float | None,
                   expected_spill_bytes: float | None) -> tuple[bool, bool, dict]:
    """Keep the chunks in the workers' memory when all of them (``expected_bytes``) fit in
    :data:`PERSIST_MEMORY_SHARE` of the workers' total memory limit (``scheduler_info()``;
    a worker without a limit counts as the memory of this machine); else in mapped files on
    their disks (``"disk"``) when the files (``expected_spill_bytes``, shared evenly by the
    workers) fit in :data:`PERSIST_DISK_SHARE` of the free space of every disk their local
    directories are on (workers on one disk add up); else made again every pass.

    Parameters
    ----------
    client
        A ``distributed.Client`` of the cluster.
    expected_bytes
        Estimated bytes of every chunk's maps and rows in memory.
    expected_spill_bytes
        Estimated bytes of every chunk's file (None: ``expected_bytes``).

    Returns
    -------
    persist, spill : bool
        Keep the chunks; keep them in files.
    record : dict
        summary.json ``compute.persist_choice``: ``persist`` (True, ``"disk"`` or False),
        ``estimated_bytes``, ``workers_memory_bytes``, ``share``, ``reason`` and, past the
        memory, ``estimated_spill_bytes`` and ``disk_share``.
    """
    import psutil

    workers = client.scheduler_info().get("workers", {})
    limits = [int(w.get("memory_limit") or 0) for w in workers.values()]
    if limits and all(limits):
        total, where = float(sum(limits)), f"{len(limits)} workers' memory_limit"
    else:
        total = float(psutil.virtual_memory().total)
        where = "this machine's memory (a worker has no memory_limit)"
    need = float(expected_bytes or 0.0)
    fits = need <= PERSIST_MEMORY_SHARE * total
    memory = (f"the chunks' maps (~{need / 1e9:.3g} GB) {'fit' if fits else 'exceed'}"
              f" {PERSIST_MEMORY_SHARE:.0%} of {where} ({total / 1e9:.3g} GB)")
    record: dict = {"persist": True, "estimated_bytes": int(need),
                    "workers_memory_bytes": int(total), "share": PERSIST_MEMORY_SHARE,
                    "reason": memory}
    if fits:
        return True, False, record
    disk_need = float(expected_spill_bytes if expected_spill_bytes is not None else need)
    short = _disk_shortfall(client, disk_need)
    record |= {"estimated_spill_bytes": int(disk_need), "disk_share": PERSIST_DISK_SHARE}
    if short is None:
        record["persist"] = "disk"
        record["reason"] = memory + (f"; their files (~{disk_need / 1e9:.3g} GB) fit "
                                     f"{PERSIST_DISK_SHARE:.0%} of the workers' free local disk")
        return True, True, record
    record["persist"] = False
    record["reason"] = memory + (f"; their files (~{disk_need / 1e9:.3g} GB) exceed "
                                 f"{PERSIST_DISK_SHARE:.0%} of the free disk of {short}: the "
                                 "maps are made again every round")
    return False, False, record


def _disk_shortfall(client: Any, need: float) -> str | None:
    """None when every disk of the workers' local directories has room for its workers'
    share of ``need`` bytes (within :data:`PERSIST_DISK_SHARE` of its free space), else the
    first disk short of it, described (host, free GB)."""
    disks: dict[tuple[str, int], list[int]] = {}
    for host, dev, free in client.run(_local_disk).values():
        disks.setdefault((host, dev), []).append(free)
    n = sum(len(v) for v in disks.values()) or 1
    for (host, _), frees in disks.items():
        share = need * len(frees) / n
        if share > PERSIST_DISK_SHARE * min(frees):
            return (f"{len(frees)} worker(s) on {host} ({min(frees) / 1e9:.3g} GB free, "
                    f"~{share / 1e9:.3g} GB needed)")
    return None

"""Fleet scale: N synthetic 1-h flights as CSV files solved on a Dask cluster of
separate ``dask scheduler`` / ``dask worker`` processes; wall time, memory, ratio to the
naive recurrence loop. Writes ``results/bench/fleet.json``.

Each solve is ``tolsynth solve PROBLEM --out DIR --no-plots --no-report`` in its own
subprocess (ball, uniform and log-volume box, worst case of the navigation-grade spec,
2 km at 1 h, INS verification of the extreme points on); the client's peak RSS and the
peak of client + scheduler + workers (sum of the RSS of all their processes, sampled every
second; a process tree's peak is at least the largest kernel high-water mark VmHWM of its
processes, read at each sample)
are recorded, and the CPU seconds (user + system) of the client and of every cluster
process during the solve (``cpu_s``: steadier than wall time on a shared machine). Two naive loops, timed in the same run on 36 flight-hours and scaled
linearly to N: the reference (``ratio_to_naive``) is the plain Python loop
X ← Φ_i X + Γ_i (7×7 @ 7×21) over every flight's steps — the loop timed at
0.21–0.23 s for 36 × 3600 steps, :func:`bench_workflow.naive_recurrence`; a stricter one
(``ratio_to_naive_stacked``) stacks all flights in one (n, 7, 7) @ (n, 7, 21) product per
step (~8× faster than the issue's loop).

    python benchmarks/bench_fleet.py --flights-dir DIR [--counts 200 1000] [--persist-both 200]

Flights are generated with ``tolsynth generate --count N --seed 5 --duration-s 3600`` into
``--flights-dir`` when it holds fewer than max(counts) CSVs (that time is reported apart).
"""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import psutil

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import ROOT, write_json  # noqa: E402
from bench_workflow import naive_recurrence  # noqa: E402

PY = sys.executable
DASK = str(Path(PY).with_name("dask"))


def naive_loop_s(n_flights: int = 36, steps: int = 3600, m: int = 21) -> float:
    """Seconds of the plain recurrence loop over ``steps`` epochs, flights stacked."""
    rng = np.random.default_rng(0)
    M = np.eye(7) + 1e-3 * rng.standard_normal((n_flights, 7, 7))
    G = 1e-3 * rng.standard_normal((n_flights, 7, m))
    y = np.zeros((n_flights, 7, m))
    t0 = time.perf_counter()
    for _ in range(steps):
        y = M @ y + G
    return time.perf_counter() - t0


def _status_kib(pid: int, field: str) -> int:
    """A ``/proc/<pid>/status`` field in bytes (``VmHWM``: the peak RSS since the process
    started), 0 if the process is gone."""
    try:
        with open(f"/proc/{pid}/status") as fh:
            for line in fh:
                if line.startswith(field + ":"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 0


def _rss_anon(pid: int) -> int:
    """Anonymous resident memory [bytes] of a process (RssAnon: not the file pages it maps,
    which the kernel can drop at any time), 0 where /proc does not say."""
    return _status_kib(pid, "RssAnon")


class Sampler:
    """Peak RSS [bytes] of a set of process trees, sampled in a thread (``peak``; ``peak_anon``
    the same for anonymous memory only). A tree's peak is at least the largest kernel
    high-water mark (VmHWM) of its processes, so a tree whose memory is one process's (the
    client; a ``dask worker`` launcher and the worker process it spawned) has that peak up
    to its last second; the sum over trees is as sampled. The period is 1 s: at 0.2 s the sampler (psutil walks
    every process of each tree) took 6 % of a core through a 67-min run."""

    def __init__(self, pids: dict[str, int], period: float = 1.0) -> None:
        self.pids, self.period = pids, period
        self.peak = {k: 0 for k in pids} | {"total": 0}
        self.peak_anon = {k: 0 for k in pids} | {"total": 0}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    @staticmethod
    def _tree_rss(pid: int) -> tuple[int, int, int]:
        """(RSS, anonymous RSS, largest VmHWM) of a process and its descendants [bytes]."""
        try:
            p = psutil.Process(pid)
            procs = [p] + p.children(recursive=True)
        except psutil.Error:
            return 0, 0, 0
        total = anon = hwm = 0
        for q in procs:
            try:
                total += q.memory_info().rss
                anon += _rss_anon(q.pid)
                hwm = max(hwm, _status_kib(q.pid, "VmHWM"))
            except psutil.Error:
                pass
        return total, anon, hwm

    def _run(self) -> None:
        while not self._stop.is_set():
            now = {k: self._tree_rss(pid) for k, pid in self.pids.items()}
            for peak, i in ((self.peak, 0), (self.peak_anon, 1)):
                for k, v in now.items():
                    peak[k] = max(peak[k], v[i])
                peak["total"] = max(peak["total"], sum(v[i] for v in now.values()))
            for k, v in now.items():
                self.peak[k] = max(self.peak[k], v[2])
            self._stop.wait(self.period)

    def __enter__(self) -> Sampler:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start_cluster(workers: int, env: dict, work: Path, profiler: bool = False
                  ) -> tuple[str, list[subprocess.Popen]]:
    """A ``dask scheduler`` and ``workers`` ``dask worker --nthreads 1`` processes on this
    machine; the workers without Dask's statistical profiler unless ``profiler`` (as the
    clusters guide advises: it cost 11-12 % of their CPU in a scan)."""
    port = _free_port()
    worker_env = dict(env, DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=str(bool(profiler)))
    addr = f"tcp://127.0.0.1:{port}"
    work.mkdir(parents=True, exist_ok=True)
    log = open(work / "cluster.log", "w")  # noqa: SIM115 - open while the cluster runs
    procs = [subprocess.Popen([DASK, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                               "--no-dashboard"], env=env, stdout=log, stderr=log)]
    time.sleep(3.0)
    for _ in range(workers):
        procs.append(subprocess.Popen([DASK, "worker", addr, "--nthreads", "1",
                                       "--nworkers", "1", "--no-dashboard",
                                       "--memory-limit", "0"], env=worker_env, stdout=log,
                                      stderr=log))
    from distributed import Client

    with Client(addr, timeout="60s") as c:
        c.wait_for_workers(workers, timeout=120)
    return addr, procs


def stop_cluster(procs: list[subprocess.Popen]) -> None:
    """Terminate the workers, then the scheduler; kill what does not exit within 30 s."""
    for p in procs[::-1]:
        p.terminate()
    for p in procs:
        try:
            p.wait(timeout=30)
        except subprocess.TimeoutExpired:
            p.kill()


def write_problem(path: Path, files: list[Path], compute: dict) -> None:
    from tolsynth.app.problem import DEMO, to_toml

    d = {k: v for k, v in DEMO.items() if k not in ("trajectories", "output")}
    d["title"] = f"fleet benchmark, {len(files)} flights"
    d["trajectories"] = {"files": [str(f) for f in files]}
    d["compute"] = compute
    d["output"] = {"plots": False, "report": False, "verify": True}
    path.write_text(to_toml(d))


def _cpu_s(pids: dict[str, int]) -> dict[str, float]:
    """User + system CPU seconds so far of each running process and its children."""
    out = {}
    for name, pid in pids.items():
        try:
            procs = [psutil.Process(pid)]
            procs += procs[0].children(recursive=True)
            out[name] = sum(sum(p.cpu_times()[:2]) for p in procs)
        except psutil.Error:
            out[name] = float("nan")
    return out


def solve(problem: Path, out: Path, env: dict, cluster_pids: dict[str, int]) -> dict:
    """One ``tolsynth solve`` subprocess; wall time, peak memory and the CPU seconds of the
    client (its own rusage once it exited) and of the cluster's processes during it."""
    import json
    import resource

    cpu0 = _cpu_s(cluster_pids)
    child0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.Popen([PY, "-m", "tolsynth", "solve", str(problem), "--out", str(out),
                             "--no-plots", "--no-report", "--quiet"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    with Sampler({"client": proc.pid, **cluster_pids}) as smp:
        stdout, stderr = proc.communicate()
    wall = time.perf_counter() - t0
    child1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu1 = _cpu_s(cluster_pids)
    if proc.returncode != 0:
        raise RuntimeError(f"solve failed ({proc.returncode}): {stderr.strip()[-500:]}")
    summary = json.loads((out / "summary.json").read_text())
    cpu = {k: cpu1[k] - cpu0[k] for k in cpu1}
    cpu["client"] = ((child1.ru_utime - child0.ru_utime)
                     + (child1.ru_stime - child0.ru_stime))
    cpu["total"] = sum(cpu.values())
    return {"wall_s": wall, "cpu_s": cpu,
            "peak_rss_bytes": smp.peak, "peak_rss_anon_bytes": smp.peak_anon,
            "timings": summary["timings"],
            "compute": summary.get("compute"), "ball_radius": summary["ball"]["radius"],
            "box_uniform_scale": summary["box_uniform"]["objective_value"],
            "worst_case_m": summary["worst_case"]["max_error_m"],
            "guaranteed": {k: summary[k]["certificate"]["guaranteed"]
                           for k in ("ball", "box_uniform", "box_logvolume")}}


def ensure_flights(d: Path, n: int, env: dict) -> float | None:
    have = sorted(d.glob("*.csv")) if d.is_dir() else []
    if len(have) >= n:
        return None
    t0 = time.perf_counter()
    subprocess.run([PY, "-m", "tolsynth", "generate", "--count", str(n), "--seed", "5",
                    "--duration-s", "3600", "--out", str(d), "--quiet"], env=env, check=True)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--flights-dir", type=Path, default=Path("/tmp/tolsynth_fleet/flights"))
    ap.add_argument("--counts", type=int, nargs="+", default=[200, 1000])
    ap.add_argument("--persist-both", type=int, default=200,
                    help="flight count also solved with persist = false (0: none)")
    ap.add_argument("--persist", choices=("memory", "disk"), default="memory",
                    help="where the runs of --counts keep their chunks between rounds")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--chunk", type=int, default=8)
    ap.add_argument("--work", type=Path, default=Path("/tmp/tolsynth_fleet"))
    args = ap.parse_args()
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    gen_s = ensure_flights(args.flights_dir, max(args.counts), env)
    files = sorted(args.flights_dir.glob("*.csv"))
    naive36 = naive_recurrence(36, 3600)                    # the reference loop
    stacked36 = min(naive_loop_s() for _ in range(3))
    (ROOT / "results" / "bench").mkdir(parents=True, exist_ok=True)
    addr, procs = start_cluster(args.workers, env, args.work)
    rows = []
    try:
        pids = {"scheduler": procs[0].pid} | {f"worker_{i}": p.pid
                                              for i, p in enumerate(procs[1:])}
        runs = [(n, True if args.persist == "memory" else "disk") for n in args.counts]
        if args.persist_both:
            runs.insert(1 if len(runs) > 1 else 0, (args.persist_both, False))
        for n, persist in runs:
            mode = {True: "persist", False: "recompute"}.get(persist, persist)
            prob = args.work / f"fleet_{n}_{mode}.toml"
            prob.parent.mkdir(parents=True, exist_ok=True)
            write_problem(prob, files[:n], {"engine": "dask", "scheduler": addr,
                                            "persist": persist, "chunk_flights": args.chunk})
            r = solve(prob, args.work / f"out_{n}_{persist}", env, pids)
            r.update(flights=n, flight_hours=n, persist=persist,
                     naive_loop_s=naive36 * n / 36.0,
                     ratio_to_naive=r["wall_s"] / (naive36 * n / 36.0),
                     naive_loop_stacked_s=stacked36 * n / 36.0,
                     ratio_to_naive_stacked=r["wall_s"] / (stacked36 * n / 36.0))
            rows.append(r)
            pk = r["peak_rss_bytes"]
            print(f"{n:5d} flights persist={persist!s:5}: wall {r['wall_s']:7.1f} s, "
                  f"naive {naive36 * n / 36:6.2f} s ({r['ratio_to_naive']:5.1f}x; stacked "
                  f"{r['ratio_to_naive_stacked']:5.1f}x), client "
                  f"peak {pk['client'] / 2**30:5.2f} GiB, all {pk['total'] / 2**30:5.2f} GiB",
                  flush=True)
    finally:
        stop_cluster(procs)
    pers = {r["flights"]: r for r in rows if r["persist"]}
    extra = {"naive_loop_36_flight_hours_s": naive36,
             "naive_loop_stacked_36_flight_hours_s": stacked36, "generate_s": gen_s,
             "workers": args.workers, "chunk_flights": args.chunk, "cpus": os.cpu_count()}
    if len(args.counts) >= 2 and args.counts[0] in pers and args.counts[-1] in pers:
        extra["wall_ratio_last_to_first"] = (pers[args.counts[-1]]["wall_s"]
                                             / pers[args.counts[0]]["wall_s"])
        print(f"wall time {args.counts[-1]} / {args.counts[0]} flights: "
              f"{extra['wall_ratio_last_to_first']:.2f}x")
    write_json("fleet", rows + [extra])


if __name__ == "__main__":
    main()

"""Load test with wrk against a real uvicorn server on loopback.

    python benchmarks/load_test.py [--duration 60] [--workers 2] [--connections 32]

Reports throughput, latency percentiles and errors for POST /api/v1/forces (200 points) and
POST /api/v1/identified/step, and the resident memory of the server processes over the run.
Targets (issue 6, 2-core machine): >= 500 requests/s for /forces with p99 < 50 ms and no errors;
memory stable over a 60 s run. The test suite runs a 3 s version (tests/test_load.py).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx
import numpy as np

if __package__ in (None, ""):  # run as a script: make the repository importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests.support.servers import start_app  # noqa: E402


def forces_body(n: int = 200) -> dict:
    rng = np.random.default_rng(0)
    L = (rng.uniform(0.6, 0.99, n) * 0.0856).tolist()
    p = rng.uniform(0, 2e5, (3, n)).tolist()
    return {"model": "identified", "geometry": {"r_e": 0.0658, "r_i": 0.0601, "r_c": 0.0501, "L_fe": 0.0856,
                                                 "L_fc": 0.0856},
            "identified": {"k": 7800, "c_m": 0.005, "c_e": 0.1134, "c_c": 0.2269},
            "points": {"L": L, "p_c": p[0], "p_i": p[1], "p_e": p[2]}}


STEP_BODY = {"preset": "prototype", "mode": "tension", "supply_pressure": 75e3, "L": 0.0753, "n_samples": 201}


def _rss_kb(pids) -> int:
    total = 0
    for pid in pids:
        try:
            for line in Path(f"/proc/{pid}/status").read_text().splitlines():
                if line.startswith("VmRSS:"):
                    total += int(line.split()[1])
        except FileNotFoundError:
            pass
    return total


def _cpu_seconds(pids) -> float:
    """User + system CPU time of the processes so far [s] (from /proc/PID/stat)."""
    total = 0
    for pid in pids:
        try:
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
            total += int(fields[11]) + int(fields[12])  # utime, stime
        except (FileNotFoundError, IndexError):
            pass
    return total / os.sysconf("SC_CLK_TCK")


def _tree(pid: int) -> list[int]:
    out = [pid]
    for p in Path("/proc").iterdir():
        if p.name.isdigit():
            try:
                if int(p.joinpath("stat").read_text().split()[3]) in out:
                    out.append(int(p.name))
            except (FileNotFoundError, IndexError, ValueError):
                pass
    return out


def start_server(workers: int):
    """The application with ``workers`` workers on a new database; returns (process, url)."""
    db = os.path.join(tempfile.mkdtemp(), "load.sqlite3")
    return start_app(["app.cli", "serve", "--workers", str(workers), "--no-access-log"], db)


def run_wrk(url: str, path: str, body: dict, duration: float, connections: int, threads: int = 2) -> dict:
    wrk = shutil.which("wrk")
    if wrk is None:
        raise RuntimeError("wrk is not installed (Debian package wrk)")
    script = tempfile.NamedTemporaryFile("w", suffix=".lua", delete=False)
    script.write('wrk.method = "POST"\nwrk.headers["Content-Type"] = "application/json"\n'
                 f"wrk.body = {json.dumps(json.dumps(body))}\n")
    script.close()
    out = subprocess.run([wrk, f"-t{threads}", f"-c{connections}", f"-d{max(1, int(duration))}s", "--latency",
                          "-s", script.name, url + path], capture_output=True, text=True, check=True).stdout
    res = {"raw": out}
    res["requests_per_s"] = float(re.search(r"Requests/sec:\s+([\d.]+)", out).group(1))
    for pct in ("50", "90", "99"):
        m = re.search(rf"\s{pct}(?:\.000)?%\s+([\d.]+)(us|ms|s)", out)
        res[f"p{pct}_ms"] = float(m.group(1)) * {"us": 1e-3, "ms": 1.0, "s": 1e3}[m.group(2)]
    m = re.search(r"Non-2xx or 3xx responses:\s+(\d+)", out)
    res["non_2xx"] = int(m.group(1)) if m else 0
    m = re.search(r"Socket errors: connect (\d+), read (\d+), write (\d+), timeout (\d+)", out)
    res["socket_errors"] = sum(map(int, m.groups())) if m else 0
    res["requests"] = int(re.search(r"(\d+) requests in", out).group(1))
    return res


SIMULATE_BODY = {"preset": "prototype", "load": {"mass": 5, "stiffness": 0, "damping": 2000,
                                                 "external_force": {"type": "constant", "value": 200}},
                 "supply_pressures": {"i": {"type": "step", "final": 75e3, "time": 0.01},
                                      "e": {"type": "step", "final": 75e3, "time": 0.01}},
                 "duration": 0.3, "L0": 0.0753, "n_samples": 601}
MEMORY_BOUND_MIB = 1500
"""What the server's processes (2 workers and their parent) may hold while saturated [MiB]."""


def saturate(duration: float, workers: int, clients: int) -> None:
    """``clients`` wrk connections on the expensive endpoints (half on step responses, half on load
    simulations) for ``duration`` s while a probe asks /health every 20 ms: its latency
    percentiles (target p99 < 100 ms), the expensive answers (2xx and 503 - a full pool answers 503
    at once, which is the bound working) and the peak memory (bound MEMORY_BOUND_MIB)."""
    proc, url = start_server(workers)
    try:
        pids = _tree(proc.pid)
        lat, rss, stop = [], [], threading.Event()

        def probe():
            with httpx.Client(timeout=10) as c:
                while not stop.is_set():
                    t0 = time.perf_counter()
                    c.get(url + "/api/v1/health").raise_for_status()
                    lat.append((time.perf_counter() - t0) * 1e3)
                    rss.append(_rss_kb(pids))
                    stop.wait(0.02)

        th = threading.Thread(target=probe)
        th.start()
        results = {}

        def hammer(path, body, n):
            results[path] = run_wrk(url, path, body, duration, n, threads=1)

        jobs = [threading.Thread(target=hammer, args=("/api/v1/identified/step", STEP_BODY, clients // 2)),
                threading.Thread(target=hammer, args=("/api/v1/identified/simulate", SIMULATE_BODY,
                                                      clients - clients // 2))]
        for j in jobs:
            j.start()
        for j in jobs:
            j.join()
        stop.set()
        th.join()
    finally:
        proc.terminate()
        proc.wait(30)
    p50, p99 = np.percentile(lat, [50, 99])
    print(f"saturated {duration:g} s, {workers} workers, {clients} clients on the expensive endpoints:")
    for path, r in results.items():
        print(f"  {path}: {r['requests_per_s']:.0f} req/s answered, {r['non_2xx']} of {r['requests']} were 503 "
              f"(pool full), {r['socket_errors']} socket errors")
    print(f"  GET /api/v1/health meanwhile: {len(lat)} probes, p50 {p50:.1f} ms, p99 {p99:.1f} ms, max "
          f"{max(lat):.1f} ms (target p99 < 100 ms)")
    print(f"  server memory peak {max(rss) / 1024:.0f} MiB (bound {MEMORY_BOUND_MIB} MiB)")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=60)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--connections", type=int, default=8)
    ap.add_argument("--saturate", type=int, metavar="CLIENTS",
                    help="instead: CLIENTS on the expensive endpoints while /health is probed (e.g. 16)")
    args = ap.parse_args()
    if args.saturate:
        return saturate(args.duration, args.workers, args.saturate)
    proc, url = start_server(args.workers)
    try:
        pids = _tree(proc.pid)
        httpx.post(url + "/api/v1/forces", json=forces_body()).raise_for_status()
        httpx.post(url + "/api/v1/identified/step", json=STEP_BODY).raise_for_status()
        samples = []
        stop = threading.Event()

        def sample():
            while not stop.is_set():
                samples.append((time.time(), _rss_kb(pids)))
                stop.wait(1.0)

        th = threading.Thread(target=sample)
        th.start()
        cpu0 = _cpu_seconds(pids)
        f = run_wrk(url, "/api/v1/forces", forces_body(), args.duration, args.connections)
        cpu_per_answer = (_cpu_seconds(pids) - cpu0) / max(f["requests"], 1)
        s = run_wrk(url, "/api/v1/identified/step", STEP_BODY, min(args.duration, 20), 8)
        stop.set()
        th.join()
    finally:
        proc.terminate()
        proc.wait(20)
    rss = [kb for _, kb in samples]
    third = max(1, len(rss) // 3)
    print(f"POST /api/v1/forces (200 points), {args.workers} workers, {args.connections} connections, "
          f"{args.duration:g} s: {f['requests_per_s']:.0f} req/s, p50 {f['p50_ms']:.1f} ms, p90 {f['p90_ms']:.1f} ms, "
          f"p99 {f['p99_ms']:.1f} ms, {f['requests']} requests, errors: {f['non_2xx']} non-2xx, "
          f"{f['socket_errors']} socket; server CPU {1e3 * cpu_per_answer:.3f} ms per answer (the machine's "
          f"{os.cpu_count()} CPUs would serve {os.cpu_count() / cpu_per_answer:.0f} req/s at that cost)")
    print(f"POST /api/v1/identified/step (0.3 s isometric response): {s['requests_per_s']:.0f} req/s, "
          f"p50 {s['p50_ms']:.1f} ms, p99 {s['p99_ms']:.1f} ms, errors: {s['non_2xx']} non-2xx, "
          f"{s['socket_errors']} socket")
    print(f"server memory (all processes): first third of the run {np.mean(rss[:third]) / 1024:.0f} MiB, last third "
          f"{np.mean(rss[-third:]) / 1024:.0f} MiB, peak {max(rss) / 1024:.0f} MiB over {len(rss)} samples")


if __name__ == "__main__":
    main()

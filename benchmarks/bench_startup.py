"""Start-up: from launching two workers to their first answers, against uvicorn's own --workers.

    python benchmarks/bench_startup.py [--runs 3]

Each run starts a server on a new SQLite database and a free loopback port and times, from the
launch: the first 200 answer of POST /api/v1/forces (200 points), and the moment both workers have
logged "Application startup complete" and a further 8 fresh connections (spread by the kernel over
the workers' sockets) have each had their /forces answered. ``bifac3 serve --workers 2`` (imports and
compiled kernels loaded once, workers forked) is timed alternately with ``python -m uvicorn
app.main:app --workers 2`` (each worker spawned, importing and loading everything itself), the
baseline, in the same run. Target (issue 15): <= 2 s to the first answer with two workers.
"""

from __future__ import annotations

import argparse
import os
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
from benchmarks.load_test import forces_body  # noqa: E402
from tests.support.servers import free_port  # noqa: E402

COMMANDS = {
    "bifac3 serve": [sys.executable, "-m", "app.cli", "serve", "--workers", "2"],
    "uvicorn --workers": [sys.executable, "-m", "uvicorn", "app.main:app", "--workers", "2"],
}


def one_run(command: list[str], timeout: float = 60.0) -> tuple[float, float]:
    """(seconds to the first /forces answer, seconds until both workers are up and answering)."""
    port = free_port()
    body = forces_body()
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, BIFAC3_DATABASE=str(Path(tmp) / "s.sqlite3"))
        t0 = time.perf_counter()
        proc = subprocess.Popen([*command, "--host", "127.0.0.1", "--port", str(port)], env=env,
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
        started, log = [], []

        def read():
            for line in proc.stdout:
                log.append(line)
                if "Application startup complete" in line:
                    started.append(time.perf_counter())

        reader = threading.Thread(target=read, daemon=True)
        reader.start()
        url = f"http://127.0.0.1:{port}/api/v1/forces"
        first = None
        try:
            while first is None:
                if time.perf_counter() - t0 > timeout or proc.poll() is not None:
                    raise RuntimeError(f"no answer within {timeout:g} s: {''.join(log)[-2000:]}")
                try:
                    if httpx.post(url, json=body, timeout=10).status_code == 200:
                        first = time.perf_counter() - t0
                except httpx.TransportError:
                    time.sleep(0.02)
            while len(started) < 2:
                if time.perf_counter() - t0 > timeout:
                    raise RuntimeError(f"the second worker did not start: {''.join(log)[-2000:]}")
                time.sleep(0.02)
            for _ in range(8):  # new connections: the kernel spreads them over both workers' sockets
                with httpx.Client() as c:
                    c.post(url, json=body, timeout=10).raise_for_status()
            both = time.perf_counter() - t0
        finally:
            os.killpg(proc.pid, 15)
            proc.wait(30)
    return first, both


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    args = ap.parse_args()
    times = {name: [] for name in COMMANDS}
    for _ in range(args.runs):
        for name, command in COMMANDS.items():  # alternately, so that both see the same machine
            times[name].append(one_run(command))
    print(f"machine: {os.cpu_count()} CPUs; {args.runs} runs each, alternately")
    for name, runs in times.items():
        first, both = np.array(runs).T
        print(f"{name:>18}: first /forces answer {first.min():.2f}-{first.max():.2f} s "
              f"(median {np.median(first):.2f}), both workers answering {both.min():.2f}-{both.max():.2f} s")
    ours, base = (np.median(np.array(times[n])[:, 0]) for n in COMMANDS)
    print(f"ratio uvicorn --workers / bifac3 serve, first answer: {base / ours:.1f} x   "
          f"(target <= 2 s: {'met' if ours <= 2.0 else 'NOT met'})")


if __name__ == "__main__":
    main()

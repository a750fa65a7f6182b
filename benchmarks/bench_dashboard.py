"""Responsiveness of the dashboard, measured in headless Chromium against a real server.

    python benchmarks/bench_dashboard.py [--runs 20]

Prints, over several runs: the time from navigation to the first rendered plot (target < 1.5 s),
and the time from an input change to the updated characteristics plot of the detailed design (target
< 150 ms), with the server's own time for the same request as the baseline in the same run.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import httpx
from playwright.sync_api import sync_playwright

if __package__ in (None, ""):  # run as a script: make the repository importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests.support.servers import start_app  # noqa: E402

ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
        "--disable-sync", "--disable-quic", "--no-first-run"]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=20)
    args = ap.parse_args()
    proc, url = start_app(["uvicorn", "app.main:app"], os.path.join(tempfile.mkdtemp(), "bench.sqlite3"))
    try:
        body = {"geometry": {"r_e": 0.0658, "r_i": 0.0601, "r_c": 0.0501, "L_fe": 0.0856, "L_fc": 0.0856},
                "pressures": [75e3, 150e3]}
        server = []
        for _ in range(args.runs):
            t0 = time.perf_counter()
            httpx.post(url + "/api/v1/detailed/characteristics", json=body).raise_for_status()
            server.append((time.perf_counter() - t0) * 1e3)
        with sync_playwright() as p:
            b = p.chromium.launch(executable_path="/usr/bin/chromium", args=ARGS)
            first, update = [], []
            for k in range(args.runs):
                page = b.new_page(viewport={"width": 1400, "height": 1000})
                page.goto(url + "/")
                page.wait_for_function("() => document.getElementById('plot-rapid-curves').data", timeout=60_000)
                first.append(page.evaluate("performance.now()"))
                page.wait_for_selector("body[data-ready='1']")
                page.click("#tab-detailed")
                for j in range(3):
                    t0 = page.evaluate("performance.now()")
                    page.fill("#detailed-r_c", f"{49.0 + 0.1 * ((k * 3 + j) % 10):.1f}")
                    page.wait_for_function(f"() => (window.bifac3.timing.lastRender.detailed || 0) > {t0}")
                    update.append(page.evaluate(
                        "window.bifac3.timing.lastRender.detailed - window.bifac3.timing.lastInputAt"))
                page.close()
            b.close()
    finally:
        proc.terminate()
        proc.wait(10)

    def stats(v):
        return f"median {statistics.median(v):.0f} ms, p90 {sorted(v)[int(0.9 * len(v))]:.0f} ms"

    print(f"first rendered plot after load: {stats(first)} (target < 1500 ms)")
    ratio = statistics.median(update) / statistics.median(server)
    print(f"input change -> updated characteristics plot: {stats(update)} (target < 150 ms), of which the "
          f"request alone (baseline, same run): {stats(server)}; ratio {ratio:.1f}x")


if __name__ == "__main__":
    main()

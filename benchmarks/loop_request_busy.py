"""POST /api/v1/identified/loop on a 10 000-sample campaign with the default candidates, alone and
while another loop runs as a job on the same server (issue 31: it must answer inside the request's
120 s budget).

    python benchmarks/loop_request_busy.py [--samples 10000] [--situations gain_damping static_friction]

In-process (the application with its job runner, SQLite in a temporary directory). The campaigns come
from the independent bench (tests/support/bench.py, other actuators than the prototype), one with
effects to find. Prints each answer's status and time, alone (the baseline in the same run) and with a
6 000-sample loop job running beside it, the ratio, and the ratio to the budget.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests.support.bench, from a checkout

import bifac3_model as bm  # noqa: E402
from app.main import create_app  # noqa: E402
from app.settings import Settings  # noqa: E402
from tests.support import bench  # noqa: E402

with warnings.catch_warnings():
    warnings.simplefilter("ignore")  # the test client's own deprecation notice
    from fastapi.testclient import TestClient


def upload(client, situation: str, size: int, seed: int):
    text, truth = bench.campaign(situation, size, seed)
    key = client.post(f"/api/v1/datasets?name={situation}-{size}", content=text.encode(),
                      headers={"content-type": "text/csv"}).json()["id"]
    return key, bm.Geometry(*bench.declared_geometry(truth)).as_dict()


def timed_loop(client, key, geometry) -> tuple[int, float, str]:
    t0 = time.perf_counter()
    r = client.post("/api/v1/identified/loop", json={"geometry": geometry, "dataset_id": key})
    seconds = time.perf_counter() - t0
    if r.status_code != 200:
        return r.status_code, seconds, r.text[:120]
    named = ", ".join(e["name"] for e in r.json()["effects"]) or "nothing named"
    return r.status_code, seconds, named


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=10_000)
    parser.add_argument("--situations", nargs="+", default=["gain_damping", "static_friction"])
    args = parser.parse_args()
    settings = Settings()
    with tempfile.TemporaryDirectory() as tmp, TestClient(create_app(Settings(database=f"{tmp}/b.sqlite3"))) as c:
        other_key, other_geometry = upload(c, "gain_damping", 6000, 1)
        for situation in args.situations:
            key, geometry = upload(c, situation, args.samples, 0)
            status, alone, named = timed_loop(c, key, geometry)
            print(f"{situation}, {args.samples} samples, alone: {status} in {alone:.1f} s ({named})", flush=True)
            job = c.post("/api/v1/loops", json={"geometry": other_geometry, "dataset_id": other_key}).json()
            while c.get(f"/api/v1/loops/{job['id']}").json()["status"] == "queued":
                time.sleep(0.05)
            status, busy, named = timed_loop(c, key, geometry)
            other = c.get(f"/api/v1/loops/{job['id']}").json()
            print(f"{situation}, {args.samples} samples, beside a running loop job ({other['status']} at "
                  f"{other['progress']:.2f} when it answered): {status} in {busy:.1f} s ({named})")
            print(f"    busy / alone = {busy / alone:.2f}; busy / budget ({settings.max_compute_seconds:g} s) = "
                  f"{busy / settings.max_compute_seconds:.2f}", flush=True)
            while c.get(f"/api/v1/loops/{job['id']}").json()["status"] in ("queued", "running"):
                time.sleep(0.2)


if __name__ == "__main__":
    main()

"""How long a cancelled loop job keeps its slot: from DELETE /api/v1/loops/{id} to the job's
status "cancelled", with the loop inside a fit of a 24 000-sample campaign.

    python benchmarks/cancel_loop_job.py [--repeats 5]

In-process (the application with its job runner, SQLite in a temporary directory). Prints each
latency and, as the baseline in the same run, the job runner's cancel poll (CANCEL_POLL) and the
target of 1 s (issue 10), with the ratios.
"""

from __future__ import annotations

import argparse
import tempfile
import time
import warnings

import bifac3_model as bm
from app.csv_import import dataset_csv
from app.jobs import CANCEL_POLL
from app.main import create_app
from app.settings import Settings
from bifac3_model.model.effects import Effect

with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)
    from fastapi.testclient import TestClient


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    P = bm.PROTOTYPE
    data, _ = bm.synthetic_campaign(P.geometry, P.identified, [Effect("friction", (6.0,))], seed=4,
                                    samples_per_sweep=920)
    with tempfile.TemporaryDirectory() as tmp, TestClient(create_app(Settings(database=f"{tmp}/b.sqlite3"))) as c:
        key = c.post("/api/v1/datasets?name=big", content=dataset_csv(data),
                     headers={"content-type": "text/csv"}).json()["id"]
        latencies = []
        for k in range(args.repeats):
            job = c.post("/api/v1/loops", json={"geometry": P.geometry.as_dict(), "dataset_id": key}).json()
            while c.get(f"/api/v1/loops/{job['id']}").json()["status"] != "running":
                time.sleep(0.01)
            time.sleep(1.0 + 0.37 * k)  # somewhere inside a fit
            asked = time.monotonic()
            c.delete(f"/api/v1/loops/{job['id']}")
            while c.get(f"/api/v1/loops/{job['id']}").json()["status"] == "running":
                time.sleep(0.005)
            latencies.append(time.monotonic() - asked)
            print(f"{data.n} samples, cancelled after {1.0 + 0.37 * k:.2f} s: slot free {latencies[-1]:.3f} s later",
                  flush=True)
    worst = max(latencies)
    print(f"\nworst {worst:.3f} s; / cancel poll ({CANCEL_POLL:g} s) = {worst / CANCEL_POLL:.2f}; "
          f"/ target (1 s) = {worst:.2f}: {'met' if worst <= 1.0 else 'MISSED'}")


if __name__ == "__main__":
    main()

"""The measured-data loop as a job resource: POST /api/v1/loops (202), GET /api/v1/loops/{id} (status,
progress, the report), DELETE (cancels within a second); the budget 422s."""


import numpy as np
import pytest

import bifac3_model as bm
from app.csv_import import dataset_csv
from bifac3_model.model.effects import Effect

from ..helpers import wait_job, wait_running
from .conftest import assert_error_names

P = bm.PROTOTYPE


def _upload(client, data, name):
    r = client.post(f"/api/v1/datasets?name={name}", content=dataset_csv(data), headers={"content-type": "text/csv"})
    assert r.status_code in (200, 201), r.text
    return r.json()["id"]


def _wait(client, job_id, timeout=120.0, seen=None):
    return wait_job(client, f"/api/v1/loops/{job_id}", timeout, seen)


def test_a_loop_job_reports_progress_and_gives_the_report_the_request_gives(client, geometry):
    data, _ = bm.synthetic_campaign(P.geometry, P.identified, [Effect("friction", (6.0,))], seed=3)
    key = _upload(client, data, "friction")
    r = client.post("/api/v1/loops", json={"geometry": geometry, "dataset_id": key})
    assert r.status_code == 202, r.text
    job = r.json()
    assert r.headers["location"].endswith(f"/api/v1/loops/{job['id']}") and job["report"] is None
    seen = []
    done = _wait(client, job["id"], seen=seen)
    assert done["status"] == "done" and done["progress"] == 1.0, done
    assert seen == sorted(seen)  # the bar never goes back
    direct = client.post("/api/v1/identified/loop", json={"geometry": geometry, "dataset_id": key}).json()
    assert done["report"]["conclusion"] == direct["conclusion"]
    assert done["report"]["heldout"]["after"]["rmse"] == pytest.approx(direct["heldout"]["after"]["rmse"], rel=1e-12)
    assert [e["name"] for e in done["report"]["effects"]] == ["friction"]
    # a loop is not another kind of job, and the other way round
    assert client.get("/api/v1/loops/nope").status_code == 404
    assert client.delete(f"/api/v1/loops/{job['id']}").status_code == 204
    assert client.get(f"/api/v1/loops/{job['id']}").status_code == 404


def test_a_cancelled_loop_stops_inside_its_fit_and_frees_its_slot(client, geometry):
    """Cancelled while it runs, the loop ends as cancelled with no report, and the next loop starts at
    once (the time it takes is measured by benchmarks/cancel_loop_job.py, not here)."""
    data, _ = bm.synthetic_campaign(P.geometry, P.identified, [Effect("friction", (6.0,))], seed=4,
                                    samples_per_sweep=400)
    key = _upload(client, data, "long")
    job = client.post("/api/v1/loops", json={"geometry": geometry, "dataset_id": key}).json()
    wait_running(client, f"/api/v1/loops/{job['id']}")  # inside its first fit
    r = client.delete(f"/api/v1/loops/{job['id']}")
    assert r.status_code == 202 and r.json()["cancel_requested"]
    end = _wait(client, job["id"])
    assert end["status"] == "cancelled" and end["report"] is None and "cancelled" in end["message"], end
    # its slot is free: the next loop runs (a worker runs one job at a time by default)
    again = client.post("/api/v1/loops", json={"geometry": geometry, "dataset_id": key, "candidates": ["friction"]})
    assert again.status_code == 202
    assert _wait(client, again.json()["id"], timeout=120)["status"] == "done"


def test_a_loop_past_its_budget_is_a_422_that_says_what_to_send(client, geometry):
    n = 30_000
    t = np.arange(n) * 0.01
    L = P.geometry.L_f * (0.8 + 0.1 * np.sin(t / 10))
    data = {"t": t.tolist(), "L": L.tolist(), "p_c": [0.0] * n, "p_i": [1e5] * n, "p_e": [1e5] * n,
            "F": [100.0] * n}
    body = assert_error_names(client.post("/api/v1/identified/loop", json={"geometry": geometry, "data": data}), "data")
    assert "POST /api/v1/loops" in str(body) and "samples" in str(body)
    # with fewer candidates the same data fit the request's budget; the job's budget is larger
    ok = client.post("/api/v1/loops", json={"geometry": geometry, "data": data, "candidates": ["friction"]})
    assert ok.status_code == 202, ok.text
    client.delete(f"/api/v1/loops/{ok.json()['id']}")

"""POST /api/v1/supply/loop and the job resource (POST /api/v1/jobs/supply-loop, GET/DELETE /api/v1/jobs/{id})."""


import pytest
from fastapi.testclient import TestClient

import bifac3_model as bm
from app.csv_import import dataset_csv
from app.main import create_app
from app.settings import Settings
from bifac3_model.supply.effects import SupplyEffect

from ..helpers import wait_job, wait_running
from .conftest import assert_error_names

P = bm.PROTOTYPE
LEAK = 2e-8


@pytest.fixture(scope="module")
def leaky():
    """Four compression-A runs (0.1 s) of the prototype with its central chamber leaking; run 3 held out."""
    return bm.synthetic_transient_campaign(P.geometry, P.identified, P.supply, modes=("compression_a",),
                                           reduced_lengths=(0.84, 0.88, 0.9, 0.92), duration=0.1, seed=7,
                                           supply_effects=(SupplyEffect("leak_c", (LEAK,)),))


@pytest.fixture(scope="module")
def long_campaign():
    """Eighteen 0.3 s runs in every mode: a loop on them takes tens of seconds, time to cancel it."""
    return bm.synthetic_transient_campaign(P.geometry, P.identified, P.supply, supply_pressures=(75e3, 150e3),
                                           seed=3, supply_effects=(SupplyEffect("leak_c", (LEAK,)),))


def _inline(data):
    return {k: (v.tolist() if hasattr(v, "tolist") else v) for k, v in data.as_dict().items()}


def _body(geometry, data, **extra):
    return {"geometry": geometry, "data": _inline(data), "candidates": ["leak_c", "valve_c"]} | extra


def _wait(client, job_id, timeout=300, seen=None):
    return wait_job(client, f"/api/v1/jobs/{job_id}", timeout, seen, poll=0.5)


@pytest.mark.slow  # a supply loop of several seconds
def test_the_loop_names_the_leak_and_its_model_drives_the_step_response(client, geometry, leaky):
    r = client.post("/api/v1/supply/loop", json=_body(geometry, leaky))
    assert r.status_code == 200, r.text
    rep = r.json()
    assert [e["name"] for e in rep["effects"]] == ["leak_c"]
    leak = rep["effects"][0]
    assert abs(leak["params"]["conductance"] - LEAK) < 3 * leak["stderr"]["conductance"]
    h = rep["heldout"]
    assert h["runs"] == [3] and rep["train_runs"] == [0, 1, 2]
    assert h["after_rmse"] < 1.3 * h["noise"] < h["before_rmse"]
    assert h["force_after_rmse"] < h["force_before_rmse"]
    assert set(rep["figures"]) == {"transients", "run_errors"} and rep["correction"] is None
    assert [r["run"] for r in rep["runs"]] == [0, 1, 2, 3] and rep["runs"][3]["heldout"]
    # the model it returns is what /identified/step takes, and it changes the answer
    model = rep["model"]
    assert model["supply_effects"] == [{"name": "leak_c", "params": leak["params"]}]
    step = {"preset": "prototype", "mode": "compression_a", "supply_pressure": 75e3, "L": 0.88 * P.geometry.L_f}
    plain = client.post("/api/v1/identified/step", json=step).json()
    fitted = client.post("/api/v1/identified/step", json=step | model).json()
    assert fitted["p_c"][-1] < plain["p_c"][-1] - 500  # the leak holds the central chamber below its supply


def test_bad_requests_name_their_field(client, geometry, leaky, friction_csv):
    assert_error_names(client.post("/api/v1/supply/loop", json=_body(geometry, leaky, heldout_runs=[0, 1, 2, 3])),
                       "heldout_runs")
    assert_error_names(client.post("/api/v1/supply/loop", json=_body(geometry, leaky, heldout_runs=[9])),
                       "heldout_runs")
    assert_error_names(client.post("/api/v1/supply/loop", json=_body(geometry, leaky, candidates=["friction"])),
                       "candidates")
    small = dict(geometry, L_fe=0.05, L_fc=0.05)  # the records' 72-79 mm lie beyond this actuator's L_f
    assert_error_names(client.post("/api/v1/supply/loop", json=_body(small, leaky)), "L_mm")
    static = client.post("/api/v1/datasets?name=bench", content=friction_csv,
                         headers={"content-type": "text/csv"}).json()["id"]
    body = {"geometry": geometry, "dataset_id": static}
    assert_error_names(client.post("/api/v1/supply/loop", json=body), "dataset_id")
    assert_error_names(client.post("/api/v1/jobs/supply-loop", json=body), "dataset_id")
    assert client.post("/api/v1/supply/loop", json={"geometry": geometry, "dataset_id": "nope"}).status_code == 404
    d = _inline(leaky)
    d["t"][5] = d["t"][4]  # a repeated time stamp within run 0
    assert_error_names(client.post("/api/v1/supply/loop", json={"geometry": geometry, "data": d}), "t")
    assert client.get("/api/v1/jobs").json() == []  # nothing was started


@pytest.fixture(scope="module")
def friction_csv():
    from bifac3_model.model.effects import Effect

    data, _ = bm.synthetic_campaign(P.geometry, P.identified, [Effect("friction", (10.0,))], seed=1)
    return dataset_csv(data)


def test_the_job_runs_reports_progress_and_gives_the_same_report(client, geometry, leaky):
    csv = dataset_csv(leaky)
    stored = client.post("/api/v1/datasets?name=leaky", content=csv, headers={"content-type": "text/csv"}).json()
    r = client.post("/api/v1/jobs/supply-loop", json={"geometry": geometry, "dataset_id": stored["id"],
                                                      "candidates": ["leak_c", "valve_c"]})
    assert r.status_code == 202, r.text
    job = r.json()
    assert r.headers["location"].endswith(f"/api/v1/jobs/{job['id']}") and job["status"] in ("queued", "running")
    assert job["kind"] == "supply_loop" and job["result"] is None
    done = _wait(client, job["id"])
    assert done["status"] == "done" and done["progress"] == 1.0, done
    assert [e["name"] for e in done["result"]["effects"]] == ["leak_c"]
    assert [j["id"] for j in client.get("/api/v1/jobs").json()] == [job["id"]]
    assert client.delete(f"/api/v1/jobs/{job['id']}").status_code == 204
    assert client.get(f"/api/v1/jobs/{job['id']}").status_code == 404


def test_a_cancelled_job_stops(client, geometry, long_campaign):
    r = client.post("/api/v1/jobs/supply-loop", json=_body(geometry, long_campaign, candidates=None))
    job_id = r.json()["id"]
    wait_running(client, f"/api/v1/jobs/{job_id}")
    r = client.delete(f"/api/v1/jobs/{job_id}")
    assert r.status_code == 202 and r.json()["cancel_requested"]
    job = _wait(client, job_id)
    assert job["status"] == "cancelled" and job["result"] is None  # stopped at a progress report, not at its end


def test_a_full_queue_is_a_503_with_retry_after(tmp_path, geometry, leaky, long_campaign):
    settings = Settings(database=str(tmp_path / "q.sqlite3"), max_jobs=1, max_queued_jobs=1)
    with TestClient(create_app(settings)) as c:
        first = c.post("/api/v1/jobs/supply-loop", json=_body(geometry, long_campaign, candidates=None))
        assert first.status_code == 202
        second = c.post("/api/v1/jobs/supply-loop", json=_body(geometry, leaky))
        assert second.status_code == 503 and second.headers["retry-after"]
        assert "queued" in second.json()["detail"][0]["msg"]
        c.delete(f"/api/v1/jobs/{first.json()['id']}")
        assert _wait(c, first.json()["id"], timeout=60)["status"] == "cancelled"


def test_an_unknown_job_is_a_404(client):
    assert client.get("/api/v1/jobs/none").status_code == 404
    assert client.delete("/api/v1/jobs/none").status_code == 404

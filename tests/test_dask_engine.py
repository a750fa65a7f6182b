"""Studies on a Dask cluster: a scheduler and two workers started here as separate processes (as a
deployment's cluster would be), the same study run locally and on the cluster, through the library and
through the API with BIFAC3_DASK_SCHEDULER set, and a DELETE that cancels the study's tasks."""

from __future__ import annotations

import os
import subprocess
import sys
import time
import warnings

import numpy as np
import pytest
from distributed import Client

from app.services.studies import open_engine
from app.settings import Settings
from bifac3_model.presets import PROTOTYPE_GEOMETRY as G
from bifac3_model.presets import PROTOTYPE_IDENTIFIED as K
from bifac3_model.presets import PROTOTYPE_SUPPLY as S
from bifac3_model.studies import DaskEngine, EngineUnavailableError, LocalEngine, make_engine, tolerance_study
from bifac3_model.studies.sensitivity import sensitivity_study
from tests.helpers import wait_job
from tests.support.servers import free_port

pytestmark = pytest.mark.slow  # a Dask cluster in subprocesses

with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)
    from fastapi.testclient import TestClient

POINTS = [{"mode": "tension", "L": 0.88 * G.L_f, "supply_pressure": 75e3},
          {"mode": "compression_a", "L": 0.80 * G.L_f, "supply_pressure": 150e3}]
TOL = {"r_e": 1e-4, "r_i": 1e-4, "r_c": 1e-4, "c_e": np.radians(0.5), "c_c": np.radians(0.5), "k": 0.05 * K.k}


@pytest.fixture(scope="module")
def scheduler():
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                               "--port", str(port), "--no-dashboard"], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, env=env)]
    time.sleep(0.5)
    procs += [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--nworkers", "1",
                                "--nthreads", "1", "--no-nanny", "--no-dashboard", "--name", f"bifac3-test-{i}"],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env) for i in range(2)]
    try:
        with Client(address, timeout=30) as c:
            c.wait_for_workers(2, timeout=90)
        yield address
    finally:
        for p in reversed(procs):  # the workers while their scheduler still answers them, then the scheduler
            p.terminate()
            try:
                p.wait(30)
            except subprocess.TimeoutExpired:
                p.kill()


def _distributions(r):
    return [(p.valid, p.force.as_dict(), p.t99.as_dict(), p.p_meets) for p in r.points]


def test_the_same_tolerance_study_on_the_cluster_as_in_process(scheduler):
    local = tolerance_study(G, K, S, samples=12_000, tolerances=TOL, points=POINTS, seed=7)
    engine = DaskEngine(scheduler)
    try:
        remote = tolerance_study(G, K, S, samples=12_000, tolerances=TOL, points=POINTS, seed=7, engine=engine)
    finally:
        engine.close()
    assert (remote.engine, remote.workers) == ("dask", 2)
    assert local.engine == "local"
    # the chunks are the same functions of the same draws: the statistics are equal, not just close
    assert _distributions(remote) == _distributions(local)


def test_a_sensitivity_study_on_the_cluster_equals_the_local_one(scheduler):
    bounds = {"r_e": [0.0648, 0.0668], "k": [7000.0, 8600.0]}
    local = sensitivity_study(G, K, S, samples=64, bounds=bounds, points=POINTS[:1])
    engine = DaskEngine(scheduler)
    try:
        remote = sensitivity_study(G, K, S, samples=64, bounds=bounds, points=POINTS[:1], engine=engine)
    finally:
        engine.close()
    for a, b in zip(local.outputs, remote.outputs, strict=True):
        for key in a.values:
            assert np.array_equal(a.values[key], b.values[key])


def _tasks_on(scheduler) -> int:
    with Client(scheduler, timeout=30) as c:
        return c.run_on_scheduler(lambda dask_scheduler: len(dask_scheduler.tasks))


def test_the_api_runs_on_the_cluster_and_a_delete_cancels_its_tasks(scheduler, monkeypatch, tmp_path):
    monkeypatch.setenv("BIFAC3_DASK_SCHEDULER", scheduler)
    from app.main import create_app
    from app.settings import Settings

    with TestClient(create_app(Settings(database=str(tmp_path / "designs.sqlite3")))) as client:
        body = {"kind": "tolerance", "preset": "prototype", "samples": 12_000, "seed": 7, "tolerances": TOL,
                "points": POINTS}
        r = client.post("/api/v1/studies", json=body)
        assert r.status_code == 202 and r.json()["engine"] == "dask"
        done = wait_job(client, r.headers["Location"], timeout=120)
        assert done["status"] == "done", done
        res = done["result"]
        assert (res["engine"], res["workers"]) == ("dask", 2)
        local = tolerance_study(G, K, S, samples=12_000, tolerances=TOL, points=POINTS, seed=7)
        for got, want in zip(res["points"], local.points, strict=True):
            assert got["force"] == pytest.approx(want.force.as_dict(), rel=1e-15)
            assert got["t99"] == pytest.approx(want.t99.as_dict(), rel=1e-15)

        # a big study: 60 chunks of 5000 actuators, about 15 s on the two workers
        r = client.post("/api/v1/studies", json={**body, "samples": 150_000})
        url = r.headers["Location"]
        deadline = time.monotonic() + 60
        while _tasks_on(scheduler) == 0 and time.monotonic() < deadline:
            time.sleep(0.1)
        assert _tasks_on(scheduler) > 0  # its tasks are on the cluster
        assert client.delete(url).status_code == 202
        t0 = time.monotonic()
        stopped = wait_job(client, url, timeout=120)
        assert stopped["status"] == "cancelled", stopped
        while _tasks_on(scheduler) and time.monotonic() - t0 < 60:
            time.sleep(0.1)
        assert _tasks_on(scheduler) == 0  # the scheduler holds none of its tasks any more
        assert stopped["progress"] < 0.9  # it stopped, it did not run to the end


def test_an_unreachable_cluster_is_named():
    with pytest.raises(EngineUnavailableError, match="127.0.0.1:9"):
        DaskEngine("tcp://127.0.0.1:9", timeout=1)
    assert isinstance(make_engine(""), LocalEngine)
    with pytest.raises(Exception, match="`scheduler` must be a scheduler address"):
        make_engine("localhost")
    with pytest.raises(Exception, match="BIFAC3_DASK_SCHEDULER"):  # the application names its setting
        open_engine(Settings(dask_scheduler="localhost").dask_scheduler)

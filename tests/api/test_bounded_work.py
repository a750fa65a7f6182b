"""Bounded work over real HTTP: a loop whose client goes away frees its slot, a computing budget stops
what would run too long, SIGTERM stops a server busy with a long loop.

Each is shown by what the server did, not by how soon (a busy machine is slower): the server's log says
the loop was stopped because its client went away, the budget's reason is given, the loop's client
is told of the shutdown. How soon a slot is free is measured by benchmarks/cancel_loops.py."""

import os
import signal
import subprocess
import sys
import threading
import time

import httpx
import pytest

import bifac3_model as bm
from tests.support.campaigns import GEOMETRY, LONG_LOOP, big_campaign_csv
from tests.support.servers import Drained, free_port, impatient_post, start_app, wait_healthy

pytestmark = pytest.mark.slow  # real servers busy with a 96 000-sample loop

HANG = 120.0
"""A slot still held, or a server still running, this long after it should not be [s]: a hang."""
@pytest.fixture(scope="module")
def big_csv():
    return big_campaign_csv()


def _upload(url, csv):
    r = httpx.post(url + "/api/v1/datasets?name=big", content=csv, headers={"content-type": "text/csv"}, timeout=120)
    assert r.status_code == 201, r.text
    return r.json()["id"]


def _fit_body() -> dict:
    d, _ = bm.synthetic_campaign(bm.PROTOTYPE.geometry, bm.PROTOTYPE.identified, (), seed=1)
    return {"geometry": GEOMETRY, "data": {k: getattr(d, k).tolist() for k in ("t", "L", "p_c", "p_i", "p_e", "F")}}


def _until_refused(url: str, fit_body: dict) -> None:
    """Small fits until one is refused (503): the loop holds the only slot, it is running."""
    give_up = time.monotonic() + HANG
    while httpx.post(url + "/api/v1/identified/fit", json=fit_body, timeout=HANG).status_code != 503:
        assert time.monotonic() < give_up, "the loop never took the slot"


def test_a_loop_whose_client_leaves_frees_its_slot_and_stops(tmp_path, big_csv):
    """One slot for expensive work. A loop on ~96 000 samples is started and its client gives up
    after 3 s; the slot is free again (a small fit answers 200, not 503), and the server's log says
    the loop was stopped because its client went away, rather than run to its end."""
    env = dict(os.environ, BIFAC3_MAX_HEAVY_REQUESTS="1")
    proc, url = start_app(["uvicorn", "app.main:app"], str(tmp_path / "b.sqlite3"), env=env, capture=True)
    output = Drained(proc)
    try:
        ds = _upload(url, big_csv)
        fit_body = _fit_body()
        gone = []
        client = threading.Thread(target=impatient_post, args=(url + "/api/v1/identified/loop",
                                                               LONG_LOOP | {"dataset_id": ds}, 3, gone))
        client.start()
        _until_refused(url, fit_body)
        client.join(HANG)
        assert gone, "the loop answered within 3 s: it is too short to test this"
        give_up = time.monotonic() + HANG
        while True:  # until a fit gets the slot
            busy = httpx.post(url + "/api/v1/identified/fit", json=fit_body, timeout=HANG)
            if busy.status_code != 503:
                break
            assert time.monotonic() < give_up, "the slot was never freed"
            time.sleep(0.02)
        assert busy.status_code == 200, busy.text
    finally:
        proc.terminate()
        proc.wait(HANG)
    log = output.text()
    assert "Stopped POST /api/v1/identified/loop: the computation was stopped: the client went away" in log, log[-3000:]


def test_a_computation_past_its_budget_is_stopped_with_a_reason(tmp_path, big_csv):
    env = dict(os.environ, BIFAC3_MAX_COMPUTE_SECONDS="1")
    proc, url = start_app(["uvicorn", "app.main:app"], str(tmp_path / "c.sqlite3"), env=env)
    try:
        ds = _upload(url, big_csv)
        r = httpx.post(url + "/api/v1/identified/loop", json=LONG_LOOP | {"dataset_id": ds}, timeout=HANG)
        assert r.status_code == 422 and "budget of 1 s" in r.json()["detail"][0]["msg"], r.text
    finally:
        proc.terminate()
        proc.wait(HANG)


def test_sigterm_stops_a_server_busy_with_a_long_loop(tmp_path, big_csv):
    """`bifac3 serve` with a loop running, and a shutdown timeout (1 s) shorter than the loop: SIGTERM
    waits that long for the requests in flight, then cancels the loop's request and stops the loop
    at its next check, which the server's log says (the loop was still running: it was stopped, not
    awaited to its end), and the process ends."""
    port = free_port()
    env = dict(os.environ, BIFAC3_DATABASE=str(tmp_path / "t.sqlite3"), BIFAC3_MAX_HEAVY_REQUESTS="1",
               BIFAC3_SHUTDOWN_TIMEOUT="1")
    proc = subprocess.Popen([sys.executable, "-m", "app.cli", "serve", "--port", str(port)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    output = Drained(proc)
    url = f"http://127.0.0.1:{port}"
    try:
        wait_healthy(url, proc)
        ds = _upload(url, big_csv)
        fit_body = _fit_body()

        def loop_client():  # retries at once while a fit holds the slot
            try:
                while httpx.post(url + "/api/v1/identified/loop", json=LONG_LOOP | {"dataset_id": ds},
                                 timeout=HANG).status_code == 503:
                    pass
            except httpx.HTTPError:  # the server went away
                pass

        threading.Thread(target=loop_client, daemon=True).start()
        _until_refused(url, fit_body)
        t0 = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        proc.wait(HANG)
        print(f"\nstopped {time.monotonic() - t0:.1f} s after SIGTERM")
    finally:
        if proc.poll() is None:
            proc.kill()
    log = output.text()
    assert "Stopped POST /api/v1/identified/loop: the server is shutting down" in log, log[-3000:]

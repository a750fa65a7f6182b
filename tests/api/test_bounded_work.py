"""Bounded work over real HTTP: a loop whose client goes away frees its slot at once, a computing
budget stops what would run too long, SIGTERM stops a server busy with a long loop."""

import os
import signal
import subprocess
import sys
import threading
import time

import httpx
import numpy as np
import pytest

import bifac3_model as bm
from tests.support.servers import free_port, impatient_post, start_app, wait_healthy

from ..helpers import dataset_csv

pytestmark = pytest.mark.slow  # real servers busy with a 96 000-sample loop

GEOMETRY = {"r_e": 0.0658, "r_i": 0.0601, "r_c": 0.0501, "L_fe": 0.0856, "L_fc": 0.0856}
LONG_LOOP = {"geometry": GEOMETRY, "candidates": ["friction"]}
"""A loop of ~96 000 samples with one candidate: within the request's budget of samples x candidates,
and tens of seconds long."""


def _big_csv(copies: int = 160) -> str:
    """The prototype's synthetic campaign (598 samples) repeated to ~96 000 samples, each copy later
    in time: a bench file of the size that kept a worker busy for half an hour."""
    P = bm.PROTOTYPE
    d, _ = bm.synthetic_campaign(P.geometry, P.identified, (), seed=3)
    span = float(d.t[-1] - d.t[0]) + 1.0
    parts = [bm.Dataset(t=d.t + k * span, L=d.L, p_c=d.p_c, p_i=d.p_i, p_e=d.p_e, F=d.F) for k in range(copies)]
    t, L, p_c, p_i, p_e, F = (np.concatenate([getattr(p, f) for p in parts]) for f in ("t", "L", "p_c", "p_i", "p_e",
                                                                                        "F"))
    rows = np.column_stack([t, L * 1e3, p_c / 1e3, p_i / 1e3, p_e / 1e3, F])
    lines = "\n".join(f"{a:.3f},{b:.4f},{c:.3f},{e:.3f},{f:.3f},{g:.2f}" for a, b, c, e, f, g in rows)
    return dataset_csv(parts[0]).split("\n", 1)[0] + "\n" + lines + "\n"  # the canonical header


@pytest.fixture(scope="module")
def big_csv():
    return _big_csv()


def _upload(url, csv):
    r = httpx.post(url + "/api/v1/datasets?name=big", content=csv, headers={"content-type": "text/csv"}, timeout=120)
    assert r.status_code == 201, r.text
    return r.json()["id"]


def test_a_loop_whose_client_leaves_frees_its_slot_within_a_second(tmp_path, big_csv):
    """One slot for expensive work. A loop on ~96 000 samples is started and its client gives up
    after 2 s; the slot is free again (a small fit answers 200, not 503) within 1 s of that."""
    env = dict(os.environ, BIFAC3_MAX_HEAVY_REQUESTS="1")
    proc, url = start_app(["uvicorn", "app.main:app"], str(tmp_path / "b.sqlite3"), env=env)
    try:
        ds = _upload(url, big_csv)
        small = bm.PROTOTYPE
        d, _ = bm.synthetic_campaign(small.geometry, small.identified, (), seed=1)
        fit_body = {"geometry": GEOMETRY, "data": {k: getattr(d, k).tolist() for k in ("t", "L", "p_c", "p_i", "p_e",
                                                                                      "F")}}
        gone = []

        client = threading.Thread(target=impatient_post, args=(url + "/api/v1/identified/loop",
                                                               LONG_LOOP | {"dataset_id": ds}, 3, gone))
        client.start()
        time.sleep(1.5)
        held = httpx.post(url + "/api/v1/identified/fit", json=fit_body, timeout=60)
        assert held.status_code == 503  # the loop holds the only slot
        client.join(30)
        assert gone, "the loop answered within 3 s: it is too short to test this"
        left = gone[0]
        while True:  # the time the first request that got the slot was sent (its fit's time is not in it)
            sent = time.monotonic()
            busy = httpx.post(url + "/api/v1/identified/fit", json=fit_body, timeout=60)
            if busy.status_code != 503 or sent - left > 10:
                break
            time.sleep(0.02)
        freed = sent - left
        assert busy.status_code == 200, busy.text
        print(f"\nslot free {freed:.2f} s after the client left")
        assert freed < 1.0
    finally:
        proc.terminate()
        proc.wait(20)


def test_a_computation_past_its_budget_is_stopped_with_a_reason(tmp_path, big_csv):
    env = dict(os.environ, BIFAC3_MAX_COMPUTE_SECONDS="1")
    proc, url = start_app(["uvicorn", "app.main:app"], str(tmp_path / "c.sqlite3"), env=env)
    try:
        ds = _upload(url, big_csv)
        t0 = time.monotonic()
        r = httpx.post(url + "/api/v1/identified/loop", json=LONG_LOOP | {"dataset_id": ds}, timeout=120)
        took = time.monotonic() - t0
        assert r.status_code == 422 and "budget of 1 s" in r.json()["detail"][0]["msg"], r.text
        assert took < 30, took
    finally:
        proc.terminate()
        proc.wait(20)


def test_sigterm_stops_a_server_busy_with_a_long_loop(tmp_path, big_csv):
    """`bifac3 serve` with a loop running: SIGTERM ends the process within the graceful-shutdown
    timeout (10 s) plus a moment, instead of when the loop would end (minutes)."""
    port = free_port()
    env = dict(os.environ, BIFAC3_DATABASE=str(tmp_path / "t.sqlite3"))
    proc = subprocess.Popen([sys.executable, "-m", "app.cli", "serve", "--port", str(port)], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}"
    try:
        wait_healthy(url, proc)
        ds = _upload(url, big_csv)
        client = threading.Thread(target=lambda: httpx.post(url + "/api/v1/identified/loop",
                                                            json=LONG_LOOP | {"dataset_id": ds},
                                                            timeout=300), daemon=True)
        client.start()
        time.sleep(2)
        t0 = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        proc.wait(30)
        took = time.monotonic() - t0
        print(f"\nstopped {took:.1f} s after SIGTERM")
        assert took < 10 + 3, took
    finally:
        if proc.poll() is None:
            proc.kill()

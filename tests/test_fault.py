"""Fault test: the server (two workers sharing one database) is killed with SIGKILL in the middle of
a stream of design and dataset writes, then restarted: the database passes its integrity check and
every write that was acknowledged is there, intact."""

import os
import signal
import sqlite3
import threading
import time

import httpx
import pytest

from tests.support.servers import free_port, start_app

pytestmark = pytest.mark.slow  # a real server killed in the middle of writes

CSV = "t_s,L_mm,p_c_kPa,p_i_kPa,p_e_kPa,F_N\n" + "".join(f"{i * 0.1},{70 + i * 0.1},0,75,75,{100 + i}\n"
                                                         for i in range(40))


def _start(db, port):
    proc, _ = start_app(["app.cli", "serve", "--workers", "2", "--no-access-log"], db, port=port, new_session=True)
    return proc


def _all(client, url):
    """Every row of a list, page after page (X-Next-Cursor)."""
    rows, params = [], {"limit": 500}
    while True:
        r = client.get(url, params=params)
        rows += r.json()
        if "x-next-cursor" not in r.headers:
            return rows
        params = {"limit": 500, "cursor": r.headers["x-next-cursor"]}


def test_sigkill_during_writes_loses_no_acknowledged_write(tmp_path):
    db = str(tmp_path / "fault.sqlite3")
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    proc = _start(db, port)
    acked_designs, acked_datasets, stop = {}, {}, threading.Event()

    def writer(k):
        with httpx.Client(timeout=60) as c:
            j = 0
            while not stop.is_set():
                j += 1
                try:
                    if j % 3:
                        name = f"w{k}-{j}"
                        r = c.post(url + "/api/v1/designs", json={"name": name, "content": {"notes": name * 20}})
                        if r.status_code == 201:
                            acked_designs[r.json()["id"]] = name
                    else:
                        r = c.post(url + f"/api/v1/datasets?name=w{k}-{j}", content=CSV,
                                   headers={"content-type": "text/csv"})
                        if r.status_code == 201:
                            acked_datasets[r.json()["id"]] = r.json()["n_samples"]
                except httpx.HTTPError:
                    pass  # the server is being killed; unacknowledged writes may be lost

    threads = [threading.Thread(target=writer, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    give_up = time.monotonic() + 120
    while len(acked_designs) <= 10 or len(acked_datasets) <= 3:  # writes acknowledged, more on their way
        assert time.monotonic() < give_up, "the writers got too few answers"
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)  # master and both workers, mid-stream
    proc.wait(10)
    stop.set()
    for t in threads:
        t.join()
    assert len(acked_designs) > 10 and len(acked_datasets) > 3

    with sqlite3.connect(db) as conn:
        assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    proc = _start(db, port)
    try:
        with httpx.Client(timeout=60) as c:
            stored = {d["id"]: d["name"] for d in _all(c, url + "/api/v1/designs")}
            for i, name in acked_designs.items():
                assert stored.get(i) == name
                assert c.get(url + f"/api/v1/designs/{i}").json()["content"]["notes"] == name * 20
            datasets = {d["id"]: d["n_samples"] for d in _all(c, url + "/api/v1/datasets")}
            for i, n in acked_datasets.items():
                assert datasets.get(i) == n == 40
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(20)

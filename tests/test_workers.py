"""Eight workers starting together on one new SQLite database all come up (none dies on the
journal-mode switch or on creating the tables) and all serve."""

import os
import subprocess
import sys
import time

import httpx

from benchmarks.load_test import _free_port


def test_eight_workers_start_together_on_a_new_database(tmp_path):
    # without the retries in app/store.py, 2 of 3 such starts lost a worker to "database is locked"
    port = _free_port()
    db = str(tmp_path / "new.sqlite3")
    proc = subprocess.Popen([sys.executable, "-m", "app.cli", "serve", "--port", str(port), "--workers", "8"],
                            env=dict(os.environ, BIFAC3_DATABASE=db), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.time() + 60
        while True:
            try:
                httpx.get(f"http://127.0.0.1:{port}/api/v1/health", timeout=1)
                break
            except httpx.TransportError:
                assert time.time() < deadline and proc.poll() is None
                time.sleep(0.2)
        time.sleep(10)  # let every worker finish its start-up
        with httpx.Client() as c:
            for k in range(40):
                assert c.post(f"http://127.0.0.1:{port}/api/v1/designs", json={"name": f"d{k}"}).status_code == 201
    finally:
        proc.terminate()
        out = proc.communicate(timeout=30)[0]
    assert "died" not in out and "database is locked" not in out, out[-3000:]
    assert out.count("Application startup complete") == 8, out[-3000:]

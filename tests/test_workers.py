"""Eight workers starting together on one new SQLite database all come up (none dies on the
journal-mode switch or on creating the tables) and all serve."""

import time

import httpx
import pytest

from tests.support.servers import Drained, start_app

pytestmark = pytest.mark.slow  # eight real workers

WORKERS = 8
HANG = 300.0
"""Eight workers not all up after this long [s]: they never will be."""


def test_eight_workers_start_together_on_a_new_database(tmp_path):
    # without the retries in app/store.py, 2 of 3 such starts lost a worker to "database is locked"
    proc, url = start_app(["app.cli", "serve", "--workers", str(WORKERS)], str(tmp_path / "new.sqlite3"),
                          capture=True)
    output = Drained(proc)
    try:
        give_up = time.monotonic() + HANG
        while output.count("Application startup complete") < WORKERS:
            assert proc.poll() is None and time.monotonic() < give_up, "".join(output.lines)[-3000:]
            time.sleep(0.1)
        with httpx.Client(timeout=60) as c:
            for k in range(40):
                assert c.post(f"{url}/api/v1/designs", json={"name": f"d{k}"}).status_code == 201
    finally:
        proc.terminate()
        proc.wait(60)
    out = output.text()
    assert "died" not in out and "database is locked" not in out, out[-3000:]
    assert out.count("Application startup complete") == WORKERS, out[-3000:]

"""Eight workers starting together on one new SQLite database all come up (none dies on the
journal-mode switch or on creating the tables) and all serve."""

import time

import httpx

from benchmarks.serverproc import start_app


def test_eight_workers_start_together_on_a_new_database(tmp_path):
    # without the retries in app/store.py, 2 of 3 such starts lost a worker to "database is locked"
    proc, url = start_app(["app.cli", "serve", "--workers", "8"], str(tmp_path / "new.sqlite3"), capture=True)
    try:
        time.sleep(10)  # let every worker finish its start-up
        with httpx.Client() as c:
            for k in range(40):
                assert c.post(f"{url}/api/v1/designs", json={"name": f"d{k}"}).status_code == 201
    finally:
        proc.terminate()
        out = proc.communicate(timeout=30)[0]
    assert "died" not in out and "database is locked" not in out, out[-3000:]
    assert out.count("Application startup complete") == 8, out[-3000:]

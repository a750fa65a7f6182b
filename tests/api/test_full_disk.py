"""A full disk: writes answer 507 and store nothing, reads go on, and space can still be freed
through the API (a delete goes through), on a real 3 MB file system filled to the last block."""

import os
import subprocess

import httpx
import pytest

from benchmarks.serverproc import start_app


@pytest.fixture
def small_disk(tmp_path):
    mount = tmp_path / "disk"
    mount.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=3m", "tmpfs", str(mount)], capture_output=True)
    if done.returncode != 0:
        pytest.fail(f"a 3 MB tmpfs could not be mounted (the test runs as root): {done.stderr.decode()}")
    yield mount
    subprocess.run(["umount", "-l", str(mount)], check=False)


def test_a_full_disk_refuses_writes_with_507_and_still_deletes(small_disk):
    proc, url = start_app(["uvicorn", "app.main:app"], str(small_disk / "db.sqlite3"))
    try:
        ids = [httpx.post(url + "/api/v1/designs", json={"name": f"d{k}", "content": {"notes": "x" * 15000}}).json()["id"]
               for k in range(5)]
        subprocess.run(f"dd if=/dev/zero of={small_disk / 'filler'} bs=4k", shell=True, capture_output=True)
        assert os.statvfs(small_disk).f_bavail == 0  # not a block left
        r = httpx.post(url + "/api/v1/designs", json={"name": "more", "content": {"notes": "y" * 19000}})
        assert r.status_code == 507 and "disk is full" in r.json()["detail"][0]["msg"], r.text
        r = httpx.post(url + "/api/v1/datasets?name=x", content="t_s,L_mm,p_c_kPa,p_i_kPa,p_e_kPa,F_N\n" + "".join(
            f"{k},70,0,50,50,100\n" for k in range(12)), headers={"content-type": "text/csv"})
        assert r.status_code == 507, r.text
        names = [d["name"] for d in httpx.get(url + "/api/v1/designs").json()]
        assert "more" not in names and len(names) == 5  # nothing half-written, reads go on
        for k in range(3):
            assert httpx.delete(url + f"/api/v1/designs/{ids[k]}").status_code == 204
        assert len(httpx.get(url + "/api/v1/designs").json()) == 2
    finally:
        proc.terminate()
        proc.wait(20)

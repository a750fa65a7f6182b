"""A full disk: writes answer 507 and store nothing, reads go on, and space can still be freed
through the API (a delete goes through), on a real small file system filled to the last block: a
SQLite file on it, or (where the test command runs PostgreSQL) a PostgreSQL cluster of its own on it."""

import glob
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import httpx
import pytest

from tests.backends import BACKENDS
from tests.support.servers import free_port, start_app

pytestmark = pytest.mark.slow  # real servers on a full tmpfs


def _mount(path, size):
    path.mkdir(exist_ok=True)
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)], capture_output=True)
    if done.returncode != 0:
        pytest.fail(f"a {size} tmpfs could not be mounted (the test runs as root): {done.stderr.decode()}")


def _postgres_on(disk):
    """A PostgreSQL cluster whose data (and WAL, in 1 MB segments) lives on ``disk``; its stop command."""
    pgbin = os.path.dirname(sorted(glob.glob("/usr/lib/postgresql/*/bin/initdb"))[-1])
    shutil.chown(disk, "postgres", "postgres")
    port = free_port()
    data = disk / "pg"
    subprocess.run(["su", "postgres", "-c", f"{pgbin}/initdb -D {data} -A trust -U postgres --wal-segsize=1"],
                   check=True, capture_output=True)
    subprocess.run(["su", "postgres", "-c", f"{pgbin}/pg_ctl -D {data} -o '-p {port} -k {disk} -c listen_addresses="
                    f"127.0.0.1 -c max_wal_size=32MB -c min_wal_size=4MB' -l {disk}/log -w start"],
                   check=True, capture_output=True)
    return (f"postgresql+psycopg://postgres@127.0.0.1:{port}/postgres",
            ["su", "postgres", "-c", f"{pgbin}/pg_ctl -D {data} -m immediate stop"])


@pytest.fixture(params=BACKENDS)
def small_disk(request, tmp_path):
    """(the disk's mount point, the BIFAC3_DATABASE setting of an empty database on it)."""
    mount = tmp_path / "disk" if request.param == "sqlite" else Path(tempfile.mkdtemp(prefix="bifac3-disk-"))
    stop = None  # (PostgreSQL runs as its own user, who cannot reach into pytest's private tmp_path)
    if request.param == "sqlite":
        _mount(mount, "3m")
        database = str(mount / "db.sqlite3")
    else:
        _mount(mount, "64m")  # initdb takes 28 MB of it
        database, stop = _postgres_on(mount)
    yield mount, database
    if stop:
        subprocess.run(stop, check=False, capture_output=True)
    if subprocess.run(["umount", str(mount)], capture_output=True).returncode != 0:
        subprocess.run(["umount", "-l", str(mount)], check=False)
    if request.param != "sqlite":
        mount.rmdir()


def test_a_full_disk_refuses_writes_with_507_and_still_deletes(small_disk):
    small_disk, database = small_disk
    proc, url = start_app(["uvicorn", "app.main:app"], database)
    try:
        ids = [httpx.post(url + "/api/v1/designs", json={"name": f"d{k}", "content": {"notes": "x" * 15000}}).json()["id"]
               for k in range(5)]
        subprocess.run(f"dd if=/dev/zero of={small_disk / 'filler'} bs=4k", shell=True, capture_output=True)
        assert os.statvfs(small_disk).f_bavail == 0  # not a block left
        r = httpx.post(url + "/api/v1/designs", json={"name": "more", "content": {"notes": os.urandom(9500).hex()}})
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

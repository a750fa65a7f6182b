"""The store on every database backend available here: SQLite always; PostgreSQL when the test
command could start one (BIFAC3_TEST_POSTGRES_URL, set by scripts/test.sh)."""

import os
import threading
import uuid

import pytest

from app.store import NotFound, Store, VersionConflict

BACKENDS = ["sqlite"] + (["postgresql"] if os.environ.get("BIFAC3_TEST_POSTGRES_URL") else [])


@pytest.fixture(params=BACKENDS)
def store(request, tmp_path):
    if request.param == "sqlite":
        s = Store(str(tmp_path / "s.sqlite3"))
    else:
        from sqlalchemy import create_engine, text

        base = os.environ["BIFAC3_TEST_POSTGRES_URL"]
        name = "t" + uuid.uuid4().hex[:12]
        admin = create_engine(base, isolation_level="AUTOCOMMIT")
        with admin.connect() as c:
            c.execute(text(f"CREATE DATABASE {name}"))
        s = Store(base.rsplit("/", 1)[0] + "/" + name)
    yield s
    s.close()
    if request.param == "postgresql":
        with admin.connect() as c:
            c.execute(text(f"DROP DATABASE {name}"))
        admin.dispose()


def test_backend_in_use(store):
    assert store.engine.dialect.name in ("sqlite", "postgresql")


def test_design_crud_and_versions(store):
    d = store.create_design("a", {"notes": "x"})
    assert store.get_design(d["id"])["content"] == {"notes": "x"}
    u = store.update_design(d["id"], "b", {"notes": "y"}, version=1)
    assert u["version"] == 2 and u["name"] == "b"
    with pytest.raises(VersionConflict):
        store.update_design(d["id"], "c", {}, version=1)
    assert [x["name"] for x in store.list_designs()] == ["b"]
    store.delete_design(d["id"])
    with pytest.raises(NotFound):
        store.get_design(d["id"])


def test_datasets_roundtrip(store):
    arrays = {k: [float(i) for i in range(20)] for k in ("t", "L", "p_c", "p_i", "p_e", "F")}
    d = store.create_dataset("bench", arrays)
    assert store.get_dataset(d["id"])["data"] == arrays
    store.delete_dataset(d["id"])
    with pytest.raises(NotFound):
        store.delete_dataset(d["id"])


def test_concurrent_versioned_updates_lose_nothing(store):
    base = store.create_design("shared", {"notes": ""})
    errors = []

    def worker(k):
        try:
            for _ in range(5):
                while True:
                    cur = store.get_design(base["id"])
                    try:
                        store.update_design(base["id"], "shared", {"notes": cur["content"]["notes"] + f"{k},"},
                                            version=cur["version"])
                        break
                    except VersionConflict:
                        continue
        except Exception as exc:  # surfaced below
            errors.append(exc)

    threads = [threading.Thread(target=worker, args=(k,)) for k in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    final = store.get_design(base["id"])
    assert final["version"] == 1 + 8 * 5
    assert sorted(final["content"]["notes"].strip(",").split(",")) == sorted([str(k) for k in range(8)] * 5)

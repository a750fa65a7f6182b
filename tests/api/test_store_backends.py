"""The store on every database backend available here: SQLite always; PostgreSQL when the test
command could start one (BIFAC3_TEST_POSTGRES_URL, set by scripts/test.sh)."""

import json
import threading

import pytest
from sqlalchemy import Column, Integer, MetaData, String, Table, Text, insert, inspect

from app.store import NotFound, Store, VersionConflict, make_engine


@pytest.fixture
def store(database):
    s = Store(database)
    yield s
    s.close()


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


def test_transient_datasets_keep_their_kind_summary_and_integer_runs(store):
    arrays = {"run": [3, 3, 7, 7], "t": [0.0, 1e-3, 0.0, 1e-3]} | {
        k: [0.5, 1.5, 2.5, 3.5] for k in ("L", "p_c", "p_i", "p_e", "F", "ps_c", "ps_i", "ps_e")}
    summary = {"modes": {"tension": 4}, "n_runs": 2, "runs": [{"run": 3, "mode": "tension"}]}
    static = store.create_dataset("sweeps", {k: [float(i) for i in range(20)] for k in ("t", "L", "F")})
    d = store.create_dataset("steps", arrays, kind="transient", summary=summary)
    assert d["kind"] == "transient" and d["n_samples"] == 4 and d["summary"] == summary
    got = store.get_dataset(d["id"])
    assert got["data"] == arrays and all(type(i) is int for i in got["data"]["run"])
    assert got["kind"] == "transient" and got["summary"] == summary
    listed = {x["id"]: x for x in store.list_datasets()}
    assert listed[d["id"]]["kind"] == "transient" and listed[d["id"]]["summary"] == summary
    assert "data" not in listed[d["id"]]
    assert listed[static["id"]]["kind"] == "static" and listed[static["id"]]["summary"] is None
    store.set_dataset_summary(static["id"], {"sweeps": 1})
    assert store.get_dataset(static["id"])["summary"] == {"sweeps": 1}


def _previous_version_database(setting: str, arrays: dict) -> None:
    """The datasets table without the columns of dataset kinds (no `kind`, no `summary`, the columns
    ADDED_COLUMNS adds), with one dataset in it."""
    old = MetaData()
    table = Table("datasets", old, Column("id", String(36), primary_key=True),
                  Column("name", String(200), nullable=False), Column("n_samples", Integer, nullable=False),
                  Column("data", Text, nullable=False), Column("created_at", String(40), nullable=False))
    engine = make_engine(setting)
    old.create_all(engine)
    with engine.begin() as c:
        c.execute(insert(table).values(id="old-1", name="from before", n_samples=len(arrays["t"]),
                                       data=json.dumps(arrays), created_at="2024-01-01T00:00:00.000+00:00"))
    engine.dispose()


def test_a_database_of_the_previous_version_opens_and_gains_the_columns(database):
    arrays = {k: [float(i) for i in range(12)] for k in ("t", "L", "p_c", "p_i", "p_e", "F")}
    _previous_version_database(database, arrays)
    s = Store(database)
    try:
        columns = {c["name"]: c for c in inspect(s.engine).get_columns("datasets")}
        assert {"kind", "summary"} <= set(columns) and not columns["kind"]["nullable"]
        old = s.get_dataset("old-1")
        assert old["kind"] == "static" and old["summary"] is None and old["data"] == arrays
        new = s.create_dataset("new", arrays | {"run": [0] * 12}, kind="transient", summary={"n_runs": 1})
        assert {d["id"]: d["kind"] for d in s.list_datasets()} == {"old-1": "static", new["id"]: "transient"}
    finally:
        s.close()
    Store(database).close()  # opening it again finds nothing to add


def test_workers_opening_an_old_database_together_all_start(database):
    """Several workers upgrade the same old database at once: one adds each column, the others see
    it added and start."""
    _previous_version_database(database, {"t": [0.0]})
    errors, stores = [], []

    def open_store():
        try:
            stores.append(Store(database))
        except Exception as exc:  # surfaced below
            errors.append(exc)

    threads = [threading.Thread(target=open_store) for _ in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for s in stores:
        s.close()
    assert not errors and len(stores) == 6
    s = Store(database)
    assert s.get_dataset("old-1")["kind"] == "static"
    s.close()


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

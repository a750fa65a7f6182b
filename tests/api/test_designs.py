import sqlite3
import threading
import warnings

from app.main import create_app
from app.settings import Settings

from .conftest import assert_error_names

with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)
    from fastapi.testclient import TestClient

CONTENT = {
    "rapid": {"tensile_force": 800.0, "stroke": 0.02, "compressive_force": 300.0, "supply_pressure": 4e5},
    "chosen_point": {"r": 0.03, "L_f": 0.1},
    "detailed": {"geometry": {"r_e": 0.0658, "r_i": 0.0601, "r_c": 0.0501, "L_fe": 0.0856, "L_fc": 0.0856},
                 "pressures": [75e3]},
    "identified": {"preset": "prototype"},
    "results": {"t99": [0.06, 0.056]},
    "notes": "for the gripper",
}


def test_crud_roundtrip(client):
    r = client.post("/api/v1/designs", json={"name": "gripper", "content": CONTENT})
    assert r.status_code == 201, r.text
    d = r.json()
    assert d["version"] == 1 and d["content"]["notes"] == "for the gripper"
    assert d["content"]["rapid"]["criterion"] == "smallest_diameter"  # defaults filled in
    assert [x["id"] for x in client.get("/api/v1/designs").json()] == [d["id"]]
    assert client.get(f"/api/v1/designs/{d['id']}").json() == d
    u = client.put(f"/api/v1/designs/{d['id']}", json={"name": "gripper v2", "content": CONTENT, "version": 1})
    assert u.status_code == 200 and u.json()["version"] == 2 and u.json()["name"] == "gripper v2"
    stale = client.put(f"/api/v1/designs/{d['id']}", json={"name": "x", "content": CONTENT, "version": 1})
    assert_error_names(stale, "version", status=409)
    assert client.get(f"/api/v1/designs/{d['id']}").json()["name"] == "gripper v2"  # nothing lost
    assert client.delete(f"/api/v1/designs/{d['id']}").status_code == 204
    assert_error_names(client.get(f"/api/v1/designs/{d['id']}"), "id", status=404)
    assert client.delete(f"/api/v1/designs/{d['id']}").status_code == 404


def test_bad_designs_are_refused_and_not_stored(client):
    assert_error_names(client.post("/api/v1/designs", json={"name": "", "content": {}}), "name")
    bad = CONTENT | {"detailed": {"geometry": CONTENT["detailed"]["geometry"] | {"r_c": 0.07}, "pressures": [1e5]}}
    assert_error_names(client.post("/api/v1/designs", json={"name": "a", "content": bad}), "r_c")
    assert_error_names(client.post("/api/v1/designs", json={"name": "a", "content": {"unknown": 1}}), "unknown")
    assert client.get("/api/v1/designs").json() == []


def test_export_import(client):
    d = client.post("/api/v1/designs", json={"name": "spring A", "content": CONTENT}).json()
    r = client.get(f"/api/v1/designs/{d['id']}/export")
    assert r.status_code == 200 and "attachment" in r.headers["content-disposition"]
    doc = r.json()
    assert doc["format"] == "bifac3-design" and doc["content"] == d["content"]
    imported = client.post("/api/v1/designs/import", json=doc).json()
    assert imported["id"] != d["id"] and imported["content"] == d["content"] and imported["name"] == "spring A"
    assert_error_names(client.post("/api/v1/designs/import", json=doc | {"format": "other"}), "format")


def test_designs_survive_a_restart(db_path):
    with TestClient(create_app(Settings(database=db_path))) as c:
        d = c.post("/api/v1/designs", json={"name": "kept", "content": CONTENT}).json()
    with TestClient(create_app(Settings(database=db_path))) as c:
        assert c.get(f"/api/v1/designs/{d['id']}").json() == d


def test_concurrent_writes_lose_nothing(client, db_path):
    base = client.post("/api/v1/designs", json={"name": "shared", "content": {}}).json()
    errors, created = [], []

    def writer(k):
        try:
            r = client.post("/api/v1/designs", json={"name": f"d{k}", "content": {"notes": str(k)}})
            assert r.status_code == 201
            created.append(r.json()["id"])
            for _ in range(3):  # read-modify-write with the version: retried on 409, never lost
                while True:
                    cur = client.get(f"/api/v1/designs/{base['id']}").json()
                    notes = cur["content"]["notes"] + f"{k},"
                    u = client.put(f"/api/v1/designs/{base['id']}",
                                   json={"name": "shared", "content": {"notes": notes}, "version": cur["version"]})
                    if u.status_code == 200:
                        break
                    assert u.status_code == 409
        except Exception as exc:  # surfaced below
            errors.append(exc)

    threads = [threading.Thread(target=writer, args=(k,)) for k in range(16)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    assert len(set(created)) == 16
    final = client.get(f"/api/v1/designs/{base['id']}").json()
    assert final["version"] == 1 + 16 * 3
    assert sorted(int(x) for x in final["content"]["notes"].strip(",").split(",")) == sorted(list(range(16)) * 3)
    with sqlite3.connect(db_path) as conn:
        assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"

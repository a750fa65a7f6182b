"""Bounded storage: pages on every list, the largest design, a quota per user."""

from fastapi.testclient import TestClient

from app.main import create_app
from app.settings import Settings, get_settings

CSV = "t_s,L_mm,p_c_kPa,p_i_kPa,p_e_kPa,F_N\n" + "".join(f"{i * 0.1:.1f},{70 + i * 0.1:.1f},0,50,50,{100 + i}\n"
                                                         for i in range(12))


def _client(database, monkeypatch, **env):
    for k, v in env.items():
        monkeypatch.setenv(k, str(v))
    get_settings.cache_clear()
    return TestClient(create_app(Settings(database=database)))


def test_every_list_comes_in_pages_that_neither_skip_nor_repeat(database, monkeypatch):
    """Seven designs and five datasets listed three at a time: every row once, newest first, the
    next page's cursor in X-Next-Cursor and Link on full pages only; a made-up cursor is 422."""
    c = _client(database, monkeypatch)
    made = [c.post("/api/v1/designs", json={"name": f"d{k}", "content": {}}).json()["id"] for k in range(7)]
    for k in range(5):
        assert c.post(f"/api/v1/datasets?name=s{k}", content=CSV, headers={"content-type": "text/csv"}).status_code \
            == 201
    for path, total in (("/api/v1/designs", made[::-1]), ("/api/v1/datasets", None)):
        seen, cursor, pages = [], None, 0
        while True:
            r = c.get(path, params={"limit": 3, **({"cursor": cursor} if cursor else {})})
            assert r.status_code == 200
            rows = r.json()
            seen += [x["id"] for x in rows]
            pages += 1
            cursor = r.headers.get("x-next-cursor")
            assert (cursor is not None) == (len(rows) == 3)
            if cursor:
                assert 'rel="next"' in r.headers["link"] and cursor in r.headers["link"]
            else:
                break
        assert len(seen) == len(set(seen)) == (7 if total else 5)
        if total:
            assert seen == total  # newest first
        assert pages == (3 if total else 2)
    bad = c.get("/api/v1/designs", params={"cursor": "not-a-cursor"})
    assert bad.status_code == 422 and bad.json()["detail"][0]["loc"] == ["query", "cursor"]
    assert c.get("/api/v1/designs", params={"limit": 0}).status_code == 422
    assert c.get("/api/v1/jobs", params={"limit": 501}).status_code == 422


def test_a_design_too_large_is_413_and_a_full_quota_507(database, monkeypatch):
    """With a 10 kB design limit and a quota of three designs and one dataset: a 20 kB design is 413
    naming content; the fourth design and the second dataset are 507 with a message; deleting one
    makes room again; an update within the size passes."""
    c = _client(database, monkeypatch, BIFAC3_MAX_DESIGN_BYTES=10_000, BIFAC3_MAX_DESIGNS_PER_USER=3,
                BIFAC3_MAX_DATASETS_PER_USER=1)
    try:
        big = c.post("/api/v1/designs", json={"name": "big", "content": {"notes": "x" * 19_000}})
        assert big.status_code == 413 and big.json()["detail"][0]["loc"] == ["body", "content"]
        ids = [c.post("/api/v1/designs", json={"name": f"d{k}", "content": {}}).json()["id"] for k in range(3)]
        full = c.post("/api/v1/designs", json={"name": "d4", "content": {}})
        assert full.status_code == 507 and "3 designs of the 3 allowed" in full.json()["detail"][0]["msg"]
        assert c.post("/api/v1/datasets?name=a", content=CSV, headers={"content-type": "text/csv"}).status_code == 201
        more = c.post("/api/v1/datasets?name=b", content=CSV, headers={"content-type": "text/csv"})
        assert more.status_code == 507 and "datasets" in more.json()["detail"][0]["msg"]
        assert c.put(f"/api/v1/designs/{ids[0]}", json={"name": "renamed", "content": {}}).status_code == 200
        assert c.delete(f"/api/v1/designs/{ids[1]}").status_code == 204
        assert c.post("/api/v1/designs", json={"name": "d4", "content": {}}).status_code == 201
    finally:
        get_settings.cache_clear()


def test_forces_memory_is_bounded_by_points_times_effects(tmp_path, monkeypatch):
    """100 000 points with 10 effects (each effect listed once) is refused naming `points`; so are 46 000
    with 10 (506 000 > 500 000); 100 000 points alone and 45 000 with 10 effects (495 000) are computed."""
    c = _client(str(tmp_path / "f.sqlite3"), monkeypatch)
    g = {"r_e": 0.0658, "r_i": 0.0601, "r_c": 0.0501, "L_fe": 0.0856, "L_fc": 0.0856}
    ident = {"k": 7800, "c_m": 0.005, "c_e": 0.1134, "c_c": 0.2269}
    effects = [{"name": "nonlinear_stiffness", "params": {"k3": 1.0}},
               {"name": "intermediate_axial_stiffness", "params": {"k_ip": 1.0}},
               {"name": "circumferential_stretch", "params": {"E_h": 1.0}},
               {"name": "fibre_extensibility", "params": {"lambda": 1e-9}},
               *({"name": f"pressure_sensor_{c}", "params": {"offset": 1.0, "gain": 0.0}} for c in "cie"),
               {"name": "load_cell_gain", "params": {"gain": 0.01}},
               {"name": "load_cell_offset", "params": {"offset": 1.0}},
               {"name": "data_driven", "params": {"P1(u)": 1.0}, "terms": ["P1(u)"]}]
    assert len(effects) == 10

    def body(n, fx):
        return {"model": "identified", "geometry": g, "identified": ident, "effects": fx,
                "points": {"L": [0.07] * n, "p_c": [0.0] * n, "p_i": [5e4] * n, "p_e": [5e4] * n}}

    r = c.post("/api/v1/forces", json=body(100_000, effects))
    assert r.status_code == 422 and "`points` x (1 + effects)" in r.json()["detail"][0]["msg"], r.text
    assert c.post("/api/v1/forces", json=body(100_000, [])).status_code == 200
    assert c.post("/api/v1/forces", json=body(46_000, effects)).status_code == 422
    r = c.post("/api/v1/forces", json=body(45_000, effects))
    assert r.status_code == 200, r.text

"""Users and their tokens (BIFAC3_AUTH=token, proxy), over real HTTP: the matrix of no token, bad
token, revoked token, another user's design, admin, for every route; the CLI that makes them."""

import os
import subprocess
import sys

import httpx
import pytest

from tests.support.servers import free_port, wait_healthy

DESIGN = {"name": "mine", "content": {}}
CSV = "t_s,L_mm,p_c_kPa,p_i_kPa,p_e_kPa,F_N\n" + "".join(f"{i * 0.1:.1f},{70 + i * 0.1:.1f},0,50,50,{100 + i}\n"
                                                         for i in range(12))


def _cli(db, *args):
    out = subprocess.run([sys.executable, "-m", "app.cli", *args, "--database", db], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    return out.stdout


def _serve(db, env_extra, tmp_path):
    port = free_port()
    env = dict(os.environ, BIFAC3_DATABASE=db, **env_extra)
    proc = subprocess.Popen([sys.executable, "-m", "uvicorn", "app.main:app", "--host", "127.0.0.1", "--port",
                             str(port)], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}"
    wait_healthy(url, proc)  # /health stays open for load balancers
    return proc, url


@pytest.fixture(scope="module")
def token_server(module_database, tmp_path_factory):
    """A server with BIFAC3_AUTH=token on each database backend; users alice, bob, eve (revoked), root (admin)."""
    tmp = tmp_path_factory.mktemp("auth")
    db = module_database
    tokens = {name: _cli(db, "users", "add", name).strip().splitlines()[-1] for name in ("alice", "bob", "eve")}
    tokens["root"] = _cli(db, "users", "add", "root", "--admin").strip().splitlines()[-1]
    _cli(db, "users", "revoke", "eve")
    proc, url = _serve(db, {"BIFAC3_AUTH": "token"}, tmp)
    yield url, tokens, db
    proc.terminate()
    proc.wait(10)


def _h(token):
    return {"Authorization": f"Bearer {token}"}


@pytest.mark.slow  # a real server in token or proxy mode
def test_users_add_prints_the_token_once_alone_on_its_last_line(token_server):
    _, tokens, db = token_server
    listing = _cli(db, "users", "list")
    assert "alice" in listing and "root" in listing and "(admin)" in listing and "(revoked)" in listing
    assert all(t not in listing for t in tokens.values())  # never shown again
    assert all(len(t) >= 40 and " " not in t for t in tokens.values())
    from app.store import Store

    stored = Store(db).engine.connect().exec_driver_sql("select token_hash from users").fetchall()
    assert tokens["alice"] not in {r[0] for r in stored}  # kept hashed


ROUTES = [  # (method, path, body kind) - every kind of API route
    ("GET", "/api/v1/designs", None), ("POST", "/api/v1/designs", "design"), ("GET", "/api/v1/datasets", None),
    ("POST", "/api/v1/datasets?name=x", "csv"), ("GET", "/api/v1/jobs", None), ("GET", "/api/v1/presets", None),
    ("GET", "/api/v1/units", None), ("POST", "/api/v1/forces", "forces"), ("POST", "/api/v1/rapid/size", "rapid"),
    ("GET", "/api/v1/users", None),
]
BODIES = {"design": DESIGN, "forces": {"model": "ideal", "geometry": {"r_e": 0.0658, "r_i": 0.0601, "r_c": 0.0501,
                                                                      "L_fe": 0.0856, "L_fc": 0.0856},
                                       "points": {"L": [0.07], "p_c": [0], "p_i": [5e4], "p_e": [5e4]}},
          "rapid": {"tensile_force": 300, "stroke": 0.012, "supply_pressure": 3e5, "n_grid": 11}}


def _call(url, method, path, kind, headers):
    if kind == "csv":
        return httpx.request(method, url + path, content=CSV, headers={**headers, "content-type": "text/csv"})
    return httpx.request(method, url + path, json=BODIES.get(kind), headers=headers)


@pytest.mark.slow  # a real server in token or proxy mode
@pytest.mark.parametrize("method, path, kind", ROUTES)
def test_every_route_needs_a_valid_token(token_server, method, path, kind):
    """No token, a malformed header, an unknown token and a revoked one: 401 with WWW-Authenticate
    and the header named; a valid token passes (2xx, or 403 for a non-admin on an admin route)."""
    url, tokens, _ = token_server
    for headers in ({}, {"Authorization": "Basic abc"}, _h("not-a-token"), _h(tokens["eve"])):
        r = _call(url, method, path, kind, headers)
        assert r.status_code == 401, (method, path, headers, r.status_code, r.text)
        assert r.headers["www-authenticate"].startswith("Bearer")
        assert r.json()["detail"][0]["loc"] == ["header", "authorization"]
    r = _call(url, method, path, kind, _h(tokens["alice"]))
    expected = 403 if path == "/api/v1/users" else None
    assert (r.status_code == expected) if expected else r.is_success, (method, path, r.status_code, r.text)
    assert _call(url, method, path, kind, _h(tokens["root"])).is_success


@pytest.mark.slow  # a real server in token or proxy mode
def test_designs_and_datasets_belong_to_their_creator(token_server):
    """Alice's design and dataset: listed, read, changed and deleted by her only; Bob sees none of
    them and gets 404 for their ids (as for a missing one); the admin sees and may change all."""
    url, tokens, _ = token_server
    alice, bob, root = _h(tokens["alice"]), _h(tokens["bob"]), _h(tokens["root"])
    did = httpx.post(url + "/api/v1/designs", json={"name": "alice's", "content": {}}, headers=alice).json()["id"]
    ds = httpx.post(url + "/api/v1/datasets?name=alice-data", content=CSV,
                    headers={**alice, "content-type": "text/csv"}).json()["id"]
    assert did in [d["id"] for d in httpx.get(url + "/api/v1/designs", headers=alice).json()]
    assert did not in [d["id"] for d in httpx.get(url + "/api/v1/designs", headers=bob).json()]
    assert ds not in [d["id"] for d in httpx.get(url + "/api/v1/datasets", headers=bob).json()]
    for method, path, body in (("GET", f"/api/v1/designs/{did}", None),
                               ("PUT", f"/api/v1/designs/{did}", {"name": "bob was here", "content": {}}),
                               ("GET", f"/api/v1/designs/{did}/export", None),
                               ("GET", f"/api/v1/designs/{did}/summary", None),
                               ("DELETE", f"/api/v1/designs/{did}", None),
                               ("GET", f"/api/v1/datasets/{ds}", None), ("DELETE", f"/api/v1/datasets/{ds}", None)):
        r = httpx.request(method, url + path, json=body, headers=bob)
        assert r.status_code == 404, (method, path, r.status_code)
    assert httpx.get(url + f"/api/v1/designs/{did}", headers=alice).json()["name"] == "alice's"  # unchanged
    assert did in [d["id"] for d in httpx.get(url + "/api/v1/designs", headers=root).json()]
    r = httpx.put(url + f"/api/v1/designs/{did}", json={"name": "checked by root", "content": {}}, headers=root)
    assert r.status_code == 200
    assert httpx.delete(url + f"/api/v1/designs/{did}", headers=alice).status_code == 204
    assert httpx.delete(url + f"/api/v1/datasets/{ds}", headers=root).status_code == 204
    users = httpx.get(url + "/api/v1/users", headers=root).json()
    assert {u["name"]: u["revoked"] for u in users} == {"alice": False, "bob": False, "eve": True, "root": False}


@pytest.mark.slow  # a real server in token or proxy mode
def test_proxy_mode_trusts_the_user_header_only_from_the_proxy(tmp_path, database):
    """BIFAC3_AUTH=proxy: the header names the user when the request comes from an address in
    FORWARDED_ALLOW_IPS (here 127.0.0.1); without the header 401; from an address not listed (the
    list set to another host) the header is not believed: 401."""
    proc, url = _serve(database, {"BIFAC3_AUTH": "proxy", "FORWARDED_ALLOW_IPS": "127.0.0.1"},
                       tmp_path)
    try:
        did = httpx.post(url + "/api/v1/designs", json=DESIGN, headers={"X-Forwarded-User": "carol"}).json()["id"]
        assert httpx.get(url + f"/api/v1/designs/{did}", headers={"X-Forwarded-User": "dave"}).status_code == 404
        assert httpx.get(url + f"/api/v1/designs/{did}", headers={"X-Forwarded-User": "carol"}).status_code == 200
        assert httpx.get(url + "/api/v1/designs").status_code == 401
    finally:
        proc.terminate()
        proc.wait(10)
    proc, url = _serve(str(tmp_path / "q.sqlite3"), {"BIFAC3_AUTH": "proxy", "FORWARDED_ALLOW_IPS": "10.9.9.9"},
                       tmp_path)
    try:
        r = httpx.get(url + "/api/v1/designs", headers={"X-Forwarded-User": "carol"})
        assert r.status_code == 401 and "proxy" in r.json()["detail"][0]["msg"]
    finally:
        proc.terminate()
        proc.wait(10)


@pytest.mark.slow  # a real server in token or proxy mode
def test_serve_refuses_to_be_open_on_all_interfaces(tmp_path):
    """`bifac3 serve --host 0.0.0.0` with the API open stops at once, naming --host and the ways
    out; BIFAC3_ALLOW_OPEN=1 or BIFAC3_AUTH=token lets it start; loopback says it is open."""
    env = dict(os.environ, BIFAC3_DATABASE=str(tmp_path / "s.sqlite3"))
    env.pop("BIFAC3_AUTH", None)
    out = subprocess.run([sys.executable, "-m", "app.cli", "serve", "--host", "0.0.0.0", "--port", str(free_port())],
                         env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode != 0 and "--host" in out.stderr and "BIFAC3_AUTH=token" in out.stderr, out.stderr
    for extra in ({"BIFAC3_ALLOW_OPEN": "1"}, {"BIFAC3_AUTH": "token"}):
        port = free_port()
        proc = subprocess.Popen([sys.executable, "-m", "app.cli", "serve", "--host", "0.0.0.0", "--port", str(port)],
                                env={**env, **extra}, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            wait_healthy(f"http://127.0.0.1:{port}", proc)
        finally:
            proc.terminate()
            text = proc.communicate(timeout=60)[0]
        assert ("the API is open" in text) == ("BIFAC3_ALLOW_OPEN" in extra), text


@pytest.mark.slow  # a real server in token or proxy mode
def test_every_operation_of_the_api_refuses_a_request_without_a_valid_token(token_server):
    """Every operation in /openapi.json but the health check (open for load balancers), asked with
    no token, an unknown one and a revoked one: 401 before anything is parsed or computed (the path
    parameters filled with a made-up id, bodies of the right type)."""
    url, tokens, _ = token_server
    doc = httpx.get(url + "/openapi.json").json()
    ops = [(m.upper(), p) for p, item in doc["paths"].items() for m in item if m in ("get", "post", "put", "delete")]
    assert len(ops) >= 30
    for method, path in ops:
        concrete = path.replace("{", "").replace("}", "")  # /designs/design_id: any id
        kind = "csv" if path == "/api/v1/datasets" and method == "POST" else None
        for headers in ({}, _h("not-a-token"), _h(tokens["eve"])):
            r = _call(url, method, concrete, kind, headers) if kind else httpx.request(
                method, url + concrete, json={} if method in ("POST", "PUT") else None, headers=headers)
            expected = 200 if path == "/api/v1/health" else 401
            assert r.status_code == expected, (method, path, headers, r.status_code, r.text[:200])


@pytest.mark.slow  # a real server in token or proxy mode
def test_jobs_belong_to_their_creator_too(token_server):
    """A job of Alice's (a supply loop she started): listed, read and cancelled by her and the admin
    only; Bob gets 404 for its id and does not see it in his list."""
    url, tokens, db = token_server
    from app.store import Store

    store = Store(db)
    job = store.create_job("supply_loop", owner="alice")["id"]
    store.close()
    alice, bob, root = _h(tokens["alice"]), _h(tokens["bob"]), _h(tokens["root"])
    assert httpx.get(url + f"/api/v1/jobs/{job}", headers=alice).status_code == 200
    assert job in [j["id"] for j in httpx.get(url + "/api/v1/jobs", headers=alice).json()]
    assert job not in [j["id"] for j in httpx.get(url + "/api/v1/jobs", headers=bob).json()]
    for method in ("GET", "DELETE"):
        assert httpx.request(method, url + f"/api/v1/jobs/{job}", headers=bob).status_code == 404, method
    assert httpx.get(url + f"/api/v1/jobs/{job}", headers=root).status_code == 200
    assert httpx.delete(url + f"/api/v1/jobs/{job}", headers=alice).status_code in (200, 202, 204)


def test_an_app_built_with_settings_uses_them(tmp_path):
    """create_app(Settings(...)) applies the settings it is given, not the environment's: the token mode
    (every API route but /health asks for a user; /forces, served by DirectJSONRoute, as FastAPI's own
    handler: invalid JSON is a 400 before the user is asked for), and the design size limit."""
    from fastapi.testclient import TestClient

    from app.main import create_app
    from app.settings import Settings

    db = str(tmp_path / "s.sqlite3")
    forces = {"model": "ideal", "geometry": {"r_e": 0.0658, "r_i": 0.0601, "r_c": 0.0501, "L_fe": 0.0856,
                                             "L_fc": 0.0856},
              "points": {"L": [0.07], "p_c": [0.0], "p_i": [7e4], "p_e": [7e4]}}
    with TestClient(create_app(Settings(database=db, auth="token"))) as c:
        assert c.get("/api/v1/health").status_code == 200
        assert c.get("/api/v1/users").status_code == 401
        assert c.post("/api/v1/designs", json=DESIGN).status_code == 401
        answers = []
        for overridden in (False, True):  # DirectJSONRoute, then FastAPI's handler
            if overridden:
                c.app.dependency_overrides[len] = len
            answers.append([(r.status_code, r.content) for r in (
                c.post("/api/v1/forces", json=forces),
                c.post("/api/v1/forces", content=b'{"model": ,}', headers={"content-type": "application/json"}),
                c.post("/api/v1/forces", json={"model": "nope"}),
                c.post("/api/v1/forces", json=forces, headers={"authorization": "Bearer nobody"}))])
        assert answers[0] == answers[1]
        assert [a[0] for a in answers[0]] == [401, 400, 401, 401]
    with TestClient(create_app(Settings(database=db, max_design_bytes=100))) as c:
        r = c.post("/api/v1/designs", json={"name": "big", "content": {"notes": "x" * 200}})
        assert r.status_code == 413 and "limit is 100" in r.json()["detail"][0]["msg"]

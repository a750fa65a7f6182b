"""The Host allow-list (DNS rebinding) and the cross-site rules (CSRF), over real HTTP."""

import os

import httpx
import pytest

from tests.support.servers import start_app

pytestmark = pytest.mark.slow  # real servers

DESIGN = {"name": "guarded", "content": {}}


@pytest.fixture(scope="module")
def loopback(module_database):
    """A server bound to 127.0.0.1 without BIFAC3_ALLOWED_HOSTS: only its loopback names (on each
    database backend)."""
    env = {k: v for k, v in os.environ.items() if k != "BIFAC3_ALLOWED_HOSTS"}
    proc, url = start_app(["uvicorn", "app.main:app"], module_database, env=env)
    yield url
    proc.terminate()
    proc.wait(10)


@pytest.fixture(scope="module")
def listed(tmp_path_factory):
    """The same with BIFAC3_ALLOWED_HOSTS naming the team's host (and 127.0.0.1, for the health check
    that waits for the server)."""
    env = dict(os.environ, BIFAC3_ALLOWED_HOSTS='["bifac3.example.org", "127.0.0.1"]')
    proc, url = start_app(["uvicorn", "app.main:app"], str(tmp_path_factory.mktemp("h") / "h.sqlite3"), env=env)
    yield url
    proc.terminate()
    proc.wait(10)


def test_a_rebound_host_name_is_refused_before_any_route(loopback):
    """DNS rebinding: the attacker's name pointed at 127.0.0.1. Reads, writes and deletes with
    `Host: attacker.example` get 400 naming the header; the design survives; loopback names work."""
    made = httpx.post(loopback + "/api/v1/designs", json=DESIGN)
    assert made.status_code == 201
    did = made.json()["id"]
    for method, path in (("GET", "/api/v1/designs"), ("DELETE", f"/api/v1/designs/{did}"), ("GET", "/")):
        r = httpx.request(method, loopback + path, headers={"Host": "attacker.example"})
        assert r.status_code == 400, (method, path, r.status_code)
        assert r.json()["detail"][0]["loc"] == ["header", "host"] and "attacker.example" in r.json()["detail"][0]["msg"]
        assert "default-src 'self'" in r.headers["content-security-policy"]
    assert httpx.get(loopback + f"/api/v1/designs/{did}").status_code == 200  # still there
    port = loopback.rsplit(":", 1)[1]
    for host in (f"localhost:{port}", f"127.0.0.1:{port}", "localhost", f"[::1]:{port}"):
        assert httpx.get(loopback + "/api/v1/health", headers={"Host": host}).status_code == 200, host


def test_allowed_hosts_replace_the_loopback_default(listed):
    port = listed.rsplit(":", 1)[1]
    assert httpx.get(listed + "/api/v1/health", headers={"Host": f"bifac3.example.org:{port}"}).status_code == 200
    assert httpx.get(listed + "/api/v1/health", headers={"Host": "attacker.example"}).status_code == 400
    assert httpx.get(listed + "/api/v1/health", headers={"Host": f"localhost:{port}"}).status_code == 400  # not listed


@pytest.mark.parametrize("content_type", ["text/plain", "application/x-www-form-urlencoded",
                                          "multipart/form-data; boundary=x", None])
def test_a_cross_origin_form_cannot_store_or_change_anything(loopback, content_type):
    """What a form on another origin or a no-cors fetch can send (the three 'simple' body types, or
    none) is refused with 415 naming content-type, for datasets and designs, and nothing is stored."""
    before = len(httpx.get(loopback + "/api/v1/datasets").json())
    headers = {"content-type": content_type} if content_type else {}
    csv = "t_s,L_mm,p_c_kPa,p_i_kPa,p_e_kPa,F_N\n0,70,0,50,50,100\n"
    for path, body in (("/api/v1/datasets?name=x", csv), ("/api/v1/designs", '{"name": "x", "content": {}}')):
        r = httpx.post(loopback + path, content=body.encode(), headers=headers)
        assert r.status_code == 415, (path, content_type, r.status_code, r.text)
        assert r.json()["detail"][0]["loc"] == ["header", "content-type"]
    assert len(httpx.get(loopback + "/api/v1/datasets").json()) == before


def test_a_request_the_browser_marks_cross_site_is_refused(loopback):
    did = httpx.post(loopback + "/api/v1/designs", json=DESIGN).json()["id"]
    r = httpx.delete(loopback + f"/api/v1/designs/{did}", headers={"Sec-Fetch-Site": "cross-site"})
    assert r.status_code == 403 and r.json()["detail"][0]["loc"] == ["header", "sec-fetch-site"]
    r = httpx.post(loopback + "/api/v1/designs", json=DESIGN, headers={"Sec-Fetch-Site": "cross-site"})
    assert r.status_code == 403
    assert httpx.get(loopback + f"/api/v1/designs/{did}").status_code == 200
    # the dashboard's own requests (same-origin) and body-less DELETEs go through
    assert httpx.delete(loopback + f"/api/v1/designs/{did}", headers={"Sec-Fetch-Site": "same-origin"}).status_code == 204


def test_a_wrong_method_is_405_with_the_paths_own_allow(loopback):
    """Every API path answers a method it does not have with 405 and its own methods in Allow
    (before the cross-site rules, and not the static files' 'GET, HEAD'), OPTIONS included (no CORS
    configured); an unknown API path is a 404 whatever the method; a static page is read-only."""
    did = httpx.post(loopback + "/api/v1/designs", json=DESIGN).json()["id"]
    cases = [("PUT", "/api/v1/designs", "GET, POST"), ("DELETE", "/api/v1/designs", "GET, POST"),
             ("PATCH", f"/api/v1/designs/{did}", "DELETE, GET, PUT"), ("POST", "/api/v1/health", "GET"),
             ("GET", "/api/v1/forces", "POST"), ("DELETE", "/api/v1/forces", "POST"), ("HEAD", "/api/v1/health", "GET"),
             ("POST", "/index.html", "GET, HEAD"), ("OPTIONS", "/api/v1/designs", "GET, POST"),
             ("OPTIONS", f"/api/v1/datasets/{did}", "DELETE, GET"), ("OPTIONS", "/index.html", "GET, HEAD"),
             ("OPTIONS", "/api/v1/designs/import", "POST"), ("PUT", "/api/v1/jobs/supply-loop", "POST")]
    for method, path, allow in cases:
        r = httpx.request(method, loopback + path)
        assert (r.status_code, r.headers.get("allow")) == (405, allow), (method, path, r.status_code, r.headers)
    for method in ("GET", "PUT", "DELETE"):
        assert httpx.request(method, loopback + "/api/v1/no-such-thing").status_code == 404


def test_free_form_json_and_names_the_store_could_not_keep_are_422(loopback):
    """A design name with a non-Latin-1 character exports (RFC 5987 filename*); results nested 300
    deep, NaN in results and a NUL in a name or notes are refused with 422 naming the field."""
    did = httpx.post(loopback + "/api/v1/designs", json={"name": "Δ-design", "content": {}}).json()["id"]
    r = httpx.get(loopback + f"/api/v1/designs/{did}/export")
    assert r.status_code == 200 and "filename*=UTF-8''%CE%94-design.bifac3.json" in r.headers["content-disposition"]
    deep = cur = {}
    for _ in range(300):
        cur["a"] = {}
        cur = cur["a"]
    bodies = [({"name": "deep", "content": {"results": deep}}, "nested more than 32"),
              ('{"name": "nan", "content": {"results": {"x": NaN}}}', "NaN"),
              ({"name": "nul\u0000", "content": {}}, "`name` contains a NUL"),
              ({"name": "ok", "content": {"notes": "a\u0000b"}}, "`notes` contains a NUL")]
    for body, words in bodies:
        if isinstance(body, str):
            r = httpx.post(loopback + "/api/v1/designs", content=body, headers={"content-type": "application/json"})
        else:
            r = httpx.post(loopback + "/api/v1/designs", json=body)
        assert r.status_code == 422 and words in r.json()["detail"][0]["msg"], (words, r.status_code, r.text)


def test_the_guard_knows_the_paths_of_the_openapi_document(client):
    """The guard reads the documented paths from the routes (building the document takes most of a
    worker's first answer): the same paths and methods as the document."""
    from app.guards import documented_paths

    application = client.app
    document = {path: set(ops) for path, ops in application.openapi()["paths"].items()}
    assert documented_paths(application) == document
    assert "/api/v1/forces" in document


def test_every_field_that_takes_a_string_is_looked_at_for_nul():
    """The NUL check looks only at the fields that may hold text (the big numeric arrays are skipped):
    every field of every request schema that pydantic itself lets a NUL string (or a list of them)
    through is one of them, so none reaches the store."""
    import inspect

    from pydantic import TypeAdapter, ValidationError

    from app import schemas

    models = [c for c in vars(schemas).values()
              if inspect.isclass(c) and issubclass(c, schemas.Strict) and c is not schemas.Strict]
    checked = skipped = 0
    for model in models:
        for name, field in model.model_fields.items():
            takes = False
            for value in ("a\x00b", ["a\x00b"]):
                try:
                    TypeAdapter(field.annotation).validate_python(value, strict=True)
                    takes = True
                except ValidationError:
                    pass
            assert not takes or name in model._text_fields, (model.__name__, name)
            checked += takes
            skipped += name not in model._text_fields
    assert checked >= 10 and skipped >= 100, (checked, skipped)
    assert {"name", "notes"} <= schemas.DesignIn._text_fields | schemas.DesignContent._text_fields


def test_fastapi_telemetry_is_off_unless_asked_for(tmp_path):
    """BIFAC3_TELEMETRY turns FastAPI's own OpenTelemetry instrumentation on; it is off by default."""
    from app.main import create_app
    from app.settings import Settings

    db = str(tmp_path / "t.sqlite3")
    off, on = create_app(Settings(database=db)), create_app(Settings(database=db, telemetry=True))
    assert not any(off._telemetry[k] for k in ("tracing", "metrics", "logs", "operation_spans"))
    assert all(on._telemetry[k] for k in ("tracing", "metrics", "logs", "operation_spans"))


def test_a_nul_in_a_dataset_name_is_422_and_nothing_is_stored(client):
    """The upload's name is a query parameter, outside every body model: it is refused with a NUL too."""
    csv = "t_s,L_mm,p_c_kPa,p_i_kPa,p_e_kPa,F_N\n" + "".join(f"{i * 0.1:.1f},{70 + i * 0.1:.1f},0,50,50,{100 + i}\n"
                                                             for i in range(12))
    before = client.get("/api/v1/datasets").json()
    r = client.post("/api/v1/datasets?name=a%00b", content=csv, headers={"content-type": "text/csv"})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["query", "name"]
    assert "NUL" in r.json()["detail"][0]["msg"]
    assert client.get("/api/v1/datasets").json() == before
    assert client.post("/api/v1/datasets?name=ok", content=csv, headers={"content-type": "text/csv"}).status_code == 201

import threading
import warnings

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from app.csv_import import CsvError, parse_csv
from app.guards import CSP
from app.main import create_app
from app.settings import Settings
from bifac3_model import TransientDataset

from ..helpers import CANONICAL_HEADER, TRANSIENT_HEADER

with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)
    from fastapi.testclient import TestClient


def test_security_headers(client):
    r = client.get("/")
    assert "default-src 'self'" in r.headers["content-security-policy"]
    assert "frame-ancestors 'none'" in r.headers["content-security-policy"]
    assert r.headers["x-content-type-options"] == "nosniff"
    assert r.headers["referrer-policy"] == "no-referrer"
    assert "access-control-allow-origin" not in client.get("/api/v1/health", headers={"Origin": "http://x"}).headers


def test_every_answer_carries_the_security_headers(tmp_path):
    """The same headers on success, 404, 413, 422 and the 500 of an unhandled exception, whose
    answer Starlette sends from outside the middleware that sets them on the others."""
    app = create_app(Settings(database=str(tmp_path / "h.sqlite3"), max_body_bytes=100))

    @app.get("/api/v1/boom", include_in_schema=False)
    def boom():
        raise RuntimeError("a bug")

    app.router.routes.insert(0, app.router.routes.pop())  # ahead of the static mount on "/"
    with TestClient(app, raise_server_exceptions=False) as c:
        answers = [c.get("/api/v1/health"), c.get("/api/v1/designs/nope"), c.get("/no/such/file"),
                   c.post("/api/v1/forces", content=b" " * 200, headers={"content-type": "application/json"}),
                   c.post("/api/v1/forces", json={}), c.get("/api/v1/boom")]
        assert [r.status_code for r in answers] == [200, 404, 404, 413, 422, 500]
        for r in answers:
            assert r.headers["content-security-policy"] == CSP, r.status_code
            assert r.headers["x-content-type-options"] == "nosniff"
            assert r.headers["referrer-policy"] == "no-referrer"
        assert answers[-1].json()["detail"][0]["msg"] == "internal server error"  # not the exception's text


def test_cors_only_for_configured_origins(tmp_path):
    app = create_app(Settings(database=str(tmp_path / "c.sqlite3"), cors_origins=["https://lab.example"]))
    with TestClient(app) as c:
        ok = c.get("/api/v1/health", headers={"Origin": "https://lab.example"})
        assert ok.headers["access-control-allow-origin"] == "https://lab.example"
        other = c.get("/api/v1/health", headers={"Origin": "https://evil.example"})
        assert "access-control-allow-origin" not in other.headers
        preflight = c.options("/api/v1/designs", headers={"Origin": "https://lab.example",
                                                          "Access-Control-Request-Method": "POST"})
        assert preflight.status_code == 200 and preflight.headers["access-control-allow-origin"] == "https://lab.example"
        plain = c.options("/api/v1/designs")  # not a preflight: OPTIONS is no method of the path
        assert plain.status_code == 405 and plain.headers["allow"] == "GET, POST"


def test_request_body_limit_413(tmp_path):
    with TestClient(create_app(Settings(database=str(tmp_path / "b.sqlite3"), max_body_bytes=2000))) as c:
        r = c.post("/api/v1/forces", content=b"{" + b" " * 5000 + b"}", headers={"content-type": "application/json"})
        assert r.status_code == 413 and "limit" in r.json()["detail"][0]["msg"]

        def chunks():  # a streamed body without a declared length is cut off too
            for _ in range(10):
                yield b" " * 500

        r = c.post("/api/v1/forces", content=chunks(), headers={"content-type": "application/json"})
        assert r.status_code == 413


def test_expensive_endpoints_answer_503_when_saturated(client, monkeypatch):
    monkeypatch.setattr(client.app.state, "heavy_slots", threading.BoundedSemaphore(1))
    client.app.state.heavy_slots.acquire()  # another request holds the only slot
    body = {"preset": "prototype", "load": {"mass": 1.0}, "supply_pressures": {}, "duration": 0.05, "L0": 0.075}
    r = client.post("/api/v1/identified/simulate", json=body)
    assert r.status_code == 503 and r.headers["retry-after"] == "2" and "busy" in r.json()["detail"][0]["msg"]
    client.app.state.heavy_slots.release()
    assert client.post("/api/v1/identified/simulate", json=body).status_code == 200


TEXT = st.text(alphabet=st.sampled_from(list("0123456789.,;-+eE \t\nabcnaNiIf_sLmkPN\r\"")), max_size=400)


@settings(max_examples=400, deadline=None, suppress_health_check=list(HealthCheck))
@given(st.one_of(TEXT, TEXT.map(lambda t: CANONICAL_HEADER + t), st.binary(max_size=300)))
def test_csv_fuzz_never_crashes(content):
    """Any input: a Dataset, or a CsvError that says where - nothing else escapes."""
    try:
        d = parse_csv(content if isinstance(content, bytes) else content.encode())
    except CsvError as exc:
        assert str(exc)
    else:
        assert d.n >= 10


@pytest.mark.slow  # a large property-based run
@settings(max_examples=60, deadline=None, suppress_health_check=list(HealthCheck))
@given(rows=st.lists(st.tuples(*[st.one_of(st.floats(-1e3, 1e3), st.just("x"), st.just("nan"))] * 6),
                     min_size=0, max_size=30))
def test_csv_upload_fuzz_imports_all_or_nothing(rows, tmp_path_factory):
    db = str(tmp_path_factory.mktemp("fz") / "f.sqlite3")
    with TestClient(create_app(Settings(database=db))) as c:
        text = CANONICAL_HEADER + "".join(",".join(str(v) for v in r) + "\n" for r in rows)
        r = c.post("/api/v1/datasets", content=text.encode(), headers={"content-type": "text/csv"})
        stored = c.get("/api/v1/datasets").json()
        assert r.status_code in (201, 422)
        if r.status_code == 201:
            assert len(stored) == 1 and stored[0]["n_samples"] == r.json()["n_samples"]
        else:
            assert stored == [] and r.json()["detail"][0]["msg"]


@pytest.mark.parametrize("path", ["/api/v1/forces", "/api/v1/rapid/size", "/api/v1/designs"])
def test_non_json_bodies_are_4xx(client, path):
    r = client.post(path, content=b"\xff\xfe\x00", headers={"content-type": "application/json"})
    assert 400 <= r.status_code < 500


TRANSIENT_TEXT = st.text(alphabet=st.sampled_from(list("0123456789.,;-+eE \t\nnaNiIf_sLmkPrunps\r\"")), max_size=400)


@settings(max_examples=400, deadline=None, suppress_health_check=list(HealthCheck))
@given(st.one_of(TRANSIENT_TEXT.map(lambda t: TRANSIENT_HEADER + t),
                 TRANSIENT_TEXT.map(lambda t: "run,ps_c_kPa," + t),
                 st.binary(max_size=300).map(lambda b: TRANSIENT_HEADER.encode() + b)))
def test_transient_csv_fuzz_never_crashes(content):
    """Any body after a transient header: a TransientDataset whose runs hold at least 2 samples,
    or a CsvError that says where - nothing else escapes."""
    try:
        d = parse_csv(content if isinstance(content, bytes) else content.encode())
    except CsvError as exc:
        assert str(exc)
    else:
        assert isinstance(d, TransientDataset)
        assert all(d.run(i).n >= 2 for i in d.runs())


def _transient_file(rows, fault):
    """A transient file from drawn rows (change of run id, time step, L, pressures, F): the run id
    mostly stays, sometimes moves on (or back: a run reappearing), time accumulates within a run, so
    that many files are valid; ``fault`` (row, column, text), if any, spoils one cell."""
    lines, t, run = [], 0.0, 0
    for k, (change, step, *values) in enumerate(rows):
        run = max(run + change, 0)
        t = 0.0 if k == 0 or change else t + step
        lines.append([str(v) for v in (run, t, *values)])
    if fault is not None and lines:
        row, column, text = fault
        lines[row % len(lines)][column] = text
    return TRANSIENT_HEADER + "".join(",".join(cells) + "\n" for cells in lines)


KPA = st.floats(-50.0, 500.0)
ROW = st.tuples(st.sampled_from([0, 0, 0, 0, 0, 1, 1, -1]), st.sampled_from([1e-3, 1e-3, 1e-3, 1e-3, 0.0, -1e-3]), st.floats(10.0, 100.0),
                KPA, KPA, KPA, st.floats(-1e3, 1e3), KPA, KPA, KPA)
FAULT = st.one_of(st.none(), st.tuples(st.integers(0, 30), st.integers(0, 9), st.sampled_from(
    ["x", "nan", "inf", "", "1.5", "-1", "-200", "1e9", "0", "2000", "1e-12"])))


@pytest.mark.slow  # a large property-based run
@settings(max_examples=120, deadline=None, suppress_health_check=list(HealthCheck))
@given(rows=st.lists(ROW, min_size=0, max_size=25), fault=FAULT)
def test_transient_upload_fuzz_imports_all_or_nothing(rows, fault, tmp_path_factory):
    db = str(tmp_path_factory.mktemp("tz") / "t.sqlite3")
    text = _transient_file(rows, fault)
    # the file's runs: blocks of equal run id (a drawn change of -1 at run 0 keeps id 0, and a fault may
    # rewrite an id)
    ids = [line.split(",", 1)[0] for line in text.splitlines()[1:]]
    with TestClient(create_app(Settings(database=db))) as c:
        r = c.post("/api/v1/datasets", content=text.encode(), headers={"content-type": "text/csv"})
        stored = c.get("/api/v1/datasets").json()
        assert r.status_code in (201, 422), r.text
        if r.status_code == 201:
            assert len(stored) == 1 and stored[0]["kind"] == "transient"
            assert stored[0]["n_samples"] == len(rows) == sum(x["n_samples"] for x in stored[0]["runs"])
            assert stored[0]["n_runs"] == 1 + sum(a != b for a, b in zip(ids, ids[1:], strict=False))
            TransientDataset.from_dict(c.get(f"/api/v1/datasets/{stored[0]['id']}").json()["data"])
        else:
            assert stored == [] and r.json()["detail"][0]["msg"]


@pytest.mark.parametrize("value", [True, False, "5e4", "0.07", None])
def test_a_number_sent_as_a_boolean_or_a_string_is_refused(client, value):
    """JSON booleans and strings are not numbers: read leniently, `true` for a fibre length would be 1 m
    and a dead volume `false` 0 (schemathesis' negative-data check sends such values). 422 naming the field."""
    g = {"r_e": 0.0658, "r_i": 0.0601, "r_c": 0.0501, "L_fe": 0.0856, "L_fc": value}
    r = client.post("/api/v1/forces", json={"model": "ideal", "geometry": g,
                                            "points": {"L": [0.07], "p_c": [0], "p_i": [5e4], "p_e": [5e4]}})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"][-1] == "L_fc", r.text
    supply = {"conductance_c": 1e-8, "conductance_i": 1e-8, "conductance_e": 1e-8, "dead_volume_e": value}
    r = client.post("/api/v1/designs", json={"name": "d", "content": {"identified": {"supply": supply}}})
    assert r.status_code == 422 and "dead_volume_e" in str(r.json()["detail"][0]["loc"]), r.text

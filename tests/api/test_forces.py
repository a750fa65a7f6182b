import asyncio
import json
import math
import random
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from numpy.testing import assert_allclose

import bifac3_model as bm

from .conftest import assert_error_names

IDENT = {"k": 7800.0, "c_m": 0.005, "c_e": float(np.radians(6.5)), "c_c": float(np.radians(13.0))}


def _points(rng, n=200):
    L = rng.uniform(0.55, 0.99, n) * 0.0856
    p_c, p_i, p_e = rng.uniform(0, 2e5, (3, n))
    return {"L": L.tolist(), "p_c": p_c.tolist(), "p_i": p_i.tolist(), "p_e": p_e.tolist()}


@pytest.mark.parametrize("model", ["simplified", "ideal", "identified"])
def test_forces_agree_with_the_library(client, geometry, rng, model):
    pts = _points(rng)
    body = {"model": model, "geometry": geometry, "points": pts}
    if model == "identified":
        body["identified"] = IDENT
    r = client.post("/api/v1/forces", json=body)
    assert r.status_code == 200, r.text
    g = bm.Geometry(**geometry)
    args = [np.array(pts[k]) for k in ("L", "p_c", "p_i", "p_e")]
    if model == "simplified":
        expected = bm.simplified_force(*args, bm.SimplifiedGeometry(r=g.r_e, L_f=g.L_fc))
    elif model == "ideal":
        expected = bm.ideal_force(*args, g)
    else:
        expected = bm.identified_force(*args, g, bm.IdentifiedParameters(**IDENT))
    assert_allclose(r.json()["F"], expected, rtol=1e-9)
    codes = {w["code"] for w in r.json()["warnings"]}
    # the warnings of the actuator's own geometry, whatever the force model
    assert codes == {w.code for w in bm.check_validity(*args, g, bm.IdentifiedParameters(**IDENT)
                                                       if model == "identified" else None)}


def test_forces_report_warnings_per_point(client, geometry):
    body = {"model": "ideal", "geometry": geometry,
            "points": {"L": [0.07, 0.07], "p_c": [0, 0], "p_i": [75e3, 30e3], "p_e": [75e3, 60e3]}}
    w = {x["code"]: x for x in client.post("/api/v1/forces", json=body).json()["warnings"]}
    assert w["intermediate_collapse"]["indices"] == [1] and w["intermediate_collapse"]["count"] == 1


def _body(geometry, **points):
    pts = {"L": [0.07], "p_c": [0.0], "p_i": [75e3], "p_e": [75e3]} | points
    return {"model": "ideal", "geometry": geometry, "points": pts}


@pytest.mark.parametrize("mutate, field", [
    (lambda b: b.pop("geometry"), "geometry"),
    (lambda b: b.update(model="exact"), "model"),
    (lambda b: b["geometry"].update(r_c="big"), "r_c"),
    (lambda b: b["geometry"].update(r_c=0.07), "r_c"),
    (lambda b: b["geometry"].update(r_e=-1), "r_e"),
    (lambda b: b["points"].update(p_i=[75e3, 1.0]), "p_i"),
    (lambda b: b["points"].update(L=[0.09]), "L"),
    (lambda b: b["points"].update(p_c=[-2e5]), "p_c"),
    (lambda b: b["points"].update(L=[0.07] * 100_001, p_c=[0.0] * 100_001, p_i=[1.0] * 100_001,
                                  p_e=[1.0] * 100_001), "L"),
    (lambda b: b.update(model="identified"), "identified"),
    (lambda b: b.update(pressure_noise=[100.0, 0.0]), "pressure_noise"),  # the ideal model has no noise average
    (lambda b: b.update(extra=1), "extra"),
    (lambda b: b["points"].update(L=[]), "L"),
])
def test_bad_input_is_4xx_naming_the_field(client, geometry, mutate, field):
    body = _body(geometry)
    mutate(body)
    assert_error_names(client.post("/api/v1/forces", json=body), field)


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity", "1e999"])
def test_non_finite_numbers_rejected(client, geometry, literal):
    text = json.dumps(_body(geometry)).replace("75000.0", literal, 1)
    r = client.post("/api/v1/forces", content=text, headers={"content-type": "application/json"})
    assert_error_names(r, "p_i")


def test_malformed_json_is_a_400_that_says_where(client):
    """A syntax error is no field's: 400, as the OpenAPI documents, with the parser's position."""
    r = client.post("/api/v1/forces", content="{not json", headers={"content-type": "application/json"})
    assert r.status_code == 400
    [detail] = r.json()["detail"]
    assert detail["loc"] == ["body"] and detail["type"] == "json_invalid"
    assert "not valid JSON" in detail["msg"] and detail["msg"].endswith("at line 1 column 2"), detail
    r = client.post("/api/v1/designs", content='{"name": "a",}', headers={"content-type": "application/json"})
    assert r.status_code == 400 and r.json()["detail"][0]["msg"] == ("the body is not valid JSON: trailing comma at "
                                                                     "line 1 column 14")
    # valid JSON with a number the parser cannot read (5000 digits): said as such, not as invalid JSON
    r = client.post("/api/v1/forces", content='{"model": "ideal", "x": ' + "9" * 5000 + "}",
                    headers={"content-type": "application/json"})
    [detail] = r.json()["detail"]
    assert r.status_code == 400 and detail["msg"].startswith("the body holds a number this server cannot read (")
    assert "range of a double" in detail["msg"] and "not valid JSON" not in detail["msg"]


def test_singular_point_is_a_clear_422(client, geometry):
    assert_error_names(client.post("/api/v1/forces", json=_body(geometry, L=[0.0856])), "L")


def test_bodies_parse_to_the_same_values_as_the_standard_library(client, geometry):
    """The routes parse JSON with pydantic-core (app/routing.py): floats from 1e-300 to 1e300 and the
    extremes, -0.0, big integers and duplicate keys read as json.loads reads them, to the last bit; NaN
    is read (and refused by name); a lone surrogate escape is invalid JSON."""
    from app.routing import JSONRequest

    rng = random.Random(3)
    values = [rng.uniform(-1, 1) * 10 ** rng.randint(-300, 300) for _ in range(20000)]
    values += [5e-324, 1.7976931348623157e308, 2.2250738585072014e-308, 0.1, -0.0]
    text = json.dumps({"v": values, "n": 123456789012345678901234567890})[:-1] + ', "n": 7}'  # a duplicate key

    async def receive():
        return {"type": "http.request", "body": text.encode(), "more_body": False}

    # in a thread of its own: Playwright's synchronous API keeps an event loop running in the main thread
    # while the e2e tests' browser is open, and this test may run on the same worker after them
    with ThreadPoolExecutor(1) as pool:
        parsed = pool.submit(asyncio.run, JSONRequest({"type": "http", "method": "POST", "headers": []},
                                                      receive).json()).result()
    expected = json.loads(text)
    assert parsed == expected and parsed["n"] == 7
    assert [math.copysign(1, x) for x in parsed["v"]] == [math.copysign(1, x) for x in expected["v"]]
    r = client.post("/api/v1/forces", content=json.dumps(_body(geometry)).replace(str(geometry["r_e"]), "NaN", 1),
                    headers={"content-type": "application/json"})
    assert_error_names(r, "r_e")
    r = client.post("/api/v1/designs", content='{"name": "\\ud800"}', headers={"content-type": "application/json"})
    assert r.status_code == 400 and r.json()["detail"][0]["type"] == "json_invalid"


def test_the_answer_is_the_json_of_its_documented_schema(client, geometry, rng):
    """/forces writes its answer directly (orjson): the same values, fields and order as the
    documented ForcesOut built from the library's results and serialised by pydantic."""
    from app.schemas import ForcesOut, WarningOut, warnings_out

    pts = _points(rng)
    pts["L"][5:40] = sorted(pts["L"][5:40])  # runs of flagged points: stretches longer than one
    body = {"model": "identified", "geometry": geometry, "identified": IDENT, "points": pts}
    r = client.post("/api/v1/forces", json=body)
    assert r.status_code == 200 and r.headers["content-type"] == "application/json"
    g, params = bm.Geometry(**geometry), bm.IdentifiedParameters(**IDENT)
    args = [np.array(pts[k]) for k in ("L", "p_c", "p_i", "p_e")]
    warnings = bm.check_validity(*args, g, params)
    documented = ForcesOut(F=bm.identified_force(*args, g, params).tolist(), warnings=warnings_out(warnings))
    got, expected = json.loads(r.content), json.loads(documented.model_dump_json())
    assert got == expected and len(got["warnings"]) == 4
    assert all(list(w) == list(WarningOut.model_fields) for w in got["warnings"])  # the schema's order
    assert any(len(w["ranges"]) > 1 and w["ranges"][0][0] != w["ranges"][0][1] for w in got["warnings"])



def _unused_dependency():  # overriding it switches /forces to FastAPI's own handler, nothing else
    return None


def test_the_direct_route_answers_as_fastapis_handler(client, geometry, monkeypatch):
    """/forces is served by DirectJSONRoute; FastAPI's own handler (which runs while any dependency
    override is set) is the oracle: the same status, body and content type for good and bad requests."""
    import app.routing as routing

    direct = []
    real = routing._json_body

    async def counted(request):
        direct.append(1)
        return await real(request)

    monkeypatch.setattr(routing, "_json_body", counted)
    good = {"model": "ideal", "geometry": geometry,
            "points": {"L": [0.07, 0.05], "p_c": [0.0, 9e4], "p_i": [75e3, 1e4], "p_e": [75e3, 3e4]}}
    deep = cur = {}
    for _ in range(300):
        cur["a"] = {}
        cur = cur["a"]
    cases = [  # (body bytes or an object to send as JSON, content type)
        (good, "application/json"), (good, "application/json; charset=utf-8"), (good, "APPLICATION/JSON"),
        (good, "application/vnd.bifac3+json"), (good, "text/csv"), (good, "application/json/x"),
        (b'{"model": "ideal",}', "application/json"), (b"", "application/json"), (b"null", "application/json"),
        (b"[1, 2]", "application/json"), (b'{"model": NaN}', "application/json"), (b"\xff\xfe{", "application/json"),
        (b'{"model": "\\ud800"}', "application/json"), (deep, "application/json"),
        (good | {"extra": 1}, "application/json"), (good | {"model": "ideal\u0000"}, "application/json"),
        (good | {"geometry": geometry | {"r_c": 0.07}}, "application/json"),
        (good | {"points": good["points"] | {"L": ["0.07", 0.05]}}, "application/json"),
        (good | {"points": good["points"] | {"L": [0.09, 0.05]}}, "application/json"),
        (good | {"model": "identified"}, "application/json"), (good, "text/plain"),
    ]
    answers = []
    for overridden in (False, True):
        if overridden:
            client.app.dependency_overrides[_unused_dependency] = _unused_dependency
        got = []
        for body, media in cases:
            content = body if isinstance(body, bytes) else json.dumps(body).encode()
            r = client.post("/api/v1/forces", content=content, headers={"content-type": media})
            got.append((r.status_code, r.headers.get("content-type"), r.content))
        answers.append(got)
        if not overridden:
            assert len(direct) == 19, len(direct)  # every case but the two the guard refused reached the direct route
    client.app.dependency_overrides.clear()
    assert len(direct) == 19  # FastAPI's handler does not come through it
    for case, a, b in zip(cases, *answers, strict=True):
        assert a == b, (case[1], case[0] if isinstance(case[0], bytes) else "...", a, b)
    statuses = {a[0] for a in answers[0]}
    assert {200, 400, 415, 422} <= statuses, statuses


def test_a_route_that_does_not_qualify_for_the_direct_handler_is_refused_at_startup():
    from fastapi import FastAPI, Query

    from app.routing import APIRouter, DirectJSONRoute
    from app.schemas import GeometryIn

    async def with_query(body: GeometryIn, n: int = Query(1)) -> dict:
        return {}

    def not_async(body: GeometryIn) -> dict:
        return {}

    for endpoint in (with_query, not_async):
        router = APIRouter()
        with pytest.raises(TypeError, match="DirectJSONRoute needs"):
            router.add_api_route("/x", endpoint, methods=["POST"], route_class_override=DirectJSONRoute)
            FastAPI().include_router(router)


def test_bad_arrays_give_a_short_answer_naming_the_first_bad_element(client, geometry):
    """400 000 NaN would give as many errors (a 48 MB answer, seconds of a worker and most of a gigabyte): each
    array stops at its first bad element, and no answer lists more than MAX_ERRORS errors."""
    from app.errors import MAX_ERRORS

    n = 100_000
    nan = "[" + ",".join(["NaN"] * n) + "]"
    body = (f'{{"model": "ideal", "geometry": {json.dumps(geometry)}, "points": {{"L": {nan}, "p_c": {nan}, '
            f'"p_i": [0.0, 1.0, NaN], "p_e": {nan}}}}}')
    r = client.post("/api/v1/forces", content=body, headers={"content-type": "application/json"})
    assert r.status_code == 422 and len(r.content) < 2000
    assert [d["loc"] for d in r.json()["detail"]] == [["body", "points", x, i] for x, i in
                                                      (("L", 0), ("p_c", 0), ("p_i", 2), ("p_e", 0))]
    junk = _body(geometry) | {f"unknown_{i}": i for i in range(3 * MAX_ERRORS)}
    detail = client.post("/api/v1/forces", json=junk).json()["detail"]
    assert len(detail) == MAX_ERRORS + 1 and all(d["loc"][1].startswith("unknown_") for d in detail[:-1])
    assert detail[-1]["type"] == "too_many_errors" and f"{2 * MAX_ERRORS} more errors" in detail[-1]["msg"]


def test_simplified_forces_warn_about_the_actuators_own_geometry(client, geometry):
    """The simplified force puts every membrane at r_e, where a reversed central membrane would touch
    its neighbour at once; the warnings are those of the real geometry (a point the ideal model and the
    rules call valid is not flagged membranes_touching)."""
    body = {"geometry": geometry, "points": {"L": [0.084], "p_c": [1e5], "p_i": [0.0], "p_e": [0.0]}}
    warned = {m: {w["code"] for w in client.post("/api/v1/forces", json=body | {"model": m}).json()["warnings"]}
              for m in ("simplified", "ideal")}
    assert warned["simplified"] == warned["ideal"] == {"pressure_reversal"}


@pytest.mark.parametrize("points, name", [({"L": [0.07, 0.0856], "p_c": [0.0, 0.0], "p_i": [7e4, 7e4]}, "L"),
                                          ({"L": [0.07, 0.09]}, "L")])
def test_a_point_outside_the_model_is_named_by_its_field(client, geometry, points, name):
    """The library's errors about the operating points name the request's field (points.L), with the index."""
    base = {"L": [0.07, 0.07], "p_c": [0.0, 0.0], "p_i": [7e4, 7e4], "p_e": [7e4, 7e4]}
    r = client.post("/api/v1/forces", json={"model": "ideal", "geometry": geometry, "points": base | points})
    detail = r.json()["detail"][0]
    assert r.status_code == 422 and detail["loc"] == ["body", "points", name], r.text
    assert detail["msg"].startswith(f"`points.{name}`") and "at index 1" in detail["msg"]


def _effects_body(geometry, effects, n=3, **points):
    L = np.linspace(0.07, 0.08, n).tolist()
    pts = {"L": L, "p_c": [0.0] * n, "p_i": [75e3] * n, "p_e": [75e3] * n} | points
    return {"model": "identified", "geometry": geometry, "identified": IDENT, "effects": effects, "points": pts}


VISCOUS = {"name": "viscous_damping", "params": {"c_v": 100.0}}
FRICTION = {"name": "friction", "params": {"F_fr": 10.0}}


@pytest.mark.parametrize("effects, points, field", [
    ([VISCOUS], {"t": [0.0, 1e-300, 2e-300]}, "points.t"),  # a velocity of ~1e298 m/s, from the times
    ([FRICTION], {"t": [0.0, 1e-310, 2e-310]}, "points.t"),
    ([VISCOUS], {"L": [0.07, 0.08], "p_c": [0.0, 0.0], "p_i": [75e3] * 2, "p_e": [75e3] * 2, "t": [0.0, 1.0]},
     "points.t"),  # two points have no slope
    ([FRICTION], {"L": [0.07], "p_c": [0.0], "p_i": [75e3], "p_e": [75e3], "t": [0.0]}, "points.t"),
])
def test_a_velocity_the_times_cannot_give_is_refused(client, geometry, effects, points, field):
    assert_error_names(client.post("/api/v1/forces", json=_effects_body(geometry, effects, **points)), field)


def test_a_short_series_with_its_direction_given_is_answered(client, geometry):
    """Friction with the direction given needs no slope of the times: two points are enough."""
    two = {"L": [0.07, 0.08], "p_c": [0.0, 0.0], "p_i": [75e3] * 2, "p_e": [75e3] * 2}
    body = _effects_body(geometry, [FRICTION], **two, t=[0.0, 1.0], direction=[1.0, -1.0])
    r = client.post("/api/v1/forces", json=body)
    assert r.status_code == 200, r.text
    base = client.post("/api/v1/forces", json=_effects_body(geometry, [], **two)).json()["F"]
    assert_allclose(np.subtract(r.json()["F"], base), [10.0, -10.0], rtol=1e-12)


@pytest.mark.parametrize("change, field", [
    (lambda b: b.update(model="ideal", effects=[]), "identified"),  # parameters the ideal model would not use
    (lambda b: b.update(model="simplified", effects=[]), "identified"),
    (lambda b: b.update(effects=[{"name": "data_driven", "params": {"q_c": 10.0}}]), "terms"),
    (lambda b: b.update(effects=[{"name": "data_driven", "params": {"q_i": 10.0, "q_c": 5.0}, "terms": ["q_i"]}]),
     "params"),
    (lambda b: b.update(effects=[{"name": "data_driven", "params": {"q_i": 10.0}, "terms": ["q_i", "q_i"]}]),
     "terms"),
    (lambda b: b.update(effects=[FRICTION | {"terms": ["q_i"]}]), "terms"),
    (lambda b: b.update(effects=[FRICTION, FRICTION], points=b["points"] | {"dL_dt": [0.1] * 3}), "friction"),
])
def test_inputs_that_would_be_ignored_or_counted_twice_are_refused(client, geometry, change, field):
    body = _effects_body(geometry, [])
    change(body)
    assert_error_names(client.post("/api/v1/forces", json=body), field)


def test_a_corrected_pressure_out_of_range_says_it_is_the_corrected_one(client, geometry):
    """The sensor effect maps the reading -100 kPa to (-100 kPa - 20 kPa) / 1.1 = -109.09 kPa, below -1 atm."""
    body = _effects_body(geometry, [{"name": "pressure_sensor_c", "params": {"offset": 2e4, "gain": 0.1}}], n=1,
                         p_c=[-1e5]) | {"measured": True}
    r = client.post("/api/v1/forces", json=body)
    assert_error_names(r, "points.p_c")
    assert "pressure_sensor_c's correction" in r.text and "-109090.9" in r.text


def test_an_effect_of_the_motion_without_the_motion_is_refused_and_at_rest_is_answered(client, geometry):
    r = client.post("/api/v1/forces", json=_effects_body(geometry, [FRICTION]))
    assert_error_names(r, "points.direction")
    assert not r.json()["detail"][0]["msg"].startswith("Value error")  # pydantic's prefix is not the user's news
    at_rest = client.post("/api/v1/forces", json=_effects_body(geometry, [FRICTION], direction=[0.0] * 3))
    assert at_rest.status_code == 200, at_rest.text
    assert at_rest.json()["F"] == client.post("/api/v1/forces", json=_effects_body(geometry, [])).json()["F"]

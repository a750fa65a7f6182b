"""The API as a client sees it, recorded to a file, and two recordings compared: the check that a
restructuring changes no answer.

    python scripts/api_snapshot.py record before.json      # on the code before the change
    python scripts/api_snapshot.py record after.json       # on the code after it
    python scripts/api_snapshot.py compare before.json after.json

A recording holds /openapi.json and the status and body of every request of REQUESTS (each stage,
valid and invalid inputs), answered in-process by a fresh application on a new database. Values that
differ from run to run by design (ids, dates, versions, ETags) are replaced by their kind; floats are
compared to 1e-9 relative (the same code on another machine may round differently), everything else
exactly.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
import tempfile
import warnings
from pathlib import Path

GEOMETRY = {"r_e": 0.0658, "r_i": 0.0601, "r_c": 0.0501, "L_fe": 0.0856, "L_fc": 0.0856}
RAPID = {"tensile_force": 800.0, "stroke": 0.02, "compressive_force": 300.0, "supply_pressure": 4e5,
         "max_outer_diameter": 0.2, "max_length": 0.3}
POINTS = {"L": [0.07, 0.075, 0.08], "p_c": [0.0, 0.0, 5e4], "p_i": [7.5e4, 7.5e4, 5e4], "p_e": [7.5e4, 7.5e4, 0.0]}
T = [k * 0.002 for k in range(51)]
REQUESTS = [  # (method, path, JSON body or None)
    ("GET", "/api/v1/health", None),
    ("GET", "/api/v1/units", None),
    ("GET", "/api/v1/presets", None),
    ("GET", "/api/v1/presets/prototype", None),
    ("GET", "/api/v1/presets/none", None),
    ("GET", "/api/v1/effects", None),
    ("GET", "/api/v1/supply/effects", None),
    *[("POST", "/api/v1/forces", {"model": m, "geometry": GEOMETRY, "points": POINTS})
      for m in ("simplified", "ideal")],
    ("POST", "/api/v1/forces", {"model": "identified", "geometry": GEOMETRY, "points": POINTS,
                                "identified": {"k": 7800.0, "c_m": 0.005, "c_e": 0.1134, "c_c": 0.2269}}),
    ("POST", "/api/v1/forces", {"model": "ideal", "geometry": GEOMETRY, "points": POINTS | {"L": [0.07, -1, 0.08]}}),
    ("POST", "/api/v1/forces", {"model": "ideal", "geometry": GEOMETRY | {"r_c": 0.07}, "points": POINTS}),
    *[("POST", "/api/v1/rapid/size", RAPID | {"criterion": c}) for c in ("smallest_diameter", "shortest")],
    ("POST", "/api/v1/rapid/size", RAPID | {"compressive_force": 3000.0, "max_outer_diameter": 0.05}),
    ("POST", "/api/v1/rapid/size", RAPID | {"stroke": -0.01}),
    ("POST", "/api/v1/rapid/evaluate", {"requirements": RAPID, "r": 0.03, "L_f": 0.1}),
    ("POST", "/api/v1/rapid/evaluate", {"requirements": RAPID, "r": 0.03, "L_f": 0.01}),
    ("POST", "/api/v1/detailed/characteristics", {"geometry": GEOMETRY, "pressures": [75e3, 150e3]}),
    ("POST", "/api/v1/detailed/check", {"geometry": GEOMETRY, "requirements": RAPID}),
    ("POST", "/api/v1/identified/characteristics", {"preset": "prototype", "pressures": [50e3, 75e3]}),
    *[("POST", "/api/v1/identified/step", {"preset": "prototype", "mode": m, "supply_pressure": 75e3, "L": 0.075})
      for m in ("tension", "compression_a", "compression_b")],
    ("POST", "/api/v1/identified/step", {"preset": "prototype", "mode": "sideways", "supply_pressure": 75e3,
                                         "L": 0.075}),
    ("POST", "/api/v1/identified/simulate", {
        "preset": "prototype", "load": {"mass": 5.0, "damping": 2000.0,
                                        "external_force": {"type": "constant", "value": 200.0}},
        "supply_pressures": {"i": {"type": "step", "final": 75e3, "time": 0.01}}, "duration": 0.1, "L0": 0.075,
        "n_samples": 101}),
    ("POST", "/api/v1/identified/replay", {"preset": "prototype", "t": T, "L": [0.075] * len(T),
                                           "ps_c": [0.0] * len(T), "ps_i": [75e3] * len(T),
                                           "ps_e": [75e3] * len(T)}),
    ("POST", "/api/v1/designs", {"name": "snapshot", "content": {
        "rapid": RAPID, "detailed": {"geometry": GEOMETRY, "pressures": [75e3]}}}),
    ("GET", "/api/v1/designs", None),
    ("GET", "/api/v1/designs/{design}/summary", None),
    ("GET", "/api/v1/designs/{design}/export", None),
    ("GET", "/api/v1/designs/none", None),
    ("GET", "/api/v1/jobs/none", None),
    ("POST", "/api/v1/studies", {"kind": "anneal"}),
    ("GET", "/api/v1/designs/{design}/report", None),
    ("PUT", "/api/v1/designs/{design}", {"name": "snapshot renamed", "content": {"rapid": RAPID}}),
    ("POST", "/api/v1/designs/import", {"name": "imported", "content": {"rapid": RAPID}}),
    ("POST", "/api/v1/datasets", "<csv>"),
    ("GET", "/api/v1/datasets", None),
    ("GET", "/api/v1/datasets/{dataset}", None),
    ("POST", "/api/v1/identified/fit", {"dataset_id": "{dataset}", "geometry": GEOMETRY}),
    ("POST", "/api/v1/identified/fit", {"dataset_id": "{dataset}", "geometry": GEOMETRY, "sequential": True}),
    ("POST", "/api/v1/identified/loop", {"dataset_id": "{dataset}", "geometry": GEOMETRY,
                                         "candidates": ["friction", "viscous_damping"]}),
    ("POST", "/api/v1/identified/loop", {"dataset_id": "none", "geometry": GEOMETRY}),
    ("POST", "/api/v1/loops", {"dataset_id": "{dataset}", "geometry": GEOMETRY, "candidates": ["friction"]}),
    ("POST", "/api/v1/identified/supply-fit", {"preset": "prototype", "response_times": [
        {"mode": m, "supply_pressure": 75e3, "L": L, "t99": t * L / 0.075} for m, t in
        (("tension", 0.060), ("compression_a", 0.045), ("compression_b", 0.050)) for L in (0.07, 0.075, 0.08)]}),
    ("POST", "/api/v1/studies", {"kind": "tolerance", "preset": "prototype", "samples": 64, "seed": 1, "points": [
        {"mode": "tension", "L": 0.075, "supply_pressure": 75e3, "force_at_least": 500.0, "t99_at_most": 0.1}]}),
    ("GET", "/api/v1/jobs", None),
    ("DELETE", "/api/v1/datasets/{dataset}", None),
    ("DELETE", "/api/v1/designs/{design}", None),
]
JOBS = ("/api/v1/loops", "/api/v1/studies")
"""POSTs answered 202 with a job: recorded once the job has ended (its final state is deterministic)."""
VOLATILE = re.compile(r"^(id|design_id|dataset_id|created|updated|created_at|updated_at|version|etag|date|"
                      r"exported_at|stored_at|app_version)$")
UUID = re.compile(r"[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}")
DATE = re.compile(r"\d{4}-\d\d-\d\d[T ]\d\d:\d\d(:\d\d(\.\d+)?)?(\+00:00|Z| UTC)?")
FLOAT_RTOL = 1e-9


def _normalise(value, key=""):
    if VOLATILE.match(key) and value is not None:
        return f"<{key}>"
    if isinstance(value, dict):
        return {k: _normalise(v, k) for k, v in value.items()}
    if isinstance(value, list):
        return [_normalise(v) for v in value]
    if isinstance(value, str):  # an id or a date inside a text (the HTML report)
        return DATE.sub("<date>", UUID.sub("<id>", value))
    return value


def _campaign_csv() -> str:
    """The prototype's synthetic campaign with friction (598 samples) as a bench file, engineering units."""
    import bifac3_model as bm

    P = bm.PROTOTYPE
    friction = bm.Effect("friction", (12.0,))
    d, _ = bm.synthetic_campaign(P.geometry, P.identified, (friction,), seed=5)
    rows = zip(d.t, d.L * 1e3, d.p_c / 1e3, d.p_i / 1e3, d.p_e / 1e3, d.F, strict=True)
    return "t_s,L_mm,p_c_kPa,p_i_kPa,p_e_kPa,F_N\n" + "".join(
        f"{a:.4f},{b:.5f},{c:.4f},{e:.4f},{f:.4f},{g:.3f}\n" for a, b, c, e, f, g in rows)


def _finished(client, location: str, timeout: float = 600.0) -> dict:
    """The job at ``location`` once it has ended (done, failed, cancelled)."""
    import time

    end = time.monotonic() + timeout
    while time.monotonic() < end:
        job = client.get(location).json()
        if job.get("status") not in ("queued", "running"):
            return job
        time.sleep(0.2)
    raise SystemExit(f"{location} did not end within {timeout} s")


def record(path: Path) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        from fastapi.testclient import TestClient
    from app.main import create_app
    from app.settings import Settings

    out = {"answers": []}
    with tempfile.TemporaryDirectory() as tmp, \
            TestClient(create_app(Settings(database=str(Path(tmp) / "snapshot.sqlite3")))) as client:
        out["openapi"] = client.get("/openapi.json").json()
        ids = {"{design}": None, "{dataset}": None}
        for method, url, body in REQUESTS:
            resolved = url
            for key, value in ids.items():
                resolved = resolved.replace(key, str(value))
            if body == "<csv>":
                r = client.request(method, resolved, content=_campaign_csv(), headers={"Content-Type": "text/csv"})
            else:
                sent = json.loads(json.dumps(body).replace('"{dataset}"', json.dumps(ids["{dataset}"])))
                r = client.request(method, resolved, json=sent)
            try:
                content = r.json()
            except ValueError:
                content = r.text
            if method == "POST" and url == "/api/v1/designs" and r.status_code == 201:
                ids["{design}"] = content["id"]
            if method == "POST" and url == "/api/v1/datasets" and r.status_code == 201:
                ids["{dataset}"] = content["id"]
            if method == "POST" and url in JOBS and r.status_code == 202:
                content = _finished(client, r.headers["Location"])
            out["answers"].append({"request": f"{method} {url}", "body": body, "status": r.status_code,
                                   "content": _normalise(content)})
    path.write_text(json.dumps(out, indent=1, sort_keys=True))
    print(f"recorded /openapi.json and {len(out['answers'])} answers in {path}")


def _differences(a, b, where="", found=None):
    found = [] if found is None else found
    if isinstance(a, float) and isinstance(b, float):
        if not (a == b or (math.isfinite(a) and math.isfinite(b)
                           and abs(a - b) <= FLOAT_RTOL * max(abs(a), abs(b)))):
            found.append(f"{where}: {a!r} != {b!r}")
    elif isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                found.append(f"{where}.{k}: only in the {'second' if k not in a else 'first'}")
            else:
                _differences(a[k], b[k], f"{where}.{k}", found)
    elif isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for k, (x, y) in enumerate(zip(a, b, strict=True)):
            _differences(x, y, f"{where}[{k}]", found)
    elif a != b:
        found.append(f"{where}: {json.dumps(a)[:200]} != {json.dumps(b)[:200]}")
    return found


def compare(first: Path, second: Path) -> int:
    a, b = json.loads(first.read_text()), json.loads(second.read_text())
    found = _differences(a["openapi"], b["openapi"], "openapi")
    for x, y in zip(a["answers"], b["answers"], strict=False):
        found += _differences(x, y, x["request"])
    if len(a["answers"]) != len(b["answers"]):
        found.append(f"{len(a['answers'])} answers against {len(b['answers'])}")
    for line in found[:200]:
        print(line)
    print(f"{len(found)} differences" if found else "the OpenAPI document and every answer are the same")
    return 1 if found else 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("record").add_argument("out", type=Path)
    c = sub.add_parser("compare")
    c.add_argument("first", type=Path)
    c.add_argument("second", type=Path)
    args = parser.parse_args(argv)
    if args.command == "record":
        record(args.out)
        return 0
    return compare(args.first, args.second)


if __name__ == "__main__":
    sys.exit(main())

"""A burst of 6 concurrent POST /api/v1/identified/replay against one request alone (issue 32: "a burst
of 6 concurrent replays all answered" on a 2-core machine).

    python benchmarks/replay_burst.py [--bursts 3] [--busy]

`bifac3 serve` as the README's start command serves (`python -m app.cli serve`, the default number
of workers), SQLite in a temporary directory. The requests are runs of the independent transient
bench (tests/support/transient_bench.py, its own integrator and physics), as recorded in its CSV
(noisy t, L, supply and chamber pressures; the chambers start at the pressures recorded at t[0]):
0.3 s runs at 1 kHz (seed 0) and at 2 kHz (seed 2) of its r_e = 40 mm actuator (not the prototype:
its geometry, force parameters and supply - valves, dead volumes, gas - are given in each request),
with the supply effect injected given as the request's `supply_effects`: an 8 ms dead time on every
valve (situation dead_time; the library's valve with its shortest opening time, 1e-5 s, for the
bench's pure delay) or a 15 cm^3 tube on the external port (situation tube). Six runs, both effects
at both rates, fills and exhausts, held and moving plates, the three modes: the burst sends each once.

Measured: one request alone (each of the six, median of 5, after one warm-up request each); then
`--bursts` bursts of the 6 requests sent at once (one thread and connection per request, released
together), with each answer's status and latency, and the ratio of the burst's slowest latency to
the lone median of the slowest run alone. "all answered" is printed only if every answer of every
burst is 200 with finite pressures; otherwise what failed, with its body. `--busy` runs two
CPU-bound busy loops (`python -c "while True: pass"`) during the bursts (the lone requests are
measured before them, on the idle machine, and once more beside them) and kills them at the end.
Target (issue 32): every request of every burst answered 200 within the replay's compute budget
(5 s, app/services/dynamics.py); the latencies are printed, not judged.
"""

from __future__ import annotations

import argparse
import io
import json
import math
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx
import numpy as np

if __package__ in (None, ""):  # run as a script: make the repository importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests.support import transient_bench as tb  # noqa: E402
from tests.support.servers import start_app  # noqa: E402

PATH = "/api/v1/identified/replay"
SIZE = 6
"""Training runs per campaign: 8 runs (ids 0-7), fills held and moving in every mode, two exhausts."""
CASES = [  # (situation, seed, run): seed 0 records at 1 kHz, seed 2 at 2 kHz (SAMPLE_RATES[seed % 4])
    ("dead_time", 0, 5), ("dead_time", 0, 7), ("tube", 0, 3),
    ("dead_time", 2, 4), ("tube", 2, 5), ("tube", 2, 6),
]
MIN_OPENING_TIME = 1e-5
"""The library's shortest valve opening time (SUPPLY_LIBRARY's bounds): the bench's pure dead time as a valve."""
BUSY_LOOPS = 2
TIMEOUT = 120.0


def _supply(truth: dict) -> dict:
    fields = tb.supply_parameters_fields(truth)
    dead = fields.pop("dead_volumes")
    return fields | {f"dead_volume_{k}": v for k, v in zip("cie", dead, strict=True)}


def _supply_effects(truth: dict) -> list[dict]:
    out = []
    for name, params in truth["effects"].items():
        params = dict(params)
        if name.startswith("valve_"):
            params["opening_time"] = max(params["opening_time"], MIN_OPENING_TIME)
        out.append({"name": name, "params": params})
    return out


def bodies() -> list[tuple[str, bytes]]:
    """(label, JSON body) of each case, from the bench's recorded CSV."""
    campaigns, out = {}, []
    for situation, seed, run in CASES:
        if (situation, seed) not in campaigns:
            campaigns[situation, seed] = tb.campaign(situation, SIZE, seed)
        text, truth = campaigns[situation, seed]
        table = np.loadtxt(io.StringIO(text), delimiter=",", skiprows=1)
        rows = table[table[:, 0] == run]
        spec = truth["runs"][run]
        t, L = rows[:, 1], rows[:, 2] * 1e-3
        p, ps = rows[:, 3:6] * 1e3, rows[:, 7:10] * 1e3
        body = {"geometry": truth["geometry"], "identified": truth["params"], "supply": _supply(truth),
                "supply_effects": _supply_effects(truth), "t": t.tolist(), "L": L.tolist(),
                "ps_c": ps[:, 0].tolist(), "ps_i": ps[:, 1].tolist(), "ps_e": ps[:, 2].tolist(),
                "initial_pressures": p[0].tolist()}
        label = (f"{truth['sample_rate_Hz'] / 1e3:g} kHz {situation} run {run} ({spec['kind']}, {spec['mode']}, "
                 f"{'moving' if spec['moving'] else 'held'}, {t.size} samples)")
        out.append((label, json.dumps(body).encode()))
    return out


def _finite(answer: dict) -> bool:
    return all(len(answer[k]) > 0 and all(math.isfinite(x) for x in answer[k]) for k in ("p_c", "p_i", "p_e"))


def post(client: httpx.Client, url: str, body: bytes) -> tuple[int, float, str]:
    """(status, latency [s], "" if 200 with finite pressures else the body)."""
    t0 = time.perf_counter()
    try:
        r = client.post(url + PATH, content=body, headers={"content-type": "application/json"}, timeout=TIMEOUT)
    except httpx.HTTPError as e:
        return 0, time.perf_counter() - t0, f"{type(e).__name__}: {e}"
    seconds = time.perf_counter() - t0
    if r.status_code != 200:
        retry = r.headers.get("retry-after")
        return r.status_code, seconds, r.text + (f" (Retry-After: {retry})" if retry else "")
    return 200, seconds, "" if _finite(r.json()) else "200 with non-finite pressures"


def lone(url: str, cases, repeat: int = 5) -> list[float]:
    """Median latency of each case alone [s] (NaN if any answer failed)."""
    medians = []
    with httpx.Client() as c:
        for label, body in cases:
            runs = [post(c, url, body) for _ in range(repeat)]
            bad = [r for r in runs if r[2]]
            medians.append(statistics.median(r[1] for r in runs) if not bad else math.nan)
            print(f"    {label}: median {medians[-1] * 1e3:.0f} ms "
                  f"({', '.join(f'{r[1] * 1e3:.0f}' for r in runs)} ms)"
                  + (f"; FAILED {bad[0][0]}: {bad[0][2][:300]}" if bad else ""), flush=True)
    return medians


def burst(url: str, cases) -> list[tuple[int, float, str]]:
    """The cases sent at once, one connection each (opened beforehand); their (status, latency, failure)."""
    results: list = [None] * len(cases)
    clients = [httpx.Client() for _ in cases]
    for c in clients:
        c.get(url + "/api/v1/health").raise_for_status()  # the connection is open before the burst
    go = threading.Barrier(len(cases))

    def send(i):
        go.wait()
        results[i] = post(clients[i], url, cases[i][1])

    threads = [threading.Thread(target=send, args=(i,)) for i in range(len(cases))]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    for c in clients:
        c.close()
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bursts", type=int, default=3)
    parser.add_argument("--busy", action="store_true", help=f"{BUSY_LOOPS} CPU-bound busy loops during the bursts")
    args = parser.parse_args()
    start = time.perf_counter()
    cases = bodies()
    print(f"{len(cases)} requests from the independent transient bench ({time.perf_counter() - start:.1f} s to record)")
    db = str(Path(tempfile.mkdtemp()) / "burst.sqlite3")
    proc, url = start_app(["app.cli", "serve", "--no-access-log"], db)
    busy: list[subprocess.Popen] = []
    failures = []
    try:
        with httpx.Client() as c:
            warm = [post(c, url, body) for _, body in cases]
        print(f"warm-up (first request of each): {', '.join(f'{s} in {t * 1e3:.0f} ms' for s, t, _ in warm)}")
        print("alone (idle machine), median of 5:")
        alone = lone(url, cases)
        slowest = max(range(len(cases)), key=lambda i: alone[i] if math.isfinite(alone[i]) else -1.0)
        base = alone[slowest]
        print(f"lone request's median: {base * 1e3:.0f} ms (the slowest alone: {cases[slowest][0]})")
        if args.busy:
            busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(BUSY_LOOPS)]
            time.sleep(1.0)
            print(f"{BUSY_LOOPS} busy loops running; alone beside them, median of 5:")
            lone(url, cases)
        for b in range(1, args.bursts + 1):
            results = burst(url, cases)
            worst = max(r[1] for r in results)
            print(f"burst {b}{' (busy)' if args.busy else ''}: statuses {[r[0] for r in results]}, "
                  f"latencies {', '.join(f'{r[1] * 1e3:.0f}' for r in results)} ms; slowest / lone median = "
                  f"{worst / base:.2f}", flush=True)
            failures += [(b, cases[i][0], r) for i, r in enumerate(results) if r[2]]
    finally:
        for p in busy:
            p.kill()
            p.wait()
        proc.terminate()
        proc.wait(30)
    if failures:
        print(f"NOT all answered: {len(failures)} of {args.bursts * len(cases)} failed")
        for b, label, (status, seconds, text) in failures:
            print(f"    burst {b}, {label}: {status} after {seconds * 1e3:.0f} ms: {text[:500]}")
    else:
        print(f"all answered: {args.bursts} bursts of {len(cases)}, every answer 200 with finite pressures")
    print(f"({time.perf_counter() - start:.1f} s in all)")


if __name__ == "__main__":
    main()

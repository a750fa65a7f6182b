"""A short version of the load test (benchmarks/load_test.py): wrk against a real server for a
few seconds; it checks that nothing fails under load. Throughput is measured, not asserted."""

import pytest

from benchmarks.load_test import STEP_BODY, forces_body, run_wrk, start_server

pytestmark = pytest.mark.slow  # wrk against real servers


def test_short_load_run_has_no_errors():
    proc, url = start_server(workers=2)
    try:
        f = run_wrk(url, "/api/v1/forces", forces_body(), duration=3, connections=8)
        s = run_wrk(url, "/api/v1/identified/step", STEP_BODY, duration=2, connections=4)
    finally:
        proc.terminate()
        proc.wait(20)
    for r in (f, s):
        assert r["requests"] > 0 and r["non_2xx"] == 0 and r["socket_errors"] == 0, r["raw"]
    print(f"\nshort load run: /forces {f['requests_per_s']:.0f} req/s (p99 {f['p99_ms']:.1f} ms), "
          f"/identified/step {s['requests_per_s']:.0f} req/s")

"""How soon the server acts on its deadlines, against the deadline itself, in one run:

    python benchmarks/deadlines.py

`bifac3 serve` with a head deadline of 1 s, a body deadline of 1.5 s and a shutdown timeout of 1 s
(BIFAC3_HEAD_TIMEOUT, BIFAC3_BODY_TIMEOUT, BIFAC3_SHUTDOWN_TIMEOUT); each figure is printed as
seconds and as a ratio to its deadline (1.00 x is exact; the tests only check the order of events:
tests/test_http_protocol.py, tests/api/test_bounded_work.py):

* a connection that sends nothing: closed after the head deadline;
* an unfinished head: 408 after the head deadline;
* a body that stops half way: closed after the body deadline;
* SIGTERM while a ~96 000-sample loop runs: the process ends after the shutdown timeout plus the
  loop's next budget check.

How soon a loop whose client leaves frees its slot: benchmarks/cancel_loops.py.
"""

from __future__ import annotations

import os
import signal
import socket
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests.support.campaigns import LONG_LOOP, big_campaign_csv  # noqa: E402
from tests.support.servers import closed_after, start_app  # noqa: E402

HEAD, BODY, SHUTDOWN = 1.0, 1.5, 1.0


def _connect(port: int) -> socket.socket:
    return socket.create_connection(("127.0.0.1", port), timeout=60)


def main() -> None:
    env = dict(os.environ, BIFAC3_HEAD_TIMEOUT=str(HEAD), BIFAC3_BODY_TIMEOUT=str(BODY),
               BIFAC3_SHUTDOWN_TIMEOUT=str(SHUTDOWN), BIFAC3_MAX_HEAVY_REQUESTS="1")
    db = str(Path(tempfile.mkdtemp()) / "deadlines.sqlite3")
    proc, url = start_app(["app.cli", "serve", "--no-access-log"], db, env=env, new_session=True)
    port = int(url.rsplit(":", 1)[1])
    try:
        with _connect(port) as s:
            silent = closed_after(s)
        with _connect(port) as s:
            t0 = time.monotonic()
            s.sendall(b"GET /api/v1/health HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Note: a")
            answer = s.recv(65536)
            unfinished = time.monotonic() - t0
        with _connect(port) as s:
            s.sendall(b"POST /api/v1/designs HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
                      b"Content-Length: 20\r\n\r\n{\"name\": ")
            stalled = closed_after(s)
        print(f"silent connection closed after {silent:.2f} s ({silent / HEAD:.2f} x the head deadline)")
        print(f"unfinished head answered {answer.split(b' ', 2)[1].decode()} after {unfinished:.2f} s "
              f"({unfinished / HEAD:.2f} x the head deadline)")
        print(f"stalled body closed after {stalled:.2f} s ({stalled / BODY:.2f} x the body deadline)")

        ds = httpx.post(url + "/api/v1/datasets?name=big", content=big_campaign_csv(),
                        headers={"content-type": "text/csv"}, timeout=120).json()["id"]

        def loop():
            try:
                httpx.post(url + "/api/v1/identified/loop", json=LONG_LOOP | {"dataset_id": ds}, timeout=300)
            except httpx.HTTPError:
                pass

        threading.Thread(target=loop, daemon=True).start()
        time.sleep(2.0)  # the loop is running (it takes about 10 s on a 2-core machine)
        t0 = time.monotonic()
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(300)
        ended = time.monotonic() - t0
        print(f"SIGTERM with a loop running: the process ended after {ended:.2f} s "
              f"({ended / SHUTDOWN:.2f} x the shutdown timeout)")
    finally:
        if proc.poll() is None:
            proc.kill()


if __name__ == "__main__":
    main()

"""The served HTTP protocol (app/http_protocol.py, app/serve.py) on a real server over raw sockets: the
request head is bounded (64 KiB), a client that does not finish its head or pauses its body is cut off
after its deadline (here 1 s and 1.5 s), so that stalled connections do not hold the worker's slots, and
bodies, keep-alive, slow but steady bodies and pipelined requests are not affected.

Nothing here asserts how soon the server acts (a busy machine is slower): a deadline is shown by what
the server answers (a 408 naming it, a 400 rather than a 408) and by its not acting before the
deadline; a server that never acted would leave the socket silent until HANG, which fails the test."""

import json
import os
import socket
import time

import pytest

from app.serve import LIMITS
from tests.support.servers import closed_after, start_app

pytestmark = pytest.mark.slow  # a real server over raw sockets, waiting out its deadlines

HEAD, BODY = 1.0, 1.5  # the deadlines of the server under test [s]
HANG = 60.0
"""A socket silent this long [s] means the server never acted: far beyond every deadline here."""
MAX_HEAD = LIMITS["h11_max_incomplete_event_size"]


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    env = dict(os.environ, BIFAC3_HEAD_TIMEOUT=str(HEAD), BIFAC3_BODY_TIMEOUT=str(BODY))
    proc, url = start_app(["app.cli", "serve", "--workers", "1"], str(tmp_path_factory.mktemp("db") / "s.sqlite3"),
                          env=env)
    yield int(url.rsplit(":", 1)[1])
    proc.terminate()
    proc.wait(20)


def _connect(port, timeout=HANG):
    return socket.create_connection(("127.0.0.1", port), timeout=timeout)


def _answers(sock, n=1):
    """Read n answers (head and body by content-length) -> [(status, headers, body)]; fewer if it closes."""
    data, out = b"", []
    while len(out) < n:
        while b"\r\n\r\n" not in data:
            chunk = sock.recv(65536)
            if not chunk:
                return out
            data += chunk
        head, data = data.split(b"\r\n\r\n", 1)
        lines = head.decode("latin-1").split("\r\n")
        headers = {k.lower(): v for k, v in (line.split(": ", 1) for line in lines[1:])}
        size = int(headers.get("content-length", 0))
        while len(data) < size:
            data += sock.recv(65536)
        out.append((int(lines[0].split()[1]), headers, data[:size]))
        data = data[size:]
    return out


def _get(path="/api/v1/health", extra=b""):
    return b"GET " + path.encode() + b" HTTP/1.1\r\nHost: 127.0.0.1\r\n" + extra + b"\r\n"


def test_a_head_just_under_the_bound_is_answered(server):
    with _connect(server) as s:
        s.sendall(_get(extra=b"X-Note: " + b"a" * (MAX_HEAD - 200) + b"\r\n"))
        [(status, _, _)] = _answers(s)
    assert status == 200


def test_a_head_over_the_bound_is_refused_at_once_and_the_connection_closes(server):
    """h11 bounds the head it holds unfinished: past the bound, 400 at once (not after the deadline). A
    head that arrives whole in one read is parsed whatever its size: memory stays bounded by the read."""
    with _connect(server) as s:
        s.sendall(b"GET /api/v1/health HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Note: " + b"a" * (MAX_HEAD + 10))
        [(status, _, _)] = _answers(s)
        closed_after(s)  # closed by the server (after the rest of its plain-text answer)
    assert status == 400  # the bound, not the head deadline (408)


def test_an_endless_header_is_cut_off(server):
    """A client that never ends its header: the server refuses it long before 4 MiB have been sent."""
    sent = 0
    with _connect(server) as s:
        s.sendall(b"GET /api/v1/health HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Note: ")
        try:
            while sent < 4 * 2**20:
                s.sendall(b"a" * 8192)
                sent += 8192
                time.sleep(0.0005)
        except (BrokenPipeError, ConnectionResetError):
            pass
    assert sent < 4 * 2**20, "the server kept reading an endless header"


def test_a_large_body_keep_alive_and_pipelined_requests_are_answered(server):
    """A 300 KiB JSON body in one write, then a second request on the same connection, then two
    pipelined requests in one write: all answered, in order."""
    n = 6000
    body = json.dumps({"model": "simplified", "geometry": {"r_e": 0.0329, "r_i": 0.0301, "r_c": 0.0251,
                                                             "L_fe": 0.0856, "L_fc": 0.0856},
                       "points": {"L": [0.07] * n, "p_c": [1e5] * n, "p_i": [1e5] * n, "p_e": [1e5] * n}}).encode()
    post = (b"POST /api/v1/forces HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
            b"Content-Length: " + str(len(body)).encode() + b"\r\n\r\n" + body)
    with _connect(server) as s:
        s.sendall(post)
        [(status, _, answer)] = _answers(s)
        assert status == 200, answer[:500]
        s.sendall(_get())
        assert _answers(s)[0][0] == 200
        s.sendall(_get() + _get("/api/v1/presets"))
        assert [a[0] for a in _answers(s, 2)] == [200, 200]


def test_a_connection_that_sends_nothing_is_closed_silently_after_the_head_deadline(server):
    with _connect(server) as s:
        waited = closed_after(s)
    assert waited > HEAD - 0.2, waited  # not before its deadline


def test_an_unfinished_head_gets_408_saying_why_after_its_deadline(server):
    with _connect(server) as s:
        t0 = time.monotonic()
        s.sendall(b"GET /api/v1/health HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Note: a")
        [(status, headers, body)] = _answers(s)
        waited = time.monotonic() - t0
        closed_after(s)
    assert status == 408 and headers["connection"] == "close" and headers["x-content-type-options"] == "nosniff"
    assert "date" in headers  # RFC 9110 on a 4xx
    assert "did not arrive within 1 s" in json.loads(body)["detail"][0]["msg"]
    assert waited > HEAD - 0.2, waited


def test_a_stalled_body_is_cut_off_but_a_slow_steady_one_is_answered(server):
    body = json.dumps({"name": "slow"}).encode()
    head = (b"POST /api/v1/designs HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
            b"Content-Length: " + str(len(body)).encode() + b"\r\n\r\n")
    with _connect(server) as s:  # half the body, then nothing
        s.sendall(head + body[:5])
        waited = closed_after(s)
    assert waited > BODY - 0.2, waited
    with _connect(server) as s:  # a byte every 0.5 s: 2.5 s in all, longer than either deadline
        s.sendall(head)
        for k in range(len(body)):
            s.sendall(body[k:k + 1])
            time.sleep(2.5 / len(body))
        [(status, _, answer)] = _answers(s)
    assert status == 201, answer


def test_stalled_connections_stop_holding_the_workers_slots(server):
    """More unfinished heads than the worker's connection slots (limit_concurrency): fresh requests get
    503 while they are held, and 200 again once their deadline has closed them."""
    held = []
    try:
        for _ in range(LIMITS["limit_concurrency"] + 20):
            s = _connect(server)
            s.sendall(b"GET /api/v1/health HTTP/1.1\r\nHost: 127.0.0.1\r\nX-a: ")
            held.append(s)
        with _connect(server) as s:
            s.sendall(_get())
            assert _answers(s)[0][0] == 503
        give_up = time.monotonic() + HANG
        while True:  # answered again once the deadline has closed the held connections
            with _connect(server) as s:
                s.sendall(_get())
                if _answers(s)[0][0] == 200:
                    break
            assert time.monotonic() < give_up, "the stalled connections were never closed"
            time.sleep(0.1)
    finally:
        for s in held:
            s.close()


def test_a_partial_head_behind_an_answered_request_gets_the_head_deadline(server):
    """A request and the start of the next head in one write: the first is answered, then the unfinished
    head gets its 408 after the head deadline (not a silent close at the 5 s keep-alive timeout)."""
    with _connect(server) as s:
        t0 = time.monotonic()
        s.sendall(_get() + b"GET /api/v1/health HTTP/1.1\r\nHost: 127.0.0.1\r\nX-a: ")
        first, second = _answers(s, 2)
        waited = time.monotonic() - t0
    assert first[0] == 200 and second[0] == 408  # the keep-alive timeout would close it without an answer
    assert "did not arrive within 1 s" in json.loads(second[2])["detail"][0]["msg"]
    assert waited > HEAD - 0.2, waited

"""The served HTTP protocol (app/http_protocol.py) on a real server over raw sockets: the request head
is bounded as h11's was (64 KiB), a head that goes past it gets 431 and the connection closes (also
when it is dribbled in without end), and bodies, keep-alive and pipelined requests are not affected."""

import json
import socket
import time

import pytest

from app.http_protocol import MAX_HEAD_BYTES
from benchmarks.serverproc import start_app


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    proc, url = start_app(["app.cli", "serve", "--workers", "1"], str(tmp_path_factory.mktemp("db") / "s.sqlite3"))
    yield int(url.rsplit(":", 1)[1])
    proc.terminate()
    proc.wait(20)


def _connect(port):
    return socket.create_connection(("127.0.0.1", port), timeout=10)


def _answers(sock, n=1):
    """Read n answers (head and body by content-length) -> [(status, headers, body)]."""
    data, out = b"", []
    while len(out) < n:
        while b"\r\n\r\n" not in data:
            chunk = sock.recv(65536)
            if not chunk:
                return out
            data += chunk
        head, data = data.split(b"\r\n\r\n", 1)
        lines = head.decode("latin-1").split("\r\n")
        headers = dict(line.split(": ", 1) for line in lines[1:])
        headers = {k.lower(): v for k, v in headers.items()}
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
        s.sendall(_get(extra=b"X-Note: " + b"a" * (MAX_HEAD_BYTES - 200) + b"\r\n"))
        [(status, _, _)] = _answers(s)
    assert status == 200


def test_a_head_over_the_bound_gets_431_naming_it_and_the_connection_closes(server):
    with _connect(server) as s:
        s.sendall(_get(extra=b"X-Note: " + b"a" * (MAX_HEAD_BYTES + 10) + b"\r\n"))
        [(status, headers, body)] = _answers(s)
        assert s.recv(1) == b""  # closed by the server
    assert status == 431 and headers["connection"] == "close"
    assert headers["x-content-type-options"] == "nosniff" and "content-security-policy" in headers
    detail = json.loads(body)["detail"][0]
    assert detail["loc"] == ["header"] and str(MAX_HEAD_BYTES) in detail["msg"]


def test_an_endless_header_is_cut_off(server):
    """A client that never ends its header: the server refuses it long before 4 MiB have been sent
    (an unbounded parser would buffer all of it and keep waiting)."""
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
        s.settimeout(10)
        try:
            answers = _answers(s)
        except ConnectionResetError:  # the refusal may be lost when the server closes with unread data
            answers = []
    assert sent < 4 * 2**20, "the server kept reading an endless header"
    assert not answers or answers[0][0] == 431
    print(f"endless header: the connection closed after {sent / 1024:.0f} KiB sent")


def test_a_large_body_keep_alive_and_pipelined_requests_are_not_heads(server):
    """A 300 KiB JSON body in one write (more than the head's bound, after a small head), then a
    second request on the same connection, then two pipelined requests in one write: all answered."""
    n = 6000
    body = json.dumps({"model": "simplified", "geometry": {"r_e": 0.0329, "r_i": 0.0301, "r_c": 0.0251,
                                                             "L_fe": 0.0856, "L_fc": 0.0856},
                       "points": {"L": [0.07] * n, "p_c": [1e5] * n, "p_i": [1e5] * n, "p_e": [1e5] * n}}).encode()
    assert len(body) > 2 * MAX_HEAD_BYTES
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

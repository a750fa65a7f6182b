"""Run the application in a subprocess on a free loopback port (for the tests and benchmarks)."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import threading
import time

import httpx


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_healthy(url: str, proc: subprocess.Popen | None = None, timeout: float = 60.0) -> None:
    """Return once GET /api/v1/health answers; raise if the process exits or the time runs out."""
    deadline = time.time() + timeout
    while True:
        try:
            httpx.get(url + "/api/v1/health", timeout=1).raise_for_status()
            return
        except httpx.HTTPError:
            if proc is not None and proc.poll() is not None:
                out = proc.stdout.read() if proc.stdout else ""
                raise RuntimeError(f"the server exited with {proc.returncode}: {out}") from None
            if time.time() > deadline:
                raise RuntimeError(f"the server did not answer within {timeout:g} s") from None
            time.sleep(0.2)


def start_app(module_args: list[str], database: str, *, port: int | None = None, capture: bool = False,
              new_session: bool = False, env: dict | None = None) -> tuple[subprocess.Popen, str]:
    """``python -m <module_args> --host 127.0.0.1 --port P`` with BIFAC3_DATABASE set; waits until healthy.

    ``capture`` keeps the output (text) on ``proc.stdout``; ``new_session`` puts the server and its
    workers in a process group of their own (to signal them all at once).
    """
    port = port or free_port()
    environment = dict(os.environ if env is None else env, BIFAC3_DATABASE=database)
    proc = subprocess.Popen([sys.executable, "-m", *module_args, "--host", "127.0.0.1", "--port", str(port)],
                            env=environment, stdout=subprocess.PIPE if capture else subprocess.DEVNULL,
                            stderr=subprocess.STDOUT, text=True, start_new_session=new_session)
    url = f"http://127.0.0.1:{port}"
    try:
        wait_healthy(url, proc)
    except RuntimeError:
        proc.kill()
        raise
    return proc, url


def closed_after(sock: socket.socket) -> float:
    """Seconds until the server closes ``sock`` (reading and dropping what it sends); socket.timeout if
    it never does within the socket's own timeout."""
    t0 = time.monotonic()
    try:
        while sock.recv(65536):
            pass
    except ConnectionResetError:
        pass
    return time.monotonic() - t0


class Drained:
    """What a process started with ``capture`` prints, read by a thread as it comes, so that a chatty
    server never blocks on a full pipe."""

    def __init__(self, proc: subprocess.Popen):
        self.lines: list[str] = []
        self._reader = threading.Thread(target=lambda: self.lines.extend(proc.stdout), daemon=True)
        self._reader.start()

    def count(self, text: str) -> int:
        """Lines printed so far that contain ``text``."""
        return sum(text in line for line in list(self.lines))

    def text(self, timeout: float = 60.0) -> str:
        """Everything printed, once the process has closed its output (it has ended)."""
        self._reader.join(timeout)
        return "".join(self.lines)


def impatient_post(url: str, body: dict, give_up_after: float, gone: list) -> None:
    """POST ``body`` as a client that gives up after ``give_up_after`` s, retrying at once while the
    server answers 503 (every slot of the worker it reached held) so that the work does start;
    appends the time.monotonic() at which it gave up to ``gone`` (nothing if it was answered)."""
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        try:
            r = httpx.post(url, json=body, timeout=give_up_after)
        except httpx.TimeoutException:
            gone.append(time.monotonic())
            return
        if r.status_code != 503:
            return

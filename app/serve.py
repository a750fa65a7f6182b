"""``bifac3 serve``: uvicorn, one process per worker, each with its own listening socket.

uvicorn's own ``--workers`` shares one listening socket between the workers, and the kernel may
hand every persistent connection to the same worker: under a load of a few keep-alive connections
one worker can do all the work and the other none (827 vs 0 CPU ticks measured, half the
throughput). Here every worker binds its own socket with SO_REUSEPORT, so the kernel spreads the
connections over the workers; a worker that dies is restarted; SIGTERM or SIGINT stops them all.
"""

from __future__ import annotations

import multiprocessing
import signal
import socket
import sys
import time

import uvicorn

APP = "app.main:app"
MAX_PORT = 65535
LIMITS = {"limit_concurrency": 200, "backlog": 512, "timeout_keep_alive": 5, "h11_max_incomplete_event_size": 64 * 1024}
"""uvicorn's own limits: connections served at once per worker (more get 503), the listen queue,
idle keep-alive [s] and the largest request head [bytes]. The deadlines on a client's head and body:
app.http_protocol; how long a SIGTERM waits for the requests in flight: BIFAC3_SHUTDOWN_TIMEOUT."""


def _config() -> dict:
    """uvicorn's options for every server: LIMITS, the shutdown timeout of the settings, proxy headers,
    and the h11 protocol with deadlines."""
    from .http_protocol import DeadlineH11Protocol
    from .settings import get_settings

    return {**LIMITS, "timeout_graceful_shutdown": get_settings().shutdown_timeout, "proxy_headers": True,
            "http": DeadlineH11Protocol}


def _bind(host: str, port: int) -> socket.socket:
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    # proto IPPROTO_TCP, not 0: asyncio only sets TCP_NODELAY on accepted sockets of that proto, and
    # without it every answer waits ~40 ms for a delayed ACK (Nagle)
    sock = socket.socket(family, socket.SOCK_STREAM, socket.IPPROTO_TCP)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
    sock.bind((host, port))
    sock.set_inheritable(True)
    return sock


def check_address(host: str, port: int) -> None:
    """Raise OSError (address in use, not this machine's, name unknown, port not allowed) unless a
    server could listen on ``host``:``port`` now.

    Without SO_REUSEPORT, so that another server already listening there (another ``bifac3 serve``
    too) is found: with it the workers would share its port and a worker that cannot bind would be
    restarted forever.
    """
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM, socket.IPPROTO_TCP) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # a port in TIME_WAIT is free
        sock.bind((host, port))


PRELOADED = ("app.answers", "app.api_docs", "app.assets", "app.auth", "app.deps", "app.errors", "app.guards",
             "app.jobs", "app.limits", "app.services", "app.settings", "app.store")
"""What the workers import, loaded once in the parent before it forks them (app.main itself is left to
each worker: importing it builds the application, with its database connections and job threads)."""


def preload() -> None:
    """Import the application's modules and load the compiled force kernels once, in the parent, so
    that a forked worker starts with them (two spawned workers, each importing everything and loading
    the kernels itself, answer their first /forces 4-6 s after the start)."""
    import importlib
    import pkgutil

    import app.services

    for name in PRELOADED:
        importlib.import_module(name)
    for info in pkgutil.iter_modules(app.services.__path__):  # what the routers compute with
        importlib.import_module(f"app.services.{info.name}")
    import bifac3_model as bm

    g = bm.PROTOTYPE.geometry
    bm.identified_force([0.07, 0.08], [0.0, 1e3], 7e4, 7e4, g, bm.PROTOTYPE.identified)
    bm.check_validity([0.07, 0.08], [0.0, 1e3], 7e4, 7e4, g, bm.PROTOTYPE.identified)


def _worker(host: str, port: int, options: dict) -> None:
    config = uvicorn.Config(APP, host=host, port=port, **{**_config(), **options})
    uvicorn.Server(config).run(sockets=[_bind(host, port)])


def serve(host: str = "127.0.0.1", port: int = 8000, workers: int = 1, **options) -> int:
    """Run the application; ``options`` go to uvicorn.Config (e.g. access_log=False)."""
    if not 1 <= port <= MAX_PORT:
        raise ValueError(f"`port` must be 1 to {MAX_PORT}; got {port}")
    if workers < 1:
        raise ValueError(f"`workers` must be >= 1; got {workers}")
    check_address(host, port)
    if workers <= 1 or not hasattr(socket, "SO_REUSEPORT"):
        uvicorn.run(APP, host=host, port=port, workers=workers, **{**_config(), **options})
        return 0
    preload()
    # fork: the workers start with the preloaded modules (the parent holds no connection and no thread)
    ctx = multiprocessing.get_context("fork")
    stopping = False

    def spawn():
        p = ctx.Process(target=_worker, args=(host, port, options), daemon=False)
        p.start()
        return p

    def stop(_signum, _frame):
        nonlocal stopping
        stopping = True

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    children = [spawn() for _ in range(workers)]
    while not stopping:
        for k, p in enumerate(children):
            if not p.is_alive() and not stopping:
                print(f"bifac3: worker {p.pid} exited with {p.exitcode}; restarting it", file=sys.stderr, flush=True)
                children[k] = spawn()
        time.sleep(0.5)
    for p in children:
        p.terminate()
    for p in children:
        p.join(15)
    return 0

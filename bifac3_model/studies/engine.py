"""Where a study's chunks run: in this process, or as tasks on an existing Dask distributed cluster.

A study splits its work into independent chunks (a slice of the drawn samples at one working point,
a generation's candidates) and hands them to an engine's :meth:`map`, which returns their results in
order. Both engines call the same chunk functions, so a study gives the same result on either.

* :class:`LocalEngine` runs the chunks one after the other in this process (each chunk's batched step
  responses use this machine's cores through :mod:`~bifac3_model.supply.batch_replay`'s threads).
* :class:`DaskEngine` submits the chunks as tasks to the scheduler at ``address``
  (``tcp://host:port``) and gathers them as they finish; the workers need this package installed at
  the same version. A study stopped while its tasks run (the budget's cancel flag, a progress
  callable that raises) cancels every task of its own that has not finished.

:func:`make_engine` picks the Dask engine when it is given a scheduler's address, else the local one.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

from .._kernels import threads
from ..budget import check as check_budget
from ..errors import InvalidInputError

CONNECT_TIMEOUT = 10.0
"""Seconds to reach the scheduler before a study fails with a message naming it."""
POLL = 0.1
"""Seconds between looks at the budget (cancellation) while tasks run on the cluster."""


class EngineUnavailableError(RuntimeError):
    """The configured cluster cannot be reached."""


class LocalEngine:
    name = "local"

    @property
    def workers(self) -> int:
        return threads.THREADS

    def map(self, fn: Callable, chunks: Sequence, progress: Callable[[int, int], None] | None = None) -> list:
        """``[fn(c) for c in chunks]``; ``progress(done, total)`` before each chunk (it may raise to stop);
        the budget is checked between chunks."""
        out = []
        for j, chunk in enumerate(chunks):
            check_budget()
            if progress:
                progress(j, len(chunks))
            out.append(fn(chunk))
        return out

    def close(self) -> None:
        pass


class DaskEngine:
    """The chunks as tasks of the Dask scheduler at ``address``."""

    name = "dask"

    def __init__(self, address: str, timeout: float = CONNECT_TIMEOUT):
        from distributed import Client

        try:
            self.client = Client(address, timeout=timeout, set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise EngineUnavailableError(f"the Dask scheduler at {address} cannot be reached: {exc}") from exc
        self.address = address

    @property
    def workers(self) -> int:
        return len(self.client.scheduler_info(n_workers=-1)["workers"])

    def map(self, fn: Callable, chunks: Sequence, progress: Callable[[int, int], None] | None = None) -> list:
        """The chunks' results in order; ``progress(done, total)`` as tasks finish; a budget stop or a
        progress that raises cancels the tasks not yet finished, then re-raises."""
        futures = self.client.map(fn, list(chunks), pure=False)
        try:
            while True:
                check_budget()
                done = sum(f.done() for f in futures)
                for f in futures:
                    if f.status == "error":
                        f.result()  # raises the task's own exception here
                if done == len(futures):
                    break
                if progress:
                    progress(done, len(futures))
                time.sleep(POLL)
            return self.client.gather(futures)
        except BaseException:
            self.client.cancel(futures, force=True)
            raise

    def close(self) -> None:
        self.client.close()


def make_engine(scheduler: str = "") -> LocalEngine | DaskEngine:
    """The Dask engine of the scheduler at ``scheduler`` (``tcp://host:port``), the local one when it is
    empty (or blank)."""
    address = scheduler.strip()
    if not address:
        return LocalEngine()
    if "://" not in address:
        raise InvalidInputError("scheduler", f"must be a scheduler address like tcp://host:8786; got {address!r}")
    return DaskEngine(address)

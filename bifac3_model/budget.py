"""A computing budget for the library's long loops: a deadline and a cancel flag that the caller
sets (a server, for a request whose client went away or a shutdown) and that the fitting loops
check at every evaluation of their objective (:func:`check`). Without a budget (the library used
alone) ``check`` costs one context-variable read and never raises.
"""

from __future__ import annotations

import contextlib
import threading
import time
from contextvars import ContextVar
from dataclasses import dataclass, field

from .errors import ComputeBudgetError


@dataclass(eq=False)
class Budget:
    """``seconds`` of computing from now, and ``cancel`` (set by the caller to stop at once)."""

    seconds: float
    cancel: threading.Event = field(default_factory=threading.Event)
    reason: str = "the client went away"

    def __post_init__(self) -> None:
        self.deadline = time.monotonic() + self.seconds


CURRENT: ContextVar[Budget | None] = ContextVar("bifac3_budget", default=None)
"""The budget the running code is under (None: no budget); :func:`budget` sets it for a block, a caller
that cannot use a ``with`` block (an async request handler) sets and resets it itself."""


@contextlib.contextmanager
def budget(b: Budget):
    """Run the block under ``b`` (in this thread and what it calls)."""
    token = CURRENT.set(b)
    try:
        yield b
    finally:
        CURRENT.reset(token)


def check() -> None:
    """Raise :class:`ComputeBudgetError` if the current budget is spent or cancelled."""
    b = CURRENT.get()
    if b is None:
        return
    if b.cancel.is_set():
        raise ComputeBudgetError(f"the computation was stopped: {b.reason}")
    if time.monotonic() > b.deadline:
        raise ComputeBudgetError(f"the computation took more than its budget of {b.seconds:g} s of wall time "
                                 "(the caller's limit, not a fault of the input: a machine busy with other "
                                 "work takes longer)")

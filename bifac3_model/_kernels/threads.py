"""Threads for the compiled kernels: a batch's members, or a long run of points, shared among the CPUs
this process may use (the kernels release the GIL)."""

from __future__ import annotations

import os
import threading

import numpy as np


def available_cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


THREADS = available_cpus()
"""Threads sharing a batch's members (the compiled kernel releases the GIL); 1 runs them all in the
calling thread. Threads are started per call, so a forked process is safe."""


def in_threads(run, arrays) -> None:
    """run(*chunk) on THREADS contiguous chunks of the members (the first axis of every array), the
    last chunk in the calling thread."""
    B = arrays[0].shape[0]
    cuts = np.linspace(0, B, min(THREADS, B) + 1).round().astype(int)
    chunks = [[a[lo:hi] for a in arrays] for lo, hi in zip(cuts[:-1], cuts[1:], strict=True)]
    errors: list[BaseException] = []

    def work(chunk):
        try:
            run(*chunk)
        except BaseException as exc:  # re-raised in the calling thread
            errors.append(exc)

    threads = [threading.Thread(target=work, args=(c,), daemon=True) for c in chunks[:-1]]
    for th in threads:
        th.start()
    work(chunks[-1])
    for th in threads:
        th.join()
    if errors:
        raise errors[0]

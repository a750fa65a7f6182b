"""Compiled kernels: numba's ``njit`` with an on-disk cache that cannot go stale and cannot fail.

The supply model's formulas (the ISO 6358 flow function, the supply state equations, the volumes
between samples) are written once, as numba-compilable functions of scalars and 1-D arrays; the
batch replay's time-stepping kernel calls them compiled, and the numpy-facing functions call the
same compiled code. Compiling them takes seconds, so the machine code is cached on disk. Two
properties of numba's own cache are fixed here:

* It is keyed on the source file of the function being compiled only: a kernel that calls a
  formula of another module would keep running the old formula after that module changed. Every
  cache entry here lives in a directory named after a fingerprint of all the modules that feed
  compiled code (COMPILED_SOURCES), so an edit of any of them starts a fresh cache.
* numba wants a writable ``__pycache__`` beside the package, else a writable user cache
  directory, and raises at import when it has neither (a read-only install without a writable
  home). Here the first writable directory of: ``$NUMBA_CACHE_DIR``, the package's
  ``__pycache__``, ``$XDG_CACHE_HOME/bifac3`` (default ``~/.cache/bifac3``) is used; with none,
  the functions are compiled in memory, once per process (slower to start, same results).
  Set ``NUMBA_CACHE_DIR`` to put the cache elsewhere (a volume of a container, say).

Compiled functions use IEEE arithmetic (``error_model="numpy"``): a division by zero gives inf or
NaN, as numpy does, which the callers detect as non-finite states, instead of raising.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import numba

PACKAGE_DIR = Path(__file__).resolve().parent.parent
"""The package's root, ``bifac3_model/``."""
COMPILED_SOURCES = ("_kernels/jit.py", "constants.py", "model/geometry.py", "model/forces.py", "model/signals.py",
                    "model/volumes.py", "model/validity.py", "supply/flow.py", "supply/effects.py",
                    "supply/batch_replay.py", "supply/batch_steps.py", "supply/adaptive_replay.py")
"""The package's modules whose code or constants end up in compiled functions (a test checks that
every module defining a compiled function is listed)."""
COMPILE_OPTIONS = {"error_model": "numpy", "nogil": True}


def source_fingerprint(package_dir: Path = PACKAGE_DIR) -> str | None:
    """A hash of COMPILED_SOURCES and of numba's version; None if a source cannot be read."""
    digest = hashlib.sha256(numba.__version__.encode())
    try:
        for name in COMPILED_SOURCES:
            digest.update(name.encode() + b"\0" + (package_dir / name).read_bytes())
    except OSError:
        return None
    return digest.hexdigest()[:16]


def _writable(path: Path) -> bool:
    try:
        path.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=path).close()
    except OSError:
        return False
    return True


def candidate_cache_dirs() -> list[Path]:
    """Where the cache may go, in order of preference (see the module notes)."""
    out = []
    if os.environ.get("NUMBA_CACHE_DIR"):
        out.append(Path(os.environ["NUMBA_CACHE_DIR"]))
    out.append(PACKAGE_DIR / "__pycache__")
    xdg = os.environ.get("XDG_CACHE_HOME")
    home = os.path.expanduser("~")  # stays "~" for a user without a home
    if xdg:
        out.append(Path(xdg) / "bifac3")
    elif os.path.isabs(home):
        out.append(Path(home) / ".cache" / "bifac3")
    return out


STALE_CACHE_AGE = 86400.0
"""Caches of other fingerprints (older sources) unused for this long are removed [s]."""


def choose_cache_dir(candidates, fingerprint: str | None) -> Path | None:
    """The first writable ``candidate / numba-<fingerprint>``, or None (no cache). Caches of other
    fingerprints left there for STALE_CACHE_AGE are removed (a process still using one would only
    compile again)."""
    if fingerprint is None:
        return None
    for base in candidates:
        path = Path(base) / f"numba-{fingerprint}"
        if _writable(path):
            for old in path.parent.glob("numba-*"):
                try:
                    if old != path and time.time() - old.stat().st_mtime > STALE_CACHE_AGE:
                        shutil.rmtree(old, ignore_errors=True)
                except OSError:
                    pass
            return path
    return None


_CACHE_DIR: Path | None | bool = False  # False: not chosen yet


def cache_dir() -> Path | None:
    """The cache directory of this process (chosen once), or None when nothing is writable."""
    global _CACHE_DIR
    if _CACHE_DIR is False:
        _CACHE_DIR = choose_cache_dir(candidate_cache_dirs(), source_fingerprint())
    return _CACHE_DIR


_DECORATING = threading.Lock()


@contextmanager
def _numba_cache_dir(path: Path):
    """numba's cache locator reads ``numba.config.CACHE_DIR`` when a function is decorated and keeps
    the path it found: point it at ``path`` for the decoration only (one decoration at a time: the
    ufuncs are made at their first use, which may come from several threads)."""
    with _DECORATING:
        saved = numba.config.CACHE_DIR
        numba.config.CACHE_DIR = str(path)
        try:
            yield
        finally:
            numba.config.CACHE_DIR = saved


def _compile(decorator, func, **options):
    path = cache_dir()
    if path is not None:
        try:
            with _numba_cache_dir(path):
                return decorator(cache=True, **options)(func)
        except RuntimeError:  # numba found no cache locator after all (NUMBA_CACHE_LOCATOR_CLASSES)
            pass
    return decorator(**options)(func)


def jit(func=None, *, allocates: bool = False, inline: bool = False):
    """``numba.njit`` with the cache of this module and IEEE arithmetic (lazy: compiled at the first
    call with each combination of argument types).

    ``@jit`` functions run without numba's reference counting (NRT; numba's ``_nrt=False``, an
    option of its own, stable in the locked release): they may not create arrays (views are
    fine: the arrays they are given stay alive in their caller), and they save the atomic
    increment and decrement of every array argument at every call, which cost the batch replay
    half its time. A function that creates arrays is ``@jit(allocates=True)``.

    ``inline=True`` inlines the function into its compiled callers (numba's ``inline="always"``):
    LLVM vectorises a loop only when every call in its body has been inlined, and leaves a call
    to a function as large as the membrane angle of eq. (7) in place otherwise."""
    if func is None:
        return lambda f: jit(f, allocates=allocates, inline=inline)
    return _compile(numba.njit, func, **COMPILE_OPTIONS, **({} if allocates else {"_nrt": False}),
                    **({"inline": "always"} if inline else {}))


def vectorize(signature: str, func):
    """``numba.vectorize`` of a scalar function into a numpy ufunc (compiled now, or loaded from the
    cache), broadcasting like any ufunc."""
    return _compile(lambda **kw: numba.vectorize([signature], **kw), func)


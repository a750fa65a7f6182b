"""The compiled code's cache: never stale (keyed on every source that feeds compiled code), never a
failure (a read-only install without a writable home compiles in memory)."""

import importlib
import os
import pkgutil
import shutil
import subprocess
import sys
import textwrap
import time
from pathlib import Path

from numba.core.registry import CPUDispatcher

import bifac3_model
from bifac3_model._kernels import jit as _jit

PACKAGE = Path(bifac3_model.__file__).resolve().parent


def test_every_module_with_compiled_code_is_in_the_fingerprint():
    """A compiled function inlines what it calls: the cache must change when any of their sources does."""
    sources = set()
    for info in pkgutil.walk_packages([str(PACKAGE)], prefix="bifac3_model."):
        module = importlib.import_module(info.name)
        for value in vars(module).values():
            if isinstance(value, CPUDispatcher):
                sources.add(Path(value.py_func.__code__.co_filename).resolve().relative_to(PACKAGE).as_posix())
    assert {"supply/flow.py", "supply/effects.py", "model/volumes.py", "supply/batch_replay.py"} <= sources
    assert sources <= set(_jit.COMPILED_SOURCES)


def test_fingerprint_follows_the_compiled_sources_only(tmp_path):
    for name in (*_jit.COMPILED_SOURCES, "design/rapid.py"):
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(PACKAGE / name, tmp_path / name)
    before = _jit.source_fingerprint(tmp_path)
    assert before == _jit.source_fingerprint(PACKAGE)
    (tmp_path / "design/rapid.py").write_text("# not compiled\n")
    assert _jit.source_fingerprint(tmp_path) == before
    with open(tmp_path / "supply/flow.py", "a") as f:
        f.write("\n# an edit\n")
    assert _jit.source_fingerprint(tmp_path) not in (before, None)
    (tmp_path / "constants.py").unlink()
    assert _jit.source_fingerprint(tmp_path) is None


def test_cache_directory_is_the_first_writable_candidate(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    unwritable = blocker / "cache"  # under a regular file: no one can create it, root included
    assert _jit.choose_cache_dir([unwritable, tmp_path / "ok"], "abc") == tmp_path / "ok" / "numba-abc"
    assert (tmp_path / "ok" / "numba-abc").is_dir()
    assert _jit.choose_cache_dir([unwritable], "abc") is None
    assert _jit.choose_cache_dir([tmp_path], None) is None


def test_caches_of_old_sources_are_removed_after_a_day(tmp_path):
    old, recent = tmp_path / "numba-old", tmp_path / "numba-recent"
    for d in (old, recent):
        d.mkdir()
        (d / "f.nbi").write_text("")
    two_days_ago = time.time() - 2 * 86400
    os.utime(old, (two_days_ago, two_days_ago))
    assert _jit.choose_cache_dir([tmp_path], "new") == tmp_path / "numba-new"
    assert not old.exists() and recent.exists()


def _run(code: str, env: dict, cwd: Path) -> str:
    r = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], env=env, cwd=cwd, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    return r.stdout


def _read_only_install(tmp_path: Path) -> tuple[Path, dict]:
    """A copy of the package whose __pycache__ cannot be created (a regular file stands there), and
    an environment without NUMBA_CACHE_DIR."""
    site = tmp_path / "site"
    shutil.copytree(PACKAGE, site / "bifac3_model", ignore=shutil.ignore_patterns("__pycache__"))
    (site / "bifac3_model" / "__pycache__").write_text("")
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    env.update(PYTHONPATH=str(site), PYTHONDONTWRITEBYTECODE="1")
    return site, env


def test_a_read_only_install_caches_in_the_user_cache_directory(tmp_path):
    site, env = _read_only_install(tmp_path)
    env["XDG_CACHE_HOME"] = str(tmp_path / "xdg")
    out = _run("""
        import bifac3_model, bifac3_model._kernels.jit as j
        print(bifac3_model.__file__)
        print(j.cache_dir())
    """, env, tmp_path)
    module_file, cache = out.split()
    assert module_file.startswith(str(site))
    assert Path(cache).parent == tmp_path / "xdg" / "bifac3"


def test_nothing_writable_compiles_in_memory(tmp_path):
    """No NUMBA_CACHE_DIR, no writable __pycache__, no writable home: importing and computing work
    (numba alone would raise 'no locator available' when the functions are decorated)."""
    _, env = _read_only_install(tmp_path)
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    env.update(XDG_CACHE_HOME=str(blocker / "xdg"), HOME=str(blocker / "home"))
    out = _run("""
        import numpy as np
        import bifac3_model as bm, bifac3_model._kernels.jit as j
        from bifac3_model.constants import RHO_N
        from bifac3_model.supply.effects import SupplySystem
        assert j.cache_dir() is None
        G = bm.port_mass_flow(500e3, 100e3, 3e-8, 0.5)
        assert abs(G / (RHO_N * 3e-8 * 500e3) - 1) < 1e-15, G
        s = bm.PROTOTYPE.supply
        dy = SupplySystem(s).rates(np.full(3, 2e5), np.full(3, 2e5), np.full(3, 1e-4), np.array([1e-3, 0, 0]),
                                   np.full(3, 2e5))
        assert abs(dy[0] / (-1.4 * 2e5 / 1e-4 * 1e-3) - 1) < 1e-14, dy
        print(type(bm.supply.flow.psi._cache).__name__)
    """, env, tmp_path)
    assert out.split() == ["NullCache"]


def test_numba_cache_dir_is_honoured(tmp_path):
    _, env = _read_only_install(tmp_path)
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "mine")
    out = _run("import bifac3_model._kernels.jit as j; print(j.cache_dir())", env, tmp_path)
    assert Path(out.strip()).parent == tmp_path / "mine"

"""The locks in requirements/ agree with pyproject.toml, and the suite runs on exactly what they pin.

pyproject.toml says what the project needs (ranges, so that `pip install .` works for people who
embed the library); requirements/test.txt and requirements/app.txt say which releases passed
(exact versions and hashes, made by scripts/lock.sh). A dependency added to, removed from or
re-ranged in one and not the other fails here.
"""

from __future__ import annotations

import re
import tomllib
from importlib import metadata
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[1]
LOCKS = {"test": ROOT / "requirements" / "test.txt", "app": ROOT / "requirements" / "app.txt"}
PROJECT = "bifac3"
PIN = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s\\;]+)")


def parse_lock(path: Path) -> dict[str, dict]:
    """name -> {version, hashes, via} of a pip-compile output with --generate-hashes."""
    entries: dict[str, dict] = {}
    current = None
    in_via = False
    for raw in path.read_text().splitlines():
        line = raw.strip()
        if not line:
            continue
        m = PIN.match(raw)
        if m:
            current = {"version": m.group(2), "hashes": [], "via": []}
            entries[canonicalize_name(m.group(1))] = current
            in_via = False
        elif line.startswith("--hash=sha256:"):
            assert current is not None, f"{path.name}: a hash before any pin: {line}"
            current["hashes"].append(line.removeprefix("--hash=sha256:").rstrip(" \\"))
        elif line.startswith("# via"):
            in_via = True
            rest = line.removeprefix("# via").strip()
            if rest and current is not None:
                current["via"].append(rest)
        elif line.startswith("#   ") or (line.startswith("#") and in_via and line != "#"):
            if in_via and current is not None:
                current["via"].append(line.lstrip("# ").strip())
        elif line.startswith("#"):
            in_via = False
        else:
            pytest.fail(f"{path.name}: a line that is not an exact pin, a hash or a comment: {raw!r}")
    return entries


def project_requirements() -> dict[str, list[Requirement]]:
    """pyproject.toml's requirements by role: runtime, the extras, and the build system."""
    doc = tomllib.loads((ROOT / "pyproject.toml").read_text())
    out = {"runtime": [Requirement(r) for r in doc["project"]["dependencies"]],
           "build": [Requirement(r) for r in doc["build-system"]["requires"]]}
    for extra, reqs in doc["project"].get("optional-dependencies", {}).items():
        out[extra] = [Requirement(r) for r in reqs]
    return out


def roots(lock: str) -> list[Requirement]:
    reqs = project_requirements()
    roles = ["runtime", "build"] + (["test", "postgres"] if lock == "test" else [])
    return [r for role in roles for r in reqs[role]]


@pytest.fixture(scope="module", params=sorted(LOCKS))
def lock(request):
    return request.param, parse_lock(LOCKS[request.param])


def test_every_project_requirement_is_pinned_within_its_range(lock):
    name, entries = lock
    problems = []
    for req in roots(name):
        entry = entries.get(canonicalize_name(req.name))
        if entry is None:
            problems.append(f"{req} is in pyproject.toml but not in requirements/{name}.txt")
        elif not req.specifier.contains(entry["version"], prereleases=True):
            problems.append(f"requirements/{name}.txt pins {req.name}=={entry['version']}, outside {req}")
    assert problems == [], "run `bash scripts/lock.sh`:\n" + "\n".join(problems)


def test_every_pin_has_hashes(lock):
    name, entries = lock
    assert len(entries) > 10
    bad = [n for n, e in entries.items() if not e["hashes"] or any(not re.fullmatch(r"[0-9a-f]{64}", h)
                                                                  for h in e["hashes"])]
    assert bad == [], f"requirements/{name}.txt: pins without valid sha256 hashes: {bad}"


def test_no_stale_pins(lock):
    """Every pin is wanted: by pyproject.toml itself (which must still list it) or by another pin."""
    name, entries = lock
    direct = {canonicalize_name(r.name) for r in roots(name)}
    stale = []
    for pkg, e in entries.items():
        parents = []
        for via in e["via"]:
            if via.startswith(f"{PROJECT} (pyproject.toml"):
                parents.append(PROJECT)
            elif via.startswith("-c "):
                continue  # app.txt's constraint on test.txt is not a reason to install
            else:
                parents.append(canonicalize_name(via.split()[0]))
        wanted = (PROJECT in parents and pkg in direct) or any(p in entries for p in parents if p != PROJECT)
        if not wanted:
            stale.append(f"{pkg} (via {e['via'] or 'nothing'})")
    assert stale == [], f"requirements/{name}.txt pins what nothing asks for; run `bash scripts/lock.sh`: {stale}"


def test_app_lock_is_the_test_lock_restricted():
    """The application runs on the same releases as the suite that passed."""
    app, test = parse_lock(LOCKS["app"]), parse_lock(LOCKS["test"])
    differ = {n: (e["version"], test.get(n, {}).get("version")) for n, e in app.items()
              if test.get(n, {}).get("version") != e["version"]}
    assert differ == {}, f"app.txt vs test.txt versions: {differ}"


def _requires(dist: metadata.Distribution, extras: set[str]) -> list[Requirement]:
    out = []
    for spec in dist.requires or []:
        req = Requirement(spec)
        if req.marker is None or any(req.marker.evaluate({"extra": x}) for x in extras | {""}):
            out.append(req)
    return out


def test_this_environment_is_exactly_the_test_lock():
    """The suite runs on what the lock pins (scripts/test.sh installs it), and the lock is closed:
    every dependency of every locked package, as its installed metadata declares it, is locked too."""
    entries = parse_lock(LOCKS["test"])
    wrong = {}
    for pkg, e in entries.items():
        try:
            have = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            have = None
        if have != e["version"]:
            wrong[pkg] = (e["version"], have)
    assert wrong == {}, ("installed versions differ from requirements/test.txt (locked, installed); "
                         f"run the suite with `bash scripts/test.sh`: {wrong}")
    missing, seen = [], set()
    todo = [(r, set(r.extras)) for r in roots("test")]
    while todo:
        req, extras = todo.pop()
        key = (canonicalize_name(req.name), frozenset(extras))
        if key in seen:
            continue
        seen.add(key)
        if key[0] not in entries:
            missing.append(str(req))
            continue
        todo += [(r, set(r.extras)) for r in _requires(metadata.distribution(req.name), extras)]
    assert missing == [], f"needed but not locked: {missing}"

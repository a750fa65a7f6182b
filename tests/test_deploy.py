"""Deployment: the Dockerfile is linted, and its exact CMD starts the application here."""

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import httpx
import pytest

from tests.support.servers import wait_healthy

pytestmark = pytest.mark.slow  # the Dockerfile's command, run as a real server

ROOT = Path(__file__).resolve().parents[1]
DOCKERFILE = (ROOT / "Dockerfile").read_text()


def _instruction(name: str) -> str:
    text = DOCKERFILE.replace("\\\n", " ")
    return [line for line in text.splitlines() if line.startswith(name + " ")][-1][len(name) + 1:].strip()


def test_dockerfile_passes_hadolint():
    exe = shutil.which("hadolint") or str(Path(sys.executable).parent / "hadolint")
    r = subprocess.run([exe, str(ROOT / "Dockerfile")], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


def test_dockerfile_shape():
    assert DOCKERFILE.count("FROM python:3.11-slim") == 2  # multi-stage on an official image
    user = _instruction("USER")
    assert user.isdigit() and user != "0"
    assert '"--workers", "2"' in _instruction("CMD") and _instruction("CMD").startswith("[")  # exec form
    assert "/api/v1/health" in _instruction("HEALTHCHECK")
    assert '"/data"' in _instruction("VOLUME") and "BIFAC3_DATABASE=/data/" in DOCKERFILE


def test_dockerfile_installs_the_lock():
    """The image gets the releases that passed: the app lock with its hashes, then the project alone
    (no dependency resolution, the locked build backend)."""
    runs = [line for line in DOCKERFILE.replace("\\\n", " ").splitlines() if line.startswith("RUN ")]
    lock = [r for r in runs if "-r requirements/app.txt" in r]
    assert lock and all("--require-hashes" in r for r in lock)
    project = [r for r in runs if r.rstrip().endswith(" .")]
    assert project and all("--no-deps" in r and "--no-build-isolation" in r for r in project)
    assert runs.index(lock[0]) < runs.index(project[0])
    assert (ROOT / "requirements" / "app.txt").is_file()
    assert "COPY requirements/app.txt" in DOCKERFILE


def test_the_exact_cmd_starts_and_the_healthcheck_passes(tmp_path):
    """The image's command listens on every interface, so it refuses to start with the API open;
    with BIFAC3_AUTH=token and a user made by `bifac3 users add` it serves, and the health check
    (no token) passes."""
    cmd = json.loads(_instruction("CMD"))
    port = int(cmd[cmd.index("--port") + 1])
    env = dict(os.environ, BIFAC3_DATABASE=str(tmp_path / "db.sqlite3"), FORWARDED_ALLOW_IPS="127.0.0.1")
    env.pop("BIFAC3_AUTH", None)
    refused = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=60)
    assert refused.returncode != 0 and "BIFAC3_AUTH=token" in refused.stderr, refused.stderr
    made = subprocess.run(["bifac3", "users", "add", "team"], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=60)
    token = made.stdout.strip().splitlines()[-1]
    env["BIFAC3_AUTH"] = "token"
    proc = subprocess.Popen(cmd, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        wait_healthy(f"http://127.0.0.1:{port}", proc)
        check = json.loads(re.sub(r"^.*?CMD\s+", "", _instruction("HEALTHCHECK")))
        assert subprocess.run(check, env=env, timeout=20).returncode == 0
        body = {"name": "in container", "content": {}}
        assert httpx.post(f"http://127.0.0.1:{port}/api/v1/designs", json=body).status_code == 401
        r = httpx.post(f"http://127.0.0.1:{port}/api/v1/designs", json=body, headers={"Authorization": f"Bearer {token}"})
        assert r.status_code == 201
        # behind a proxy: the forwarded scheme is honoured from an allowed proxy address
        r = httpx.get(f"http://127.0.0.1:{port}/api/v1/health", headers={"X-Forwarded-Proto": "https"})
        assert r.status_code == 200
    finally:
        proc.terminate()
        proc.wait(20)

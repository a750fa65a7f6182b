"""End-to-end fixtures: a real uvicorn server on loopback and Debian's headless Chromium."""

import shutil
from pathlib import Path

import pytest

from tests.support.servers import start_app

CHROMIUM = "/usr/bin/chromium"
ARTIFACTS = Path(__file__).resolve().parents[2] / "test-artifacts" / "screenshots"
LAUNCH_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
               "--disable-sync", "--disable-quic", "--no-first-run"]


@pytest.fixture(scope="session")
def server(tmp_path_factory):
    proc, url = start_app(["uvicorn", "app.main:app"], str(tmp_path_factory.mktemp("e2e") / "e2e.sqlite3"))
    yield url
    proc.terminate()
    proc.wait(10)


@pytest.fixture(scope="session")
def browser():
    # A missing browser is a failure, not a skip: CI must prove the dashboard works.
    if not Path(CHROMIUM).exists() and not shutil.which("chromium"):
        pytest.fail("Debian's chromium is not installed (scripts/test.sh installs it)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=LAUNCH_ARGS)
        yield b
        b.close()


@pytest.fixture
def page(browser, server):
    context = browser.new_context(viewport={"width": 1400, "height": 1000}, accept_downloads=True)
    pg = context.new_page()
    pg.console_errors = []
    pg.on("console", lambda m: pg.console_errors.append(m.text) if m.type == "error" else None)
    pg.on("pageerror", lambda e: pg.console_errors.append(str(e)))
    yield pg
    context.close()


def screenshot(page, name: str, **options) -> Path:
    """The whole page, or what ``options`` of ``page.screenshot`` say (``full_page=False``, ``clip``)."""
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    path = ARTIFACTS / f"{name}.png"
    page.screenshot(path=str(path), **{"full_page": True, **options})
    return path

import os

import numpy as np
import pytest

import bifac3_model as bm
from tests.backends import BACKENDS, fresh_database


def pytest_configure(config):
    """In a pytest-xdist worker the compiled kernels run on one thread: the workers already share the
    cores between them, and two threads in each only contend (the tests that are about threads set
    THREADS themselves)."""
    if os.environ.get("PYTEST_XDIST_WORKER"):
        from bifac3_model._kernels import threads

        threads.THREADS = 1


def pytest_collection_modifyitems(config, items):
    """How pytest-xdist shares the tests among its workers (scripts/test.sh: ``--dist loadgroup``): the
    tests of a module that use a module- or session-scoped fixture of ours (a server, a browser, a
    campaign) go together to one worker, so that the fixture is made once (the e2e tests as one group:
    their server and browser are the session's); any other test goes to whichever worker is free
    (``_fixtureinfo`` is pytest's own record of an item's fixtures). Modules with slow tests run
    first: the longest work started first keeps every core busy to the end. Each module's own order
    is kept."""
    for item in items:
        module = item.nodeid.split("::")[0]
        shared = [module if d.scope in ("module", "class") else d.baseid  # a session fixture: where it is defined
                  for defs in item._fixtureinfo.name2fixturedefs.values() for d in defs[-1:]
                  if d.scope != "function" and d.baseid.startswith("tests")]
        if shared:
            item.add_marker(pytest.mark.xdist_group(min(shared, key=len)))
    slow = {item.nodeid.split("::")[0] for item in items if item.get_closest_marker("slow")}
    items.sort(key=lambda item: item.nodeid.split("::")[0] not in slow)


@pytest.fixture
def prototype():
    return bm.PROTOTYPE


@pytest.fixture
def rng():
    return np.random.default_rng(20141215)


@pytest.fixture
def client_factory(tmp_path):
    """TestClient factory over a database file (default: a fresh one in tmp_path)."""
    import warnings

    from app.main import create_app
    from app.settings import Settings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        from fastapi.testclient import TestClient
    clients = []

    def make(db=None):
        c = TestClient(create_app(Settings(database=db or str(tmp_path / "cli.sqlite3"))))
        clients.append(c)
        return c

    yield make
    for c in clients:
        c.close()


@pytest.fixture(params=BACKENDS)
def database(request, tmp_path):
    """A new, empty database on each backend available here (its BIFAC3_DATABASE setting)."""
    with fresh_database(request.param, tmp_path) as setting:
        yield setting


@pytest.fixture(scope="module", params=BACKENDS)
def module_database(request, tmp_path_factory):
    """The same, shared by a module's tests (for a server started once per module)."""
    with fresh_database(request.param, tmp_path_factory.mktemp("db")) as setting:
        yield setting

import numpy as np
import pytest

import bifac3_model as bm
from tests.backends import BACKENDS, fresh_database


def pytest_collection_modifyitems(config, items):
    """Modules with slow tests run first. scripts/test.sh runs the suite on every core with pytest-xdist,
    which hands whole modules (--dist loadfile) to whichever worker is free: the longest work started
    first keeps every core busy to the end instead of one finishing a long module alone. Each module's
    own order is kept."""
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

import numpy as np
import pytest

import bifac3_model as bm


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

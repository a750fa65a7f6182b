import warnings

import pytest

with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)
    from fastapi.testclient import TestClient

from app.main import create_app
from app.settings import Settings


@pytest.fixture
def db_path(tmp_path):
    return str(tmp_path / "designs.sqlite3")


FUNCTIONAL_BUDGET = 900.0
"""The compute budget of the tests of what the API answers [s]: a loop that takes 80 s on a slow machine
can take more than the production default of 120 s there under load, and its test would then fail on
the machine's speed, not on the answer. The budget itself is tested with small budgets (test_bounded_work)."""


@pytest.fixture
def client(db_path):
    with TestClient(create_app(Settings(database=db_path, max_compute_seconds=FUNCTIONAL_BUDGET))) as c:
        yield c


@pytest.fixture
def geometry():
    return {"r_e": 0.0658, "r_i": 0.0601, "r_c": 0.0501, "L_fe": 0.0856, "L_fc": 0.0856}


def assert_error_names(response, field, status=422):
    assert response.status_code == status, response.text
    body = response.json()
    text = " ".join(str(d.get("loc")) + " " + d.get("msg", "") for d in body["detail"])
    assert field in text, text
    return body

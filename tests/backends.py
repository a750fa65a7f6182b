"""The database backends the store's tests run on here: SQLite always; PostgreSQL when the test
command could start a server (it sets BIFAC3_TEST_POSTGRES_URL, see scripts/test.sh)."""

from __future__ import annotations

import os
import uuid
from contextlib import contextmanager
from pathlib import Path

import pytest

BACKENDS = ["sqlite"] + ([pytest.param("postgresql", marks=pytest.mark.slow)]
                         if os.environ.get("BIFAC3_TEST_POSTGRES_URL") else [])
"""Fixture parameters: a test on PostgreSQL is in the slow tier (a real server)."""


@contextmanager
def fresh_database(kind: str, directory: Path):
    """The BIFAC3_DATABASE setting of a new, empty database of ``kind``: a SQLite file in
    ``directory``, or a PostgreSQL database made for the test and dropped after it."""
    if kind == "sqlite":
        yield str(directory / f"{uuid.uuid4().hex[:8]}.sqlite3")
        return
    from sqlalchemy import create_engine, text

    base = os.environ["BIFAC3_TEST_POSTGRES_URL"]
    name = "t" + uuid.uuid4().hex[:12]
    admin = create_engine(base, isolation_level="AUTOCOMMIT")
    try:
        with admin.connect() as c:
            c.execute(text(f"CREATE DATABASE {name}"))
        yield base.rsplit("/", 1)[0] + "/" + name
        with admin.connect() as c:
            c.execute(text(f"DROP DATABASE {name} WITH (FORCE)"))
    finally:
        admin.dispose()

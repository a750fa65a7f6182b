"""Persistent store of designs and datasets, through SQLAlchemy Core.

The database setting is a SQLite file path (the default, embedded) or a database URL. Every
write is one transaction; SQLite runs in WAL mode with synchronous=FULL so that an acknowledged
write survives a crash, and a busy timeout so that concurrent writers queue instead of failing.
Updates can carry the version they were based on: a stale one is refused (optimistic
concurrency), so two clients cannot silently overwrite each other. A database made by an earlier
version is brought up to date when it is opened (columns added since are added, with their default).
A store opened with ``read_only=True`` (``bifac3 export``) creates, migrates and writes nothing.
"""

from __future__ import annotations

import base64
import contextlib
import hashlib
import json
import re
import secrets
import sqlite3
import time
import uuid
from datetime import UTC, datetime
from pathlib import Path

from sqlalchemy import (
    Column,
    Integer,
    MetaData,
    String,
    Table,
    Text,
    and_,
    create_engine,
    event,
    insert,
    inspect,
    or_,
    select,
    text,
    update,
)
from sqlalchemy import delete as sql_delete
from sqlalchemy.engine import Engine, make_url
from sqlalchemy.exc import ArgumentError, IntegrityError, OperationalError, ProgrammingError

metadata = MetaData()

designs = Table(
    "designs",
    metadata,
    Column("id", String(36), primary_key=True),
    Column("name", String(200), nullable=False),
    Column("content", Text, nullable=False),
    Column("version", Integer, nullable=False),
    Column("created_at", String(40), nullable=False),
    Column("updated_at", String(40), nullable=False),
    Column("owner", String(200), nullable=True),  # added later (ADDED_COLUMNS); NULL: made with no users
)


datasets = Table(
    "datasets",
    metadata,
    Column("id", String(36), primary_key=True),
    Column("name", String(200), nullable=False),
    Column("n_samples", Integer, nullable=False),
    Column("data", Text, nullable=False),
    Column("created_at", String(40), nullable=False),
    # also in ADDED_COLUMNS, which adds them to a database made without them: its rows get the default
    Column("kind", String(20), nullable=False, server_default="static"),
    Column("summary", Text, nullable=True),
    Column("owner", String(200), nullable=True),
)

jobs = Table(
    "jobs",
    metadata,
    Column("id", String(36), primary_key=True),
    Column("kind", String(40), nullable=False),
    Column("status", String(20), nullable=False),
    Column("fraction", Text, nullable=False, server_default="0"),
    Column("message", Text, nullable=False, server_default=""),
    Column("result", Text, nullable=True),
    Column("error", Text, nullable=True),
    Column("cancel", Integer, nullable=False, server_default="0"),
    Column("created_at", String(40), nullable=False),
    Column("updated_at", String(40), nullable=False),
    Column("heartbeat", Text, nullable=False, server_default="0"),
    Column("owner", String(200), nullable=True),
)

users = Table(
    "users",
    metadata,
    Column("name", String(200), primary_key=True),
    Column("token_hash", String(64), nullable=False, unique=True),
    Column("admin", Integer, nullable=False, server_default="0"),
    Column("revoked", Integer, nullable=False, server_default="0"),
    Column("created_at", String(40), nullable=False),
)
"""API users (BIFAC3_AUTH=token): a token is shown once when made and kept only as its SHA-256 (a
random 256-bit token needs no slow hash: nothing can be guessed from it)."""
"""Long work (loops) run in the background: status, progress, result or error, and a cancel flag
that the running job reads. Any worker can answer for any job: the state is here, not in memory."""


ADDED_COLUMNS = {"datasets": {"kind": "VARCHAR(20) NOT NULL DEFAULT 'static'", "summary": "TEXT",
                              "owner": "VARCHAR(200)"},
                 "designs": {"owner": "VARCHAR(200)"}, "jobs": {"owner": "VARCHAR(200)"}}
"""Columns added to a table after it was first released, with their SQL type and default, added to a
database made earlier when it is opened. ``summary`` is then NULL: the caller computes it again."""


class NotFound(LookupError):
    def __init__(self, key: str, what: str = "design"):
        self.what = what
        super().__init__(key)


JOB_FIELDS = ("status", "fraction", "message", "result", "error", "cancel", "heartbeat")


class NoDatabase(LookupError):
    """A store opened read-only found no bifac3 database: the sentence says where and why."""


class VersionConflict(RuntimeError):
    def __init__(self, current: int):
        self.current = current
        super().__init__(f"the design was changed meanwhile (now version {current})")


def database_url(setting: str) -> str:
    """A URL from the setting: a URL as is, otherwise a SQLite file path."""
    if "://" in setting:
        return setting
    path = Path(setting).expanduser()
    path.parent.mkdir(parents=True, exist_ok=True)
    return f"sqlite:///{path}"


def describe_database(setting: str) -> str:
    """Where the database of ``setting`` is, for people: the SQLite file's absolute path, or the URL
    with its password masked. Unlike :func:`database_url` it creates nothing."""
    if "://" not in setting:
        return str(Path(setting).expanduser().absolute())
    try:
        return make_url(setting).render_as_string(hide_password=True)
    except ArgumentError:  # not a URL SQLAlchemy reads: still never show what may be a password
        return re.sub(r"(://[^/@:]*:)[^/@]*@", r"\1***@", setting)


def sqlite_file(setting: str) -> Path | None:
    """The file of a SQLite ``setting`` (a path, or a ``sqlite://`` URL naming a file); None for any
    other database, an in-memory one, or a URL SQLAlchemy cannot read."""
    if "://" not in setting:
        return Path(setting).expanduser()
    try:
        url = make_url(setting)
    except ArgumentError:
        return None
    if url.get_backend_name() != "sqlite" or url.database in (None, "", ":memory:") \
            or url.database.startswith("file:"):
        return None
    return Path(url.database).expanduser()


def _read_only_engine(setting: str) -> Engine:
    path = sqlite_file(setting)
    if path is None:  # a server: reading creates nothing
        return create_engine(setting, pool_pre_ping=True)
    path = path.absolute()
    if path.is_dir():
        raise NoDatabase(f"{path} is a directory, not a database")
    if not path.exists():  # checked before opening: SQLite would create an empty database
        raise NoDatabase(f"no database at {path}")
    # mode=rw never creates the file; query_only refuses any write. Not mode=ro: a read-only
    # connection to a WAL database leaves its -wal and -shm files behind, a read-write one removes
    # them when it closes.
    uri = f"{path.as_uri()}?mode=rw"

    def connect():
        conn = sqlite3.connect(uri, uri=True, timeout=30, check_same_thread=False)
        conn.execute("PRAGMA query_only=ON")
        return conn

    return create_engine("sqlite://", creator=connect)


def make_engine(setting: str, read_only: bool = False) -> Engine:
    """The engine of ``setting``; ``read_only`` for one that never creates the database nor
    writes to it (a missing SQLite file raises :class:`NoDatabase`)."""
    if read_only:
        return _read_only_engine(setting)
    url = database_url(setting)
    if url.startswith("sqlite"):
        engine = create_engine(url, connect_args={"check_same_thread": False, "timeout": 30})

        @event.listens_for(engine, "connect")
        def _pragmas(dbapi_connection, _record):
            cursor = dbapi_connection.cursor()
            cursor.execute("PRAGMA busy_timeout=30000")
            # Switching to WAL needs a moment alone with the file: several workers starting together
            # on a new database see "database is locked" here, so wait for the others (seen under load).
            for _ in range(300):
                try:
                    cursor.execute("PRAGMA journal_mode=WAL")
                    break
                except sqlite3.OperationalError:
                    time.sleep(0.1)
            else:
                cursor.execute("PRAGMA journal_mode=WAL")
            cursor.execute("PRAGMA synchronous=FULL")
            cursor.close()

        return engine
    return create_engine(url, pool_pre_ping=True)


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="milliseconds")


class Store:
    """Designs store; all methods are safe to call from concurrent threads.

    ``read_only`` opens an existing database without creating or migrating anything (only the
    readers may be called); one without the designs table raises :class:`NoDatabase`.
    """

    def __init__(self, setting: str, read_only: bool = False):
        self.engine = make_engine(setting, read_only)
        if read_only:
            try:
                found = inspect(self.engine).has_table(designs.name)
            except BaseException:
                self.engine.dispose()
                raise
            if not found:
                self.engine.dispose()
                raise NoDatabase(f"{describe_database(setting)} has no table of designs: it is not a bifac3 "
                                 "database")
            return
        for attempt in range(50):  # workers starting together race to create the tables
            try:
                metadata.create_all(self.engine)
                break
            except (OperationalError, ProgrammingError, IntegrityError):
                if attempt == 49:
                    raise
                time.sleep(0.1)
        self._add_missing_columns()
        file = sqlite_file(setting)
        self._reserve = None if file is None else file.with_name(file.name + ".reserve")
        self._keep_reserve()

    RESERVE_BYTES = 512 * 1024
    """Space a SQLite store keeps aside in a file beside the database, given up to let a delete
    through when the disk is full (SQLite's deletes write to its log too): so that space can
    always be freed through the API."""

    def _keep_reserve(self) -> None:
        if self._reserve is None or self._reserve.exists():
            return
        try:
            with open(self._reserve, "wb") as f:
                f.write(b"\0" * self.RESERVE_BYTES)
        except OSError:  # no space yet: made again after the next delete
            with contextlib.suppress(OSError):
                self._reserve.unlink()

    def _deleting(self, run):
        """``run()`` (a delete); if the disk is full, once more after giving up the reserve."""
        try:
            return run()
        except OperationalError as exc:
            if self._reserve is None or "disk is full" not in str(exc.orig).lower() or not self._reserve.exists():
                raise
            self._reserve.unlink()
            return run()
        finally:
            self._keep_reserve()

    def _add_missing_columns(self) -> None:
        for table, added in ADDED_COLUMNS.items():
            for name, ddl in added.items():
                if name in self._columns(table):
                    continue
                try:
                    with self.engine.begin() as conn:
                        conn.execute(text(f"ALTER TABLE {table} ADD COLUMN {name} {ddl}"))
                except (OperationalError, ProgrammingError):
                    if name not in self._columns(table):  # not just another worker adding it first
                        raise

    def _columns(self, table: str) -> set[str]:
        return {c["name"] for c in inspect(self.engine).get_columns(table)}

    def close(self) -> None:
        self.engine.dispose()

    @staticmethod
    def _row(row) -> dict:
        d = dict(row._mapping)
        d.pop("owner", None)
        d["content"] = json.loads(d["content"])
        return d

    # ``owner``: the creating user of a create_*; for the others, None sees every row (no users, or
    # an admin) and a name only that user's rows (another's id is then NotFound, as a missing one)

    def create_design(self, name: str, content: dict, owner: str | None = None) -> dict:
        now = _now()
        row = {"id": str(uuid.uuid4()), "name": name, "content": json.dumps(content, allow_nan=False),
               "version": 1, "created_at": now, "updated_at": now, "owner": owner}
        with self.engine.begin() as conn:
            conn.execute(insert(designs).values(**row))
        return {k: v for k, v in row.items() if k != "owner"} | {"content": content}

    def list_designs(self, owner: str | None = None, limit: int | None = None, cursor: str | None = None) -> list[dict]:
        """Newest change first; ``limit`` rows after ``cursor`` (:func:`next_cursor` of the last page)."""
        cols = [designs.c.id, designs.c.name, designs.c.version, designs.c.created_at, designs.c.updated_at]
        stmt = _page(_owned(select(*cols), designs, owner), designs, designs.c.updated_at, limit, cursor)
        with self.engine.connect() as conn:
            rows = conn.execute(stmt).all()
        return [dict(r._mapping) for r in rows]

    def get_design(self, design_id: str, owner: str | None = None) -> dict:
        with self.engine.connect() as conn:
            row = conn.execute(_owned(select(designs).where(designs.c.id == design_id), designs, owner)).first()
        if row is None:
            raise NotFound(design_id)
        return self._row(row)

    def update_design(self, design_id: str, name: str, content: dict, version: int | None = None,
                      owner: str | None = None) -> dict:
        with self.engine.begin() as conn:
            current = conn.execute(_owned(select(designs.c.version).where(designs.c.id == design_id), designs,
                                          owner)).scalar()
            if current is None:
                raise NotFound(design_id)
            if version is not None and version != current:
                raise VersionConflict(current)
            stmt = (update(designs).where(designs.c.id == design_id, designs.c.version == current)
                    .values(name=name, content=json.dumps(content, allow_nan=False), version=current + 1,
                            updated_at=_now()))
            if conn.execute(stmt).rowcount != 1:  # another writer got in between
                raise VersionConflict(current + 1)
            row = conn.execute(select(designs).where(designs.c.id == design_id)).first()
        return self._row(row)

    def delete_design(self, design_id: str, owner: str | None = None) -> None:
        self._deleting(lambda: self._delete(designs, design_id, owner, "design"))

    def _delete(self, table, key: str, owner: str | None, what: str) -> None:
        """Delete row ``key`` of ``table`` (``owner``'s, None: anyone's); NotFound if there is none."""
        with self.engine.begin() as conn:
            if conn.execute(_owned(sql_delete(table).where(table.c.id == key), table, owner)).rowcount != 1:
                raise NotFound(key, what)

    # --- datasets: SI arrays, written in one transaction (all or nothing) ------------------

    def create_dataset(self, name: str, arrays: dict[str, list], kind: str = "static",
                       summary: dict | None = None, owner: str | None = None) -> dict:
        """Store ``arrays`` (SI lists, ``t`` among them) of a ``kind`` ('static' or 'transient') dataset
        with its ``summary`` (free-form JSON); returns the row without the arrays."""
        row = {"id": str(uuid.uuid4()), "name": name, "n_samples": len(arrays["t"]), "kind": kind,
               "data": json.dumps(arrays, allow_nan=False),
               "summary": None if summary is None else json.dumps(summary, allow_nan=False), "created_at": _now(),
               "owner": owner}
        with self.engine.begin() as conn:
            conn.execute(insert(datasets).values(**row))
        return {k: v for k, v in row.items() if k not in ("data", "owner")} | {"summary": summary}

    def list_datasets(self, owner: str | None = None, limit: int | None = None,
                      cursor: str | None = None) -> list[dict]:
        """Every dataset without its arrays, newest first; ``summary`` None for one stored before summaries were."""
        cols = [datasets.c.id, datasets.c.name, datasets.c.kind, datasets.c.n_samples, datasets.c.summary,
                datasets.c.created_at]
        with self.engine.connect() as conn:
            rows = conn.execute(_page(_owned(select(*cols), datasets, owner), datasets, datasets.c.created_at, limit,
                                      cursor)).all()
        return [self._dataset_row(r) for r in rows]

    def get_dataset(self, dataset_id: str, owner: str | None = None) -> dict:
        with self.engine.connect() as conn:
            row = conn.execute(_owned(select(datasets).where(datasets.c.id == dataset_id), datasets, owner)).first()
        if row is None:
            raise NotFound(dataset_id, "dataset")
        d = self._dataset_row(row)
        d["data"] = json.loads(d["data"])
        return d

    def set_dataset_summary(self, dataset_id: str, summary: dict) -> None:
        """Keep the summary computed again for a dataset stored without one (a no-op once it is deleted)."""
        with self.engine.begin() as conn:
            conn.execute(update(datasets).where(datasets.c.id == dataset_id)
                         .values(summary=json.dumps(summary, allow_nan=False)))

    @staticmethod
    def _dataset_row(row) -> dict:
        d = dict(row._mapping)
        d.pop("owner", None)
        d["summary"] = None if d["summary"] is None else json.loads(d["summary"])
        return d

    def delete_dataset(self, dataset_id: str, owner: str | None = None) -> None:
        self._deleting(lambda: self._delete(datasets, dataset_id, owner, "dataset"))

    # --- jobs ----------------------------------------------------------------------------------

    def create_job(self, kind: str, owner: str | None = None) -> dict:
        now = _now()
        row = {"id": str(uuid.uuid4()), "kind": kind, "status": "queued", "fraction": "0", "message": "queued",
               "result": None, "error": None, "cancel": 0, "created_at": now, "updated_at": now,
               "heartbeat": repr(time.time()), "owner": owner}
        with self.engine.begin() as conn:
            conn.execute(insert(jobs).values(**row))
        return self._job_row(row)

    def update_job(self, job_id: str, *, only_if_active: bool = False, **fields) -> bool:
        """Set ``fields`` (of JOB_FIELDS; result and error as JSON-able objects); with
        ``only_if_active``, only while the job is queued or running. True if a row changed."""
        unknown = set(fields) - set(JOB_FIELDS)
        if unknown:
            raise ValueError(f"unknown job fields {sorted(unknown)}")
        values = {k: (json.dumps(v, allow_nan=False) if k in ("result", "error") and v is not None else v)
                  for k, v in fields.items()}
        if "fraction" in values:
            values["fraction"] = repr(float(values["fraction"]))
        values["updated_at"] = _now()
        values["heartbeat"] = repr(time.time())
        stmt = update(jobs).where(jobs.c.id == job_id)
        if only_if_active:
            stmt = stmt.where(jobs.c.status.in_(("queued", "running")))
        with self.engine.begin() as conn:
            return conn.execute(stmt.values(**values)).rowcount == 1

    def touch_jobs(self, job_ids) -> None:
        """The heartbeat of the queued or running jobs among ``job_ids``: their worker is alive."""
        if not job_ids:
            return
        stmt = (update(jobs).where(jobs.c.id.in_(list(job_ids)), jobs.c.status.in_(("queued", "running")))
                .values(heartbeat=repr(time.time())))
        with self.engine.begin() as conn:
            conn.execute(stmt)

    def get_job(self, job_id: str, with_result: bool = True, owner: str | None = None) -> dict:
        cols = list(jobs.c) if with_result else [c for c in jobs.c if c.name != "result"]
        with self.engine.connect() as conn:
            row = conn.execute(_owned(select(*cols).where(jobs.c.id == job_id), jobs, owner)).first()
        if row is None:
            raise NotFound(job_id, "job")
        return self._job_row(dict(row._mapping))

    def list_jobs(self, owner: str | None = None, limit: int | None = None, cursor: str | None = None) -> list[dict]:
        """Every job without its result, newest first."""
        cols = [c for c in jobs.c if c.name != "result"]
        with self.engine.connect() as conn:
            rows = conn.execute(_page(_owned(select(*cols), jobs, owner), jobs, jobs.c.created_at, limit,
                                      cursor)).all()
        return [self._job_row(dict(r._mapping)) for r in rows]

    def delete_job(self, job_id: str, owner: str | None = None) -> None:
        self._delete(jobs, job_id, owner, "job")

    @staticmethod
    def _job_row(d: dict) -> dict:
        d = dict(d)
        d.pop("owner", None)
        for k in ("result", "error"):
            if isinstance(d.get(k), str):
                d[k] = json.loads(d[k])
        d["fraction"] = float(d["fraction"])
        d["heartbeat"] = float(d["heartbeat"])
        d["cancel"] = bool(d["cancel"])
        return d

    def usage(self, owner: str | None) -> dict:
        """What ``owner`` (None: the rows made with no users) keeps: designs, datasets, bytes."""
        from sqlalchemy import func

        out = {}
        with self.engine.connect() as conn:
            for table, blob in ((designs, designs.c.content), (datasets, datasets.c.data)):
                who = table.c.owner.is_(None) if owner is None else table.c.owner == owner
                n, size = conn.execute(select(func.count(), func.coalesce(func.sum(func.length(blob)), 0))
                                       .where(who)).one()
                out[table.name] = int(n)
                out[f"{table.name}_bytes"] = int(size)
        out["bytes"] = out["designs_bytes"] + out["datasets_bytes"]
        return out

    # --- users (BIFAC3_AUTH=token) -------------------------------------------------------------

    def add_user(self, name: str, admin: bool = False) -> str:
        """A new user and their API token, returned once (only its hash is kept)."""
        token = secrets.token_urlsafe(32)
        row = {"name": name, "token_hash": token_hash(token), "admin": int(admin), "revoked": 0, "created_at": _now()}
        try:
            with self.engine.begin() as conn:
                conn.execute(insert(users).values(**row))
        except IntegrityError:
            raise ValueError(f"a user {name!r} exists already") from None
        return token

    def list_users(self) -> list[dict]:
        with self.engine.connect() as conn:
            rows = conn.execute(select(users.c.name, users.c.admin, users.c.revoked, users.c.created_at)
                                .order_by(users.c.name)).all()
        return [{**dict(r._mapping), "admin": bool(r.admin), "revoked": bool(r.revoked)} for r in rows]

    def revoke_user(self, name: str) -> None:
        with self.engine.begin() as conn:
            if conn.execute(update(users).where(users.c.name == name).values(revoked=1)).rowcount != 1:
                raise NotFound(name, "user")

    def user_for_token(self, token: str) -> dict | None:
        """The user a token belongs to, None for an unknown or revoked one."""
        with self.engine.connect() as conn:
            row = conn.execute(select(users.c.name, users.c.admin).where(
                users.c.token_hash == token_hash(token), users.c.revoked == 0)).first()
        return None if row is None else {"name": row.name, "admin": bool(row.admin)}


def token_hash(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


def _owned(stmt, table, owner: str | None):
    """``stmt`` restricted to ``owner``'s rows (None: every row)."""
    return stmt if owner is None else stmt.where(table.c.owner == owner)


class BadCursor(ValueError):
    """A list's ``cursor`` that no page gave."""


def next_cursor(row: dict, sort_key: str) -> str:
    """The cursor of the page after the one ending with ``row`` (opaque to clients)."""
    raw = json.dumps([row[sort_key], row["id"]]).encode()
    return base64.urlsafe_b64encode(raw).decode().rstrip("=")


def _page(stmt, table, sort_col, limit: int | None, cursor: str | None):
    """``stmt`` newest first by ``sort_col`` then id (a total order, so that pages neither skip nor
    repeat a row), from after ``cursor``, at most ``limit`` rows."""
    if cursor:
        try:
            value, key = json.loads(base64.urlsafe_b64decode(cursor + "=" * (-len(cursor) % 4)))
            if not isinstance(value, str) or not isinstance(key, str):
                raise TypeError
        except (ValueError, TypeError):
            raise BadCursor("`cursor` is not one a page of this list gave") from None
        stmt = stmt.where(or_(sort_col < value, and_(sort_col == value, table.c.id < key)))
    stmt = stmt.order_by(sort_col.desc(), table.c.id.desc())
    return stmt if limit is None else stmt.limit(limit)

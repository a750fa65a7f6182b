"""``bifac3 serve | users | export | report``: the server, its users, and the saved designs read from its
database (never created nor written to by export and report)."""

from __future__ import annotations

import errno
import re
from pathlib import Path

from .common import DATABASE_VARIABLE, CliError, env_settings

ALL_INTERFACES = ("0.0.0.0", "::", "")

def _database_source(from_environment: bool) -> str:
    return f"from {DATABASE_VARIABLE}" if from_environment else f"default; set {DATABASE_VARIABLE} to change"


def serve_banner(host: str, port: int, database: str, *, from_environment: bool) -> list[str]:
    """What ``bifac3 serve`` prints before it serves: the database (and whether it is the one
    ``BIFAC3_DATABASE`` gives or the default) and the URLs to open."""
    from ..store import describe_database

    lines = [f"bifac3: database {describe_database(database)} ({_database_source(from_environment)})"]
    local = host
    if host in ALL_INTERFACES:
        lines.append(f"bifac3: listening on all interfaces ({host or '0.0.0.0'}), port {port}")
        local = "127.0.0.1"
    base = f"http://{f'[{local}]' if ':' in local else local}:{port}/"
    return lines + [f"bifac3: dashboard {base}", f"bifac3: API docs  {base}docs"]


def serve_command(args) -> int:
    from ..serve import check_address, serve

    settings = env_settings()
    try:  # refused here, in one line, rather than by every worker with a traceback
        check_address(args.host, args.port)
    except OSError as exc:
        option = "--port" if isinstance(exc, PermissionError) or exc.errno == errno.EADDRINUSE else "--host"
        raise CliError(option, f"cannot listen on {args.host or '0.0.0.0'} port {args.port}: "
                               f"{exc.strerror or exc}") from None
    from ..guards import is_loopback

    loopback = is_loopback(args.host)
    if settings.auth == "open" and not loopback and not settings.allow_open:
        raise CliError("--host", f"{args.host or '0.0.0.0'} is reachable from other machines and the API is open "
                                 "(anyone could read, change and delete every design): set BIFAC3_AUTH=token (users "
                                 "from `bifac3 users add`) or proxy, or BIFAC3_ALLOW_OPEN=1 on a trusted network")
    from_environment = "database" in settings.model_fields_set
    for line in serve_banner(args.host, args.port, settings.database, from_environment=from_environment):
        print(line, flush=True)
    if settings.auth == "open":
        where = " (loopback only: this machine's users and pages)" if loopback else " (BIFAC3_ALLOW_OPEN)"
        print(f"bifac3: the API is open: no user, no token{where}", flush=True)
    else:
        print(f"bifac3: users by {'API token' if settings.auth == 'token' else 'the reverse proxy'} (BIFAC3_AUTH="
              f"{settings.auth})", flush=True)
    return serve(args.host, args.port, args.workers, **({"access_log": False} if args.no_access_log else {}))


def _without_link(text: str) -> str:
    """SQLAlchemy's message without its "(Background on this error at: URL)"."""
    return re.sub(r"\s*\(Background on this error at: [^)]*\)", "", str(text))


def _read_design(setting: str, design_id: str) -> dict:
    """The design ``design_id`` of the database ``setting``, which is never created nor written to."""
    from sqlalchemy.exc import ArgumentError, DBAPIError, SQLAlchemyError

    from ..store import NoDatabase, Store, describe_database

    where = describe_database(setting)
    try:
        store = Store(setting, read_only=True)
        try:
            return store.get_design(design_id)
        finally:
            store.close()
    except NoDatabase as exc:
        raise CliError("--database", str(exc)) from None
    except ImportError as exc:  # the driver of a database URL
        hint = "; install the postgres extra: pip install 'bifac3[postgres]'" if "postgres" in setting else ""
        raise CliError("--database", f"{where}: its Python driver is not installed ({exc}){hint}") from None
    except ArgumentError as exc:  # not a URL SQLAlchemy reads, or a dialect it does not know
        raise CliError("--database", f"{where}: not a database SQLAlchemy can open ({_without_link(exc)})") from None
    except DBAPIError as exc:  # cannot connect, not a database, no permission
        raise CliError("--database", f"cannot read {where}: {exc.orig}") from None
    except SQLAlchemyError as exc:
        raise CliError("--database", f"cannot read {where}: {_without_link(exc)}") from None


def _stored_design(args) -> dict:
    """The design ``args.design`` of ``--database`` (else BIFAC3_DATABASE, else the default), read only."""
    from ..store import NotFound, describe_database

    if args.database is not None:
        setting, source = args.database, ""
    else:
        settings = env_settings()
        from_environment = "database" in settings.model_fields_set
        setting = settings.database
        source = f" ({'from' if from_environment else 'the default; give --database or set'} {DATABASE_VARIABLE})"
    try:
        d = _read_design(setting, args.design)
    except NotFound:
        raise CliError("DESIGN", f"no design with id {args.design!r} in {describe_database(setting)}{source}") \
            from None
    except CliError as exc:
        if source:  # not typed: say where the database came from
            raise CliError(exc.option, exc.reason + source) from None
        raise
    return d


def users_command(args) -> int:
    """``bifac3 users add NAME [--admin]`` (the new token alone on the last line, shown once),
    ``users list``, ``users revoke NAME``, on --database (else BIFAC3_DATABASE)."""
    from ..store import NotFound, Store

    setting = args.database if args.database is not None else env_settings().database
    store = Store(setting)
    try:
        if args.action == "add":
            if not args.name or not args.name.strip() or "\x00" in args.name or len(args.name) > 200:
                raise CliError("NAME", "give a user name of 1 to 200 characters")
            try:
                token = store.add_user(args.name.strip(), admin=args.admin)
            except ValueError as exc:
                raise CliError("NAME", str(exc)) from None
            print(f"bifac3: user {args.name.strip()!r} added{' (admin)' if args.admin else ''}; its API token, "
                  "shown only now (send it as `Authorization: Bearer TOKEN`):")
            print(token)
        elif args.action == "list":
            for u in store.list_users():
                flags = ", ".join(f for f, on in (("admin", u["admin"]), ("revoked", u["revoked"])) if on)
                print(f"{u['name']}\t{u['created_at']}{f'  ({flags})' if flags else ''}")
        else:
            if not args.name:
                raise CliError("NAME", "give the user to revoke")
            try:
                store.revoke_user(args.name)
            except NotFound:
                raise CliError("NAME", f"no user {args.name!r}") from None
            print(f"bifac3: user {args.name!r} revoked: its token no longer works")
    finally:
        store.close()
    return 0


def export_command(args) -> int:
    from ..schemas import DesignExport

    d = _stored_design(args)
    doc = DesignExport(name=d["name"], content=d["content"]).model_dump_json(indent=2)
    if args.output:
        try:
            Path(args.output).write_text(doc)
        except OSError as exc:
            raise CliError("-o/--output", f"cannot write {args.output!r}: {exc.strerror or exc}") from None
    else:
        print(doc)
    return 0


def report_command(args) -> int:
    from ..design_report import report_html, safe_filename

    d = _stored_design(args)
    page = report_html(d, standalone=True)
    path = Path(args.out or f"{safe_filename(d['name'])}-report.html")
    try:
        path.write_text(page, encoding="utf-8")
    except OSError as exc:
        raise CliError("--out", f"cannot write {str(path)!r}: {exc.strerror or exc}") from None
    print(f"wrote {path}")
    return 0

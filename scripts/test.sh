#!/usr/bin/env bash
# Installs what the test suite needs and runs it: the README's test command. Options go to pytest:
#   bash scripts/test.sh                 everything, as CI runs it
#   bash scripts/test.sh -m "not slow"   the fast tier, to run while working (see the README)
# The tests run on every core (pytest-xdist: tests/conftest.py says how they are shared); -n 0 runs them in
# this process.
#  - Python packages from the lock, requirements/test.txt, into the active virtual environment or
#    .venv (scripts/venv.sh);
#  - Debian's chromium drives the dashboard's end-to-end tests (Playwright never downloads a browser);
#  - wrk drives the short load test;
#  - PostgreSQL, when it can be installed, runs the store's tests against a real server
#    (a throwaway cluster on a private port, removed afterwards); SQLite otherwise.
set -euo pipefail
cd "$(dirname "$0")/.."
need=()
command -v chromium >/dev/null 2>&1 || need+=(chromium)
command -v wrk >/dev/null 2>&1 || need+=(wrk)
ls /usr/lib/postgresql/*/bin/initdb >/dev/null 2>&1 || need+=(postgresql)
if [ ${#need[@]} -gt 0 ]; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
        apt-get update -qq
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need[@]}" >/dev/null || true
    fi
fi
for tool in chromium wrk; do  # the slow tier's end-to-end and load tests fail without them; the fast tier needs neither
    command -v "$tool" >/dev/null 2>&1 || echo "$tool is missing (install Debian's $tool package): the tests that use it will fail" >&2
done
. scripts/venv.sh test editable

initdb=$(ls /usr/lib/postgresql/*/bin/initdb 2>/dev/null | tail -n 1 || true)
unset BIFAC3_TEST_POSTGRES_URL
if [ -n "$initdb" ] && [ "$(id -u)" = 0 ] && id postgres >/dev/null 2>&1; then
    pgbin=$(dirname "$initdb")
    pgdata=$(mktemp -d)
    pgport=$(python -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
    chown postgres "$pgdata"
    if su postgres -c "$pgbin/initdb -D $pgdata -A trust -U postgres" >/dev/null \
        && su postgres -c "$pgbin/pg_ctl -D $pgdata -o '-p $pgport -k $pgdata -c listen_addresses=127.0.0.1' -l $pgdata/log -w start" >/dev/null; then
        trap 'su postgres -c "$pgbin/pg_ctl -D $pgdata -m fast stop" >/dev/null 2>&1; rm -rf "$pgdata"' EXIT
        export BIFAC3_TEST_POSTGRES_URL="postgresql+psycopg://postgres@127.0.0.1:$pgport/postgres"
        echo "store tests will also run against PostgreSQL ($("$pgbin/postgres" --version))"
    else
        echo "PostgreSQL did not start (see $pgdata/log): the store tests run against SQLite only"
    fi
else
    echo "PostgreSQL is not available here: the store tests run against SQLite only"
fi

# pytest keeps its rewritten test modules, and Python the project's bytecode, only where bytecode may be
# written: with PYTHONDONTWRITEBYTECODE set (some machines set it) every run, and every worker, would
# rewrite some 330 modules again (pytest rewrites the whole package of every plugin, schemathesis's too)
unset PYTHONDONTWRITEBYTECODE
python -m ruff check .
python -m pytest -n auto --dist loadgroup "$@"

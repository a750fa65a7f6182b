#!/usr/bin/env bash
# Installs what the test suite needs and runs it: the README's test command.
# Debian's chromium drives the dashboard's end-to-end tests (Playwright never downloads a browser);
# PostgreSQL, when it can be installed, runs the store's tests against a real server.
set -euo pipefail
cd "$(dirname "$0")/.."
if ! command -v chromium >/dev/null 2>&1; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
        apt-get update -qq
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null
    else
        echo "chromium is missing: install Debian's chromium package (the browser tests need it)" >&2
        exit 1
    fi
fi
python3 -m pip install --quiet --disable-pip-version-check -e ".[test]"
python3 -m ruff check .
python3 -m pytest "$@"

#!/usr/bin/env bash
# Regenerates the locks in requirements/ from pyproject.toml with pip-tools (pip-compile):
#   requirements/test.txt  every runtime, test and build dependency (the README's test command, CI)
#   requirements/app.txt   runtime and build dependencies only (the README's start command, the Dockerfile),
#                          constrained to the versions of test.txt so both run the same releases
# Exact versions with the sha256 of every file the registry has for them (pip then installs in
# --require-hashes mode). Run after changing a dependency in pyproject.toml:
#   bash scripts/lock.sh              keep the locked versions where pyproject.toml still allows them
#   bash scripts/lock.sh --upgrade    move everything to the newest allowed releases
# then run the suite (bash scripts/test.sh) and commit pyproject.toml and requirements/ together.
set -euo pipefail
cd "$(dirname "$0")/.."
tools=${BIFAC3_LOCK_TOOLS:-${TMPDIR:-/tmp}/bifac3-lock-tools}
[ -x "$tools/bin/pip-compile" ] || { python3 -m venv "$tools" && "$tools/bin/pip" install --quiet pip-tools; }
# resolve against the public index alone: no machine-local find-links or extra indexes leak into the lock
export PIP_CONFIG_FILE=/dev/null
unset PIP_FIND_LINKS PIP_EXTRA_INDEX_URL PIP_INDEX_URL
export CUSTOM_COMPILE_COMMAND="bash scripts/lock.sh"
common=(--quiet --generate-hashes --allow-unsafe --strip-extras --no-emit-index-url --no-emit-find-links
        --all-build-deps --newline=LF)
"$tools/bin/pip-compile" "${common[@]}" "$@" --extra test --extra postgres -o requirements/test.txt pyproject.toml
# --upgrade: app.txt follows test.txt's pins exactly, whatever it held before
"$tools/bin/pip-compile" "${common[@]}" --upgrade --constraint requirements/test.txt -o requirements/app.txt \
    pyproject.toml

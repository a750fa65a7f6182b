#!/usr/bin/env bash
# The README's start command: installs the application with its locked dependencies
# (scripts/venv.sh) and starts it; arguments go to `bifac3 serve` (see `bifac3 serve --help`).
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/venv.sh app
exec bifac3 serve "$@"

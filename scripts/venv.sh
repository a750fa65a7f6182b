# Sourced by scripts/serve.sh and scripts/test.sh: installs the locked dependencies into a virtual
# environment and activates it.
#   - the active virtual environment if there is one ($VIRTUAL_ENV), otherwise .venv in the checkout
#     (made on first use), never the machine's own site-packages;
#   - requirements/$1.txt (app or test) with --require-hashes: exactly the versions that passed, each
#     file checked against its sha256;
#   - then the project itself without dependencies and without build isolation, so that the build
#     backend (setuptools, wheel) is the locked one too.
# $2: "editable" for a development install (tests), anything else for a regular one.
lock=$1
if [ -z "${VIRTUAL_ENV:-}" ]; then
    if [ ! -x .venv/bin/python ]; then
        python3 -m venv .venv || { echo "could not make a virtual environment (.venv): on Debian install python3-venv" >&2; exit 1; }
    fi
    # shellcheck disable=SC1091
    . .venv/bin/activate
fi
echo "installing requirements/$lock.txt into $VIRTUAL_ENV"
python -m pip install --quiet --disable-pip-version-check --require-hashes -r "requirements/$lock.txt"
if [ "${2:-}" = editable ]; then
    python -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
else
    python -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation .
fi
# the compiled kernels, once: a fresh install's first request (or test) would otherwise wait for them (30-35 s for all of them)
python -m bifac3_model.warm

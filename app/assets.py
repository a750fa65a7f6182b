"""Where the dashboard's files and plotly.js are, for the server and for the command line (which
must not import app.main: that builds the app and opens its database)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import plotly


def _static_dir() -> Path:
    """The top-level static/ folder: beside the package in a checkout, app/static when installed."""
    checkout = Path(__file__).resolve().parent.parent / "static"
    if checkout.is_dir():
        return checkout
    spec = importlib.util.find_spec("app.static")
    return Path(next(iter(spec.submodule_search_locations)))


STATIC_DIR = _static_dir()
PLOTLY_JS = Path(plotly.__file__).parent / "package_data" / "plotly.min.js"
"""plotly.js of the installed plotly package: served at /vendor/plotly.min.js, inlined in a report file."""

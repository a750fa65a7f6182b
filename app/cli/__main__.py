"""``python -m app.cli``: the ``bifac3`` command."""

from . import main

raise SystemExit(main())

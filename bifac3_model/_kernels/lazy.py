"""SciPy imported at its first use rather than with the package.

Imported with the package, SciPy's statistics, integration and optimisation modules would be most
of 0.9 s of ``import bifac3_model``, and a server's force and step-response answers do not use them;
every worker of the API would pay it at start-up. The names below stand for a SciPy module or
function and import it when first used.
"""

from __future__ import annotations

import importlib


class LazyModule:
    """A module, imported at the first attribute access."""

    def __init__(self, name: str):
        self._name = name

    def __getattr__(self, attribute: str):
        return getattr(importlib.import_module(self._name), attribute)


def lazy_function(module: str, name: str):
    """``module.name``, imported at the first call."""

    def call(*args, **kwargs):
        return getattr(importlib.import_module(module), name)(*args, **kwargs)

    call.__name__ = call.__qualname__ = name
    call.__doc__ = f"``{module}.{name}``, imported at its first call."
    return call

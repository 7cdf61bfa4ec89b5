"""fchv-dae: equation-based fuel-cell hybrid vehicle powertrain models.

Components declare sympy equations, are joined acausally and flattened into a
hybrid DAE that CasADi/IDAS integrates with located mode events.

The submodules and ``simulate``/``inspect`` are imported on first use (PEP 562),
so that ``import fchv_dae`` (and ``fchv --version``) does not pay for sympy,
xarray and CasADi (1.3 s of imports).
"""

from __future__ import annotations

import importlib
import sys
import types

__version__ = "0.1.0"

__all__ = ["__version__", "cycles", "errors", "inspect", "simulate", "vehicles"]


def __getattr__(name: str):
    if name == "simulate":
        from .simulation import simulate

        return simulate
    try:
        return importlib.import_module(f".{name}", __name__)
    except ModuleNotFoundError as exc:
        if exc.name != f"{__name__}.{name}":
            raise
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None


def __dir__():
    return sorted(set(globals()) | set(__all__))


class _Package(types.ModuleType):
    """``fchv_dae.inspect`` is the function :func:`fchv_dae.inspect.inspect_model`.

    The submodule of the same name would otherwise replace it on the package
    when it is first imported (the import system binds a submodule on its
    parent); the setter ignores that binding.
    """

    @property
    def inspect(self):
        from .inspect import inspect_model

        return inspect_model

    @inspect.setter
    def inspect(self, value):
        pass


sys.modules[__name__].__class__ = _Package

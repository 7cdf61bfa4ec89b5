"""fchv-dae: equation-based fuel-cell hybrid vehicle powertrain models.

Components declare sympy equations, are joined acausally and flattened into a
hybrid DAE that CasADi integrates (a Rosenbrock-Wanner method compiled to C, or
IDAS) with located mode events.

The submodules and ``simulate``/``inspect`` are imported on first use (PEP 562),
so that ``import fchv_dae`` (and ``fchv --version``) does not pay for sympy,
xarray and CasADi (1.3 s of imports).
"""

from __future__ import annotations

import importlib
import sys
import types

__version__ = "0.1.0"

__all__ = ["__version__", "cycles", "errors", "inspect", "optimal", "plot", "sensitivity",
           "simulate", "study", "vehicles"]

#: package attributes that are functions of a submodule (imported on first use)
_FUNCTIONS = {"simulate": ("simulation", "simulate"), "optimal": ("optimal", "optimal"),
              "plot": ("plot", "plot"), "sensitivity": ("sensitivities", "sensitivity")}


def __getattr__(name: str):
    try:
        if name in _FUNCTIONS:
            mod, attr = _FUNCTIONS[name]
            return getattr(importlib.import_module(f".{mod}", __name__), attr)
        try:
            return importlib.import_module(f".{name}", __name__)
        except ModuleNotFoundError as exc:
            if exc.name != f"{__name__}.{name}":
                raise
            raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None
    except KeyboardInterrupt as exc:  # a Ctrl-C (or SIGTERM) while `fchv` imports: one line
        from .cli import startup_interrupted

        code = startup_interrupted(exc)
        if code is not None:
            raise SystemExit(code) from None
        raise


def __dir__():
    """The public names and the module's dunders; not its helpers or the modules it
    imports (``sys``, ``types``, ``importlib`` were listed)."""
    return sorted(set(__all__) | {n for n in globals() if n.startswith("__")})


def _function(module: str, attr: str):
    """A package attribute that is a function of the submodule of the same name.

    The import system binds a submodule on its parent when it is first imported,
    which would replace the function by the module; the setter ignores that."""

    def get(self):
        return getattr(importlib.import_module(f".{module}", __name__), attr)

    return property(get, lambda self, value: None)


class _Package(types.ModuleType):
    """``fchv_dae.inspect``, ``.optimal`` and ``.plot`` are functions (of the
    submodules of the same names: ``from fchv_dae.plot import ...`` still works)."""

    inspect = _function("inspect", "inspect_model")
    optimal = _function("optimal", "optimal")
    plot = _function("plot", "plot")


sys.modules[__name__].__class__ = _Package

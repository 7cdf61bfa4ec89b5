"""fchv-dae: equation-based fuel-cell hybrid vehicle powertrain models.

Components declare sympy equations, are joined acausally and flattened into a
hybrid DAE that CasADi/IDAS integrates with located mode events.
"""

__version__ = "0.1.0"

try:
    from . import cycles, errors, vehicles
    from .inspect import inspect_model as inspect
    from .optimal import optimal
    from .plot import plot
    from .simulation import simulate
except BaseException as _exc:  # a Ctrl-C while `fchv` starts: one line, no traceback
    from .cli import startup_interrupted

    if startup_interrupted(_exc):
        raise SystemExit(130) from None
    raise

__all__ = ["__version__", "cycles", "errors", "inspect", "optimal", "plot", "simulate",
           "study", "vehicles"]


def __getattr__(name):
    # ``fchv_dae.study`` on first use: it pulls in dask, scipy and pyDOE3
    if name == "study":
        import importlib

        return importlib.import_module(".study", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

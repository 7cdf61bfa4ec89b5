"""fchv-dae: equation-based fuel-cell hybrid vehicle powertrain models.

Components declare sympy equations, are joined acausally and flattened into a
hybrid DAE that CasADi/IDAS integrates with located mode events.
"""

__version__ = "0.1.0"

from . import cycles, errors, vehicles  # noqa: E402
from .inspect import inspect_model as inspect  # noqa: E402
from .plot import plot  # noqa: E402
from .simulation import simulate  # noqa: E402

__all__ = ["__version__", "cycles", "errors", "inspect", "plot", "simulate", "study",
           "vehicles"]


def __getattr__(name):
    # ``fchv_dae.study`` on first use: it pulls in dask, scipy and pyDOE3
    if name == "study":
        import importlib

        return importlib.import_module(".study", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

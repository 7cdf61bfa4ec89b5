"""fchv-dae: equation-based fuel-cell hybrid vehicle powertrain models.

Components declare sympy equations, are joined acausally and flattened into a
hybrid DAE that CasADi/IDAS integrates with located mode events.
"""

__version__ = "0.1.0"

try:
    from . import cycles, errors, vehicles
    from .inspect import inspect_model as inspect
    from .optimal import optimal
    from .simulation import simulate
except BaseException as _exc:  # a Ctrl-C while `fchv` starts: one line, no traceback
    from .cli import startup_interrupted

    if startup_interrupted(_exc):
        raise SystemExit(130) from None
    raise

__all__ = ["__version__", "cycles", "errors", "inspect", "optimal", "simulate", "vehicles"]

"""fchv-dae: equation-based fuel-cell hybrid vehicle powertrain models.

Components declare sympy equations, are joined acausally and flattened into a
hybrid DAE that CasADi/IDAS integrates with located mode events.
"""

__version__ = "0.1.0"

from . import cycles, errors, vehicles  # noqa: E402
from .inspect import inspect_model as inspect  # noqa: E402
from .optimal import optimal  # noqa: E402
from .simulation import simulate  # noqa: E402

__all__ = ["__version__", "cycles", "errors", "inspect", "optimal", "simulate", "vehicles"]

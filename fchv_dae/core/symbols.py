"""Declarations of model quantities: :class:`Variable`, :class:`Parameter`,
:class:`Discrete`, :class:`Input`, and the derivative operator :func:`der`.

Declarations are class attributes of a :class:`~fchv_dae.core.component.Component`.
Read through an instance they return the sympy symbol of that instance's
quantity, named by its hierarchical path (``battery.it``), so equations are
written as ordinary sympy expressions::

    class Resistor(OnePort):
        R = Parameter(1.0, "ohm", "resistance")

        def equations(self):
            return super().equations() + [sp.Eq(self.v, self.R * self.i)]
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import sympy as sp


class der(sp.Function):
    """Time derivative operator: ``der(x)`` marks ``x`` as a differential state.

    Printed ``der(x)`` as text (Modelica's spelling) and
    :math:`\\frac{\\mathrm{d} x}{\\mathrm{d} t}` in LaTeX.
    """

    nargs = 1

    def _latex(self, printer, exp=None):
        (x,) = self.args
        arg = printer._print(x)
        if not x.is_Atom:
            arg = r"\left(" + arg + r"\right)"
        out = r"\frac{\mathrm{d} " + arg + r"}{\mathrm{d} t}"
        if exp is not None:
            out = r"\left(" + out + r"\right)^{" + exp + "}"
        return out

    def _sympystr(self, printer):
        return f"der({printer._print(self.args[0])})"


#: The independent variable (simulation time, s).
time = sp.Symbol("time")


def symbol(name: str) -> sp.Symbol:
    """Return the sympy symbol used for the quantity with full path ``name``."""
    return sp.Symbol(name)


@dataclass(frozen=True)
class Declaration:
    """Common part of every declared quantity."""

    default: object = None
    unit: str = "1"
    description: str = ""
    bounds: tuple[float | None, float | None] = (None, None)
    name: str = ""
    #: what the quantity *is* for the layers above the core (keyword-only use):
    #: ``role`` names the dataset variable it also appears as (``"soc"``, ``"speed"``);
    #: ``combine="sum"`` lets several components share one role (their sum);
    #: ``energy`` is its part in the energy balance (see :data:`ENERGY_ROLES`);
    #: ``metric`` names a scalar metric taken from it (its value at the start);
    #: ``integer`` (parameters) makes a non-integer value a ParameterError.
    role: str = ""
    combine: str = ""
    energy: str = ""
    metric: str = ""
    integer: bool = False

    kind = "quantity"

    def __post_init__(self):
        if self.energy and self.energy not in ENERGY_ROLES:
            raise ValueError(f"energy role {self.energy!r} is not one of "
                             f"{', '.join(ENERGY_ROLES)}")
        if self.combine not in ("", "sum"):
            raise ValueError(f"combine={self.combine!r}: only 'sum' is known")
        # an unparsable unit is an error where it is declared (pint reads it, or
        # remembers having accepted it: core/unit_memo.py)
        from ..errors import UnitError
        from .unit_memo import check

        where = f"{type(self).__name__}(unit={self.unit!r}, description={self.description!r})"
        try:
            check(self.unit, where)
        except UnitError as exc:
            if isinstance(self.default, str):  # Input("W", "power"): arguments shifted
                raise UnitError(f"{exc}; the first positional argument is the default "
                                f"({self.default!r}): pass unit= and description= by "
                                "keyword") from None
            raise

    def __set_name__(self, owner, name):  # noqa: D401 - descriptor protocol
        object.__setattr__(self, "name", name)

    def __get__(self, obj, objtype=None):
        if obj is None:
            return self
        return obj._sym(self.name)

    def with_default(self, default) -> Declaration:
        """Copy of this declaration with another default value."""
        return replace(self, default=default)


@dataclass(frozen=True)
class Variable(Declaration):
    """A continuous unknown of the model.

    ``default`` is its start value: the initial value when the variable turns out
    to be a differential state (it appears inside :func:`der`), otherwise the
    initial guess for the consistent initialisation. It may be a number or the
    name of a parameter of the same component (``Variable("v0", "V")``).

    ``nominal`` (optional, in the variable's unit; Modelica's attribute of that
    name) is its typical magnitude. A state with one gets the absolute tolerance
    ``reltol * nominal`` (an error below that fraction of its usual size is
    negligible) instead of the global ``abstol``, which near zero would ask for
    accuracy far below what the variable means.
    """

    nominal: float | None = None

    kind = "variable"

    def with_default(self, default) -> Variable:
        return replace(self, default=default)


class Parameter(Declaration):
    """A named constant with a unit and a source (set at build or simulate time)."""

    kind = "parameter"


class Constant(Parameter):
    """A physical or mathematical constant (Faraday's, the gas constant, seconds
    per hour): it appears in equations like a parameter, with its unit, but no
    user, study or ``--set`` can change it."""

    kind = "constant"


class Discrete(Declaration):
    """A piecewise-constant variable changed only at events (a mode, a switch).

    ``labels`` optionally names the integer values (``{1: "Off", 2: "On"}``).
    """

    kind = "discrete"

    def __init__(self, default=0, unit="1", description="", bounds=(None, None), name="",
                 labels=None, **kw):
        super().__init__(default, unit, description, bounds, name, **kw)
        object.__setattr__(self, "labels", dict(labels or {}))

    def with_default(self, default):
        d = replace(self, default=default)
        object.__setattr__(d, "labels", self.labels)
        return d

    def __hash__(self):
        return hash((self.name, self.unit, self.description))


class Input(Declaration):
    """A time-table input: a piecewise-linear function of time given by a table.

    Inside equations ``der(u)`` of an input is its slope on the current segment.
    The table is set on the component instance (``comp.set_table("u", t, y)``)
    or passed to ``simulate(..., inputs={"path.u": (t, y)})``.
    """

    kind = "input"


#: Energy roles a variable (an integrated energy [J]) can declare. The energy
#: balance is ``sum(supply) + sum(released) = sum(stored) + sum(loss) + sum(load)``,
#: each term the variable's change over the run:
#:
#: * ``supply``: energy brought in from outside (the LHV of the hydrogen reacted);
#: * ``released``: energy delivered by a storage (a battery's E*i integral);
#: * ``stored``: energy held in the system (kinetic energy of body and wheels);
#: * ``loss``: energy dissipated (converter, machine, battery, tyre slip, brakes);
#: * ``load``: work done on the surroundings (aerodynamic drag, rolling, grade).
ENERGY_ROLES = ("supply", "released", "stored", "loss", "load")

#: Bounds of a strictly positive parameter (a capacitance, a mass): lets the
#: causalisation divide by it, and makes a zero or negative value a typed error.
POSITIVE = (2.2250738585072014e-308, None)

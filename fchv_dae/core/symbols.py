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

    kind = "quantity"

    def __set_name__(self, owner, name):  # noqa: D401 - descriptor protocol
        object.__setattr__(self, "name", name)

    def __get__(self, obj, objtype=None):
        if obj is None:
            return self
        return obj._sym(self.name)

    def with_default(self, default) -> Declaration:
        """Copy of this declaration with another default value."""
        return type(self)(default, self.unit, self.description, self.bounds, self.name)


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


class Discrete(Declaration):
    """A piecewise-constant variable changed only at events (a mode, a switch).

    ``labels`` optionally names the integer values (``{1: "Start", ...}``).
    """

    kind = "discrete"

    def __init__(self, default=0, unit="1", description="", bounds=(None, None), name="",
                 labels=None):
        super().__init__(default, unit, description, bounds, name)
        object.__setattr__(self, "labels", dict(labels or {}))

    def with_default(self, default):
        return type(self)(default, self.unit, self.description, self.bounds, self.name,
                          self.labels)

    def __hash__(self):
        return hash((self.name, self.unit, self.description))


class Input(Declaration):
    """A time-table input: a piecewise-linear function of time given by a table.

    Inside equations ``der(u)`` of an input is its slope on the current segment.
    The table is set on the component instance (``comp.set_table("u", t, y)``)
    or passed to ``simulate(..., inputs={"path.u": (t, y)})``.
    """

    kind = "input"


#: Bounds of a strictly positive parameter (a capacitance, a mass): lets the
#: causalisation divide by it, and makes a zero or negative value a typed error.
POSITIVE = (2.2250738585072014e-308, None)

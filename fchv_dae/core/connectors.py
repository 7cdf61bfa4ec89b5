"""Connectors: one potential and one flow variable each (Modelica-style).

Connecting connectors makes their potentials equal and their flows sum to zero.
Flows are positive *into* the component that owns the connector.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from ..errors import ModelError


@dataclass(frozen=True)
class Potential:
    unit: str
    description: str


@dataclass(frozen=True)
class Flow:
    unit: str
    description: str


class Connector:
    """Base connector. Subclasses set ``potential`` and ``flow`` (name, unit, text)."""

    potential: tuple[str, str, str]
    flow: tuple[str, str, str]
    domain = "generic"

    def __init__(self, owner, name: str, unit: str | None = None):
        self._owner = owner
        self._name = name
        if unit is not None:
            if self.flow is not None:
                raise ModelError(f"{type(self).__name__} {name!r}: the units of a "
                                 f"{self.domain} connector are fixed ({self.potential[1]}, "
                                 f"{self.flow[1]}); unit= is for signals")
            self.potential = (self.potential[0], unit, self.potential[2])

    @property
    def path(self) -> str:
        p = self._owner.path
        return f"{p}.{self._name}" if p else self._name

    def __getattr__(self, item):
        if item.startswith("_"):
            raise AttributeError(item)
        if item == self.potential[0] or (self.flow is not None and item == self.flow[0]):
            return sp.Symbol(f"{self.path}.{item}")
        raise AttributeError(f"{type(self).__name__} has no variable {item!r}")

    @property
    def pot(self) -> sp.Symbol:
        """The potential variable's symbol."""
        return sp.Symbol(f"{self.path}.{self.potential[0]}")

    @property
    def flw(self) -> sp.Symbol:
        """The flow variable's symbol."""
        return sp.Symbol(f"{self.path}.{self.flow[0]}")

    def __repr__(self):
        return f"<{type(self).__name__} {self.path}>"


class Pin(Connector):
    """Electrical pin: potential ``v`` [V], current ``i`` [A] (into the component)."""

    potential = ("v", "V", "electric potential")
    flow = ("i", "A", "current into the component")
    domain = "electrical"


class Flange(Connector):
    """Rotational flange: angular velocity ``w`` [rad/s], torque ``tau`` [N*m]."""

    potential = ("w", "rad/s", "angular velocity")
    flow = ("tau", "N*m", "torque acting on the component")
    domain = "rotational"


class TFlange(Connector):
    """Translational flange: velocity ``v`` [m/s], force ``f`` [N]."""

    potential = ("v", "m/s", "velocity")
    flow = ("f", "N", "force acting on the component")
    domain = "translational"


def _delegate(op):
    def f(self, *args):
        return getattr(self.pot, op)(*args)
    f.__name__ = op
    return f


class RealSignal(Connector):
    """Causal-free signal connector: one potential ``u`` and no flow.

    Connecting signals only equates their values (Modelica RealInput/RealOutput).
    Its unit is given by the port (``Port(RealSignal, "speed", unit="m/s")``);
    without one it is unknown (``""``) and the unit check accepts any dimension
    for it (Modelica's ``unit=""``).
    """

    potential = ("u", "", "signal value")
    flow = None
    domain = "signal"
    #: "input" / "output" for a :class:`RealInput` / :class:`RealOutput` port,
    #: None for a plain (undirected) signal
    direction: str | None = None
    #: for a RealOutput on a declared variable: that variable's name
    of: str | None = None

    @property
    def pot(self) -> sp.Symbol:
        """The signal's symbol: ``path.u``; for a directional port the port's
        own path (the connector is the variable), or the variable it outputs."""
        if self.of is not None:
            p = self._owner.path
            return sp.Symbol(f"{p}.{self.of}" if p else self.of)
        if self.direction is not None:
            return sp.Symbol(self.path)
        return sp.Symbol(f"{self.path}.u")

    def __getattr__(self, item):
        if item == "u":
            return self.pot
        return super().__getattr__(item)

    # a directional signal is used in equations as the variable it is
    def _sympy_(self):
        return self.pot

    for _op in ("__add__", "__radd__", "__sub__", "__rsub__", "__mul__", "__rmul__",
                "__truediv__", "__rtruediv__", "__pow__", "__rpow__", "__neg__", "__pos__",
                "__abs__", "__lt__", "__le__", "__gt__", "__ge__"):
        locals()[_op] = _delegate(_op)
    del _op

    @property
    def flw(self):  # pragma: no cover - signals have no flow
        raise AttributeError("a RealSignal has no flow variable")


class Port:
    """Declares a connector of a component: ``p = Port(Pin)``; a signal takes its
    unit here: ``speed = Port(RealSignal, "vehicle speed", unit="m/s")``."""

    direction: str | None = None
    of: str | None = None

    def __init__(self, cls: type[Connector], description: str = "", unit: str | None = None):
        self.cls = cls
        self.description = description
        self.unit = unit
        self.name = ""
        if unit is not None:
            from .unit_memo import check

            check(unit, f"Port({cls.__name__}, {description!r})")

    def __set_name__(self, owner, name):
        self.name = name

    def __get__(self, obj, objtype=None):
        if obj is None:
            return self
        conns = obj.__dict__.setdefault("_connectors", {})
        if self.name not in conns:
            con = self.cls(obj, self.name, self.unit)
            if self.direction is not None:
                con.direction, con.of, con.description = self.direction, self.of, \
                    self.description
            conns[self.name] = con
        return conns[self.name]


class RealInput(Port):
    """A signal input where the connector is the variable (Modelica's RealInput):
    ``speed = RealInput("vehicle speed", unit="m/s")``, used in equations as
    ``self.speed`` (``self.speed.u`` is the same symbol, ``path.speed``).

    It connects to :class:`RealOutput` and plain :class:`RealSignal` ports.
    """

    direction = "input"

    def __init__(self, description: str = "", unit: str | None = None):
        super().__init__(RealSignal, description, unit)


class RealOutput(Port):
    """A signal output where the connector is the variable (Modelica's RealOutput).

    ``y = RealOutput("speed", unit="m/s")`` declares a new variable ``path.y``
    that the component's equations define (``Eq(self.y, ...)``);
    ``p_out = RealOutput("power", of="p_elec")`` makes the declared variable
    ``p_elec`` itself the connector (no copy equation; its unit is the
    variable's). At most one output drives a connection set.
    """

    direction = "output"

    def __init__(self, description: str = "", unit: str | None = None, of: str | None = None):
        super().__init__(RealSignal, description, unit)
        self.of = of

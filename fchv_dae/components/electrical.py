"""Basic electrical library: the test bed of the modelling core.

Sign convention (Modelica): a pin's current is positive *into* the component;
for a :class:`OnePort`, ``v = p.v - n.v`` and ``i`` flows from ``p`` through
the component to ``n``.
"""

from __future__ import annotations

import sympy as sp

from ..core import POSITIVE, Component, Discrete, Parameter, Pin, Port, Variable, When, der


class TwoPin(Component):
    """Two pins and the voltage between them (no current relation).

    Connectors: p, n (Pin). Variables: v [V] = p.v - n.v.
    """

    p = Port(Pin, "positive pin")
    n = Port(Pin, "negative pin")
    v = Variable(0.0, "V", "voltage drop p - n")

    def equations(self):
        return [sp.Eq(self.v, self.p.v - self.n.v)]


class OnePort(TwoPin):
    """Two-terminal element: the current entering p leaves by n.

    Connectors: p, n (Pin). Variables: v [V] = p.v - n.v, i [A] from p to n.
    """

    i = Variable(0.0, "A", "current from p to n through the element")

    def equations(self):
        return super().equations() + [
            sp.Eq(0, self.p.i + self.n.i),
            sp.Eq(self.i, self.p.i),
        ]


class GeneratorPort(TwoPin):
    """Two-terminal source in generator convention: i [A] is the current
    delivered out of p (``i = -p.i``), into the circuit and back by n."""

    i = Variable(0.0, "A", "current delivered out of p")

    def equations(self):
        return [sp.Eq(self.p.i + self.n.i, 0), sp.Eq(self.i, -self.p.i)] + super().equations()


class Ground(Component):
    """Reference potential: p.v = 0. Connectors: p (Pin)."""

    p = Port(Pin, "ground pin")

    def equations(self):
        return [sp.Eq(self.p.v, 0)]


class Resistor(OnePort):
    """Ohmic resistor: v = R*i. Parameters: R [ohm]."""

    R = Parameter(1.0, "ohm", "resistance", bounds=(0.0, None))

    def equations(self):
        return super().equations() + [sp.Eq(self.v, self.R * self.i)]


class Capacitor(OnePort):
    """Ideal capacitor: C dv/dt = i. States: v [V]. Parameters: C [F], v0 [V]."""

    C = Parameter(1.0, "F", "capacitance", bounds=POSITIVE)
    v0 = Parameter(0.0, "V", "initial voltage")
    v = Variable("v0", "V", "voltage drop p - n")

    def equations(self):
        return super().equations() + [sp.Eq(self.C * der(self.v), self.i)]


class Inductor(OnePort):
    """Ideal inductor: L di/dt = v. States: i [A]. Parameters: L [H], i0 [A]."""

    L = Parameter(1.0, "H", "inductance", bounds=POSITIVE)
    i0 = Parameter(0.0, "A", "initial current")
    i = Variable("i0", "A", "current from p to n")

    def equations(self):
        return super().equations() + [sp.Eq(self.L * der(self.i), self.v)]


class ConstantVoltage(OnePort):
    """Ideal voltage source: v = V. Parameters: V [V]."""

    V = Parameter(1.0, "V", "source voltage")

    def equations(self):
        return super().equations() + [sp.Eq(self.v, self.V)]


class ConstantCurrent(OnePort):
    """Ideal current source: i = I (from p to n inside). Parameters: I [A]."""

    I = Parameter(1.0, "A", "source current")  # noqa: E741 - the customary name

    def equations(self):
        return super().equations() + [sp.Eq(self.i, self.I)]


class VoltageSensor(Component):
    """Ideal voltmeter: no current, ``v = p.v - n.v``. Connectors: p, n."""

    p = Port(Pin, "positive pin")
    n = Port(Pin, "negative pin")
    v = Variable(0.0, "V", "measured voltage")

    def equations(self):
        return [sp.Eq(self.p.i, 0), sp.Eq(self.n.i, 0), sp.Eq(self.v, self.p.v - self.n.v)]


class HysteresisSwitch(OnePort):
    """Ideal switch opened and closed by a hysteresis on a sensed voltage.

    Connectors: p, n (switched path), sp, sn (sensing pins, no current).
    Discrete: closed (0/1). Parameters: v_high [V] (opens when the sensed
    voltage rises above it), v_low [V] (closes when it falls below it),
    R_on [ohm] on-resistance. Open: i = 0; closed: v = R_on*i.
    """

    s_p = Port(Pin, "sensing pin +")
    s_n = Port(Pin, "sensing pin -")
    v_high = Parameter(6.0, "V", "sensed voltage above which the switch opens")
    v_low = Parameter(4.0, "V", "sensed voltage below which the switch closes")
    R_on = Parameter(0.0, "ohm", "on-resistance", bounds=(0.0, None))
    r_scale = Parameter(1.0, "ohm", "scale of the open-state equation r_scale*i = 0 "
                        "(choice: 1 ohm)", bounds=POSITIVE)
    closed = Discrete(1, "1", "switch state (1 closed, 0 open)", labels={0: "open", 1: "closed"})
    v_sense = Variable(0.0, "V", "sensed voltage")

    def equations(self):
        c = self.closed
        return super().equations() + [
            sp.Eq(self.s_p.i, 0),
            sp.Eq(self.s_n.i, 0),
            sp.Eq(self.v_sense, self.s_p.v - self.s_n.v),
            sp.Eq(0, c * (self.v - self.R_on * self.i) + (1 - c) * self.r_scale * self.i),
        ]

    def events(self):
        s = self.closed
        return [
            When("opens: v_sense>v_high", self.v_sense - self.v_high, +1, {s: 0},
                 condition=sp.Eq(s, 1)),
            When("closes: v_sense<v_low", self.v_sense - self.v_low, -1, {s: 1},
                 condition=sp.Eq(s, 0)),
        ]


"""Small test-bench components used to drive the powertrain components.

Each one imposes a single quantity by an equation, so the component under test
sees an ideal source (a signal value, a shaft speed, a shaft torque, a
tabulated current).
"""

from __future__ import annotations

import sympy as sp

from fchv_dae.components.electrical import OnePort
from fchv_dae.core import Component, Flange, Input, Parameter, Port, RealSignal, Variable, der


class SignalSource(Component):
    """Constant signal: ``y.u = level``."""

    y = Port(RealSignal, "output signal")
    level = Parameter(0.0, "1", "signal value (not `value`: that is Component.value())")

    def equations(self):
        return [sp.Eq(self.y.u, self.level)]


class SpeedSource(Component):
    """Prescribed shaft speed: ``flange.w = w0`` (supplies whatever torque is needed)."""

    flange = Port(Flange, "driven shaft")
    w0 = Parameter(0.0, "rad/s", "imposed angular velocity")

    def equations(self):
        return [sp.Eq(self.flange.w, self.w0)]


class TorqueSource(Component):
    """Prescribed torque acting on this component's flange: ``flange.tau = tau0``.

    ``tau0 = 0`` is a free shaft end (nothing drives or brakes the shaft).
    """

    flange = Port(Flange, "shaft")
    tau0 = Parameter(0.0, "N*m", "torque acting on this component")

    def equations(self):
        return [sp.Eq(self.flange.tau, self.tau0)]


class TableCurrent(OnePort):
    """Current source following a piecewise-linear time table: ``i = i_set(t)``."""

    i_set = Input(unit="A", description="current from p to n")

    def equations(self):
        return super().equations() + [sp.Eq(self.i, self.i_set)]


class Clock(Component):
    """A single state ``der(elapsed) = 1``.

    The backend refuses a model without a differential state; purely algebraic
    benches (a gear between ideal sources) carry this clock to be integrable.
    """

    elapsed = Variable(0.0, "s", "time since the start")

    def equations(self):
        return [sp.Eq(der(self.elapsed), 1)]

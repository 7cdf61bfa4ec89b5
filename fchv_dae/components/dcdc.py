"""Average-value DC/DC converters on the DC bus (paper Table 1, sec. 2.6).

The FC converter is a one-way,
power-controlled boost that delivers the commanded power to the bus; the
battery converter is two-way and regulates the bus voltage (500 V). Each has
an efficiency (0.95, choice) whose loss is an output and an integrated energy.

Connectors: lp, ln (low side Pin), hp, hn (high side Pin); the FC converter
also has the signal input p_ref [W] (RealInput: power asked of the stack).
Low-side current flows into lp; high-side current flows out of hp.
"""

from __future__ import annotations

import sympy as sp

from ..core import (
    Component,
    Parameter,
    Pin,
    Port,
    RealInput,
    Variable,
    der,
)


class _TwoSided(Component):
    lp = Port(Pin, "low side +")
    ln = Port(Pin, "low side -")
    hp = Port(Pin, "high side +")
    hn = Port(Pin, "high side -")
    eta = Parameter(0.95, "1", "conversion efficiency (choice: the paper gives none)",
                    bounds=(0.01, 1.0))

    v_low = Variable(200.0, "V", "low-side voltage")
    i_low = Variable(0.0, "A", "low-side current (into the converter)")
    v_high = Variable(500.0, "V", "high-side voltage")
    # nominal: choice, the order of a converter's bus current on the packaged cycles
    # (RMS 7-17 A), the scale of its absolute tolerance (as the battery's current)
    i_high = Variable(0.0, "A", "high-side current (out of the converter, into the bus)",
                      nominal=20.0)
    p_low = Variable(0.0, "W", "low-side power (into the converter)")
    p_high = Variable(0.0, "W", "high-side power (out to the bus)")
    p_loss = Variable(0.0, "W", "conversion loss p_low - p_high")
    e_loss = Variable(0.0, "J", "conversion loss energy", energy="loss")

    def equations(self):
        return [
            sp.Eq(self.lp.i + self.ln.i, 0),
            sp.Eq(self.hp.i + self.hn.i, 0),
            sp.Eq(self.i_low, self.lp.i),
            sp.Eq(self.i_high, -self.hp.i),
            sp.Eq(self.v_low, self.lp.v - self.ln.v),
            sp.Eq(self.v_high, self.hp.v - self.hn.v),
            sp.Eq(self.p_low, self.v_low * self.i_low),
            sp.Eq(self.p_high, self.v_high * self.i_high),
            sp.Eq(self.p_loss, self.p_low - self.p_high),
            sp.Eq(der(self.e_loss), self.p_loss),
        ]


class UnidirectionalConverter(_TwoSided):
    """One-way power-controlled converter (fuel cell): it draws the power the HCU
    asks of the stack, ``p_low = max(p_ref, 0)``, and delivers ``p_high = eta*p_low``
    to the bus. The stack never sees a negative current."""

    p_ref = RealInput("power asked of the stack", unit="W")

    def equations(self):
        return super().equations() + [
            sp.Eq(self.p_low, sp.Max(self.p_ref, 0)),
            sp.Eq(self.p_high, self.eta * self.p_low),
        ]


class BidirectionalConverter(_TwoSided):
    """Two-way bus-regulating converter (battery): v_high = v_bus.

    Losses in both directions: p_low = p_high/eta when discharging into the bus,
    p_low = p_high*eta when charging; the two are blended by
    ``s = (1 + tanh(p_high/p_smooth))/2`` over a band of ``p_smooth`` (50 W,
    choice) so the DAE stays smooth through zero power. The loss
    ``p_low - p_high`` is >= 0 in both directions.
    """

    v_bus = Parameter(500.0, "V", "regulated DC bus voltage (paper Table 1)", bounds=(10.0, 2000.0))
    p_smooth = Parameter(50.0, "W", "width of the direction blend (choice)", bounds=(1e-3, 1e4))

    def equations(self):
        s = (1 + sp.tanh(self.p_high / self.p_smooth)) / 2
        return super().equations() + [
            sp.Eq(self.v_high, self.v_bus),
            sp.Eq(self.p_low, self.p_high * (s / self.eta + (1 - s) * self.eta)),
        ]

"""A step that crosses the point where the current mode's equations lose their
solution is retried shorter, so the mode switch before it is found."""

import numpy as np
import pytest
import sympy as sp

from fchv_dae.components.electrical import ConstantVoltage, Ground, OnePort, Resistor
from fchv_dae.core import Discrete, Input, System, Variable, When, compile_model, der


class PowerLoad(OnePort):
    """Constant-power load v*i = on*p_ref, switched off when p_ref exceeds 20 W."""

    v = Variable(10.0, "V", "voltage drop p - n (start: the no-load voltage)")
    p_ref = Input(unit="W", description="power asked")
    on = Discrete(1, "1", "load connected")
    e = Variable(0.0, "J", "energy taken")

    def equations(self):
        return super().equations() + [sp.Eq(self.v * self.i, self.on * self.p_ref),
                                      sp.Eq(der(self.e), self.v * self.i)]

    def events(self):
        return [When("load off: p_ref>20", self.p_ref - 20.0, +1, {self.on: 0})]


def power_circuit(load=None, p_ref=(1.0, 31.0)):
    """A power load behind 10 V and 1 ohm, asked ``p_ref`` ramping over [0, 1] s
    (without a table when ``p_ref`` is None)."""
    s = System("s", src=ConstantVoltage(V=10.0), r=Resistor(R=1.0),
               load=load if load is not None else PowerLoad(), gnd=Ground())
    s.connect(s.src.p, s.r.p)
    s.connect(s.r.n, s.load.p)
    s.connect(s.load.n, s.src.n, s.gnd.p)
    if p_ref is not None:
        s.load.set_table("p_ref", [0.0, 1.0], list(p_ref))
    return s


def test_switch_found_before_the_fold():
    # 10 V behind 1 ohm delivers at most E^2/(4R) = 25 W: v*i = P has no root
    # beyond t = 24/30 s, and the 1-s step [0, 1] s would cross it
    ds = compile_model(power_circuit()).simulate(np.array([0.0, 1.0]))
    (te,) = ds["event_time"].values
    assert te == pytest.approx(19.0 / 30.0, abs=1e-8)  # p_ref = 20 W at t = 19/30 s
    assert abs(float(ds["load.i"][-1])) < 1e-12
    # energy taken until the switch: integral of 1 + 30 t over [0, 19/30]
    assert float(ds["load.e"][-1]) == pytest.approx(19 / 30 + 15 * (19 / 30) ** 2, rel=1e-6)

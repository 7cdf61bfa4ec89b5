"""Directional signals: RealInput / RealOutput, where the connector is the variable."""

import numpy as np
import pytest
import sympy as sp

from fchv_dae.core import (
    Component,
    Port,
    RealInput,
    RealOutput,
    RealSignal,
    System,
    Variable,
    compile_model,
    der,
    flatten,
)
from fchv_dae.errors import ConnectorError, ModelError, UnitError


class Clock(Component):
    """y = t, as a state with an output on it (no copy equation)."""

    t = Variable(0.0, "s", "elapsed time")
    y = RealOutput("elapsed time", of="t")

    def equations(self):
        return [sp.Eq(der(self.t), 1)]


class Gain(Component):
    """y = k*u - |u| + max(u, 1 s), written on the connectors themselves."""

    u = RealInput("input", unit="s")
    y = RealOutput("output", unit="s")

    def equations(self):
        return [sp.Eq(self.y, 3 * self.u - abs(self.u) + sp.Max(self.u, 0) / 2
                      + sp.Piecewise((0, self.u >= 100), (0, True)))]


class Sink(Component):
    """A component with an old-style undirected signal port."""

    u = Port(RealSignal, "value", unit="s")
    x = Variable(0.0, "s", "copy")

    def equations(self):
        return [sp.Eq(self.x, self.u.u)]


def test_output_on_a_variable_needs_no_copy_equation():
    s = System("s", clk=Clock(), g=Gain(), sink=Sink())
    s.connect(s.clk.y, s.g.u)
    s.connect(s.g.y, s.sink.u)  # RealOutput -> plain RealSignal
    flat = flatten(s)
    # the connector is the variable: clk.t itself, g.u and g.y (no ".u" variables)
    assert "clk.y" not in flat.info and "clk.y.u" not in flat.info
    assert flat.info["g.u"].unit == "s" and flat.info["g.y"].kind in ("algebraic", "alias")
    # equations: der(t) = 1, the gain, the sink's copy, two connections
    assert len(flat.original_equations) == 5
    ds = compile_model(s).simulate(np.linspace(0, 2, 5))
    t = ds.time.values
    np.testing.assert_allclose(ds["sink.x"].values, 2.5 * t, atol=1e-9)
    assert s.g.u.u == sp.Symbol("g.u") == sp.sympify(s.g.u)


def test_two_outputs_on_one_signal_are_refused():
    s = System("s", a=Clock(), b=Clock(), g=Gain(), sink=Sink())
    s.connect(s.a.y, s.b.y, s.g.u)
    s.connect(s.g.y, s.sink.u)
    with pytest.raises(ConnectorError, match="outputs a.y, b.y all drive one signal"):
        flatten(s)


def test_output_of_must_name_a_variable():
    class Bad(Component):
        y = RealOutput("output", of="nothing")

    s = System("s", b=Bad(), sink=Sink())
    s.connect(s.b.y, s.sink.u)
    with pytest.raises(ModelError, match="outputs 'nothing', which is not a Variable"):
        flatten(s)


def test_signal_units_are_checked_across_connections():
    class Watts(Component):
        u = RealInput("power", unit="W")
        x = Variable(0.0, "W", "copy")

        def equations(self):
            return [sp.Eq(self.x, self.u)]

    s = System("s", clk=Clock(), w=Watts())
    s.connect(s.clk.y, s.w.u)
    with pytest.raises(UnitError, match=r"connect\(clk.y, w.u\).*\[W\].*\[s\]"):
        flatten(s)

"""Units: pint parsing at declaration, dimensional check of every flattened equation."""

import pytest
import sympy as sp

from fchv_dae.components.electrical import Capacitor, ConstantVoltage, Ground, OnePort, Resistor
from fchv_dae.core import (
    Component,
    Input,
    Parameter,
    Port,
    RealSignal,
    System,
    Variable,
    der,
    flatten,
)
from fchv_dae.core.units import check_equation
from fchv_dae.errors import UnitError


def test_unparsable_unit_fails_at_declaration():
    with pytest.raises(UnitError, match="'power asked' is not a unit.*by keyword"):
        class Load(Component):  # noqa: F841 - the class body is the test
            p_ref = Input("W", "power asked")
    with pytest.raises(UnitError, match="'furlongs per fortnite'"):
        Parameter(1.0, "furlongs per fortnite", "speed")
    with pytest.raises(UnitError, match="'Vx'"):
        Port(RealSignal, "speed", unit="Vx")
    # what pint reads is accepted, with "1" and "" (unknown) as special cases
    for u in ("W", "N*m", "kg/m^3", "(km/h)/(m/s)", "1", "", "rad/s", "A*h"):
        Parameter(1.0, u, "ok")


def _rc(r):
    s = System("s", src=ConstantVoltage(V=1.0), r=r, c=Capacitor(), gnd=Ground())
    s.connect(s.src.p, s.r.p)
    s.connect(s.r.n, s.c.p)
    s.connect(s.c.n, s.src.n, s.gnd.p)
    return s


class _VoltsEqualOhms(Resistor):
    def equations(self):
        return super().equations()[:-1] + [sp.Eq(self.v, self.R)]


def test_mismatch_names_equation_component_and_both_units():
    with pytest.raises(UnitError) as ei:
        flatten(_rc(_VoltsEqualOhms()))
    msg = str(ei.value)
    assert "equation r.v = r.R [r]" in msg
    assert "[V]" in msg and "[Ω]" in msg
    # the check can be switched off (for a model under construction)
    flatten(_rc(_VoltsEqualOhms()), check_units=False)


class _BadInductor(OnePort):
    L = Parameter(1.0, "H", "inductance")
    i = Variable(0.0, "A", "current")

    def equations(self):
        return super().equations() + [sp.Eq(self.L * der(self.i), self.i)]  # H*A/s is V


def test_derivatives_carry_per_second():
    with pytest.raises(UnitError,
                       match=r"der\(r.i\)\*r.L is \[A \* H / s\] but right side r.i is \[A\]"):
        flatten(_rc(_BadInductor()))


@pytest.mark.parametrize("expr, match", [
    (sp.exp(sp.Symbol("v")), "exp needs a dimensionless argument, v is"),
    (sp.tanh(sp.Symbol("v") / sp.Symbol("R")), "tanh needs a dimensionless argument"),
    (sp.Max(sp.Symbol("v"), sp.Symbol("i")), "Max arguments differ"),
    (sp.Piecewise((sp.Symbol("v"), sp.Symbol("i") > 0), (sp.Symbol("i"), True)),
     "Piecewise branches differ"),
    (sp.Piecewise((sp.Symbol("v"), sp.Symbol("i") > sp.Symbol("v")), (sp.Symbol("y"), True)),
     "the sides of i > v differ"),
    (sp.Symbol("v") + sp.Symbol("i"), "terms of a sum differ"),
    (sp.Symbol("v") ** sp.Symbol("v"), "a power with a symbolic exponent"),
])
def test_expression_rules(expr, match):
    units = {"v": "V", "i": "A", "R": "ohm", "y": "V"}
    with pytest.raises(UnitError, match=match):
        check_equation(sp.Symbol("y"), expr, units, "demo")


def test_consistent_expressions_pass():
    units = {"v": "V", "i": "A", "R": "ohm", "p": "W", "t": "s", "w": "rad/s", "x": "1",
             "s": "", "kmh": "(km/h)/(m/s)", "slope": "h/km", "spd": "m/s"}
    S = sp.Symbol
    check_equation(S("p"), S("v") * S("i"), units, "demo")
    check_equation(S("v"), sp.sqrt(S("p") * S("R")), units, "demo")
    check_equation(S("x"), 1 - S("slope") * S("kmh") * S("spd"), units, "demo")
    check_equation(S("v"), sp.Max(S("R") * S("i"), 0), units, "demo")  # 0 fits any unit
    check_equation(S("x"), sp.sin(S("w") * S("t")), units, "demo")  # rad is dimensionless
    check_equation(S("p"), S("s") * S("v"), units, "demo")  # unknown unit fits any
    check_equation(S("x"), sp.Piecewise((S("x"), S("v") >= 0), (0, True)), units, "demo")


class _Src(Component):
    y = Port(RealSignal, "speed", unit="m/s")

    def equations(self):
        return [sp.Eq(self.y.u, 1.0)]


class _Sink(Component):
    u = Port(RealSignal, "power", unit="W")
    x = Variable(0.0, "W", "copy")

    def equations(self):
        return [sp.Eq(self.x, self.u.u)]


def test_connected_signals_must_agree():
    s = System("s", a=_Src(), b=_Sink())
    s.connect(s.a.y, s.b.u)
    with pytest.raises(UnitError, match=r"connect\(a.y, b.u\).*\[W\].*\[m / s\]"):
        flatten(s)


def test_paper_vehicle_is_dimensionally_consistent():
    import fchv_dae as fd

    for tyres in ("slip", "rigid"):
        flatten(fd.vehicles.paper_fchv(tyres=tyres))  # check_units=True: no exemption


@pytest.mark.parametrize("controller", ["hcu", "ecms", "fc_alone"])
def test_paper_vehicle_declares_every_unit(controller):
    import fchv_dae as fd

    flat = flatten(fd.vehicles.paper_fchv(controller=controller))
    unknown = sorted(n for n, v in flat.info.items() if v.unit == "")
    assert not unknown, unknown


def test_inspect_lists_undeclared_units():
    from fchv_dae.inspect import Report

    class Loose(Component):
        u = Port(RealSignal, "a signal without a unit")
        x = Variable(0.0, "1", "copy")

        def equations(self):
            return [sp.Eq(self.x, self.u.u)]

    s = System("s", a=_Src(), b=Loose())
    s.connect(s.a.y, s.b.u)
    txt = Report(flatten(s)).structure_text()
    assert "unit not declared (dimension not checked): b.u.u" in txt


def test_start_value_parameter_must_match_the_variable():
    class Cap(Capacitor):
        i0 = Parameter(0.0, "A", "a current")
        v = Variable("i0", "V", "voltage drop p - n")  # start from a current: wrong

    with pytest.raises(UnitError, match=r"start value of c.v.*\[V\].*\[A\]"):
        flatten(_rc_with_cap(Cap()))


def _rc_with_cap(cap):
    s = System("s", src=ConstantVoltage(V=1.0), r=Resistor(), c=cap, gnd=Ground())
    s.connect(s.src.p, s.r.p)
    s.connect(s.r.n, s.c.p)
    s.connect(s.c.n, s.src.n, s.gnd.p)
    return s

"""Inspection of equations: the flattened Battery equations keep the component's own."""

import sympy as sp

from fchv_dae.components.battery import Battery
from fchv_dae.components.electrical import ConstantCurrent, Ground
from fchv_dae.core import System, der, flatten


def bench():
    s = System("b", battery=Battery(soc0=1.0), load=ConstantCurrent(I=1.3), gnd=Ground())
    s.connect(s.battery.p, s.load.p)
    s.connect(s.battery.n, s.load.n, s.gnd.p)
    return s


def test_battery_E_equation_latex_in_flat_system():
    s = bench()
    flat = flatten(s)
    b = s.battery
    e_eq = next(eq for eq in b.equations() if eq.lhs == b.e)
    # the component's own expression for E, as sympy typesets it
    assert e_eq.rhs == b.E0 - b.K * b.Q / (b.Q - b.it) + b.A * sp.exp(-b.B * b.it)
    expected = f"{sp.latex(e_eq.lhs)} = {sp.latex(e_eq.rhs)}"
    latexes = [fe.latex() for fe in flat.original_equations]
    assert expected in latexes
    fe = flat.original_equations[latexes.index(expected)]
    assert fe.origin.startswith("battery")
    assert sp.simplify(fe.residual - (e_eq.lhs - e_eq.rhs)) == 0


def _latex(eq):
    return f"{sp.latex(eq.lhs)} = {sp.latex(eq.rhs)}"


def test_every_algebraic_battery_equation_survives_flattening():
    s = bench()
    flat = flatten(s)
    flat_latex = {fe.latex() for fe in flat.original_equations if fe.origin.startswith("battery")}
    algebraic = [eq for eq in s.battery.equations() if not eq.has(der)]
    assert len(algebraic) == 12
    for eq in algebraic:
        assert _latex(eq) in flat_latex


def test_battery_derivative_equations_latex_in_flat_system():
    s = bench()
    flat = flatten(s)
    flat_latex = {fe.latex() for fe in flat.original_equations if fe.origin.startswith("battery")}
    differential = [eq for eq in s.battery.equations() if eq.has(der)]
    assert len(differential) == 3  # it, e_chem, e_loss
    for eq in differential:
        assert _latex(eq) in flat_latex
    # and it typesets as a derivative, with balanced braces
    one = _latex(differential[1])
    assert r"\frac{\mathrm{d} battery.e_{chem}}{\mathrm{d} t}" in one
    assert one.count("{") == one.count("}")

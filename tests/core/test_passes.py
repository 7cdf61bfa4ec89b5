"""The flattening passes, each on its own small system."""

import pytest
import sympy as sp

from fchv_dae.components.electrical import Capacitor, ConstantVoltage, Ground, Resistor
from fchv_dae.core import Flange, Port, System
from fchv_dae.core.flatten import (
    FlatEquation,
    VarInfo,
    collect,
    connection_equations,
    connection_sets,
    derived_parameters,
    detect_states,
    eliminate_aliases,
    flatten,
    start_values,
    structure,
)
from fchv_dae.errors import ConnectorError, HigherIndexError, ModelError

from .conftest import rc_circuit

S = sp.Symbol


def test_collect_names_declarations_connectors_and_equations():
    c = collect(rc_circuit())
    assert c.params["r.R"] == 100.0 and c.info["r.R"].kind == "parameter"
    assert c.info["c.v"].kind == "algebraic" and c.start_raw["c.v"] == ("v0", "c")
    assert set(c.connectors) == {"src.p", "src.n", "r.p", "r.n", "c.p", "c.n", "gnd.p"}
    assert c.info["r.p.i"].unit == "A"  # connector variables are declared too
    # Resistor: 3 OnePort equations + Ohm's law
    assert sum(e.origin == "r" for e in c.equations) == 4


def test_connection_sets_and_equations():
    c = collect(rc_circuit())
    sets = connection_sets(c.comps, c.connectors)
    assert sorted(map(tuple, sets)) == [("c.n", "gnd.p", "src.n"), ("c.p", "r.n"),
                                        ("r.p", "src.p")]
    eqs = connection_equations(sets, c.connectors)
    texts = {e.text() for e in eqs}
    assert "gnd.p.v = c.n.v" in texts and "src.n.v = c.n.v" in texts
    assert "c.n.i + gnd.p.i + src.n.i = 0" in texts
    assert len(eqs) == 2 + 1 + 1 + 1 + 1 + 1  # potentials: 2+1+1, flows: one per set


def test_connection_sets_reject_unconnected_and_mixed():
    s = System("s", r=Resistor(), gnd=Ground())
    s.connect(s.r.p, s.gnd.p)
    c = collect(s)
    with pytest.raises(ConnectorError, match="unconnected connector.*r.n"):
        connection_sets(c.comps, c.connectors)

    class Shaft(Resistor):
        f = Port(Flange, "a shaft")

    s = System("s", a=Shaft(), b=Shaft(), gnd=Ground())
    s.connect(s.a.p, s.a.n, s.b.p, s.b.n, s.gnd.p)
    s.connect(s.a.f, s.b.f)
    s._connections.append((s.a.f, s.gnd.p))  # bypasses connect()'s own kind check
    c = collect(s)
    with pytest.raises(ConnectorError, match="mixes connector kinds"):
        connection_sets(c.comps, c.connectors)


def test_detect_states_replaces_der():
    from fchv_dae.core import der

    info = {"x": VarInfo("x", "algebraic"), "y": VarInfo("y", "algebraic")}
    eqs = [FlatEquation(der(S("x")), -S("x") + S("y"), "m"),
           FlatEquation(S("y"), sp.Integer(1), "m")]
    states, out = detect_states(eqs, info, {})
    assert states == ["x"] and info["x"].kind == "state" and info["y"].kind == "algebraic"
    assert out[0].lhs == S("der(x)")
    with pytest.raises(ModelError, match="der\\(p\\) in m: p is not a variable"):
        detect_states([FlatEquation(der(S("p")), sp.Integer(0), "m")],
                      {"p": VarInfo("p", "parameter")}, {})


def test_eliminate_aliases():
    info = {n: VarInfo(n, "algebraic") for n in ("a", "b", "c", "d", "e")}
    info["x"] = VarInfo("x", "state")
    eqs = [FlatEquation(S("a"), S("b"), "m"),           # a = b
           FlatEquation(S("c"), -S("a"), "m"),          # c = -a
           FlatEquation(S("d"), sp.Float(2.0), "m"),              # d = 2
           FlatEquation(S("b"), S("x"), "m"),           # b = x: the state is kept
           FlatEquation(S("a"), S("x"), "m"),           # repeats a = x: redundant
           FlatEquation(S("e"), S("a") * S("d") + S("c") ** 2, "m")]
    aliases, kept, redundant = eliminate_aliases(eqs, info)
    assert aliases["a"] == S("x") and aliases["b"] == S("x") and aliases["c"] == -S("x")
    assert aliases["d"] == 2.0 and "x" not in aliases
    assert [e.residual for e in kept] == [S("e") - 2.0 * S("x") - S("x") ** 2]
    assert [e.text() for e in redundant] == ["a = x"]
    # two states tied together stay an equation (a constraint, for the index reduction)
    info2 = {"x": VarInfo("x", "state"), "y": VarInfo("y", "state")}
    aliases, kept, _ = eliminate_aliases([FlatEquation(S("x"), S("y"), "m")], info2)
    assert not aliases and len(kept) == 1


def test_derived_parameters_and_start_values():
    s = rc_circuit()
    s.bind(s.c.v0, s.src.V)
    c = collect(s)
    derived, sub = derived_parameters(c.comps, c.params, c.info)
    assert derived == {"c.v0": S("src.V")} and "c.v0" not in c.params
    start, guess = start_values(["c.v", "r.i"], c.start_raw, c.params, derived, sub)
    assert start["c.v"] == S("src.V") and guess["c.v"] == 10.0
    assert float(start["r.i"]) == 0.0 and guess["r.i"] == 0.0


def test_structure_pass_reduces_or_raises():
    s = System("s", src=ConstantVoltage(V=1.0), r=Resistor(), c1=Capacitor(),
               c2=Capacitor(), gnd=Ground())
    s.connect(s.src.p, s.r.p)
    s.connect(s.r.n, s.c1.p, s.c2.p)
    s.connect(s.src.n, s.c1.n, s.c2.n, s.gnd.p)
    flat = flatten(s, check=False, index_reduction=False)
    assert flat.structure.index == 2
    with pytest.raises(HigherIndexError):
        structure(flat, check=True, index_reduction=False)
    red = structure(flat, check=True, index_reduction=True)
    assert red.structure.index == 1 and red.structure.reduction.original_index == 2
    assert len(red.equations) == len(flat.equations) + 1

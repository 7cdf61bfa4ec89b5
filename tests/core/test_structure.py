"""Flattening and structural diagnostics."""

import numpy as np
import pytest
import sympy as sp

from fchv_dae.components.electrical import Capacitor, ConstantVoltage, Ground, OnePort, Resistor
from fchv_dae.core import Constant, Parameter, System, Variable, compile_model, der, flatten
from fchv_dae.errors import (
    ConnectorError,
    HigherIndexError,
    OverdeterminedError,
    ParameterError,
    SingularError,
    UnderdeterminedError,
)


def test_flat_names_and_counts(rc):
    flat = flatten(rc)
    assert flat.states == ["c.v"]
    assert "r.i" in flat.algebraics or "r.i" in flat.aliases
    c = flat.counts()
    # square: one equation per unknown (der(c.v) plus algebraics)
    assert c["equations"] == c["states"] + c["algebraics"]
    assert flat.structure.index == 1
    assert flat.aliases["gnd.p.v"] == 0
    # potentials of one connection set are aliases of one representative
    rep = flat.aliases.get("r.n.v")
    assert rep in (sp.Symbol("c.p.v"), sp.Symbol("c.v")) or "r.n.v" not in flat.aliases


def test_unconnected_pin_is_named():
    s = System("s", src=ConstantVoltage(V=1.0), r=Resistor(), gnd=Ground())
    s.connect(s.src.p, s.r.p)
    s.connect(s.src.n, s.gnd.p)
    with pytest.raises(ConnectorError, match=r"r\.n"):
        flatten(s)


def test_missing_ground_is_underdetermined():
    s = System("s", src=ConstantVoltage(V=1.0), r=Resistor(), c=Capacitor())
    s.connect(s.src.p, s.r.p)
    s.connect(s.r.n, s.c.p)
    s.connect(s.c.n, s.src.n)
    with pytest.raises(UnderdeterminedError, match="Ground is missing") as ei:
        flatten(s)
    assert ei.value.variables


def test_two_sources_fixing_one_potential_is_singular():
    s = System("s", a=ConstantVoltage(V=10.0), b=ConstantVoltage(V=5.0), r=Resistor(),
               gnd=Ground())
    s.connect(s.a.p, s.b.p, s.r.p)
    s.connect(s.a.n, s.b.n, s.r.n, s.gnd.p)
    with pytest.raises(SingularError, match="two sources") as ei:
        flatten(s)
    assert any("a.V" in e for e in ei.value.equations)
    assert any("b.V" in e for e in ei.value.equations)


class _OverResistor(Resistor):
    """A resistor that also (wrongly) fixes its current: one equation too many."""

    def equations(self):
        return super().equations() + [sp.Eq(self.i, 1.0 + 0 * self.R)]


class _UnderResistor(Resistor):
    """A resistor that forgot Ohm's law: one equation too few."""

    def equations(self):
        return super().equations()[:-1]


def _circuit(r):
    s = System("s", src=ConstantVoltage(V=1.0), r=r, c=Capacitor(), gnd=Ground())
    s.connect(s.src.p, s.r.p)
    s.connect(s.r.n, s.c.p)
    s.connect(s.c.n, s.src.n, s.gnd.p)
    return s


def test_overdetermined_names_the_competing_equations():
    with pytest.raises(OverdeterminedError, match="over-determined") as ei:
        flatten(_circuit(_OverResistor()))
    assert any("r.R" in e or "r" in e for e in ei.value.equations)


def test_underdetermined_names_the_free_variables():
    with pytest.raises(UnderdeterminedError, match="under-determined") as ei:
        flatten(_circuit(_UnderResistor()))
    assert ei.value.variables


def test_two_capacitors_in_parallel_is_higher_index():
    s = System("s", src=ConstantVoltage(V=1.0), r=Resistor(), c1=Capacitor(), c2=Capacitor(),
               gnd=Ground())
    s.connect(s.src.p, s.r.p)
    s.connect(s.r.n, s.c1.p, s.c2.p)
    s.connect(s.src.n, s.c1.n, s.c2.n, s.gnd.p)
    with pytest.raises(HigherIndexError, match="index 2") as ei:
        flatten(s, index_reduction=False)
    assert set(ei.value.variables) == {"c1.v", "c2.v"}
    flat = flatten(s, check=False, index_reduction=False)
    assert flat.structure.index == 2
    assert flat.structure.differentiate  # Pantelides names the constraint to differentiate


def test_unknown_parameter_and_bad_value(rc):
    with pytest.raises(ParameterError, match="has no parameter"):
        Resistor(Q=1.0)
    m = compile_model(rc)
    with pytest.raises(ParameterError, match="did you mean r.R"):
        m.simulate([0, 1], params={"r.r": 2.0})
    with pytest.raises(ParameterError, match="not finite"):
        m.simulate([0, 1], params={"r.R": float("nan")})
    with pytest.raises(ParameterError, match="outside its bounds"):
        m.simulate([0, 1], params={"r.R": -1.0})
    with pytest.raises(ParameterError, match="strictly increasing"):
        m.simulate([0, 1, 1])


def test_blt_blocks_cover_all_equations(rc):
    flat = flatten(rc)
    blocks = flat.structure.blocks
    assert sorted(i for b in blocks for i in b) == list(range(len(flat.equations)))


def test_sympy_and_casadi_residuals_agree(hyst):
    """The CasADi translation evaluates the same residual as sympy (1e-12)."""
    m = compile_model(hyst)
    flat = m.flat
    rng = np.random.default_rng(0)
    syms = ([sp.Symbol(n) for n in m.x_names]
            + [sp.Symbol(f"der({n})") for n in m.x_names]
            + [sp.Symbol(n) for n in flat.algebraics]
            + [sp.Symbol(n) for n in m.p_names] + [sp.Symbol(n) for n in m.d_names])
    res_sym = sp.lambdify(syms, [e.residual for e in flat.equations], "math")
    for _ in range(20):
        x = rng.normal(size=len(m.x_names))
        zz = rng.normal(size=len(m.full_names))
        p = rng.uniform(0.5, 2.0, size=len(m.p_names))
        d = rng.integers(0, 2, size=len(m.d_names)).astype(float)
        ref = np.array(res_sym(*x, *zz, *p, *d), dtype=float)
        got = np.array(m.res_fun(x, zz, p, d, [], [], 0.0)).ravel()
        np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12)



class _Counter(OnePort):
    """A 2-ohm resistor that counts its charge: ``k der(q) = i``, ``k`` a Constant
    (seconds per hour), ``der(q)`` the unknown of a one-equation block."""

    R = Parameter(2.0, "ohm", "resistance", bounds=(1e-6, None))
    k = Constant(3600.0, "s/h", "seconds per hour")
    q = Variable(0.0, "A*h", "charge passed")

    def coefficient(self):
        return self.k

    def equations(self):
        return super().equations() + [sp.Eq(self.v, self.R * self.i),
                                      sp.Eq(self.coefficient() * der(self.q), self.i)]


class _FreeCounter(_Counter):
    """The same with a parameter (no bounds: it may be set to zero) as the coefficient."""

    kp = Parameter(3600.0, "s/h", "seconds per hour, a free parameter")

    def coefficient(self):
        return self.kp


def _counter(cls, value):
    c = cls(kp=value) if cls is _FreeCounter else cls()
    s = System("s", src=ConstantVoltage(V=4.0), r=Resistor(R=2.0), c=c, gnd=Ground())
    s.connect(s.src.p, s.r.p)
    s.connect(s.r.n, s.c.p)
    s.connect(s.c.n, s.src.n, s.gnd.p)
    return s


class _NegativeCounter(_Counter):
    """A constant of negative value as the coefficient (the charge counted backwards)."""

    kn = Constant(-3600.0, "s/h", "minus seconds per hour")

    def coefficient(self):
        return self.kn


@pytest.mark.parametrize("cls, value, explicit", [
    (_Counter, 3600.0, True),             # a positive constant: der(q) = i / k
    (_NegativeCounter, -3600.0, False),   # a constant, not positive: left to the solver
    (_FreeCounter, 3600.0, False),        # a parameter that may be set to 0: the same
])
def test_a_positive_constant_coefficient_is_solved_explicitly(cls, value, explicit):
    from fchv_dae.core.structure import causalize

    flat = flatten(_counter(cls, value))
    implicit = [n for st in causalize(flat) if st[0] == "implicit" for n in st[1]]
    assert ("der(c.q)" not in implicit) is explicit, implicit
    # either way the same answer: 4 V over 2 + 2 ohm is 1 A, q = t / k
    ds = compile_model(_counter(cls, value)).simulate(np.linspace(0.0, 36.0, 5))
    np.testing.assert_allclose(ds["c.q"].values, np.linspace(0.0, 36.0, 5) / value,
                               rtol=1e-9, atol=1e-15)


class _Bus(OnePort):
    """A bus held at a positively bounded voltage: ``v = V``."""

    V = Parameter(500.0, "V", "bus voltage", bounds=(10.0, 2000.0))

    def equations(self):
        return super().equations() + [sp.Eq(self.v, self.V)]


class _PowerLoad(OnePort):
    """A constant-power load ``v i = P``."""

    P = Parameter(2000.0, "W", "power taken")

    def equations(self):
        return super().equations() + [sp.Eq(self.v * self.i, self.P)]


@pytest.mark.parametrize("bounded, explicit", [(True, True), (False, False)])
def test_an_unknown_set_to_a_positive_parameter_is_a_positive_coefficient(bounded, explicit):
    # v = V with V > 0 by its bounds: the load's current P = v i is i = P / v; behind a
    # source whose V may be 0 (ConstantVoltage, no bounds) it stays a solver's unknown
    from fchv_dae.core.structure import causalize

    def system():
        # (and an RC branch on the bus: a state, something to integrate)
        src = _Bus() if bounded else ConstantVoltage(V=500.0)
        s = System("s", src=src, load=_PowerLoad(), gnd=Ground(), c=Capacitor(C=1e-3, v0=0.0),
                   r=Resistor(R=10.0))
        s.connect(s.src.p, s.load.p)
        s.connect(s.load.n, s.src.n, s.gnd.p)
        s.connect(s.src.p, s.r.p)
        s.connect(s.r.n, s.c.p)
        s.connect(s.c.n, s.gnd.p)
        return s

    flat = flatten(system())
    implicit = [n for st in causalize(flat) if st[0] == "implicit" for n in st[1]]
    assert ("load.i" not in implicit) is explicit, implicit
    ds = compile_model(system()).simulate(np.linspace(0.0, 0.01, 3))
    np.testing.assert_allclose(ds["load.i"].values, 2000.0 / 500.0, rtol=1e-10)


def test_a_value_the_model_was_built_with_is_checked_against_its_bounds():
    # the causalisation trusts the bounds (i = P / v on a bus bounded above 0 V): a
    # constructor value outside them is refused at the simulation, as a params value is
    # (before: not checked; with the bus at 0 V the load's current came out inf)
    from fchv_dae.errors import ParameterError

    s = System("s", src=_Bus(V=0.0), load=_PowerLoad(), gnd=Ground(),
               c=Capacitor(C=1e-3, v0=0.0), r=Resistor(R=10.0))
    s.connect(s.src.p, s.load.p, s.r.p)
    s.connect(s.r.n, s.c.p)
    s.connect(s.load.n, s.src.n, s.c.n, s.gnd.p)
    m = compile_model(s)
    with pytest.raises(ParameterError, match=r"'src\.V' = 0\.0 is outside its bounds "
                                             r"\[10\.0, 2000\.0\].*built with"):
        m.simulate(np.linspace(0.0, 0.01, 3))
    ds = m.simulate(np.linspace(0.0, 0.01, 3), params={"src.V": 400.0})
    np.testing.assert_allclose(ds["load.i"].values, 2000.0 / 400.0, rtol=1e-10)

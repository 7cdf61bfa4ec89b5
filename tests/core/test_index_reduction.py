"""Index reduction (Pantelides + dummy derivatives) against analytic references."""

import numpy as np
import pytest
import sympy as sp
from scipy.special import ellipk

from fchv_dae.components.electrical import Capacitor, ConstantVoltage, Ground, Resistor
from fchv_dae.core import (
    POSITIVE,
    Component,
    Flange,
    Input,
    Parameter,
    Port,
    System,
    Variable,
    When,
    compile_model,
    der,
    flatten,
)
from fchv_dae.errors import HigherIndexError


class Pendulum(Component):
    """Point mass on a massless rod of length L, Cartesian coordinates (index 3)::

        der(x) = vx, der(y) = vy, m der(vx) = -lam x, m der(vy) = -lam y - m g,
        x^2 + y^2 = L^2
    """

    m = Parameter(1.0, "kg", "mass", bounds=POSITIVE)
    L = Parameter(1.0, "m", "rod length", bounds=POSITIVE)
    g = Parameter(9.81, "m/s^2", "gravity", bounds=POSITIVE)
    theta0 = Parameter(0.5, "rad", "initial angle from the downward vertical")
    x = Variable(lambda c: c.L * sp.sin(c.theta0), "m", "horizontal position")
    y = Variable(lambda c: -c.L * sp.cos(c.theta0), "m", "vertical position")
    vx = Variable(0.0, "m/s", "horizontal velocity")
    vy = Variable(0.0, "m/s", "vertical velocity")
    lam = Variable(0.0, "N/m", "rod force per length (Lagrange multiplier)")

    def equations(self):
        return [
            sp.Eq(der(self.x), self.vx),
            sp.Eq(der(self.y), self.vy),
            sp.Eq(self.m * der(self.vx), -self.lam * self.x),
            sp.Eq(self.m * der(self.vy), -self.lam * self.y - self.m * self.g),
            sp.Eq(self.x**2 + self.y**2, self.L**2),
        ]

    def events(self):
        return [When("x falls through 0", self.x, -1)]


def test_pendulum_period_and_constraint():
    theta0, L, g = 0.5, 1.0, 9.81
    s = System("pend", p=Pendulum(theta0=theta0, L=L, g=g))
    flat = flatten(s)
    red = flat.structure.reduction
    assert red.original_index == 3 and flat.structure.index == 1
    # the position constraint twice, the kinematic equations once
    assert sorted(k for _, k in red.differentiated) == [1, 1, 2]
    # |y| > |x| at 0.5 rad: the horizontal motion is kept (valid over the whole swing)
    assert flat.states == ["p.x", "p.vx"]
    assert set(red.states_removed) == {"p.y", "p.vy"}
    # exact period 4 sqrt(L/g) K(k), k = sin(theta0/2) (scipy's ellipk takes m = k^2)
    period = 4 * np.sqrt(L / g) * ellipk(np.sin(theta0 / 2) ** 2)
    n = 20
    ds = compile_model(s).simulate(np.linspace(0, (n + 0.4) * period, 2001))
    t_cross = ds["event_time"].values
    assert len(t_cross) == n + 1
    # crossings at T/4 + k T: a straight-line fit gives the period; IDAS at
    # rtol 1e-10 and event location at 1e-9 s leave ~1e-9 relative error
    slope = np.polyfit(np.arange(n + 1), t_cross, 1)[0]
    assert slope == pytest.approx(period, rel=1e-7)
    assert t_cross[0] == pytest.approx(period / 4, rel=1e-7)
    res = ds["p.x"].values ** 2 + ds["p.y"].values ** 2 - L**2
    assert np.max(np.abs(res)) < 1e-6
    # energy is conserved: m g y + m v^2/2 stays at its start value
    e = g * ds["p.y"].values + 0.5 * (ds["p.vx"].values ** 2 + ds["p.vy"].values ** 2)
    assert np.max(np.abs(e - e[0])) < 1e-6


class Inertia(Component):
    """J der(w) = flange.tau."""

    flange = Port(Flange, "shaft")
    J = Parameter(1.0, "kg*m^2", "inertia", bounds=POSITIVE)
    w0 = Parameter(0.0, "rad/s", "initial speed")
    w = Variable("w0", "rad/s", "speed")

    def equations(self):
        return [sp.Eq(self.w, self.flange.w), sp.Eq(self.J * der(self.w), self.flange.tau)]


class TorqueSource(Component):
    """Constant torque T into the flange system, minus a viscous loss d w."""

    flange = Port(Flange, "shaft")
    T = Parameter(1.0, "N*m", "torque")
    d = Parameter(0.5, "N*m*s/rad", "viscous damping", bounds=POSITIVE)

    def equations(self):
        return [sp.Eq(self.flange.tau, -(self.T - self.d * self.flange.w))]


def test_two_rigidly_joined_inertias():
    J1, J2, T, d, w0 = 2.0, 3.0, 4.0, 0.5, 1.0
    s = System("rot", a=Inertia(J=J1, w0=w0), b=Inertia(J=J2), src=TorqueSource(T=T, d=d))
    s.connect(s.a.flange, s.b.flange, s.src.flange)
    with pytest.raises(HigherIndexError, match="index 2"):
        flatten(s, index_reduction=False)
    flat = flatten(s)
    assert flat.structure.reduction.original_index == 2
    # the inertia whose start is a parameter (a.w0) stays the state
    assert flat.states == ["a.w"]
    t = np.linspace(0, 20, 41)
    ds = compile_model(s).simulate(t)
    tau = (J1 + J2) / d
    w = T / d + (w0 - T / d) * np.exp(-t / tau)
    np.testing.assert_allclose(ds["a.w"].values, w, rtol=0, atol=1e-8)
    np.testing.assert_allclose(ds["b.w"].values, w, rtol=0, atol=1e-8)
    # the torque through the rigid joint accelerates b: J2 dw/dt
    np.testing.assert_allclose(ds["b.flange.tau"].values, J2 * (T / d - w0) / tau
                               * np.exp(-t / tau), rtol=0, atol=1e-8)


def test_two_capacitors_in_parallel_are_reduced():
    R, C1, C2, V = 2.0, 1.0, 3.0, 1.0
    s = System("s", src=ConstantVoltage(V=V), r=Resistor(R=R), c1=Capacitor(C=C1),
               c2=Capacitor(C=C2), gnd=Ground())
    s.connect(s.src.p, s.r.p)
    s.connect(s.r.n, s.c1.p, s.c2.p)
    s.connect(s.src.n, s.c1.n, s.c2.n, s.gnd.p)
    flat = flatten(s)
    red = flat.structure.reduction
    assert red.original_index == 2 and len(flat.states) == 1
    assert len(red.differentiated) == 1 and len(red.dummy_derivatives) == 1
    t = np.linspace(0, 30, 31)
    ds = compile_model(s).simulate(t)
    v = V * (1 - np.exp(-t / (R * (C1 + C2))))
    for c in ("c1", "c2"):
        np.testing.assert_allclose(ds[f"{c}.v"].values, v, rtol=0, atol=1e-8)
    # the charging current splits as the capacitances
    i1, i2 = ds["c1.i"].values, ds["c2.i"].values
    np.testing.assert_allclose(i2, C2 / C1 * i1, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(i1 + i2, V / R * np.exp(-t / (R * (C1 + C2))), atol=1e-8)


def test_reduction_is_reported_by_inspect():
    from fchv_dae.inspect import Report

    s = System("s", a=Inertia(J=1.0), b=Inertia(J=1.0), src=TorqueSource())
    s.connect(s.a.flange, s.b.flange, s.src.flange)
    txt = Report(flatten(s)).structure_text()
    assert "index 2 -> 1" in txt
    assert "dummy derivatives" in txt and ("der(b.w)" in txt or "der(a.w)" in txt)
    assert "d/dt: b.w = a.w" in txt or "d/dt: a.w = b.w" in txt


def test_static_choice_that_turns_singular_is_explained():
    from fchv_dae.errors import SimulationError

    # started at 1.2 rad, |x| > |y|: the height is kept as the state, which cannot
    # determine x where x = 0 (the bottom of the swing)
    s = System("pend", p=Pendulum(theta0=1.2))
    assert flatten(s).states == ["p.y", "p.vy"]
    with pytest.raises(SimulationError, match="index-reduced with a fixed choice of dummy"):
        compile_model(s).simulate(np.linspace(0, 2, 21))


class _Follower(Component):
    """A mass on a spring to ground whose position is prescribed by a time table
    (index 3: the constraint x = pos(t) is differentiated twice, through the input)."""

    m = Parameter(2.0, "kg", "mass", bounds=POSITIVE)
    k = Parameter(3.0, "N/m", "spring to ground")
    pos = Input(unit="m", description="prescribed position")
    x = Variable(0.0, "m", "position")
    v = Variable(0.0, "m/s", "velocity")
    f = Variable(0.0, "N", "force that imposes the motion")
    e = Variable(0.0, "J", "work done by that force")

    def equations(self):
        return [sp.Eq(der(self.x), self.v), sp.Eq(self.m * der(self.v), self.f - self.k * self.x),
                sp.Eq(self.x, self.pos), sp.Eq(der(self.e), self.f * self.v)]


def test_constraint_through_an_input():
    s = System("s", a=_Follower())
    s.a.set_table("pos", [0.0, 1.0], [0.0, 2.0])  # x = 2 t: v = 2, f = k x = 6 t
    flat = flatten(s)
    assert flat.structure.reduction.original_index == 3 and flat.states == ["a.e"]
    t = np.linspace(0.0, 1.0, 9)
    ds = compile_model(s).simulate(t)
    np.testing.assert_allclose(ds["a.v"].values, 2.0, atol=1e-9)
    np.testing.assert_allclose(ds["a.f"].values, 6.0 * t, atol=1e-8)
    np.testing.assert_allclose(ds["a.e"].values, 6.0 * t**2, atol=1e-8)  # int f v dt

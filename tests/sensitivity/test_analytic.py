"""Forward sensitivities through events against closed forms (issue #31): a bouncing
ball (impact times and heights in the restitution coefficient and gravity), an RC
circuit whose source a threshold switches off (the switching time and the voltage
after it), a linear ODE with parameters in its jump and its time (exact).

Tolerance 1e-6 relative, the issue's: the models are integrated at reltol 1e-10 and
their events located to 1e-12 s, so the replay's tangents carry ~1e-9 of integration
and location error; the closed forms' derivatives are sympy's, exact."""

import numpy as np
import pytest
import sympy as sp

from fchv_dae.core import (
    Component,
    Discrete,
    Parameter,
    SolverOptions,
    System,
    Variable,
    When,
    compile_model,
    der,
    time,
)

TIGHT = SolverOptions(event_tol=1e-12, reltol=1e-10, abstol=1e-10)
RTOL = 1e-6


class Ball(Component):
    """A ball dropped from ``h0``: ``h'' = -g``, and at each impact ``v+ = -e v-``."""

    h = Variable(10.0, "m", "height")
    v = Variable(0.0, "m/s", "vertical speed, up")
    g = Parameter(9.81, "m/s^2", "gravity")
    e = Parameter(0.8, "1", "coefficient of restitution")

    def equations(self):
        return [sp.Eq(der(self.h), self.v), sp.Eq(der(self.v), -self.g)]

    def events(self):
        return [When("impact", self.h, -1, reinit={self.v: -self.e * self.v})]


def _ball_closed_form(tt, n_impacts=4):
    """Impact times and the height at ``tt`` as sympy expressions of (g, e)."""
    g, e = sp.symbols("g e", positive=True)
    h0 = sp.Integer(10)
    t1 = sp.sqrt(2 * h0 / g)
    times = [t1]
    for n in range(1, n_impacts):  # each bounce lasts 2 v+/g = 2 e^n t1
        times.append(times[-1] + 2 * e ** n * t1)
    values = {g: 9.81, e: 0.8}
    tnum = [float(t.subs(values)) for t in times]
    heights = []
    for t in tt:
        n = int(np.searchsorted(tnum, t))  # impacts before t
        if n == 0:
            heights.append(h0 - g * t ** 2 / 2)
            continue
        vplus = e ** n * sp.sqrt(2 * g * h0)
        s_ = t - times[n - 1]
        heights.append(vplus * s_ - g * s_ ** 2 / 2)
    return (g, e), values, times, heights


def test_bouncing_ball_impact_times_and_heights():
    m = compile_model(System("s", ball=Ball()), TIGHT)
    t = np.linspace(0.0, 6.0, 61)
    ds, tan = m.sensitivities(t, ["ball.g", "ball.e"])
    (g, e), values, times, heights = _ball_closed_form(t)
    assert ds.sizes["event"] == 3 and tan.flags == [[], []]
    for i, tn in enumerate(times[:3]):  # d(t_n)/dg, d(t_n)/de
        assert ds.event_time.values[i] == pytest.approx(float(tn.subs(values)), abs=1e-9)
        want = [float(sp.diff(tn, v).subs(values)) for v in (g, e)]
        np.testing.assert_allclose(tan.d_event_time[i], want, rtol=RTOL, atol=1e-12)
    dh = tan.of(m, "ball.h")
    for i, h in enumerate(heights):
        want = [float(sp.diff(h, v).subs(values)) for v in (g, e)]
        # (atol: the heights' derivatives pass through zero; 1e-7 m per unit)
        np.testing.assert_allclose(dh[i], want, rtol=RTOL, atol=1e-7)


class RC(Component):
    """A capacitor charged from ``V`` through ``R`` until its voltage reaches ``v_th``;
    then the source switches off (``on = 0``) and it discharges through ``R``."""

    v = Variable(0.0, "V", "capacitor voltage")
    i = Variable(0.0, "A", "charging current")
    R = Parameter(1000.0, "ohm", "resistance")
    C = Parameter(1e-3, "F", "capacitance")
    V = Parameter(10.0, "V", "source voltage")
    v_th = Parameter(6.0, "V", "switching threshold")
    on = Discrete(1, "1", "source on", labels={0: "off", 1: "on"})

    def equations(self):
        return [sp.Eq(self.i, (self.on * self.V - self.v) / self.R),
                sp.Eq(self.C * der(self.v), self.i)]

    def events(self):
        return [When("threshold", self.v - self.v_th, +1, {self.on: 0},
                     condition=sp.Eq(self.on, 1))]


def test_rc_switching_time_and_the_voltage_after_it():
    m = compile_model(System("s", rc=RC()), TIGHT)
    t = np.linspace(0.0, 3.0, 31)
    names = ["rc.R", "rc.C", "rc.V", "rc.v_th"]
    ds, tan = m.sensitivities(t, names)
    R, C, V, vth, tt = sp.symbols("R C V v_th t", positive=True)
    ts = -R * C * sp.log(1 - vth / V)
    values = {R: 1000.0, C: 1e-3, V: 10.0, vth: 6.0}
    syms = (R, C, V, vth)
    assert ds.sizes["event"] == 1
    assert ds.event_time.values[0] == pytest.approx(float(ts.subs(values)), abs=1e-9)
    want = [float(sp.diff(ts, s_).subs(values)) for s_ in syms]
    np.testing.assert_allclose(tan.d_event_time[0], want, rtol=RTOL)
    t_s = float(ts.subs(values))
    before = V * (1 - sp.exp(-tt / (R * C)))
    after = vth * sp.exp(-(tt - ts) / (R * C))
    dv = tan.of(m, "rc.v")
    for k, tk in enumerate(t):
        f = before if tk < t_s else after
        want = [float(sp.diff(f, s_).subs(values).subs(tt, tk)) for s_ in syms]
        np.testing.assert_allclose(dv[k], want, rtol=RTOL, atol=1e-12)


class Decay(Component):
    """``x' = -a x``; at ``t = t1`` the jump ``x+ = c x- + b``."""

    x = Variable(2.0, "1", "the state")
    a = Parameter(0.5, "1/s", "decay rate")
    b = Parameter(0.3, "1", "the jump's offset")
    c = Parameter(1.5, "1", "the jump's gain")
    t1 = Parameter(1.25, "s", "the jump's time")
    jumped = Discrete(0, "1", "after the jump")

    def equations(self):
        return [sp.Eq(der(self.x), -self.a * self.x)]

    def events(self):
        return [When("jump", time - self.t1, +1, {self.jumped: 1},
                     {self.x: self.c * self.x + self.b}, condition=sp.Eq(self.jumped, 0))]


def test_linear_ode_with_parameters_in_its_jump_is_exact():
    m = compile_model(System("s", dec=Decay()), TIGHT)
    t = np.linspace(0.0, 4.0, 17)
    names = ["dec.a", "dec.b", "dec.c", "dec.t1"]
    ds, tan = m.sensitivities(t, names)
    a, b, c, t1, tt = sp.symbols("a b c t1 t")
    values = {a: 0.5, b: 0.3, c: 1.5, t1: 1.25}
    x0 = 2
    before = x0 * sp.exp(-a * tt)
    after = (c * x0 * sp.exp(-a * t1) + b) * sp.exp(-a * (tt - t1))
    syms = (a, b, c, t1)
    np.testing.assert_allclose(tan.d_event_time[0], [0, 0, 0, 1], rtol=0, atol=1e-9)
    dx = tan.of(m, "dec.x")
    for k, tk in enumerate(t):
        # (the output at t1 itself is the left limit: the event fires at t1 + 0)
        f = before if tk <= 1.25 else after
        want = [float(sp.diff(f, s_).subs(values).subs(tt, tk)) for s_ in syms]
        np.testing.assert_allclose(dx[k], want, rtol=RTOL, atol=1e-12)


class Apex(Ball):
    """The ball with a sensor at ``h_top`` that counts passes upward."""

    h_top = Parameter(6.39, "m", "sensor height")
    passes = Discrete(0, "1", "passes upward")

    def events(self):
        return super().events() + [When("sensor", self.h - self.h_top, +1,
                                        {self.passes: self.passes + 1})]


def test_a_guard_short_of_firing_is_flagged():
    # the first bounce's apex is e^2 h0 = 6.4 m, 0.01 m above the sensor: it fires; at
    # h_top = 6.401 m it misses by 1 mm, which a 1e-3 change of e (apex 6.41 m) undoes:
    # flagged for e and for h_top (a 1e-3 change moves it 6.4 mm), not for g (the apex
    # does not depend on g)
    m = compile_model(System("s", ball=Apex(h_top=6.401)), TIGHT)
    t = np.linspace(0.0, 3.4, 341)
    ds, tan = m.sensitivities(t, ["ball.g", "ball.e", "ball.h_top"])
    assert list(ds.event_guard.values) == ["impact"]  # the first impact, no pass
    assert tan.flags[0] == []
    for f in tan.flags[1:]:
        assert len(f) == 1 and f[0].startswith("'sensor' is 0.001 from firing at t = 2.57 s")
        assert f[0].endswith("a 0.001 change adds an event")

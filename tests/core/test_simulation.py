"""Transients and events against analytic solutions."""

import numpy as np
import pytest
import xarray as xr

from fchv_dae.components.electrical import (
    Capacitor,
    ConstantCurrent,
    ConstantVoltage,
    Ground,
    Inductor,
    Resistor,
)
from fchv_dae.core import System, compile_model, simulate

from .conftest import hysteresis_circuit


def test_acceptance_rc(rc):
    t = np.linspace(0.0, 0.5, 501)
    res = simulate(rc, t)
    assert isinstance(res, xr.Dataset)
    assert np.allclose(res["c.v"].values, 10 * (1 - np.exp(-t / 0.1)), atol=1e-4)
    # the current follows from the same solution: i = (V - v)/R
    np.testing.assert_allclose(res["r.i"].values, 0.1 * np.exp(-t / 0.1), atol=1e-6)
    assert res["c.v"].attrs["units"] == "V"


def test_rl_transient():
    s = System("rl", src=ConstantVoltage(V=12.0), r=Resistor(R=4.0), l=Inductor(L=0.2),
               gnd=Ground())
    s.connect(s.src.p, s.r.p)
    s.connect(s.r.n, s.l.p)
    s.connect(s.l.n, s.src.n, s.gnd.p)
    t = np.linspace(0, 0.3, 301)
    res = simulate(s, t)
    exact = 12.0 / 4.0 * (1 - np.exp(-t * 4.0 / 0.2))
    np.testing.assert_allclose(res["l.i"].values, exact, atol=1e-6)


def test_rlc_two_states_underdamped():
    R, L, C, V = 1.0, 1e-3, 1e-3, 1.0
    s = System("rlc", src=ConstantVoltage(V=V), r=Resistor(R=R), l=Inductor(L=L),
               c=Capacitor(C=C), gnd=Ground())
    s.connect(s.src.p, s.r.p)
    s.connect(s.r.n, s.l.p)
    s.connect(s.l.n, s.c.p)
    s.connect(s.c.n, s.src.n, s.gnd.p)
    t = np.linspace(0, 0.02, 401)
    res = simulate(s, t)
    a = R / (2 * L)
    wd = np.sqrt(1 / (L * C) - a**2)
    vc = V * (1 - np.exp(-a * t) * (np.cos(wd * t) + a / wd * np.sin(wd * t)))
    assert sorted(res.attrs and compile_model(s).x_names) == ["c.v", "l.i"]
    np.testing.assert_allclose(res["c.v"].values, vc, atol=1e-5)


def test_current_source_into_capacitor_is_a_ramp():
    s = System("ic", src=ConstantCurrent(I=2e-3), c=Capacitor(C=1e-3), gnd=Ground())
    s.connect(s.src.n, s.c.p)
    s.connect(s.src.p, s.c.n, s.gnd.p)
    t = np.linspace(0, 2, 21)
    res = simulate(s, t)
    np.testing.assert_allclose(res["c.v"].values, 2.0 * t, atol=1e-8)


def test_hysteresis_event_times(hyst):
    t = np.linspace(0.0, 1.0, 101)
    res = simulate(hyst, t)
    ton, toff = 0.08, 0.4
    t1 = ton * np.log((8 - 0) / (8 - 6))
    t2 = t1 + toff * np.log(6 / 4)
    t3 = t2 + ton * np.log((8 - 4) / (8 - 6))
    expected = [t1, t2]
    while expected[-1] < 1.0:
        expected.append(expected[-1] + (t3 - t2 if len(expected) % 2 == 0 else t2 - t1))
    expected = [e for e in expected if e < 1.0]
    got = res["event_time"].values
    assert len(got) == len(expected)
    np.testing.assert_allclose(got, expected, atol=1e-6, rtol=0)
    assert list(res["event_from"].values[:2]) == ["closed", "open"]
    assert list(res["event_to"].values[:2]) == ["open", "closed"]
    # the capacitor voltage stays inside the band after the first charge
    v = res["c.v"].values[t > t1]
    assert v.max() <= 6.0 + 1e-6 and v.min() >= 4.0 - 1e-6
    # switch state as an integer flag variable
    assert res["sw.closed"].attrs["flag_meanings"] == "open closed"


def test_parameters_change_without_recompile(rc):
    m = compile_model(rc)
    t = np.linspace(0, 0.2, 21)
    a = m.simulate(t)
    b = m.simulate(t, params={"r.R": 50.0})
    np.testing.assert_allclose(b["c.v"].values, 10 * (1 - np.exp(-t / 0.05)), atol=1e-5)
    assert not np.allclose(a["c.v"].values, b["c.v"].values)


def test_time_table_input_and_its_slope():
    """A voltage source following a table: v_c of an RC driven by a ramp."""
    import sympy as sp

    from fchv_dae.components.electrical import OnePort
    from fchv_dae.core import Input

    class TableVoltage(OnePort):
        u = Input(unit="V", description="table voltage")

        def equations(self):
            return super().equations() + [sp.Eq(self.v, self.u)]

    s = System("tab", src=TableVoltage(), r=Resistor(R=1.0), c=Capacitor(C=1.0), gnd=Ground())
    s.connect(s.src.p, s.r.p)
    s.connect(s.r.n, s.c.p)
    s.connect(s.c.n, s.src.n, s.gnd.p)
    t = np.linspace(0, 3, 31)
    # ramp u = t until 1 s, then constant 1
    res = simulate(s, t, inputs={"src.u": ([0.0, 1.0, 10.0], [0.0, 1.0, 1.0])})
    # exact: for t<=1: v = t - 1 + e^-t ; after: v = 1 - (1 - v1) e^-(t-1)
    v1 = np.exp(-1.0)
    exact = np.where(t <= 1, t - 1 + np.exp(-t), 1 - (1 - v1) * np.exp(-(t - 1)))
    np.testing.assert_allclose(res["c.v"].values, exact, atol=1e-6)


def test_missing_table_is_a_typed_error():
    import sympy as sp

    from fchv_dae.components.electrical import OnePort
    from fchv_dae.core import Input
    from fchv_dae.errors import ParameterError

    class TableVoltage(OnePort):
        u = Input(unit="V")

        def equations(self):
            return super().equations() + [sp.Eq(self.v, self.u)]

    s = System("tab", src=TableVoltage(), c=Capacitor(C=1.0), r=Resistor(), gnd=Ground())
    s.connect(s.src.p, s.r.p)
    s.connect(s.r.n, s.c.p)
    s.connect(s.c.n, s.src.n, s.gnd.p)
    with pytest.raises(ParameterError, match="src.u"):
        simulate(s, [0, 1])


def test_reusable_hysteresis_circuit_twice_gives_same_events():
    t = np.linspace(0, 0.5, 11)
    a = simulate(hysteresis_circuit(), t)
    b = simulate(hysteresis_circuit(), t)
    np.testing.assert_array_equal(a["event_time"].values, b["event_time"].values)

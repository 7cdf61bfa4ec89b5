"""DC/DC converters: efficiency, commanded power, bus regulation, loss energy."""

import numpy as np
import pytest
from scipy.integrate import simpson

from fchv_dae.components.dcdc import BidirectionalConverter, UnidirectionalConverter
from fchv_dae.components.electrical import ConstantVoltage, Ground
from fchv_dae.components.fuel_cell import FuelCellStack
from fchv_dae.core import System, compile_model

from .helpers import SignalSource, TableCurrent

ETA = 0.95


@pytest.fixture(scope="module")
def uni():
    """117-cell stack -> one-way converter -> 500 V bus held by a voltage source."""
    s = System("u", stack=FuelCellStack.paper(), conv=UnidirectionalConverter(),
               bus=ConstantVoltage(V=500.0), pref=SignalSource(level=8000.0),
               g_fc=Ground(), g_bus=Ground())
    s.connect(s.stack.p, s.conv.lp)
    s.connect(s.stack.n, s.conv.ln, s.g_fc.p)
    s.connect(s.conv.hp, s.bus.p)
    s.connect(s.conv.hn, s.bus.n, s.g_bus.p)
    s.connect(s.pref.y, s.conv.p_ref)
    return compile_model(s)


@pytest.mark.parametrize("p_ref", [2000.0, 8000.0, 15000.0])
def test_unidirectional_delivers_commanded_power(uni, p_ref):
    ds = uni.simulate(np.linspace(0.0, 2.0, 3), params={"pref.level": p_ref})
    last = {k: ds[k].values[-1] for k in ("conv.p_low", "conv.p_high", "conv.v_high",
                                          "stack.p_elec", "conv.e_loss")}
    # algebraic relations: exact up to the Newton tolerance of the DAE solve
    assert last["conv.p_low"] == pytest.approx(p_ref, rel=1e-9)
    assert last["stack.p_elec"] == pytest.approx(p_ref, rel=1e-9)
    assert last["conv.p_high"] == pytest.approx(ETA * p_ref, rel=1e-9)
    assert last["conv.v_high"] == pytest.approx(500.0, rel=1e-12)
    # constant loss (1 - eta) p_ref over 2 s
    assert last["conv.e_loss"] == pytest.approx((1 - ETA) * p_ref * 2.0, rel=1e-8)


def test_unidirectional_never_draws_negative_power(uni):
    ds = uni.simulate(np.linspace(0.0, 1.0, 3), params={"pref.level": -500.0})
    # max(p_ref, 0): the stack sees zero current, not a reverse current
    assert abs(ds["conv.p_low"].values[-1]) < 1e-9
    assert abs(ds["stack.i"].values[-1]) < 1e-9


@pytest.fixture(scope="module")
def bidi():
    """200 V battery-like source -> two-way converter -> bus with a tabulated current load."""
    s = System("b", src=ConstantVoltage(V=200.0), conv=BidirectionalConverter(),
               load=TableCurrent(), g_batt=Ground(), g_bus=Ground())
    s.connect(s.src.p, s.conv.lp)
    s.connect(s.src.n, s.conv.ln, s.g_batt.p)
    s.connect(s.conv.hp, s.load.p)
    s.connect(s.conv.hn, s.load.n, s.g_bus.p)
    return compile_model(s)


@pytest.mark.parametrize("i_load", [10.0, -10.0, 40.0, -40.0])
def test_bidirectional_regulates_bus_and_losses(bidi, i_load):
    ds = bidi.simulate(np.linspace(0.0, 1.0, 3), inputs={"load.i_set": ([0.0, 1.0],
                                                                        [i_load, i_load])})
    v_high = ds["conv.v_high"].values[-1]
    p_high = ds["conv.p_high"].values[-1]
    p_low = ds["conv.p_low"].values[-1]
    assert v_high == pytest.approx(500.0, rel=1e-12)
    assert p_high == pytest.approx(500.0 * i_load, rel=1e-9)
    # |p_high| >= 5 kW = 100 p_smooth: the tanh blend is 1 - 2e-87 away from a pure
    # direction, so the ideal efficiency relation holds to float precision
    if i_load > 0:  # discharging the battery into the bus
        assert p_low == pytest.approx(p_high / ETA, rel=1e-9)
    else:  # charging
        assert p_low == pytest.approx(p_high * ETA, rel=1e-9)
    assert ds["conv.p_loss"].values[-1] > 0
    # the source (battery) current matches the low-side power at 200 V
    assert -ds["src.i"].values[-1] * 200.0 == pytest.approx(p_low, rel=1e-9)


def test_bidirectional_loss_nonnegative_and_energy_is_integral(bidi):
    t = np.linspace(0.0, 10.0, 2001)
    # load current ramps -20 A -> +20 A: charging, through zero power, discharging
    ds = bidi.simulate(t, inputs={"load.i_set": ([0.0, 10.0], [-20.0, 20.0])})
    p_loss = ds["conv.p_loss"].values
    assert np.all(p_loss >= -1e-9)
    e_int = simpson(p_loss, x=t)
    # Simpson on 2001 points of a smooth curve (the blend width 50 W is 0.1 A,
    # ~10 samples): quadrature error well below 1e-5 of ~2.6 kJ
    assert ds["conv.e_loss"].values[-1] == pytest.approx(e_int, rel=1e-5)
    # sanity: far from zero the loss is the ideal one: 10 kW charging at t=0
    assert p_loss[0] == pytest.approx(10e3 * (1 - ETA), rel=1e-9)
    assert p_loss[-1] == pytest.approx(10e3 * (1 / ETA - 1), rel=1e-9)

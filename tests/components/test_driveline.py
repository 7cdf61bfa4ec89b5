"""VariableRatioGear: speed-scheduled ratio, kinematics and power conservation."""

import numpy as np
import pytest

from fchv_dae.components.driveline import VariableRatioGear
from fchv_dae.core import System, compile_model

from .helpers import Clock, SignalSource, SpeedSource, TorqueSource

W_B = 10.0  # rad/s, wheel side
TAU_A = 50.0  # N*m, torque the motor-side source exerts (acts on the source: -50 on gear)


@pytest.fixture(scope="module")
def bench():
    s = System("g", gear=VariableRatioGear(), spd=SignalSource(level=0.0),
               wb=SpeedSource(w0=W_B), ta=TorqueSource(tau0=TAU_A), clk=Clock())
    s.connect(s.spd.y, s.gear.speed)
    s.connect(s.wb.flange, s.gear.flange_b)
    s.connect(s.ta.flange, s.gear.flange_a)
    return compile_model(s)


@pytest.mark.parametrize("v_kmh", [0.0, 30.0, 60.0, 90.0, 120.0])
def test_ratio_schedule_and_power(bench, v_kmh):
    ds = bench.simulate(np.array([0.0, 0.1]), params={"spd.level": v_kmh / 3.6})
    g = {k: float(ds[f"gear.{k}"].values[-1])
         for k in ("ratio", "flange_a.w", "flange_b.w", "flange_a.tau", "flange_b.tau")}
    expected = 5.0 - v_kmh / 30.0
    # ideal algebraic gear: only float rounding of 1/30 * 3.6 / 3.6
    assert g["ratio"] == pytest.approx(expected, rel=1e-12)
    assert float(ds["gear.ratio"].values[-1]) == pytest.approx(expected, rel=1e-12)
    assert g["flange_a.w"] == pytest.approx(expected * W_B, rel=1e-12)
    assert g["flange_b.tau"] == pytest.approx(expected * TAU_A, rel=1e-12)
    power = g["flange_a.tau"] * g["flange_a.w"] + g["flange_b.tau"] * g["flange_b.w"]
    assert abs(power) < 1e-9 * abs(g["flange_b.tau"] * W_B)


def test_ratio_at_60_kmh_is_3(bench):
    ds = bench.simulate(np.array([0.0, 0.1]), params={"spd.level": 60.0 / 3.6})
    assert float(ds["gear.ratio"].values[-1]) == pytest.approx(3.0, rel=1e-12)


def test_ratio_floor_above_135_kmh(bench):
    ds = bench.simulate(np.array([0.0, 0.1]), params={"spd.level": 150.0 / 3.6})
    # 5 - 150/30 = 0 would lock the wheels out: the documented floor ratio_min = 0.5
    assert float(ds["gear.ratio"].values[-1]) == pytest.approx(0.5, rel=1e-12)

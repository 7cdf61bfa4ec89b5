"""FuelCellStack: datasheet polarisation points, scaling, hydrogen, efficiency, lag.

Bench: the stack drives an ideal ConstantCurrent load (current from stack.p
through the load back into stack.n), so ``stack.i = load.I``.
"""

import math

import numpy as np
import pytest

from fchv_dae.components.electrical import ConstantCurrent, Ground
from fchv_dae.components.fuel_cell import FuelCellStack, datasheet_extraction
from fchv_dae.core import System, compile_model

M_H2 = 2.016e-3  # kg/mol
F = 96485.0  # C/mol
TD = 1.0  # s, default response time of the preset


def stack_bench(stack, current=1.0):
    s = System("fc", stack=stack, load=ConstantCurrent(I=current), gnd=Ground())
    s.connect(s.stack.p, s.load.p)
    s.connect(s.stack.n, s.load.n, s.gnd.p)
    return s


@pytest.fixture(scope="module")
def ref6kw():
    return compile_model(stack_bench(FuelCellStack.reference_6kw()))


@pytest.fixture(scope="module")
def paper117():
    return compile_model(stack_bench(FuelCellStack.paper()))


# Steady state: the activation lag has time constant Td/3, so after 5 s = 15
# time constants the residual of the lag is exp(-15) ~ 3e-7 of the activation
# drop (< 1e-5 V), far below the 0.1 % (>= 37 mV) tolerance of the datasheet check.
T_SETTLE = np.linspace(0.0, 5.0 * TD, 11)

DATASHEET = [(1.0, 63.0), (133.3, 45.0), (225.0, 37.0)]


@pytest.mark.parametrize(("current", "v_ref"), DATASHEET)
def test_reference_6kw_polarisation_points(ref6kw, current, v_ref):
    ds = ref6kw.simulate(T_SETTLE, params={"load.I": current})
    assert ds["stack.i"].values[-1] == pytest.approx(current, rel=1e-12)
    # 0.1 %: the calibration reproduces the datasheet points up to the smooth
    # max(i, i0) (eps = 1 mA) and the rounding of the preset constants.
    assert ds["stack.v"].values[-1] == pytest.approx(v_ref, rel=1e-3)


@pytest.mark.parametrize(("current", "v_ref"), DATASHEET)
def test_paper_stack_scales_with_cell_count(paper117, current, v_ref):
    ds = paper117.simulate(T_SETTLE, params={"load.I": current})
    # every term of V_fc is proportional to N (E_oc, N*A, N*r_cell): same 0.1 %
    # as the 65-cell datasheet check.
    assert ds["stack.v"].values[-1] == pytest.approx(v_ref * 117 / 65, rel=1e-3)


def test_hydrogen_mass_faraday(ref6kw):
    current, t_end = 133.3, 20.0
    ds = ref6kw.simulate(np.linspace(0.0, t_end, 21), params={"load.I": current})
    expected = 65 * current * t_end * M_H2 / (2 * F)
    # dm/dt is a constant, so IDAS integrates it exactly up to its tolerance
    # (reltol 1e-10): 1e-6 relative leaves a wide margin.
    assert ds["stack.h2_mass"].values[-1] == pytest.approx(expected, rel=1e-6)
    np.testing.assert_allclose(ds["stack.h2_mass"].values,
                               65 * current * ds.time.values * M_H2 / (2 * F),
                               rtol=1e-6, atol=1e-15)


def test_efficiency_at_nominal_point(ref6kw):
    ds = ref6kw.simulate(T_SETTLE, params={"load.I": 133.3})
    # spec: 55 % +- 1 point at the nominal point (45 V, 65 cells: 2F*45/(65*dH0) = 55.2 %)
    assert 100 * ds["stack.efficiency"].values[-1] == pytest.approx(55.0, abs=1.0)


def test_activation_lag_time_constant(ref6kw):
    """Current step 0 -> 133.3 A at t = 0 (v_act starts at 0): v relaxes as
    v(t) = v_inf + (v(0) - v_inf) exp(-3 t / Td)."""
    tau = TD / 3
    t = np.array([0.0, tau, 2 * tau, 3 * tau, 15 * tau])
    ds = ref6kw.simulate(t, params={"load.I": 133.3})
    v = ds["stack.v"].values
    v0, v_inf = v[0], v[-1]
    # v(0+) is the open-circuit voltage minus the ohmic drop only (no activation yet)
    assert v0 == pytest.approx(ds["stack.e_oc"].values[0] - 0.07833 * 133.3, rel=1e-4)
    for k in (1, 2, 3):
        expected = v_inf + (v0 - v_inf) * math.exp(-k)
        # ~1 % of the activation drop (v0 - v_inf ~ 14 V): the linear lag is
        # exactly first order; 1 % leaves room for the 1 mA smooth-max width.
        assert abs(v[k] - expected) < 0.01 * abs(v0 - v_inf)
    # and the point at t = Td/3 itself is 63.2 % of the way to steady state
    frac = (v0 - v[1]) / (v0 - v_inf)
    assert frac == pytest.approx(1 - math.exp(-1), abs=0.01)


def test_datasheet_extraction_spec_values():
    na, r, i0 = datasheet_extraction(65, 63, 133.3, 45, 225, 37)
    # spec values are given to 5 significant digits: half a unit of the last digit
    assert na == pytest.approx(1.5609, abs=5e-5)
    assert r == pytest.approx(0.07833, abs=5e-6)
    assert i0 == pytest.approx(0.29197, abs=5e-6)


def test_stack_parameters_consistent_with_extraction(ref6kw):
    """The simulated Tafel slope N*A and i0 of the calibrated stack equal the extraction."""
    ds = ref6kw.simulate(np.array([0.0, 0.1]), params={"load.I": 1.0})
    na, _, i0 = datasheet_extraction(65, 63, 133.3, 45, 225, 37)
    # calibration is an exact algebraic inversion: only float rounding remains
    assert ds["stack.tafel"].values[-1] == pytest.approx(na, rel=1e-9)
    assert ds["stack.i0"].values[-1] == pytest.approx(i0, rel=1e-9)

"""Battery (paper's Shepherd NiMH model): discharge curve, SOC, empty event."""

import numpy as np
import pytest
import xarray as xr

from fchv_dae.components.battery import Battery
from fchv_dae.components.electrical import ConstantCurrent, Ground
from fchv_dae.core import SolverOptions, System, compile_model
from fchv_dae.errors import TerminalEventError

Q_MAX = 1.05 * 6.5  # A*h = 6.825


def battery_bench(current, soc0=1.0):
    s = System("b", battery=Battery(soc0=soc0), load=ConstantCurrent(I=current), gnd=Ground())
    s.connect(s.battery.p, s.load.p)
    s.connect(s.battery.n, s.load.n, s.gnd.p)
    return s


@pytest.fixture(scope="module")
def discharge_1c3():
    # no event happens before 4 h (SOC stays > 0.23), so long integrator
    # segments (600 s) are safe and keep the 4 h run fast
    m = compile_model(battery_bench(1.3), SolverOptions(max_segment=600.0))
    return m.simulate(np.array([0.0, 1800.0, 3600.0, 7200.0, 10800.0, 14400.0]))


@pytest.mark.parametrize(("t", "v_ref"), [(0.0, 234.0), (3600.0, 210.5), (14400.0, 200.0)])
def test_discharge_curve_points(discharge_1c3, t, v_ref):
    v = float(discharge_1c3["battery.v"].sel(time=t))
    # 0.5 %: the reference points are read off the paper's Fig. 4 to ~0.5 V
    assert v == pytest.approx(v_ref, rel=5e-3)


def test_soc_linear_in_charge(discharge_1c3):
    t = discharge_1c3.time.values
    it = 1.3 * t / 3600.0
    # d(it)/dt is constant: integrated exactly to the solver tolerance (1e-10)
    np.testing.assert_allclose(discharge_1c3["battery.it"].values, it, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(discharge_1c3["battery.soc"].values, 1 - it / Q_MAX,
                               rtol=1e-8, atol=1e-12)


def test_discharge_until_empty_raises_terminal_event():
    # 13 A empties the battery in 0.99*6.825/13 h = 1871.1 s; default options
    # (1 s segments) so the guard soc - soc_min is checked every second
    m = compile_model(battery_bench(13.0))
    t = np.linspace(0.0, 2500.0, 26)
    with pytest.raises(TerminalEventError) as exc:
        m.simulate(t)
    err = exc.value
    assert "battery" in str(err).lower()
    # event time from SOC = 1 - 13 t/(3600*6.825) = 0.01; event_tol is 1e-9 s,
    # the message prints 5 significant digits: 0.1 s
    assert err.time == pytest.approx(0.99 * Q_MAX / 13.0 * 3600.0, abs=0.1)
    part = err.partial
    assert isinstance(part, xr.Dataset)
    assert part.time.values[-1] <= err.time
    assert len(part.time) >= 19  # every output time before the event (0 .. 1800 s)
    soc = part["battery.soc"].values
    assert np.all(np.isfinite(soc)) and np.all(np.isfinite(part["battery.v"].values))
    np.testing.assert_allclose(soc, 1 - 13.0 * part.time.values / 3600.0 / Q_MAX, rtol=1e-8)


@pytest.mark.parametrize("soc0", [1.0, 0.7, 0.3])
def test_discharge_power_capability_below_the_fold(soc0):
    # HPPC-style capability at the cut-off voltage: P_dis = v_min (E - v_min)/R,
    # always below the matched-load power E^2/(4R) where V i = (E - R i) i folds
    m = compile_model(battery_bench(1.3, soc0=soc0))
    ds = m.simulate(np.array([0.0, 1.0]))
    e, p_dis = float(ds["battery.e"][0]), float(ds["battery.p_dis_max"][0])
    assert p_dis == pytest.approx(150.0 * (e - 150.0) / 0.69076, rel=1e-12)
    assert p_dis < e**2 / (4 * 0.69076)

"""The DP of the vehicle with the fuel-cell system (paper_fchv_bop): net system power,
the stack's on/off state, start cost and wear weight (issue #25 item 4)."""

import numpy as np
import pytest

import fchv_dae as fd
from fchv_dae.errors import GridError
from fchv_dae.vehicles.fchv_optimum import _resolve
from fchv_dae.vehicles.fchv_quasi_static import QuasiStaticFCHV

#: coarse settings: these tests check the on/off behaviour, not the accuracy
FAST = {"soc_step": 1e-3, "p_step": 250.0}


@pytest.fixture(scope="module")
def bop():
    return fd.vehicles.get("paper_fchv_bop")


@pytest.fixture(scope="module")
def nedc(bop):
    with_cost = fd.optimal(bop, "NEDC", **FAST)
    free = fd.optimal(bop, "NEDC", params={"fc_ops.m_start": 0.0}, **FAST)
    return with_cost, free


def test_net_power_is_the_controllers_net_maximum(bop):
    """The plant's loads solved from their equations give, at the stack's maximum
    current, the net maximum the vehicle binds for its controllers."""
    _, _, values = _resolve(bop, "ECE15", None)
    fcs = QuasiStaticFCHV(bop, values).fc_system
    assert fcs is not None
    i_max = values["stack.i_max"]
    assert float(fcs.net_power(i_max)) == pytest.approx(values["fc_ops.p_max"], rel=1e-9)
    i, p_stack, p_plant, _ = fcs.at_net(np.array([0.0, 5000.0]))
    assert np.allclose(p_stack - p_plant, [0.0, 5000.0], atol=1e-6)
    assert np.all(p_plant > 0) and np.all(i > 0)  # a running system at zero net burns


def test_the_start_cost_gives_fewer_starts_and_no_less_hydrogen(nedc):
    with_cost, free = nedc
    a, b = with_cost.attrs, free.attrs
    assert a["fc_starts"] < b["fc_starts"]
    assert a["h2_consumed_g"] >= b["h2_consumed_g"]
    assert a["h2_corrected_g"] >= b["h2_corrected_g"]
    for ds in nedc:
        # a shortfall cheaper than a start may remain (fchv_onoff's docstring)
        assert ds.attrs["soc_final"] >= (ds.attrs["soc_target"] - 1e-9
                                         - ds.attrs["soc_shortfall_max"])
        # the reported hydrogen is the stack's plus a purge per start
        h2 = float(ds["h2_mass"].values[-1]) * 1e3  # kg
        assert h2 == pytest.approx(ds.attrs["h2_consumed_g"])
        starts = np.sum(np.diff(np.r_[0.0, ds["fc_on"].values]) > 0)
        assert starts == ds.attrs["fc_starts"]
        off = ds["fc_on"].values == 0
        assert np.all(ds["p_fc"].values[off] == 0) and np.all(ds["p_plant"].values[off] == 0)


def test_the_switch_makes_starts_free(bop, nedc):
    """start_cost=False is the m_start = 0 problem (no wear weight: the start costs
    nothing either way)."""
    free = fd.optimal(bop, "NEDC", start_cost=False, **FAST)
    assert free.attrs["fc_starts"] == nedc[1].attrs["fc_starts"]
    assert np.array_equal(free["p_fc"].values, nedc[1]["p_fc"].values)


def test_a_larger_wear_weight_never_increases_the_degradation(bop):
    deg = []
    for w in (0.0, 1.0, 10.0):
        ds = fd.optimal(bop, "ECE15", wear_weight=w, **FAST)
        deg.append(ds.attrs["fc_degradation_objective_pct"])
        assert ds.attrs["wear_weight"] == w
    assert np.all(np.diff(deg) <= 1e-12)
    assert deg[-1] < deg[0]  # the weight acts


def test_the_options_need_the_fuel_cell_system():
    veh = fd.vehicles.paper_fchv()
    with pytest.raises(GridError, match="fuel-cell system"):
        fd.optimal(veh, "ECE15", wear_weight=1.0, **FAST)
    with pytest.raises(GridError, match="fuel-cell system"):
        fd.optimal(veh, "ECE15", start_cost=False, **FAST)


def test_bad_wear_weight(bop):
    with pytest.raises(GridError, match="wear_weight"):
        fd.optimal(bop, "ECE15", wear_weight=-1.0, **FAST)


def test_replay_of_the_optimum(bop, nedc):
    """The optimum's net power through replay: the same hydrogen (purges included) and
    SOC."""
    ds = nedc[0]
    from fchv_dae.optimal import replay

    r = replay(bop, "NEDC", ds["p_fc"].values, on=ds["fc_on"].values)
    assert r["h2_g"] == pytest.approx(ds.attrs["h2_consumed_g"], rel=1e-9)
    assert np.allclose(r["soc"], ds["soc"].values, atol=1e-9)


def test_cli_options(capsys):
    from fchv_dae.cli import main

    assert main(["optimal", "--vehicle", "paper_fchv_bop", "--cycle", "ECE15",
                 "--soc-step", "0.001", "--p-step", "250", "--wear-weight", "1"]) == 0
    text = capsys.readouterr().out
    assert "FC starts" in text and "running cost" in text
    assert main(["optimal", "--cycle", "ECE15", "--soc-step", "0.001", "--p-step", "500",
                 "--no-start-cost"]) == 2
    assert "fuel-cell system" in capsys.readouterr().err


def test_the_optimum_holds_in_the_full_simulator(nedc):
    """The DP's on/off and net power as the controller's table in the simulator (IDAS,
    operating limits, slew): the same starts, the voltage loss and the SOC-corrected
    hydrogen within 2 % (NEDC, the coarse grid; measured at the default grid: 1 start
    each, 0.005523 % vs 0.005535 %, 38.05 g vs 37.89 g)."""
    from fchv_dae.optimal import simulate_optimum

    dp = nedc[0]
    sim = simulate_optimum(dp)
    assert sim.attrs["fc_starts"] == dp.attrs["fc_starts"]
    assert sim.attrs["fc_degradation_pct"] == pytest.approx(dp.attrs["fc_degradation_pct"],
                                                            rel=0.02)
    assert sim.attrs["h2_corrected_g"] == pytest.approx(dp.attrs["h2_corrected_g"], rel=0.02)


def test_the_timer_enforces_the_minimum_on_and_off_times(bop):
    """Free starts chatter (ECE15: 12 starts, 10 on-spells < 20 s, 7 off-spells < 10 s at
    this grid); the timer state leaves none and fewer starts; a generic check of the
    two-dimensional next mode of the solver too."""
    free = fd.optimal(bop, "ECE15", start_cost=False, **FAST)
    timed = fd.optimal(bop, "ECE15", start_cost=False, min_on_off=True, **FAST)
    assert free.attrs["fc_min_on_violations"] + free.attrs["fc_min_off_violations"] > 0
    assert timed.attrs["fc_min_on_violations"] == timed.attrs["fc_min_off_violations"] == 0
    assert timed.attrs["fc_starts"] < free.attrs["fc_starts"]
    assert timed.attrs["n_modes"] == 30  # 10 s off + 20 s on at 1 s steps

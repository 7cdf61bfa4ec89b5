"""A-ECMS (fchv_dae/hcu/aecms.py, issue #26 part 2): one causal tuning,
charge-sustaining where weaker ECMS feedback is not, and its measured gap to the DP
on NEDC (the docstring's number, read back)."""

import re
import warnings

import pytest

import fchv_dae as fd


@pytest.fixture(scope="module")
def veh():
    return fd.vehicles.paper_fchv(controller="aecms")


def _run(veh, cycle, **params):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fd.simulate(veh, cycle, params=params)


# (NEDC, 6 s: test_aecms_gap_to_the_dp_on_nedc checks its charge too)
@pytest.mark.parametrize("cycle", [pytest.param("NEDC", marks=pytest.mark.slow), "WLTC3b"])
def test_aecms_is_charge_sustaining(veh, cycle):
    # measured: NEDC +0.0010, WLTC 3b -0.0075. The same feedback without the demand
    # term (aecms.k_pf = 0, s0 1.6) ends WLTC 3b at -0.040 and NEDC at -0.012: the
    # equivalence factor that rises with the recent demand is what recovers the
    # charge of a high-demand end
    ds = _run(veh, cycle)
    assert abs(ds.attrs["delta_soc"]) <= 0.01
    assert ds["mode"].attrs["flag_meanings"] == "Drive Brake Standstill"
    assert ds.attrs["trace_rmse_kmh"] < 0.05
    if cycle == "WLTC3b":
        # the filtered demand follows the extra-high phase (up to 131 km/h)
        t = ds.time.values
        s = ds["aecms.s_eq"].values
        assert s[t > 1600].mean() > s[t < 1000].mean() + 0.3
        flat = _run(veh, cycle, **{"aecms.k_pf": 0.0, "aecms.s0": 1.6})
        assert flat.attrs["delta_soc"] < -0.02


def test_aecms_gap_to_the_dp_on_nedc(veh):
    """The exact equal-charge gap (DP to the run's own final SOC) is the docstring's,
    within 0.1 percentage point, and below today's ECMS (+2.87 %)."""
    from fchv_dae.hcu import aecms

    doc = re.search(r"NEDC +([+-][0-9.]+) %", aecms.__doc__)
    assert doc, "the module docstring lists the NEDC gap"
    promised = float(doc.group(1))
    a = _run(veh, "NEDC").attrs
    assert abs(a["delta_soc"]) <= 0.01  # (charge-sustaining: as on WLTC 3b below)
    dp = fd.optimal(fd.vehicles.paper_fchv(), "NEDC", soc_final=a["soc_final"]).attrs
    gap = 100 * (a["h2_consumed_g"] / dp["h2_consumed_g"] - 1)
    assert gap == pytest.approx(promised, abs=0.1)
    assert gap < 2.8

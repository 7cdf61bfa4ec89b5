"""The vehicle's solver tolerances (simulation.VEHICLE_OPTIONS) against tight ones.

Reference: the same run at reltol 1e-8 (and absolute tolerances 100x tighter), whose
own error is ~100x below the vehicle's. UDDS: ~1,000 table kinks and 396 events,
the packaged cycle where the vehicle tolerances closed the energy balance worst
(1.2e-7; hydrogen 7e-10 off, SOC 1e-8, measured)."""

import dataclasses
import warnings

import numpy as np
import pytest

import fchv_dae as fd
from fchv_dae.simulation import VEHICLE_OPTIONS


def test_the_vehicle_tolerances_give_the_tight_answers_on_udds():
    veh = fd.vehicles.paper_fchv()
    tight = dataclasses.replace(VEHICLE_OPTIONS, reltol=1e-8, abstol=1e-10, jit=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = fd.simulate(veh, "UDDS")
        ref = fd.simulate(veh, "UDDS", options=tight)
    # issue #13's bars are 1e-4 on hydrogen and 1e-6 on the balance; these are 100x
    # and 8x the measured errors: at reltol 3e-5 an event time is 2e-4 s off and the
    # balance 1.06e-6, at 1e-4 the hydrogen 1.2e-6 too (measured)
    assert ds.attrs["h2_consumed_g"] == pytest.approx(ref.attrs["h2_consumed_g"], rel=1e-7)
    np.testing.assert_allclose(ds["battery.soc"].values, ref["battery.soc"].values,
                               rtol=0, atol=1e-6)
    assert ds.attrs["n_events"] == ref.attrs["n_events"]
    np.testing.assert_allclose(ds["event_time"].values, ref["event_time"].values, rtol=0,
                               atol=1e-4)
    assert ds.attrs["energy_balance_error"] < 1e-6

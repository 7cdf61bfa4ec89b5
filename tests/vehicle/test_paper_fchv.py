"""The paper's FCHV on drive cycles: acceptance of the vehicle issue."""

import json
import warnings

import numpy as np
import pytest
import xarray as xr

import fchv_dae as fd
from fchv_dae.errors import ParameterError


@pytest.fixture(scope="module")
def veh():
    return fd.vehicles.paper_fchv()


@pytest.fixture(scope="module")
def nedc(veh):
    return fd.simulate(veh, fd.cycles.get("NEDC"))


def test_nedc_defaults(nedc):
    a = nedc.attrs
    # the driver follows NEDC's breakpoints to 4e-4 km/h RMSE (measured 3.8e-4, 9e-4 at
    # most: the launches wait for 2 mm/s of schedule); 0.01 km/h is 25 x that and a
    # hundredth of the feed-forward's absence (test_driver's ramp)
    assert a["trace_rmse_kmh"] < 0.01 and a["trace_max_error_kmh"] < 0.01
    # conservation of energy over every integrated term: the solver's error only
    # (measured 2e-9; 1e-6, the accuracy every packaged cycle meets, issue #13)
    assert a["energy_balance_error"] < 1e-6
    # SOC stays inside the HCU's band [SOC_low, SOC_up] = [0.6, 0.8]
    soc = nedc["soc"].values
    assert soc.min() > 0.6 and soc.max() < 0.8
    # distance of NEDC from its breakpoints (11.028 km) is driven
    assert a["distance_km"] == pytest.approx(11.028, abs=0.01)
    # plausibility: the hydrogen's LHV must cover the road load at least once over
    # (aero + rolling = 1.64 MJ at 120 MJ/kg -> >= 124 g/100 km), and a 55 % stack
    # behind 95 % converters and a ~90 % motor needs well below 3x that
    assert 150 < a["h2_g_per_100km"] < 500
    # the headline numbers themselves (README; every pinned run: tests/reference), at
    # the model's accuracy of 1e-6: a halved hydrogen mass constant fails here
    assert a["h2_consumed_g"] == pytest.approx(35.5577, rel=1e-5)
    assert a["h2_g_per_100km"] == pytest.approx(a["h2_consumed_g"] / a["distance_km"] * 100,
                                                rel=1e-12)
    # the modes NEDC can reach occur (Power_FC needs SOC < SOC_low, which NEDC at
    # SOC0 = 70 % does not reach)
    for mode in ("Start", "Accel_FCBat", "Cruise", "RE_Brake", "Pause"):
        assert a[f"time_in_{mode}_s"] > 0, mode
    total = sum(a[k] for k in a if k.startswith("time_in_"))
    assert total == pytest.approx(1180.0, abs=1e-6)
    assert set(nedc["event_to"].values) >= {"Start", "Cruise", "RE_Brake", "Pause"}


def test_metrics_known_to_studies_are_reported(nedc):
    from fchv_dae.study.spec import known_metrics

    assert set(known_metrics()) <= set(nedc.attrs)
    # sizing metrics: N v_nom_cell i_nom = 117 x (45/65 V) x 133.3 A; P_th as set
    assert nedc.attrs["fc_nominal_power_w"] == pytest.approx(117 * 45 / 65 * 133.3, rel=1e-12)
    assert nedc.attrs["hcu_p_threshold_w"] == 8000.0


def test_nedc_outputs_and_netcdf(nedc, tmp_path):
    for name in ("speed", "speed_ref", "ap", "mode", "soc", "p_request", "p_fc", "p_batt",
                 "p_motor", "p_friction_brake", "i_fc", "v_fc", "v_batt", "h2_mass"):
        assert name in nedc, name
        assert np.all(np.isfinite(nedc[name].values)), name
    assert nedc["mode"].attrs["flag_meanings"].split()[0] == "Start"
    assert -1.0 <= nedc["ap"].min() and nedc["ap"].max() <= 1.0
    # the paper's Fig. 8: AP over NEDC between about -0.2 and 0.6 (AP relative to the
    # motor envelope T_max(w), Fig. 12; measured -0.18 and 0.50)
    assert -0.3 < nedc["ap"].min() < -0.1 and 0.4 < nedc["ap"].max() < 0.65
    # the bus is held at 500 V by the battery converter
    np.testing.assert_allclose(nedc["batt_conv.v_high"].values, 500.0, rtol=1e-9)
    path = tmp_path / "nedc.nc"
    fd.core.save_netcdf(nedc, path)
    xr.testing.assert_identical(nedc, fd.core.load_netcdf(path))


def _ece(veh, **p):
    return fd.simulate(veh, fd.cycles.get("ECE15"), params=p).attrs


def test_more_cells_use_less_hydrogen(veh):
    # at the same power a larger stack runs each cell at lower current density,
    # higher cell voltage and so higher efficiency
    assert _ece(veh, **{"stack.n_cells": 160})["h2_consumed_g"] < \
        _ece(veh, **{"stack.n_cells": 80})["h2_consumed_g"]


def test_lower_initial_soc_costs_hydrogen(veh):
    lo, hi = _ece(veh, **{"battery.soc0": 0.65}), _ece(veh, **{"battery.soc0": 0.75})
    assert lo["h2_consumed_g"] > hi["h2_consumed_g"]
    assert lo["soc_initial"] == pytest.approx(0.65)


def test_soc_low_starts_power_fc(veh):
    # paper sec. 3.2: below SOC_low the HCU enters Power_FC, the battery is disabled
    # and the stack alone drives; with SOC_low under the initial SOC it never does
    on = _ece(veh, **{"battery.soc0": 0.58})
    off = _ece(veh, **{"battery.soc0": 0.58, "hcu.soc_low": 0.5})
    assert on["time_in_Power_FC_s"] > 10.0 and off["time_in_Power_FC_s"] == 0.0
    # disabled, the battery is only charged (by regeneration), never discharged
    assert on["soc_final"] >= on["soc_initial"] > off["soc_final"] - 0.05


def test_soc_high_stops_regeneration(veh):
    # above SOC_up braking energy goes to the friction brakes only
    full = _ece(veh, **{"battery.soc0": 0.79, "hcu.soc_high": 0.77})
    room = _ece(veh, **{"battery.soc0": 0.79, "hcu.soc_high": 0.9})
    def friction(a):
        return a["energy_wheel_f.e_brake_J"] + a["energy_wheel_r.e_brake_J"]

    assert friction(full) > 5e4 > friction(room)
    assert full["soc_final"] < room["soc_final"]


@pytest.mark.parametrize("params, match", [
    ({"stack.ncells": 100}, "did you mean stack.n_cells"),
    ({"stack.n_cells": 0}, "outside its bounds"),
    ({"stack.n_cells": 100.5}, "whole number"),
    ({"battery.soc0": 70}, "fraction"),
    ({"hcu.soc_low": 0.8, "hcu.soc_high": 0.6}, "below"),
    ({"battery.soc0": 0.005}, "above the empty limit"),
    ({"hcu.p_threshold": 30000.0}, "maximum power"),
    ({"stack.F": 96000.0}, "physical constant"),
    ({"hcu.ap_threshold": float("nan")}, "not finite"),
])
def test_bad_parameters_are_typed_errors(veh, params, match):
    with pytest.raises(ParameterError, match=match):
        fd.simulate(veh, fd.cycles.get("ECE15"), params=params)


def test_vehicle_mass_synonym(veh):
    light = _ece(veh, **{"vehicle.mass": 600.0})
    heavy = _ece(veh, **{"vehicle.mass": 900.0})
    assert heavy["h2_consumed_g"] > light["h2_consumed_g"]
    # the driver's estimates follow the vehicle (derived parameters)
    p = json.loads(heavy["parameters"])
    assert p["driver.m_est"] == pytest.approx(900.0 + 2 * 0.5 / 0.3 ** 2)
    assert p["driver.f_roll_est"] == pytest.approx(0.009 * 900.0 * 9.81)
    # and so the trace is followed as well as at the paper's mass
    assert heavy["trace_rmse_kmh"] < 0.05


def test_derived_parameters_cannot_be_set(veh):
    with pytest.raises(ParameterError, match="hcu.wheel_radius.*derived.*wheel_f.re"):
        _ece(veh, **{"hcu.wheel_radius": 0.35})
    rows = {r["path"]: r for r in veh.parameter_table()}
    assert rows["hcu.brake_torque_max"]["derived"] == "driver.f_brake_max*wheel_f.re"
    assert rows["hcu.brake_torque_max"]["default"] == pytest.approx(1650.0)


@pytest.mark.parametrize("name", ["EUDC", "UDDS", "HWFET", "US06", "WLTC3a", "WLTC3b"])
def test_every_packaged_cycle_runs(veh, name):
    ds = fd.simulate(veh, fd.cycles.get(name))
    a = ds.attrs
    # no guard fires twice at one crossing (a located event is on the firing side)
    times, guards = ds["event_time"].values, ds["event_guard"].values
    twice = [(g, t) for g, t, g2, t2 in zip(guards, times, guards[1:], times[1:], strict=False)
             if g == g2 and t2 - t < 1e-3]
    assert not twice
    assert np.isfinite(a["h2_consumed_g"]) and a["h2_consumed_g"] > 0
    assert a["energy_balance_error"] < 0.01
    # a miss is reported, never a crash
    assert np.isfinite(a["trace_rmse_kmh"])


def test_us06_launch_keeps_the_battery_off_its_fold(veh):
    # US06's 3.7 m/s^2 launch in Start (FC off) once drove the battery to its
    # matched-load power E^2/(4R) (IDAS convergence failure at t = 10.7 s); the
    # inverter's DC-link limit keeps the battery at or above its cut-off voltage
    ds = fd.simulate(veh, fd.cycles.get("US06"))
    v_min = 150.0  # battery.v_min
    assert float(ds["battery.v"].min()) > v_min - 0.5
    e2_4r = ds["battery.e"] ** 2 / (4 * 0.69076)
    assert float((e2_4r - ds["p_batt"]).min()) > 2000.0


@pytest.mark.parametrize("params, warns", [
    ({}, False),                                               # 8 kW <= 10.8 kW
    ({"hcu.p_threshold": 10500.0}, False),
    ({"hcu.p_threshold": 12000.0}, True),                      # nominal < P_th < maximum
    ({"hcu.p_threshold": 9000.0, "stack.n_cells": 90}, True),  # 90 cells: 8.3 kW nominal
])
def test_p_threshold_above_nominal_is_a_rule_warning(veh, params, warns):
    """Issue #26: the paper's rule is P_th <= FC nominal power (10.8 kW for 117
    cells); the check compared with the maximum power (15.0 kW) only. Above the
    maximum it is an error (test_bad_parameters_are_typed_errors); between nominal
    and maximum a valid vehicle that breaks the paper's rule: a RuleWarning, also a
    line of the Dataset's warnings."""
    from fchv_dae.errors import RuleWarning

    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        ds = fd.simulate(veh, fd.cycles.get("ECE15"), params=params)
    rules = [w for w in got if issubclass(w.category, RuleWarning)]
    assert len(rules) == int(warns)
    assert ("RuleWarning: paper_fchv: P_th (hcu.p_threshold) is above the stack's nominal power"
            in ds.attrs["warnings"]) == warns
    if warns:
        assert "the paper sets P_th <= FC nominal power" in str(rules[0].message)


def _graded(grade):
    base = fd.cycles.get("ECE15")
    return fd.cycles.DriveCycle(name=f"ECE15 at {grade:+.0%}", time=base.time,
                                speed=base.speed, grade=np.full(base.time.shape, grade),
                                source="ECE15 on a constant grade", description="")


def test_a_grade_costs_uphill_and_returns_downhill(veh):
    """Issue #32: no vehicle test drove on a grade (a flipped grade force took NEDC at
    +2 % from 54.78 to 17.91 g unseen). ECE15 at +2 %, 0 and -2 %: the grade work is
    m g sin(atan(0.02)) times the distance (139.8 kJ, to 1e-6), and the corrected
    hydrogen rises uphill and falls downhill by that work valued at the flat run's
    hydrogen per joule of battery energy, within [0.7, 1.5] of it (measured: +2.29 g
    = 1.29 x, -1.57 g = 0.89 x; the marginal cost of power is above the mean uphill,
    the returned energy passes through the battery downhill)."""
    runs = {g: fd.simulate(veh, _graded(g)).attrs for g in (0.02, 0.0, -0.02)}
    flat = runs[0.0]
    k = flat["h2_value_of_battery_energy_g_per_MJ"] * 1e-6  # g/J
    for g in (0.02, -0.02):
        a = runs[g]
        work = 700.0 * 9.81 * np.sin(np.arctan(g)) * a["distance_km"] * 1e3
        assert a["energy_body.e_grade_J"] == pytest.approx(work, rel=1e-6)
        dh = a["h2_corrected_g"] - flat["h2_corrected_g"]
        assert np.sign(dh) == np.sign(g)
        assert 0.7 * abs(work) * k < abs(dh) < 1.5 * abs(work) * k
        assert a["trace_max_error_kmh"] < 0.05 and a["energy_balance_error"] < 1e-6

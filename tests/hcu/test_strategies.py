"""The controller interface on the paper vehicle: a controller written here, the
paper HCU's power split (paper sec. 3.2, Table 3), the battery limits every
controller keeps, and ECMS's charge sustenance."""

import json
import warnings

import numpy as np
import pytest
import sympy as sp

import fchv_dae as fd
from fchv_dae.core import Assign, Discrete, Parameter, hysteresis
from fchv_dae.hcu import EnergyController


class Thermostat(EnergyController):
    """Stack on at full nominal power below soc_on, off above soc_off (no registry)."""

    soc_on = Parameter(0.62, "1", "stack on below this SOC", bounds=(0.0, 1.0))
    soc_off = Parameter(0.64, "1", "stack off above this SOC", bounds=(0.0, 1.0))
    mode = Discrete(1, "1", "thermostat state", labels={1: "Off", 2: "On"}, role="mode")
    s_on = Discrete(0, "1", "stack on")

    def equations(self):
        on = sp.Eq(self.mode, 2)
        return super().equations() + [
            sp.Eq(self.tau_ref, sp.Piecewise((-self.regen_torque(), self.ap.u < 0),
                                             (self.ap.u * self.t_avail, True))),
            sp.Eq(self.brake_torque, sp.Piecewise((self.friction_torque(), self.ap.u < 0),
                                                  (0, True))),
            sp.Eq(self.p_fc_want, sp.Piecewise((self.p_fc_nominal.u, on), (0, True))),
            sp.Eq(self.p_dc_max, self.eta_batt_path * self.p_batt_out_max()
                  + self.eta_fc_path * sp.Piecewise((self.p_fc_nominal.u, on), (0, True))),
            sp.Eq(self.motor_enable, 1),
        ]

    def events(self):
        return super().events() + hysteresis("SOC<soc_on", self.s_on, -self.soc.u,
                                             -self.soc_off, -self.soc_on) + [
            Assign(self.mode, sp.Piecewise((2, sp.Eq(self.s_on, 1)), (1, True)))]


def _quiet_sim(veh, cycle, **params):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fd.simulate(veh, cycle, params=params)


def _in_mode(ds, name):
    """Samples in mode ``name`` away from its switching instants (1 s margin)."""
    a = ds["mode"].attrs
    code = dict(zip(a["flag_meanings"].split(), a["flag_values"], strict=True))[name]
    m = ds["mode"].values == code
    steady = m & np.roll(m, 1) & np.roll(m, -1)
    return steady


def test_a_controller_defined_here_runs_in_the_paper_vehicle():
    veh = fd.vehicles.paper_fchv(controller=Thermostat())
    ds = _quiet_sim(veh, "ECE15", **{"battery.soc0": 0.63})
    assert ds["mode"].attrs["flag_meanings"] == "Off On"
    assert ds.attrs["time_in_On_s"] > 5 and ds.attrs["time_in_Off_s"] > 5
    on = _in_mode(ds, "On")
    # on: the stack gives its nominal power (the cap never bites at SOC < 0.64)
    np.testing.assert_allclose(ds["p_fc"].values[on], ds.attrs["fc_nominal_power_w"],
                               rtol=1e-6)
    assert "controller.soc_on" in {r["path"] for r in veh.parameter_table()}


@pytest.fixture(scope="module")
def hcu_veh():
    return fd.vehicles.paper_fchv()


def test_power_fc_disables_the_battery(hcu_veh):
    ds = _quiet_sim(hcu_veh, "ECE15", **{"battery.soc0": 0.58})
    sel = _in_mode(ds, "Power_FC")
    assert sel.sum() > 10
    assert np.max(np.abs(ds["battery.i"].values[sel])) < 0.5


def test_cruise_holds_the_battery_current_at_zero(hcu_veh):
    # the paper's Table 3: P_fc = P_mot, battery off (recharge option off)
    ds = _quiet_sim(hcu_veh, "NEDC", **{"hcu.cruise_recharge": 0})
    sel = _in_mode(ds, "Cruise")
    assert sel.sum() > 300
    assert np.max(np.abs(ds["battery.i"].values[sel])) < 0.5


def test_regeneration_within_the_charge_capability(hcu_veh):
    ds = _quiet_sim(hcu_veh, "US06")
    charge = -ds["p_batt"].values
    assert charge.max() > 5e3  # US06 brakes hard: the limit is reached
    assert np.all(charge <= ds["battery.p_chg_max"].values * (1 + 1e-6) + 1.0)


@pytest.mark.parametrize("params", [
    # the aggressive settings that used to end at SOC 0.964
    {"battery.soc0": 0.79, "hcu.p_threshold": 1000.0, "hcu.ap_threshold": 0.1},
    # a large stack run at nominal power most of the time (the study's corner)
    {"stack.n_cells": 160, "hcu.p_threshold": 2000.0, "hcu.ap_threshold": 0.1,
     "hcu.v_threshold": 2.0, "battery.soc0": 0.75},
])
def test_no_mode_charges_above_soc_up(hcu_veh, params):
    ds = _quiet_sim(hcu_veh, "NEDC", **params)
    assert float(ds["soc"].max()) <= 0.8 + 1e-3


def test_battery_cannot_pass_full_charge():
    # a controller that ignores the charge capability hits the battery's terminal event
    from fchv_dae.errors import TerminalEventError

    class Greedy(Thermostat):
        def equations(self):
            eqs = super().equations()
            return [e for e in eqs if e.lhs != self.p_fc_ref] + [
                sp.Eq(self.p_fc_ref, self.p_fc_max.u)]

    veh = fd.vehicles.paper_fchv(controller=Greedy(soc_on=0.99, soc_off=1.0))
    with pytest.raises(TerminalEventError, match="battery is full"):
        _quiet_sim(veh, "ECE15", **{"battery.soc0": 0.97})


def test_thresholds_move_the_mode_times(hcu_veh):
    # EUDC, time in Accel_FCBat (measured): 34 s at the defaults (AP_th 0.3), 5 s at
    # AP_th 0.45, 56 s at AP_th 0.2; with AP_th 0.1 (so that P_th binds) 132 s at
    # P_th 4 kW and 38 s at 10 kW. Margins of ~1.5-2x, so the test fails if a
    # threshold stops acting, not on solver noise.
    def accel(**p):
        return _quiet_sim(hcu_veh, "EUDC", **p).attrs["time_in_Accel_FCBat_s"]

    base = accel()
    assert 20.0 < base
    assert accel(**{"hcu.ap_threshold": 0.45}) < 0.5 * base
    assert accel(**{"hcu.ap_threshold": 0.2}) > 1.3 * base
    assert accel(**{"hcu.ap_threshold": 0.1, "hcu.p_threshold": 4000.0}) > \
        2.0 * accel(**{"hcu.ap_threshold": 0.1, "hcu.p_threshold": 10000.0})
    slow = _quiet_sim(hcu_veh, "ECE15", **{"hcu.v_threshold": 12.0}).attrs
    fast = _quiet_sim(hcu_veh, "ECE15", **{"hcu.v_threshold": 2.0}).attrs
    assert slow["time_in_Start_s"] > fast["time_in_Start_s"] + 20.0


# (UDDS and HWFET, 11 s: the same check on two more cycles; NEDC and WLTC 3b, the
# largest SOC swing, in the default run)
@pytest.mark.parametrize("cycle", ["NEDC", pytest.param("UDDS", marks=pytest.mark.slow),
                                   pytest.param("HWFET", marks=pytest.mark.slow), "WLTC3b"])
def test_ecms_is_charge_sustaining(cycle):
    ds = _quiet_sim(fd.vehicles.paper_fchv(controller="ecms"), cycle)
    assert abs(ds.attrs["delta_soc"]) <= 0.01
    # and within what the s0 parameter's description (fchv params) promises
    import re

    from fchv_dae.hcu.ecms import ECMS
    promised = float(re.search(r"\|delta SOC\| <= ([0-9.]+)", ECMS.s0.description).group(1))
    assert abs(ds.attrs["delta_soc"]) <= promised
    assert ds["mode"].attrs["flag_meanings"] == "Drive Brake Standstill"
    assert ds.attrs["trace_rmse_kmh"] < 0.05


def test_unknown_controller_is_a_clear_error():
    from fchv_dae.errors import ParameterError

    with pytest.raises(ParameterError, match="did you mean 'ecms'"):
        fd.vehicles.paper_fchv(controller="ecsm")


class _NoDCLimit(Thermostat):
    """The Thermostat without its p_dc_max equation (a forgotten output)."""

    def equations(self):
        eqs = super().equations()
        return [e for e in eqs if self.p_dc_max not in e.lhs.free_symbols
                or e in EnergyController.equations(self)]


def test_a_controller_missing_an_output_equation_is_one_line_naming_it():
    from fchv_dae.core.flatten import flatten
    from fchv_dae.errors import ModelError

    # checked when the model is flattened (a model served from the disk cache was
    # checked when it was built), before the structural check of the whole model
    veh = fd.vehicles.paper_fchv(controller=_NoDCLimit())
    for build in (lambda: flatten(veh), lambda: fd.simulate(veh, "ECE15")):
        with pytest.raises(ModelError) as exc:
            build()
        text = str(exc.value)
        assert "\n" not in text and "_NoDCLimit" in text and "p_dc_max (the DC-link" in text
        assert "tau_ref" not in text  # only the missing one is named
    flatten(fd.vehicles.paper_fchv(controller=Thermostat()))  # the complete one passes


def test_a_parameter_of_another_controller_says_which_to_select(hcu_veh):
    from fchv_dae.errors import ParameterError

    with pytest.raises(ParameterError, match=r"'ecms' is another controller, this vehicle "
                       r"runs 'hcu'; select it with --controller ecms"):
        fd.simulate(hcu_veh, "ECE15", params={"ecms.s0": 2.0})
    with pytest.raises(ParameterError, match="runs 'ecms'; select it with --controller hcu"):
        fd.simulate(fd.vehicles.paper_fchv(controller="ecms"), "ECE15",
                    params={"hcu.ap_threshold": 0.3})
    with pytest.raises(ParameterError, match="did you mean hcu.ap_threshold"):  # as before
        fd.simulate(hcu_veh, "ECE15", params={"hcu.ap_treshold": 0.3})


@pytest.mark.parametrize("name", ["ecms", "fc_alone"])
def test_pedal_modes_follow_the_pedal_and_standstill(name):
    # EnergyController.pedal_mode (shared by ECMS and fuel cell alone): Standstill at
    # rest with no pedal, Brake with the decelerator, Drive otherwise; samples 1 s away
    # from the switching instants, beyond the pedal dead band ap_eps = 0.01
    ds = _quiet_sim(fd.vehicles.paper_fchv(controller=name), "ECE15")
    assert ds["mode"].attrs["flag_meanings"] == "Drive Brake Standstill"
    ap, v = ds["ap"].values, ds["speed"].values
    for mode in ("Drive", "Brake", "Standstill"):
        assert _in_mode(ds, mode).any()
    assert np.all(ap[_in_mode(ds, "Brake")] < 0)
    assert np.all(v[_in_mode(ds, "Standstill")] < 0.2)
    assert np.all(ap[_in_mode(ds, "Drive")] > -0.01)


@pytest.mark.parametrize("controller, standstill", [("hcu", "Pause"), ("ecms", "Standstill"),
                                                    ("fc_alone", "Standstill")])
def test_a_stopped_vehicle_is_at_standstill(controller, standstill):
    """Issue #26: at the schedule's stops the driver releases the pedal and every
    controller is in its standstill mode (motor disabled), 2 s after the car stopped.
    Before, fc_alone's pedal settled at -0.006..-0.012 inside the brake switch's
    hysteresis band, so it stayed in Brake with the motor's 300 W no-load loss on at
    every stop."""
    ds = _quiet_sim(fd.vehicles.paper_fchv(controller=controller), "ECE15")
    a = ds["mode"].attrs
    code = dict(zip(a["flag_meanings"].split(), a["flag_values"], strict=True))[standstill]
    stopped = (ds["speed_ref"].values == 0) & (np.abs(ds["speed"].values) < 0.1)
    settled = stopped & np.roll(stopped, 1) & np.roll(stopped, 2)  # 2 s into the stop
    settled[:2] = stopped[:2]
    assert settled.sum() >= 55  # ECE15 stands still 58 s of its 195 s
    assert np.all(ds["mode"].values[settled] == code)
    # the pedal is released there: only the driver's P term on the last creep, inside
    # the half dead band ap_eps/2 = 0.005 where the brake switch turns off
    assert np.max(np.abs(ds["ap"].values[settled])) < 0.005
    # the motor is disabled: no 300 W no-load loss, only the iron term's k_fe w_eps = 3 W
    assert np.all(ds["motor.p_loss"].values[settled] < 5.0)


def test_pmp_shoots_its_costate_to_the_target_and_meets_the_dp():
    """Issue #26: PMP finds the constant costate whose run ends at the initial SOC
    (within shoot_tol = 1e-4) and is the DP's equal: on ECE15 2.3672 g at SOC 0.70004
    against the DP's 2.3678 g to that SOC (the forward model is a little cheaper than
    the quasi-static one: -0.02 %). Tolerance 0.5 %: the issue's bound."""
    veh = fd.vehicles.paper_fchv(controller="pmp")
    ds = _quiet_sim(veh, "ECE15")
    a = ds.attrs
    assert abs(a["soc_final"] - a["soc_initial"]) <= 1e-4
    assert np.isnan(a["pmp_t_jump_s"]) and a["pmp_costate"] == a["pmp_costate_2"]
    tuned = json.loads(a["tuned_parameters"])
    assert tuned == {"pmp.costate": a["pmp_costate"]}
    dp = fd.optimal(fd.vehicles.paper_fchv(), "ECE15", soc_final=a["soc_final"])
    assert a["h2_consumed_g"] == pytest.approx(dp.attrs["h2_consumed_g"], rel=5e-3)
    # shoot = 0: the given costate, one run, nothing tuned
    once = _quiet_sim(veh, "ECE15", **{"pmp.shoot": 0, "pmp.costate": a["pmp_costate"]})
    assert "tuned_parameters" not in once.attrs
    assert once.attrs["soc_final"] == a["soc_final"]


@pytest.mark.slow  # (8 s: two shootings; the shooting itself is tested in the default run)
def test_pmp_jumps_its_costate_at_the_charge_limit():
    """Where the constant costate's run reaches the charge limit (here SOC_up lowered
    to 0.7005 on ECE15, the run reaches 0.7008), the costate jumps once: a lower
    first-arc costate that just reaches the limit, a higher one after the jump, which
    ends the run at the target."""
    veh = fd.vehicles.paper_fchv(controller="pmp")
    a = _quiet_sim(veh, "ECE15", **{"pmp.soc_high": 0.7005}).attrs
    assert abs(a["soc_final"] - a["soc_initial"]) <= 1e-4
    # measured: 1.547 until 157.5 s, 1.724 after, 70 runs
    assert a["pmp_costate_2"] > a["pmp_costate"]
    assert 0 < a["pmp_t_jump_s"] < 195
    assert a["pmp_shooting_runs"] > 4


class FullStack(EnergyController):
    """Asks the stack for its maximum power at every instant (no registry)."""

    mode = Discrete(1, "1", "state", labels={1: "Full"}, role="mode")

    def equations(self):
        return super().equations() + [
            sp.Eq(self.tau_ref, sp.Piecewise((-self.regen_torque(), self.ap.u < 0),
                                             (self.ap.u * self.t_avail, True))),
            sp.Eq(self.brake_torque, sp.Piecewise((self.friction_torque(), self.ap.u < 0),
                                                  (0, True))),
            sp.Eq(self.p_fc_want, self.p_fc_max.u),
            sp.Eq(self.p_dc_max, self.sources_dc_limit(self.p_fc_max.u)),
            sp.Eq(self.motor_enable, 1),
        ]


def test_the_charge_cap_charges_at_exactly_the_batterys_capability():
    """Issue #32 (the cap's /eta_batt written *eta_batt changed no run): a controller
    asking the stack for its maximum power is capped so that the battery is charged at
    exactly its charge capability, P_fc_ref = (P_motor + P_chg/eta_b)/eta_fc: the
    battery's terminal power is -P_chg to the solver's accuracy wherever the cap binds
    (ECE15's first 55 s, before SOC_up is reached; the charge cut-off lowered to
    240 V brings the capability to 10.5 kW, below what the stack could push). With
    *eta_b it would be eta_b^2 P_chg, 10 % less."""
    ds = _quiet_sim(fd.vehicles.paper_fchv(controller=FullStack()), "ECE15",
                    **{"battery.v_max": 240.0})
    t = ds.time.values
    want, ref = ds["controller.p_fc_want"].values, ds["controller.p_fc_ref"].values
    capped = (want - ref > 100.0) & (t < 55.0) & (ds["controller.s_full"].values == 0)
    assert capped.sum() > 20
    np.testing.assert_allclose(ds["battery.p_elec"].values[capped],
                               -ds["battery.p_chg_max"].values[capped], rtol=1e-4)


def test_the_cruise_recharge_is_clipped():
    """Issue #32 (the recharge clip removed was caught by chance): in Cruise the HCU
    recharges at k_recharge (soc_target - SOC) clipped to [0, p_recharge_max]: on HWFET
    from SOC 0.62 (8 % below target: 4.8 kW unclipped) exactly 3 kW while the deficit
    exceeds 5 %, proportional below, none above the target (from SOC 0.75)."""
    veh = fd.vehicles.paper_fchv()
    low = _quiet_sim(veh, "HWFET", **{"battery.soc0": 0.62})
    rc, soc = low["hcu.p_recharge"].values, low["soc"].values
    cruise = _in_mode(low, "Cruise")
    deep = cruise & (soc < 0.7 - 0.05 - 1e-3)
    assert deep.sum() > 50
    np.testing.assert_allclose(rc[deep], 3000.0, rtol=1e-12)
    mid = cruise & (soc > 0.66) & (soc < 0.699)
    np.testing.assert_allclose(rc[mid], 60000.0 * (0.7 - soc[mid]), rtol=1e-9)
    assert rc.max() <= 3000.0 + 1e-9
    high = _quiet_sim(veh, "HWFET", **{"battery.soc0": 0.75})
    above = high["soc"].values > 0.7
    assert np.all(high["hcu.p_recharge"].values[above] == 0.0)

"""Hybrid control unit: six operating modes as a hybrid automaton.

Paper section 3 (Fig. 10-12, Table 3); spec ``shared/spec/MODEL.md`` section 8.

Every threshold comparison is a boolean discrete switched by zero-crossing
events, with a hysteresis band where the comparison would chatter:

============  ===========================  ======================  =================
switch        on when                      off when                band (choice)
============  ===========================  ======================  =================
s_drive       AP > ap_eps                  AP < ap_eps/2           pedal noise
s_brake       AP < -ap_eps                 AP > -ap_eps/2          pedal noise
s_ap          AP > ap_threshold + ap_band  AP < ap_threshold       ap_band = 0.01
s_p           P_req > p_threshold + p_band P_req < p_threshold     p_band = 200 W
s_v           v > v_threshold + v_band     v < v_threshold         v_band = 0.2 m/s
s_soc_low     SOC < soc_low                SOC > soc_low+soc_band  soc_band = 0.02
s_soc_high    SOC > soc_high               SOC < soc_high-soc_band soc_band = 0.02
s_stop        v < v_stop                   v > 2 v_stop            v_stop = 0.1 m/s
============  ===========================  ======================  =================

After each event the mode is recomputed (an :class:`~fchv_dae.core.Assign`),
in this priority:

6 Pause (v = 0 and AP = 0) > 4 RE_Brake (AP < 0) > 5 Power_FC (SOC < SOC_low)
> 2 Accel_FCBat (AP > AP_th and P_req > P_th) > 3 Cruise (v > V_th) > 1 Start.

Outputs (Fig. 12): motor torque reference ``AP * T_avail(w)`` in the driving
modes, where ``T_avail = min(T_max(w), k_margin (P_batt_max + eta P_fc_nom)/|w|)``
and a traction-control limit ``f_traction_max * re / ratio`` (without it
full pedal at low speed spins the wheels past the tyre's peak friction)
keep the demand within what tyres and sources can deliver (the battery
has no solution beyond its matched-load power, so the limit is a physical
necessity, not a tuning knob); in RE_Brake the braking torque asked at the wheels
``|AP| * brake_torque_max`` goes to the motor as regenerative torque up to its
envelope at that speed (``min(T_b/ratio, T_max)``, only while SOC < SOC_up),
the rest to the friction brakes. FC power asked of the stack: 0 (Start,
RE_Brake, Pause), nominal (Accel_FCBat), ``P_motor + P_recharge`` limited to
[0, P_max] (Cruise, Power_FC), with the recharge option
``P_recharge = clip(k_recharge (soc_target - SOC), 0, p_recharge_max)``.
DC-link power limit sent to the motor inverter, by mode (what the sources that
are on can deliver to the bus)::

    p_dc_max = eta_batt_path min(p_batt_max, P_dis) + eta_fc_path P_fc(mode)
    P_fc     = 0 (Start, RE_Brake, Pause), p_fc_nominal (Accel_FCBat),
               p_fc_max (Cruise, Power_FC)

with ``P_dis = v_min (E - v_min)/R`` the battery's discharge capability at its
cut-off voltage. Without it the battery alone (Start: FC off) can be asked more
than its matched-load power E^2/(4R) (15.9 kW at SOC 0.7), where
``V i = (E - R i) i`` has no root. ``T_avail`` (the driver's AP denominator) is
mode-independent on purpose: a mode-dependent one would make AP jump at every
Start <-> Accel_FCBat switch and chatter across AP_th.
Thresholds are parameters: ``ap_threshold`` [-], ``v_threshold`` [m/s],
``p_threshold`` [W], ``soc_low`` and ``soc_high`` as fractions (0-1).
"""

from __future__ import annotations

import sympy as sp

from ..core import (
    POSITIVE,
    Assign,
    Component,
    Discrete,
    Parameter,
    Port,
    RealSignal,
    Variable,
    hysteresis,
)

MODES = {1: "Start", 2: "Accel_FCBat", 3: "Cruise", 4: "RE_Brake", 5: "Power_FC", 6: "Pause"}
MODE_LABELS = {v: k for k, v in MODES.items()}


class HybridControlUnit(Component):
    """The paper's HCU (logic-threshold strategy). See the module docstring."""

    ap = Port(RealSignal, "pedal AP [-]")
    speed = Port(RealSignal, "vehicle speed [m/s]")
    soc = Port(RealSignal, "battery state of charge [-]")
    w_motor = Port(RealSignal, "motor speed [rad/s]")
    t_max = Port(RealSignal, "motor torque envelope at the current speed [N*m]")
    ratio = Port(RealSignal, "gear ratio [-]")
    p_motor = Port(RealSignal, "motor electrical power [W]")
    p_fc_nominal = Port(RealSignal, "stack nominal power [W]")
    p_fc_max = Port(RealSignal, "stack maximum power [W]")
    p_batt_avail = Port(RealSignal, "battery discharge power capability [W]")
    tau_ref_out = Port(RealSignal, "motor torque reference [N*m]")
    brake_out = Port(RealSignal, "friction brake torque per wheel [N*m]")
    p_fc_ref_out = Port(RealSignal, "power asked of the stack [W]")
    motor_enable_out = Port(RealSignal, "motor enable [0/1]")
    p_dc_max_out = Port(RealSignal, "DC-link power limit for the motor inverter [W]")

    ap_threshold = Parameter(0.3, "1", "AP_th (spec sec. 8 choice)", bounds=(0.0, 1.0))
    v_threshold = Parameter(20 / 3.6, "m/s", "V_th = 20 km/h (spec sec. 8 choice)",
                            bounds=(0.0, None))
    p_threshold = Parameter(8000.0, "W", "P_th (spec sec. 8 choice)", bounds=(0.0, None))
    soc_low = Parameter(0.6, "1", "SOC_low (spec sec. 8 choice: 60 %)", bounds=(0.0, 1.0))
    soc_high = Parameter(0.8, "1", "SOC_up (spec sec. 8 choice: 80 %)", bounds=(0.0, 1.0))
    soc_target = Parameter(0.7, "1", "SOC the recharge option aims at (choice)",
                           bounds=(0.0, 1.0))
    p_recharge_max = Parameter(3000.0, "W", "largest recharge power (choice)", bounds=(0, None))
    k_recharge = Parameter(60000.0, "W", "recharge power per unit SOC deficit (choice: "
                           "3 kW at 5 % below target)", bounds=(0, None))
    brake_torque_max = Parameter(1650.0, "N*m", "wheel braking torque at AP = -1 "
                                 "(= driver f_brake_max * re; choice)", bounds=(0, None))
    n_brakes = Parameter(2.0, "1", "braked wheels sharing the friction torque", bounds=(1, None))
    ap_eps = Parameter(0.01, "1", "pedal dead band for drive/brake/pause (choice)",
                       bounds=(0.0, None))
    ap_band = Parameter(0.01, "1", "hysteresis of AP vs AP_th (choice)", bounds=(0.0, None))
    p_band = Parameter(200.0, "W", "hysteresis of P_req vs P_th (choice)", bounds=(0.0, None))
    v_band = Parameter(0.2, "m/s", "hysteresis of v vs V_th (choice)", bounds=(0.0, None))
    soc_band = Parameter(0.02, "1", "hysteresis of the SOC limits (choice)", bounds=(0.0, None))
    v_stop = Parameter(0.1, "m/s", "speed taken as standstill (choice)", bounds=(0.0, None))
    p_batt_max = Parameter(15e3, "W", "battery discharge power limit (choice); the HCU "
                           "also caps it at the battery's capability v_min (E - v_min)/R, "
                           "which keeps it below the matched-load fold E^2/(4R) (15.9 kW "
                           "at SOC 0.7, 19.8 kW full)", bounds=(0.0, None))
    eta_fc_path = Parameter(0.95, "1", "FC converter efficiency assumed by the HCU",
                            bounds=(0.0, 1.0))
    eta_batt_path = Parameter(0.95, "1", "battery converter efficiency assumed by the HCU "
                              "(spec sec. 4; paper_fchv binds it to batt_conv.eta)",
                              bounds=(0.0, 1.0))
    f_traction_max = Parameter(5500.0, "N", "traction-control force limit at the tyres "
                               "(0.8 of the tyre peak mu*m*g for 700 kg; choice)",
                               bounds=POSITIVE)
    wheel_radius = Parameter(0.3, "m", "wheel radius used by the traction limit (Table 2)",
                             bounds=POSITIVE)
    k_motor_margin = Parameter(0.85, "1", "share of the available electrical power given "
                               "to the shaft (margin for motor losses; choice)",
                               bounds=(0.0, 1.0))

    mode = Discrete(6, "1", "HCU operating mode", labels=MODES)
    s_drive = Discrete(0, "1", "AP > 0 (accelerator pressed)")
    s_brake = Discrete(0, "1", "AP < 0 (decelerator pressed)")
    s_ap = Discrete(0, "1", "AP > AP_th")
    s_p = Discrete(0, "1", "P_req > P_th")
    s_v = Discrete(0, "1", "v > V_th")
    s_soc_low = Discrete(0, "1", "SOC < SOC_low")
    s_soc_high = Discrete(0, "1", "SOC > SOC_up (no regenerative braking)")
    s_stop = Discrete(0, "1", "v = 0")

    tau_ref = Variable(0.0, "N*m", "motor torque reference")
    t_avail = Variable(400.0, "N*m", "drive torque available: envelope and power limit")
    brake_torque = Variable(0.0, "N*m", "friction brake torque, all wheels")
    brake_demand = Variable(0.0, "N*m", "braking torque asked at the wheels")
    p_request = Variable(0.0, "W", "request power T_ref * w_motor")
    p_recharge = Variable(0.0, "W", "recharge power (Cruise, Power_FC)")
    p_fc_ref = Variable(0.0, "W", "power asked of the stack")
    p_dc_max = Variable(12330.0, "W", "DC-link power limit: sources on in this mode")
    fc_enable = Variable(0.0, "1", "FC enable")
    motor_enable = Variable(0.0, "1", "motor enable")
    battery_enable = Variable(1.0, "1", "battery enable (discharge allowed)")

    def _is(self, k):
        return sp.Eq(self.mode, k)

    def equations(self):
        ap = self.ap.u
        regen_ok = 1 - self.s_soc_high
        w_abs = sp.sqrt(self.w_motor.u**2 + 1)
        p_avail = self.k_motor_margin * (self.p_batt_max
                                         + self.eta_fc_path * self.p_fc_nominal.u)
        drive_tau = ap * self.t_avail
        brake_dem = sp.Max(-ap, 0) * self.brake_torque_max
        regen = regen_ok * sp.Min(brake_dem / self.ratio.u, self.t_max.u)
        rc = sp.Max(0, sp.Min(self.p_recharge_max,
                              self.k_recharge * (self.soc_target - self.soc.u)))
        follow = sp.Min(self.p_fc_max.u, sp.Max(0, self.p_motor.u + self.p_recharge))
        return [
            sp.Eq(self.t_avail, sp.Min(self.t_max.u, p_avail / w_abs,
                                       self.f_traction_max * self.wheel_radius
                                       / self.ratio.u)),
            sp.Eq(self.brake_demand, brake_dem),
            sp.Eq(self.tau_ref, sp.Piecewise((0, self._is(6)), (-regen, self._is(4)),
                                             (drive_tau, True))),
            sp.Eq(self.brake_torque, sp.Piecewise(
                (sp.Max(brake_dem - sp.Abs(self.tau_ref) * self.ratio.u, 0), self._is(4)),
                (0, True))),
            sp.Eq(self.p_request, self.tau_ref * self.w_motor.u),
            sp.Eq(self.p_recharge, sp.Piecewise((rc, sp.Or(self._is(3), self._is(5))),
                                                (0, True))),
            sp.Eq(self.p_fc_ref, sp.Piecewise((self.p_fc_nominal.u, self._is(2)),
                                              (follow, sp.Or(self._is(3), self._is(5))),
                                              (0, True))),
            sp.Eq(self.p_dc_max, self.eta_batt_path * sp.Min(self.p_batt_max,
                                                              self.p_batt_avail.u)
                  + self.eta_fc_path * sp.Piecewise(
                      (self.p_fc_nominal.u, self._is(2)),
                      (self.p_fc_max.u, sp.Or(self._is(3), self._is(5))), (0, True))),
            sp.Eq(self.fc_enable, sp.Piecewise((1, sp.Or(self._is(2), self._is(3),
                                                         self._is(5))), (0, True))),
            sp.Eq(self.motor_enable, sp.Piecewise((0, self._is(6)), (1, True))),
            sp.Eq(self.battery_enable, sp.Piecewise((0, sp.Or(self._is(5), self._is(6))),
                                                    (1, True))),
            sp.Eq(self.tau_ref_out.u, self.tau_ref),
            sp.Eq(self.brake_out.u, self.brake_torque / self.n_brakes),
            sp.Eq(self.p_fc_ref_out.u, self.p_fc_ref),
            sp.Eq(self.motor_enable_out.u, self.motor_enable),
            sp.Eq(self.p_dc_max_out.u, self.p_dc_max),
        ]

    def events(self):
        ap, v, soc = self.ap.u, self.speed.u, self.soc.u
        ev = []
        ev += hysteresis("AP>0", self.s_drive, ap, self.ap_eps / 2, self.ap_eps)
        ev += hysteresis("AP<0", self.s_brake, -ap, self.ap_eps / 2, self.ap_eps)
        ev += hysteresis("AP>AP_th", self.s_ap, ap, self.ap_threshold,
                         self.ap_threshold + self.ap_band)
        ev += hysteresis("P_req>P_th", self.s_p, self.p_request, self.p_threshold,
                         self.p_threshold + self.p_band)
        ev += hysteresis("v>V_th", self.s_v, v, self.v_threshold, self.v_threshold + self.v_band)
        ev += hysteresis("SOC<SOC_low", self.s_soc_low, -soc, -(self.soc_low + self.soc_band),
                         -self.soc_low)
        ev += hysteresis("SOC>SOC_up", self.s_soc_high, soc, self.soc_high - self.soc_band,
                         self.soc_high)
        ev += hysteresis("v=0", self.s_stop, -v, -2 * self.v_stop, -self.v_stop)
        one = sp.Integer(1)
        mode = sp.Piecewise(
            (6, sp.And(sp.Eq(self.s_stop, one), sp.Eq(self.s_drive, 0), sp.Eq(self.s_brake, 0))),
            (4, sp.Eq(self.s_brake, one)),
            (5, sp.Eq(self.s_soc_low, one)),
            (2, sp.And(sp.Eq(self.s_ap, one), sp.Eq(self.s_p, one))),
            (3, sp.Eq(self.s_v, one)),
            (1, True),
        )
        ev.append(Assign(self.mode, mode, "mode logic (Fig. 11)"))
        return ev

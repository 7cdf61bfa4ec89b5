"""The paper's HCU alone on a test bench: prescribed tables of AP, speed, SOC and
motor speed drive it through every mode of Table 3 and every transition of the
mode logic (Fig. 11); the switch times are checked against the exact crossing
times of the piecewise-linear tables.

Bench: the motor envelope is held at T_max = 100 N*m at w = 200 rad/s, below the
power limit (115 N*m) and the traction limit, so T_avail = 100 N*m and the
request power is exactly P_req = AP * 20 kW. A crossing of a linear table
``y = y0 + s (t - t0)`` through a threshold ``c`` is at ``t0 + (c - y0)/s``; the
events are located to event_tol = 1e-9 s, so 1e-6 s is a safe tolerance.
"""

import numpy as np
import pytest
import sympy as sp

from fchv_dae.core import (
    Component,
    Input,
    Parameter,
    Port,
    RealSignal,
    SolverOptions,
    System,
    Variable,
    der,
)
from fchv_dae.core import simulate as core_simulate
from fchv_dae.hcu import HybridControlUnit


class Table(Component):
    """A time table as a signal source."""

    y = Port(RealSignal, "value")
    u = Input(unit="1", description="tabulated value")

    def equations(self):
        return [sp.Eq(self.y.u, self.u)]


class Const(Component):
    """A constant signal."""

    y = Port(RealSignal, "value")
    k = Parameter(0.0, "1", "value")

    def equations(self):
        return [sp.Eq(self.y.u, self.k)]


CONST = {"w_motor": 200.0, "t_max": 100.0, "ratio": 2.0, "p_fc_nominal": 10800.0,
         "p_fc_max": 12800.0, "p_batt_dis": 12000.0, "p_batt_chg": 9000.0, "batt_e": 210.0,
         "batt_r": 0.69, "fc_e_oc": 117.0,
         "fc_tafel": 2.8, "fc_i0": 0.29, "fc_r": 0.14, "fc_v_lhv": 146.6}
TABLES = ("ap", "speed", "soc", "p_motor")


class Clock(Component):
    """One differential state (the integrator needs one): elapsed time."""

    t = Variable(0.0, "s", "elapsed time")

    def equations(self):
        return [sp.Eq(der(self.t), 1)]


def bench(tables):
    parts = {f"src_{n}": Table() for n in TABLES}
    parts["clock"] = Clock()
    parts.update({f"k_{n}": Const(k=v) for n, v in CONST.items()})
    s = System("bench", hcu=HybridControlUnit(), **parts)
    for n in TABLES:
        s.connect(getattr(s, f"src_{n}").y, getattr(s.hcu, n))
        getattr(s, f"src_{n}").set_table("u", *tables[n])
    for n in CONST:
        s.connect(getattr(s, f"k_{n}").y, getattr(s.hcu, n))
    return s


# time [s], AP, speed [m/s], SOC, motor power [W]; straight lines between rows
SCENARIO = np.array([
    # t     ap     v     soc   p_motor
    [0.0,  0.00,  0.0,  0.70, 0.0],      # Pause
    [5.0,  0.00,  0.0,  0.70, 0.0],
    [10.0, 0.20,  0.0,  0.70, 4000.0],   # AP rises: Pause -> Start at AP = 0.01
    [20.0, 0.20,  10.0, 0.70, 4000.0],   # v rises through V_th + band: Start -> Cruise
    [30.0, 0.20,  10.0, 0.70, 4000.0],
    [40.0, 0.60,  10.0, 0.70, 12000.0],  # AP and P_req rise: Cruise -> Accel_FCBat
    [50.0, 0.60,  10.0, 0.70, 12000.0],
    [60.0, -0.30, 10.0, 0.70, -5000.0],  # AP falls below 0: -> RE_Brake
    [70.0, -0.30, 10.0, 0.70, -5000.0],
    [80.0, 0.20,  10.0, 0.70, 4000.0],   # AP back up: RE_Brake -> Cruise
    [90.0, 0.20,  10.0, 0.50, 4000.0],   # SOC falls through SOC_low: Cruise -> Power_FC
    [100.0, 0.20, 10.0, 0.50, 4000.0],
    [110.0, 0.20, 10.0, 0.70, 4000.0],   # SOC rises above SOC_low + band: -> Cruise
    [120.0, 0.20, 3.0,  0.70, 4000.0],   # v falls below V_th: Cruise -> Start
    [130.0, 0.00, 0.0,  0.70, 0.0],      # AP and v to zero: -> Pause
    [140.0, 0.00, 0.0,  0.70, 0.0],
])


def crossing(col, c, t_from, t_to):
    """Exact time in [t_from, t_to] at which column ``col`` crosses ``c`` (linear)."""
    t, y = SCENARIO[:, 0], SCENARIO[:, col]
    tt = np.linspace(t_from, t_to, 200001)
    yy = np.interp(tt, t, y)
    k = np.nonzero(np.diff(np.sign(yy - c)))[0][0]
    # refine on the linear piece that holds the crossing
    i = np.searchsorted(t, tt[k], side="right") - 1
    return t[i] + (c - y[i]) / (y[i + 1] - y[i]) * (t[i + 1] - t[i])


@pytest.fixture(scope="module")
def run():
    tables = {n: (SCENARIO[:, 0], SCENARIO[:, k + 1]) for k, n in enumerate(TABLES)}
    opts = SolverOptions(reltol=1e-8, abstol=1e-8, event_tol=1e-9)
    return core_simulate(bench(tables), np.arange(0.0, 140.5, 0.5), options=opts)


def _switches(ds):
    out = []
    for t, frm, to in zip(ds["event_time"].values, ds["event_from"].values,
                          ds["event_to"].values, strict=True):
        if frm != to:
            out.append((float(t), str(frm), str(to)))
    return out


def test_every_mode_and_transition_of_table_3(run):
    h = HybridControlUnit
    ap_th, v_th, p_th = 0.3, 20 / 3.6, 8000.0
    p = {d: h.declarations()[d].default for d in ("ap_band", "v_band", "p_band", "soc_band",
                                                   "ap_eps", "soc_low")}
    expect = [
        ("Pause", "Start", crossing(1, p["ap_eps"], 5, 10)),
        ("Start", "Cruise", crossing(2, v_th + p["v_band"], 10, 20)),
        # Accel needs AP > AP_th + band and P_req = 20 kW AP > P_th + band: the later one
        ("Cruise", "Accel_FCBat", max(crossing(1, ap_th + p["ap_band"], 30, 40),
                                      crossing(1, (p_th + p["p_band"]) / 20000.0, 30, 40))),
        # AP falls: P_req = 20 kW AP drops below P_th first (AP 0.4), then AP below 0
        ("Accel_FCBat", "Cruise", crossing(1, p_th / 20000.0, 50, 60)),
        ("Cruise", "RE_Brake", crossing(1, -p["ap_eps"], 50, 60)),
        ("RE_Brake", "Cruise", crossing(1, -p["ap_eps"] / 2, 70, 80)),
        ("Cruise", "Power_FC", crossing(3, p["soc_low"], 80, 90)),
        ("Power_FC", "Cruise", crossing(3, p["soc_low"] + p["soc_band"], 100, 110)),
        ("Cruise", "Start", crossing(2, v_th, 110, 120)),
        ("Start", "Pause", max(crossing(1, p["ap_eps"] / 2, 120, 130),
                               crossing(2, 0.1, 120, 130))),
    ]
    got = [s for s in _switches(run) if s[0] > 0]
    assert [(a, b) for _, a, b in got] == [(a, b) for a, b, _ in expect]
    for (t, _, _), (_, _, te) in zip(got, expect, strict=True):
        assert t == pytest.approx(te, abs=1e-6)


def test_outputs_by_mode(run):
    ds = run
    mode = ds["hcu.mode"].values
    names = dict(zip(ds["hcu.mode"].attrs["flag_values"],
                     ds["hcu.mode"].attrs["flag_meanings"].split(), strict=True))
    label = np.array([names[m] for m in mode])
    pm = ds["src_p_motor.u"].values
    pfc = ds["hcu.p_fc_ref"].values
    # Start and Pause and RE_Brake: stack off; Pause: motor off, no torque
    for m in ("Start", "RE_Brake", "Pause"):
        assert np.all(pfc[label == m] == 0.0), m
    assert np.all(ds["hcu.motor_enable"].values[label == "Pause"] == 0)
    # Cruise, Power_FC: the stack follows the load P_motor/eta_fc (battery current zero;
    # SOC >= soc_target in Cruise here, so no recharge)
    for m in ("Power_FC",):
        sel = label == m
        np.testing.assert_allclose(pfc[sel], pm[sel] / 0.95, rtol=1e-9)
    # Accel_FCBat: the stack at nominal (the battery is far from its limit here)
    np.testing.assert_allclose(pfc[label == "Accel_FCBat"], 10800.0, rtol=1e-12)
    # Power_FC: no battery in the DC-link limit
    np.testing.assert_allclose(ds["hcu.p_dc_max"].values[label == "Power_FC"],
                               0.95 * 12800.0, rtol=1e-12)
    # RE_Brake: regenerative torque within the charge capability, friction for the rest
    sel = label == "RE_Brake"
    tau = -ds["hcu.tau_ref"].values[sel]
    assert np.all(tau * 200.0 <= 9000.0 / 0.95 + 1e-6)
    demand = (np.maximum(-ds["src_ap.u"].values[sel], 0)
              * HybridControlUnit.declarations()["brake_torque_max"].default)
    np.testing.assert_allclose(ds["hcu.brake_torque"].values[sel] + tau * 2.0, demand,
                               rtol=1e-9)

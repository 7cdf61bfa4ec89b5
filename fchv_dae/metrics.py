"""Headline metrics of a vehicle simulation: hydrogen, SOC, trace error,
energy balance and time per mode.

The energy balance closes every term the model integrates as a state::

    E_H2 (LHV in) + E_batt (no-load energy out of the battery)
      = dKE + E_aero + E_roll + E_grade                (wheel work)
      + FC, converter, battery, motor and tyre-slip losses
      + friction braking

Gear and differential are lossless, so the relative closure error measures
only the numerical error of the integration.
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from .hcu import MODES


def _last(ds, name):
    return float(ds[name].values[-1])


def _delta(ds, name):
    v = ds[name].values
    return float(v[-1] - v[0])


def energy_terms(ds: xr.Dataset, params: dict) -> dict[str, float]:
    """Every term of the energy balance [J] (see the module docstring)."""
    m = params["body.mass"]
    iw_f, iw_r = params["wheel_f.Iw"], params["wheel_r.Iw"]
    v, wf, wr = ds["body.v"].values, ds["wheel_f.w"].values, ds["wheel_r.w"].values
    ke = 0.5 * m * v**2 + 0.5 * iw_f * wf**2 + 0.5 * iw_r * wr**2
    return {
        "h2_lhv_in": _delta(ds, "stack.e_h2"),
        "battery_out": _delta(ds, "battery.e_chem"),
        "kinetic_energy_change": float(ke[-1] - ke[0]),
        "aero": _delta(ds, "body.e_aero"),
        "rolling": _delta(ds, "body.e_roll"),
        "grade": _delta(ds, "body.e_grade"),
        "loss_fc": _delta(ds, "stack.e_loss"),
        "loss_fc_converter": _delta(ds, "fc_conv.e_loss"),
        "loss_battery_converter": _delta(ds, "batt_conv.e_loss"),
        "loss_battery": _delta(ds, "battery.e_loss"),
        "loss_motor": _delta(ds, "motor.e_loss"),
        "loss_tyre_slip": _delta(ds, "wheel_f.e_slip") + _delta(ds, "wheel_r.e_slip"),
        "friction_braking": _delta(ds, "wheel_f.e_brake") + _delta(ds, "wheel_r.e_brake"),
    }


def mode_durations(ds: xr.Dataset) -> dict[str, float]:
    """Seconds spent in each HCU mode, from the event log (exact switching times)."""
    t0, t1 = float(ds.time.values[0]), float(ds.time.values[-1])
    labels = {v: k for k, v in MODES.items()}
    mode0 = MODES[int(ds["hcu.mode"].values[0])]
    # the initial cascade happens at t0; take mode changes after it
    times = [t0]
    seq = [mode0]
    for t, frm, to in zip(ds["event_time"].values, ds["event_from"].values,
                          ds["event_to"].values, strict=True):
        if frm != to and to in labels:
            if float(t) <= t0:
                seq[-1] = str(to)
                continue
            times.append(float(t))
            seq.append(str(to))
    times.append(t1)
    out = {name: 0.0 for name in MODES.values()}
    for k, name in enumerate(seq):
        out[name] += times[k + 1] - times[k]
    return out


def compute_metrics(ds: xr.Dataset, params: dict) -> dict[str, float]:
    """Headline metrics as a flat dict of floats (also stored as Dataset attrs)."""
    h2_g = _delta(ds, "stack.h2_mass") * 1e3
    dist_km = _delta(ds, "body.distance") / 1e3
    err = (ds["body.v"].values - ds["driver.v_ref"].values) * 3.6
    terms = energy_terms(ds, params)
    supply = terms["h2_lhv_in"] + terms["battery_out"]
    demand = sum(v for k, v in terms.items() if k not in ("h2_lhv_in", "battery_out"))
    scale = max(terms["h2_lhv_in"], abs(terms["battery_out"]), 1.0)
    out = {
        "h2_consumed_g": h2_g,
        "distance_km": dist_km,
        "h2_g_per_100km": h2_g / dist_km * 100 if dist_km > 1e-6 else float("nan"),
        "soc_initial": float(ds["battery.soc"].values[0]),
        "soc_final": _last(ds, "battery.soc"),
        "trace_rmse_kmh": float(np.sqrt(np.mean(err**2))),
        "trace_max_error_kmh": float(np.max(np.abs(err))),
        "energy_balance_error": abs(supply - demand) / scale,
        "n_events": int(ds.sizes.get("event", 0)),
    }
    out["delta_soc"] = out["soc_final"] - out["soc_initial"]
    # sizing quantities, so that studies can constrain thresholds against them
    # (the paper sets P_th <= FC nominal power: "fc_nominal_power_w - hcu_p_threshold_w")
    for key, var in (("fc_nominal_power_w", "stack.p_nominal"), ("fc_max_power_w", "stack.p_max")):
        if var in ds:
            out[key] = float(ds[var].values[0])
    if "hcu.p_threshold" in params:
        out["hcu_p_threshold_w"] = float(params["hcu.p_threshold"])
    for k, v in terms.items():
        out[f"energy_{k}_J"] = v
    for k, v in mode_durations(ds).items():
        out[f"time_in_{k}_s"] = v
    return out

"""The public simulation API: a vehicle on a drive cycle.

>>> import fchv_dae as fd
>>> veh = fd.vehicles.paper_fchv()
>>> ds = fd.simulate(veh, fd.cycles.get("ECE15"))
>>> round(ds.attrs["distance_km"], 2)
1.02
"""

from __future__ import annotations

import json

import numpy as np
import xarray as xr

from . import __version__
from .core import SolverOptions, cached_model
from .errors import ParameterError
from .metrics import compute_metrics
from .vehicles import resolve_path

#: Solver settings for vehicles: 1e-6 relative keeps the energy balance closed
#: to ~2e-7 on NEDC (the core's default 1e-10 is for analytic test circuits);
#: event times to 1 us (the HCU's signals change on a 0.1-1 s scale; 1e-9 s costs
#: ~12 % more run time for H2 equal to 1e-6 g on NEDC).
VEHICLE_OPTIONS = SolverOptions(reltol=1e-6, abstol=1e-8, event_tol=1e-6)

#: Friendly names: dataset variable -> (model variable, long name)
FRIENDLY = {
    "speed": ("body.v", "vehicle speed"),
    "speed_ref": ("driver.v_ref", "drive schedule speed"),
    "ap": ("driver.ap", "accelerator/decelerator pedal AP"),
    "mode": ("hcu.mode", "HCU operating mode"),
    "soc": ("battery.soc", "battery state of charge"),
    "p_request": ("hcu.p_request", "request power T_ref * w_motor"),
    "p_fc": ("stack.p_elec", "fuel-cell stack electrical power"),
    "p_batt": ("battery.p_elec", "battery terminal power (> 0 discharging)"),
    "p_motor": ("motor.p_elec", "motor electrical power from the bus"),
    "i_fc": ("stack.i", "stack current"),
    "v_fc": ("stack.v", "stack voltage"),
    "v_batt": ("battery.v", "battery terminal voltage"),
    "h2_mass": ("stack.h2_mass", "hydrogen consumed"),
    "distance": ("body.distance", "distance travelled"),
}


def check_params(model, params: dict | None) -> tuple[dict[str, float], dict[str, float]]:
    """Resolve paths and check values; raises ParameterError naming the field.

    Returns the user's overrides by model path and the value of every parameter.
    """
    out = {resolve_path(k): v for k, v in (params or {}).items()}
    # names, numbers, finiteness; the specific checks below come before the bounds
    merged = model.parameter_values(out, check_bounds=False)
    out = {k: merged[k] for k in out}
    if merged.get("stack.n_cells", 1) <= 0 or merged.get("stack.n_cells", 1) != round(
            merged.get("stack.n_cells", 1)):
        raise ParameterError(f"stack.n_cells = {merged['stack.n_cells']} must be a positive "
                             "integer")
    for key in ("battery.soc0", "hcu.soc_low", "hcu.soc_high", "hcu.soc_target"):
        if key in merged and not 0.0 <= merged[key] <= 1.0:
            raise ParameterError(f"{key} = {merged[key]} must be a fraction in [0, 1] "
                                 "(70 % is 0.7)")
    if merged.get("hcu.soc_low", 0) >= merged.get("hcu.soc_high", 1):
        raise ParameterError(f"hcu.soc_low = {merged['hcu.soc_low']} must be below "
                             f"hcu.soc_high = {merged['hcu.soc_high']}")
    if not 0.0 < merged.get("hcu.ap_threshold", 0.3) < 1.0:
        raise ParameterError(f"hcu.ap_threshold = {merged['hcu.ap_threshold']} must lie in "
                             "(0, 1)")
    for key in ("hcu.v_threshold", "hcu.p_threshold"):
        if merged.get(key, 0.0) < 0:
            raise ParameterError(f"{key} = {merged[key]} must be >= 0")
    if merged.get("hcu.p_threshold", 0) > merged.get("stack.n_cells", 117) * merged.get(
            "stack.v_max_cell", 1) * merged.get("stack.i_max", 1):
        raise ParameterError("hcu.p_threshold is above the stack's maximum power; the paper "
                             "sets P_th <= FC nominal power")
    model.check_bounds(out)
    return out, merged


def simulate(vehicle, cycle, params: dict | None = None, output_step: float = 1.0,
             options: SolverOptions | None = None) -> xr.Dataset:
    """Simulate ``vehicle`` over drive ``cycle``; returns an xarray.Dataset.

    Parameters
    ----------
    vehicle : FCHV
        For example ``fchv_dae.vehicles.paper_fchv()`` (compiled once, cached).
    cycle : DriveCycle or str
        A cycle object or a name for :func:`fchv_dae.cycles.get`.
    params : dict, optional
        Parameter values by dotted path, e.g. ``{"stack.n_cells": 110}``.
    output_step : float
        Output sampling [s].
    """
    from . import cycles as _cycles

    if isinstance(cycle, str):
        cycle = _cycles.get(cycle)
    if not (np.isfinite(output_step) and output_step > 0):
        raise ParameterError(f"output_step = {output_step} must be a positive number of "
                             "seconds")
    import logging
    import time as _time

    log = logging.getLogger("fchv_dae")
    log.info("simulating %s on %s", getattr(vehicle, "_name", "vehicle"), cycle.name)
    started = _time.perf_counter()
    model = cached_model(vehicle, options or VEHICLE_OPTIONS)
    p, pv = check_params(model, params)
    t0, t1 = float(cycle.time[0]), float(cycle.time[-1])
    t = np.arange(t0, t1 + 1e-9, output_step)
    if t[-1] < t1:
        t = np.append(t, t1)
    ds = model.simulate(t, params=p, inputs={"driver.v_ref": (cycle.time, cycle.speed),
                                             "body.grade": (cycle.time, cycle.grade)})
    extra = {}
    for name, (src, long) in FRIENDLY.items():
        extra[name] = ds[src].copy()
        extra[name].attrs["long_name"] = long
    extra["p_friction_brake"] = ds["wheel_f.tau_brake"] * ds["wheel_f.w"] + \
        ds["wheel_r.tau_brake"] * ds["wheel_r.w"]
    extra["p_friction_brake"].attrs.update(units="W", long_name="friction braking power")
    ds = ds.assign(extra)  # one merge: item-by-item assignment re-merges every time
    # the friendly variables first (ncdump, Panoply and ``print(ds)`` list in order)
    ds = ds[list(extra) + [n for n in ds.data_vars if n not in extra]]
    log.info("%s: %d events, %.2f s", cycle.name, ds.attrs.get("n_events", 0),
             _time.perf_counter() - started)
    metrics = compute_metrics(ds, pv)
    ds.attrs.update(metrics)
    ds.attrs.update({
        "cycle": cycle.name,
        "cycle_source": cycle.source,
        "vehicle": getattr(vehicle, "_name", "vehicle"),
        "fchv_dae_version": __version__,
        "user_parameters": json.dumps(p, sort_keys=True),
    })
    return ds

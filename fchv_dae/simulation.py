"""The public simulation API: a vehicle on a drive cycle.

>>> import fchv_dae as fd
>>> veh = fd.vehicles.paper_fchv()
>>> ds = fd.simulate(veh, fd.cycles.get("ECE15"))
>>> round(ds.attrs["distance_km"], 2)
1.02
"""

from __future__ import annotations

import json
import re
import warnings

import numpy as np
import xarray as xr

from . import __version__
from .core import SolverOptions, cached_model
from .core.results import bytes_per_sample, output_names
from .errors import CycleWarning, OutputError, ParameterError, TraceWarning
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


#: Sources of the derived variable ``p_friction_brake``.
_BRAKE_SOURCES = ("wheel_f.tau_brake", "wheel_f.w", "wheel_r.tau_brake", "wheel_r.w")

#: Default limit of a simulation's Dataset [bytes] (``max_output_bytes``, CLI
#: ``--max-output-mb``). Choice: 1 GB, a 300-hour run at 1 s with every variable
#: (about 1.8 KB per output time); a run's peak memory is about twice its Dataset.
MAX_OUTPUT_BYTES = 1_000_000_000

#: Largest trace error [km/h] a run may end with before a :class:`TraceWarning`.
#: Source: UNECE GTR No. 15 (WLTP) speed-trace tolerance, +-2 km/h (there within
#: +-1 s; the run's error is taken at equal times, so this is stricter).
TRACE_TOLERANCE_KMH = 2.0


def _trace_check(ds, params):
    miss = ds.attrs.get("trace_max_error_kmh")
    if miss is None or not miss > TRACE_TOLERANCE_KMH:
        return None
    t_worst = float(ds.time.values[int(np.argmax(np.abs(
        ds["body.v"].values - ds["driver.v_ref"].values)))])
    return TraceWarning, (f"the vehicle missed the drive schedule by up to {miss:.3g} km/h "
                          f"(at t = {t_worst:.6g} s; tolerance {TRACE_TOLERANCE_KMH:g} km/h): "
                          "it cannot follow this cycle, compare its results with care")


#: Checks of a finished run: ``check(ds, params) -> (WarningClass, text) or None``.
#: Each hit is one warning line and a line of the Dataset's ``warnings``
#: attribute. Append a check here (e.g. the final SOC against the controller's
#: window) to have it reported the same way.
RUN_CHECKS = [_trace_check]


def _metric_variables(names) -> set[str]:
    """Model variables the metrics read: the names quoted in the metrics module.

    The metrics read fixed model paths (``ds["stack.h2_mass"]``); a
    ``variables=`` selection keeps these too, so the headline metrics are the
    same with or without it."""
    import inspect

    from . import metrics

    quoted = set(re.findall(r"[\"']([A-Za-z_][\w.]*)[\"']", inspect.getsource(metrics)))
    return quoted & set(names)


def resolve_variables(model, variables) -> list[str] | None:
    """Model variables to keep for a ``variables=`` selection (None: all).

    Accepts dataset names (``speed``, ``p_fc``, ``p_friction_brake``) and model
    paths (``stack.i``); raises ParameterError for an unknown name."""
    if variables is None:
        return None
    if isinstance(variables, str):
        variables = [v for v in variables.replace(",", " ").split() if v]
    names = output_names(model)
    keep = set()
    for v in variables:
        v = str(v).strip()
        if v in FRIENDLY:
            keep.add(FRIENDLY[v][0])
        elif v == "p_friction_brake":
            keep.update(_BRAKE_SOURCES)
        elif v in names:
            keep.add(v)
        else:
            import difflib

            close = difflib.get_close_matches(v, list(FRIENDLY) + names, n=3)
            raise ParameterError(f"unknown variable {v!r} in variables"
                                 + (f"; did you mean {', '.join(close)}?" if close else
                                    "; see `fchv inspect` for the model's variables"))
    keep |= _metric_variables(names)
    return [n for n in names if n in keep]


def simulate(vehicle, cycle, params: dict | None = None, output_step: float = 1.0,
             options: SolverOptions | None = None, variables=None,
             max_output_bytes: float | None = MAX_OUTPUT_BYTES) -> xr.Dataset:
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
    variables : list of str, optional
        Keep only these variables (dataset names such as ``"speed"``, ``"p_fc"`` or
        model paths such as ``"stack.i"``), plus those the metrics need; the
        metrics are the same. Default: every variable.
    max_output_bytes : float or None
        Refuse (OutputError, before running) a run whose Dataset would be larger,
        estimated from the number of output times and variables; None: no limit.
        Default :data:`MAX_OUTPUT_BYTES`.

    Warnings
    --------
    CycleWarning
        The cycle does not start at the vehicle's initial speed.
    TraceWarning
        The vehicle missed the schedule by more than :data:`TRACE_TOLERANCE_KMH`.
    Each warning is also a line of ``ds.attrs["warnings"]``.

    Ctrl-C (SIGINT) and SIGTERM stop the run between two solver calls; the
    exception is ``KeyboardInterrupt`` (or what the signal's handler raises).
    """
    from . import cycles as _cycles

    if isinstance(cycle, str):
        cycle = _cycles.get(cycle)
    if not (np.isfinite(output_step) and output_step > 0):
        raise ParameterError(f"output_step = {output_step} must be a positive number of "
                             "seconds")
    model = cached_model(vehicle, options or VEHICLE_OPTIONS)
    p, pv = check_params(model, params)
    keep = resolve_variables(model, variables)
    t0, t1 = float(cycle.time[0]), float(cycle.time[-1])
    n_out = int(np.floor((t1 - t0) / output_step + 1e-9)) + 2
    size = n_out * (bytes_per_sample(model, keep) + 8 * (len(FRIENDLY) + 1))
    if max_output_bytes is not None and size > max_output_bytes:
        raise OutputError(f"output_step = {output_step:g} s gives {n_out} output times over "
                          f"the {t1 - t0:g} s cycle, about {size / 1e6:.0f} MB of results, "
                          f"above the limit of {max_output_bytes / 1e6:.0f} MB; use a larger "
                          "step, keep fewer variables, or raise the limit (max_output_bytes, "
                          "CLI --max-output-mb)")
    run_warnings = []
    text = _cycles.start_warning(cycle, pv.get("body.v0", 0.0))
    if text:
        run_warnings.append((CycleWarning, text))
        warnings.warn(text, CycleWarning, stacklevel=2)  # now: the run may fail
    t = np.arange(t0, t1 + 1e-9, output_step)
    if t[-1] < t1:
        t = np.append(t, t1)
    ds = model.simulate(t, params=p, inputs={"driver.v_ref": (cycle.time, cycle.speed),
                                             "body.grade": (cycle.time, cycle.grade)},
                        variables=keep)
    extra = {}
    for name, (src, long) in FRIENDLY.items():
        if src in ds:
            # a second name of the same values: no copy of the data
            extra[name] = ds[src].copy(deep=False)
            extra[name].attrs["long_name"] = long
    if all(n in ds for n in _BRAKE_SOURCES):
        extra["p_friction_brake"] = ds["wheel_f.tau_brake"] * ds["wheel_f.w"] + \
            ds["wheel_r.tau_brake"] * ds["wheel_r.w"]
        extra["p_friction_brake"].attrs.update(units="W", long_name="friction braking power")
    ds = ds.assign(extra)  # one merge: item-by-item assignment re-merges every time
    metrics = compute_metrics(ds, pv)
    ds.attrs.update(metrics)
    for check in RUN_CHECKS:
        hit = check(ds, pv)
        if hit:
            run_warnings.append(hit)
    ds.attrs["warnings"] = "\n".join(f"{cls.__name__}: {msg}" for cls, msg in run_warnings)
    ds.attrs["trace_tolerance_kmh"] = TRACE_TOLERANCE_KMH
    for cls, msg in run_warnings:
        if cls is not CycleWarning:
            warnings.warn(msg, cls, stacklevel=2)
    ds.attrs.update({
        "cycle": cycle.name,
        "cycle_source": cycle.source,
        "vehicle": getattr(vehicle, "_name", "vehicle"),
        "fchv_dae_version": __version__,
        "user_parameters": json.dumps(p, sort_keys=True),
    })
    return ds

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
from .core.component import check_assertions
from .errors import ParameterError
from .metrics import compute_metrics
from .vehicles import resolve_path

#: Solver settings for vehicles: 1e-6 relative keeps the energy balance closed
#: to ~2e-7 on NEDC (the core's default 1e-10 is for analytic test circuits);
#: event times to 1 us (the HCU's signals change on a 0.1-1 s scale; 1e-9 s costs
#: ~12 % more run time for H2 equal to 1e-6 g on NEDC).
VEHICLE_OPTIONS = SolverOptions(reltol=1e-6, abstol=1e-8, event_tol=1e-6)

def check_params(model, params: dict | None, system=None
                 ) -> tuple[dict[str, float], dict[str, float]]:
    """Resolve paths and check values; raises ParameterError naming the field.

    Names, numbers and finiteness first, then each parameter's declared bounds and
    integrality, then the components' own assertions (``Component.assertions``)
    of ``system``. Returns the user's overrides by model path and the value of
    every parameter.
    """
    out = {resolve_path(k): v for k, v in (params or {}).items()}
    merged = model.parameter_values(out, check_bounds=False)
    out = {k: merged[k] for k in out}
    model.check_bounds(out)
    model.check_bounds({k: merged[k] for k in model.derived_names})
    if system is not None:
        check_assertions(system, merged)
    return out, merged


def role_variables(ds: xr.Dataset) -> dict[str, xr.DataArray]:
    """The dataset variables named by their declared roles (``soc``, ``speed``, ``mode``
    ...): one variable per role, or the sum where the role is declared
    ``combine="sum"`` (friction braking power of every wheel)."""
    groups: dict[str, list[str]] = {}
    for name, var in ds.data_vars.items():
        role = var.attrs.get("role")
        if role and role != name:
            groups.setdefault(role, []).append(name)
    out = {}
    for role, names in groups.items():
        first = ds[names[0]]
        if len(names) > 1 and first.attrs.get("combine") != "sum":
            continue  # ambiguous role: keep the variables under their paths only
        da = sum((ds[n] for n in names[1:]), first.copy())
        da.attrs = {k: v for k, v in first.attrs.items() if k not in ("role", "combine")}
        if len(names) > 1:
            da.attrs["long_name"] = f"{first.attrs.get('long_name', role)} (sum over " \
                                    f"{', '.join(names)})"
        else:
            da.attrs["source"] = names[0]
        out[role] = da
    return out


def _cycle_inputs(model, cycle) -> dict:
    """The cycle's tables for the inputs that declare their role (speed_ref, grade)."""
    tables = {"speed_ref": (cycle.time, cycle.speed), "grade": (cycle.time, cycle.grade)}
    out = {}
    for name in model.u_names:
        role = model.flat.info[name].role
        if role in tables:
            out[name] = tables[role]
    if "speed_ref" not in {model.flat.info[n].role for n in out}:
        raise ParameterError("the vehicle has no input declared with role 'speed_ref' "
                             "(the drive schedule); declare one on the driver")
    return out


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
        Parameter values by dotted path (``fchv params`` lists them).
    output_step : float
        Output sampling [s].
    """
    from . import cycles as _cycles

    if isinstance(cycle, str):
        cycle = _cycles.get(cycle)
    if not (np.isfinite(output_step) and output_step > 0):
        raise ParameterError(f"output_step = {output_step} must be a positive number of "
                             "seconds")
    model = cached_model(vehicle, options or VEHICLE_OPTIONS)
    p, pv = check_params(model, params, vehicle)
    t0, t1 = float(cycle.time[0]), float(cycle.time[-1])
    t = np.arange(t0, t1 + 1e-9, output_step)
    if t[-1] < t1:
        t = np.append(t, t1)
    ds = model.simulate(t, params=p, inputs=_cycle_inputs(model, cycle))
    ds = ds.assign(role_variables(ds))  # one merge: item-by-item assignment re-merges
    metrics = compute_metrics(ds, pv, vehicle)
    ds.attrs.update(metrics)
    ds.attrs.update({
        "cycle": cycle.name,
        "cycle_source": cycle.source,
        "vehicle": getattr(vehicle, "_name", "vehicle"),
        "fchv_dae_version": __version__,
        "user_parameters": json.dumps(p, sort_keys=True),
    })
    describe = getattr(vehicle, "provenance", None)
    if describe is not None:
        ds.attrs.update(describe())
    return ds

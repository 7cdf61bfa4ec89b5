"""Results as :class:`xarray.Dataset` with CF-style attributes.

One data variable per model variable over the ``time`` coordinate (attrs
``units``, ``long_name``), discrete variables as integers (with CF
``flag_values``/``flag_meanings`` where they have labels), time-table inputs,
the event log over an ``event`` dimension (time, guard, from-mode, to-mode,
changes) and provenance attributes. Everything is netCDF-serialisable:
``ds.to_netcdf(path)`` and ``xarray.open_dataset(path)`` round-trip exactly.
"""

from __future__ import annotations

import json

import numpy as np
import xarray as xr

from .. import __version__
from ..files import atomic_write


def _cf_units(unit: str) -> str:
    return "1" if unit in ("", "1", "-") else unit


def _meaning(info) -> dict:
    """Declared meaning as netCDF attributes (read by metrics and role lookup)."""
    out = {}
    for key, attr in (("role", "role"), ("combine", "combine"), ("energy", "energy_role")):
        if getattr(info, key, ""):
            out[attr] = getattr(info, key)
    return out


def make_dataset(model, times, rec, p, log, options, attrs) -> xr.Dataset:
    """Assemble the Dataset of a simulation (used by the CasADi backend)."""
    flat = model.flat
    n = len(times)
    coords = {"time": ("time", np.asarray(times, dtype=float),
                       {"units": "s", "long_name": "simulation time",
                        "standard_name": "time"})}
    data = {}
    if n:
        X = np.array([r[0] for r in rec]).T
        ZZ = np.array([r[1] for r in rec]).T
        D = np.array([r[2] for r in rec]).T
        U = np.array([r[3] for r in rec]).T
        DU = np.array([r[4] for r in rec]).T
        P = np.repeat(p.reshape(-1, 1), n, axis=1)
        T = np.asarray(times, dtype=float).reshape(1, -1)
        f = model.out_fun.map(n)
        out = np.array(f(X, ZZ, P, D.reshape(len(model.d_names), n),
                         U.reshape(len(model.u_names), n), DU.reshape(len(model.u_names), n),
                         T))
    else:
        out = np.zeros((len(model.out_names), 0))
        D = np.zeros((len(model.d_names), 0))
        U = np.zeros((len(model.u_names), 0))
    for k, name in enumerate(model.out_names):
        info = flat.info[name]
        data[name] = ("time", out[k], {"units": _cf_units(info.unit),
                                       "long_name": info.description or name,
                                       "kind": info.kind, **_meaning(info)})
    for k, name in enumerate(model.d_names):
        info = flat.info[name]
        a = {"long_name": info.description or name, "kind": "discrete", **_meaning(info)}
        if info.labels:
            keys = sorted(info.labels)
            a["flag_values"] = np.array(keys, dtype=np.int32)
            a["flag_meanings"] = " ".join(str(info.labels[k2]).replace(" ", "_") for k2 in keys)
        data[name] = ("time", np.round(D[k]).astype(np.int32), a)
    for k, name in enumerate(model.u_names):
        info = flat.info[name]
        data[name] = ("time", U[k], {"units": _cf_units(info.unit),
                                     "long_name": info.description or name, "kind": "input",
                                     **_meaning(info)})
    ne = len(log)
    data["event_time"] = ("event", np.array([e["time"] for e in log], dtype=float),
                          {"units": "s", "long_name": "event time"})
    data["event_guard"] = ("event", np.array([e["guard"] for e in log], dtype=object),
                           {"long_name": "guard (zero-crossing) that fired"})
    data["event_from"] = ("event", np.array([e["from"] for e in log], dtype=object),
                          {"long_name": "mode before the event"})
    data["event_to"] = ("event", np.array([e["to"] for e in log], dtype=object),
                        {"long_name": "mode after the event"})
    data["event_changes"] = ("event", np.array([e["changes"] for e in log], dtype=object),
                             {"long_name": "discrete variables changed (name:old->new)"})
    ds = xr.Dataset(data, coords=coords)
    ds.attrs.update({
        "title": f"fchv-dae simulation of {flat.name}",
        "Conventions": "CF-1.8",
        "model": flat.name,
        "fchv_dae_version": __version__,
        "solver": "CasADi IDAS with located zero-crossing events",
        "solver_options": options.to_json(),
        "casadi_version": _casadi_version(),
        "parameters": json.dumps(_all_parameters(model, p), sort_keys=True),
        "n_events": ne,
        "n_states": len(model.x_names),
        "n_algebraics": len(model.z_names),
    })
    ds.attrs.update(attrs)
    return ds


def _casadi_version() -> str:
    import casadi

    return casadi.__version__


def save_netcdf(ds: xr.Dataset, path) -> None:
    """Write ``ds`` to ``path`` atomically (temporary file, then rename)."""
    atomic_write(path, lambda tmp: ds.to_netcdf(tmp, engine="netcdf4"))


def _all_parameters(model, p) -> dict[str, float]:
    """Every parameter value of a run, derived ones (``bind()``) included."""
    out = dict(zip(model.p_names, map(float, p), strict=True))
    if getattr(model, "derived_names", None):
        dv = np.asarray(model.derived_fun(p)).ravel()
        out.update(zip(model.derived_names, map(float, dv), strict=True))
    return out

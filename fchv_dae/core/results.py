"""Results as :class:`xarray.Dataset` with CF-style attributes.

One data variable per model variable over the ``time`` coordinate (attrs
``units``, ``long_name``), discrete variables as integers (with CF
``flag_values``/``flag_meanings`` where they have labels), time-table inputs,
the event log over an ``event`` dimension (time, guard, from-mode, to-mode,
changes) and provenance attributes. Everything is netCDF-serialisable:
:func:`save_netcdf` and :func:`load_netcdf` round-trip exactly.

**The file form** (:func:`to_file_form`, what :func:`save_netcdf` writes) differs
from the Dataset in memory only where CF-1.8 asks (issue #29): a time coordinate
(units ``s``) is stored as ``seconds since 1970-01-01 00:00:00`` (CF 4.4 asks
every time coordinate for a reference date; a drive cycle's time is elapsed time,
so the date is nominal, said in the variable's ``comment``), its bounds with it and
without a ``long_name`` of their own (CF 7.1). On request (``cf_names=True``,
``fchv simulate --cf-names``) the dotted model paths become CF-safe names
(``part.sub.x`` -> ``part__sub__x``, the path kept in the variable's
``fchv_dae_name``; global attributes ``energy_part.e_J`` -> ``energy_part__e_J``);
:func:`load_netcdf` (and every reader of the package)
reads either form back to the Dataset that was saved. With xarray alone:
``xarray.open_dataset(path, decode_times=False)`` keeps the time in seconds (by
default xarray decodes it to dates from 1970-01-01).

CF-1.8: global ``Conventions``, ``title``, ``history`` and ``date_created``;
``units`` and ``long_name`` on every numeric variable (``"1"`` for dimensionless
ones, as CF asks). A signal connector's variable (``body.speed_out.u``) is
declared without a unit; it takes the unit of the physical variable it is an
alias of (``body.v``, m/s) when that is unambiguous.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import xarray as xr

from .. import __version__
from ..files import atomic_write


def _cf_units(unit: str) -> str:
    return "1" if unit in ("", "1", "-") else unit


def alias_units(flat) -> dict[str, str]:
    """Units of dimensionless-declared variables taken from their alias class.

    Variables joined by an alias ``a = b`` or ``a = -b`` are one physical
    quantity; a member declared with unit ``"1"`` (a signal connector's ``u``)
    gets the unit of the other members when they agree on exactly one unit.
    """
    parent: dict[str, str] = {}

    def find(n):
        while parent.get(n, n) != n:
            n = parent[n]
        return n

    for name, expr in flat.aliases.items():
        syms = list(getattr(expr, "free_symbols", ()))
        if len(syms) == 1 and (expr == syms[0] or expr == -syms[0]):
            a, b = find(name), find(syms[0].name)
            if a != b:
                parent[a] = b
    members: dict[str, list[str]] = {}
    for n in list(parent) + [v for v in parent.values()]:
        members.setdefault(find(n), []).append(n)
    out = {}
    for group in members.values():
        units = {_cf_units(flat.info[n].unit) for n in group if n in flat.info} - {"1"}
        if len(units) == 1:
            (unit,) = units
            out.update({n: unit for n in group if n in flat.info
                        and _cf_units(flat.info[n].unit) == "1"})
    return out


def utc_now() -> str:
    """ISO 8601 UTC time to the second (CF ``date_created``, ``history``)."""
    import datetime as _dt

    return _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


def cf_complete(ds: xr.Dataset, skip=()) -> xr.Dataset:
    """``ds`` with ``units`` and ``long_name`` on every numeric variable and the
    CF-1.8 global attributes (``title``, ``Conventions``, ``history``, ``date_created``).

    Missing ``long_name`` falls back to the variable's name, missing ``units`` on
    a numeric variable to ``"1"`` only when it is an integer (flags, counts);
    a float variable without units keeps none rather than a wrong one. The
    variables named in ``skip`` (bounds) are left as they are.
    """
    for name, var in ds.variables.items():
        if name in skip:  # a time coordinate's bounds: they take its attributes (CF 7.1)
            continue
        if var.dtype.kind not in "fiub":
            var.attrs.setdefault("long_name", str(name))
            continue
        var.attrs.setdefault("long_name", str(name))
        if "units" not in var.attrs and var.dtype.kind in "iub":
            var.attrs["units"] = "1"
    now = utc_now()
    named = [str(ds.attrs[k]) for k in ("study_name", "vehicle", "cycle")
             if isinstance(ds.attrs.get(k), str)]
    ds.attrs.setdefault("title", "fchv-dae: " + (", ".join(named) or "result"))
    ds.attrs.setdefault("Conventions", "CF-1.8")
    ds.attrs.setdefault("date_created", str(ds.attrs.get("created") or now))
    ds.attrs.setdefault("history", f"{now} created by fchv-dae {__version__}")
    return ds


def _meaning(info) -> dict:
    """Declared meaning as netCDF attributes (read by metrics and role lookup)."""
    out = {}
    for key, attr in (("role", "role"), ("combine", "combine"), ("energy", "energy_role")):
        if getattr(info, key, ""):
            out[attr] = getattr(info, key)
    return out


#: Output times evaluated per call of the mapped output function: bounds the
#: temporary memory of :func:`make_dataset` whatever the number of output times.
#: CasADi's conversion of a call's inputs and outputs costs ~32 bytes per number
#: (~6 KB per time for the vehicle's 183 outputs); 256 times keep that near 1.5 MB
#: and are also the fastest (23,601 NEDC times: 0.30 s at 256, 0.50 s at 2048).
OUTPUT_CHUNK = 256


def output_names(model) -> list[str]:
    """Every variable a simulation of ``model`` can return: continuous outputs
    (states, algebraics, aliases), discrete variables, inputs."""
    return list(model.out_names) + list(model.d_names) + list(model.u_names)


def bytes_per_sample(model, variables=None) -> int:
    """Memory of one output time in the Dataset [bytes]: 8 per float variable,
    4 per discrete (int32), 8 for the time itself (``variables``: the kept names,
    default all)."""
    keep = None if variables is None else set(variables)
    n_float = sum(1 for n in list(model.out_names) + list(model.u_names)
                  if keep is None or n in keep)
    n_int = sum(1 for n in model.d_names if keep is None or n in keep)
    return 8 * n_float + 4 * n_int + 8


def _discrete_variables(model, D, keep) -> dict:
    """The discrete variables as integers, with CF flags where they have labels."""
    data = {}
    for k, name in enumerate(model.d_names):
        if keep is not None and name not in keep:
            continue
        info = model.info[name]
        a = {"units": "1", "long_name": info.description or name, "kind": "discrete",
             **_meaning(info)}
        if info.labels:
            keys = sorted(info.labels)
            a["flag_values"] = np.array(keys, dtype=np.int32)
            a["flag_meanings"] = " ".join(str(info.labels[k2]).replace(" ", "_") for k2 in keys)
        data[name] = xr.Variable("time", np.round(D[k]).astype(np.int32), a)
    return data


def _input_variables(model, U, keep) -> dict:
    """The time-table inputs at the output times."""
    data = {}
    for k, name in enumerate(model.u_names):
        if keep is not None and name not in keep:
            continue
        info = model.info[name]
        data[name] = xr.Variable("time", U[k].copy(), {"units": _cf_units(info.unit),
                                                       "long_name": info.description or name,
                                                       "kind": "input", **_meaning(info)})
    return data


def _event_variables(log) -> dict:
    """The event log over the ``event`` dimension."""
    events = {"event_time": ([e["time"] for e in log], float, {"units": "s",
                                                                "long_name": "event time"}),
              "event_guard": ([e["guard"] for e in log], object,
                              {"long_name": "guard (zero-crossing) that fired"}),
              "event_from": ([e["from"] for e in log], object,
                             {"long_name": "mode before the event"}),
              "event_to": ([e["to"] for e in log], object, {"long_name": "mode after the event"}),
              "event_changes": ([e["changes"] for e in log], object,
                                {"long_name": "discrete variables changed (name:old->new)"})}
    return {name: xr.Variable("event", np.array(values, dtype=dtype), a)
            for name, (values, dtype, a) in events.items()}


def make_dataset(model, times, rec, p, log, options, attrs, variables=None,
                 arrange=None) -> xr.Dataset:
    """Assemble the Dataset of a simulation (used by the CasADi backend).

    ``rec`` holds the solver's values at each output time, one column per time:
    rows states, implicit unknowns, discretes, inputs, input slopes. Only the
    ``variables`` named are kept (default: all; names as in :func:`output_names`).
    ``arrange``: a callable that takes the data variables (a dict of
    ``xarray.Variable`` by name, in the model's order) and returns the dict the
    Dataset is built from, in its order (it may add variables); default: as they are.
    """
    info_of = model.info
    n = len(times)
    keep = None if variables is None else set(variables)
    # the time coordinate handed over as a pandas index: given an array, xarray
    # converts it through its duck-array checks, which import pint when it is
    # installed (0.2-0.3 s of a fresh process's first run)
    coords = {"time": ("time", pd.Index(np.asarray(times, dtype=float), name="time"),
                       {"units": "s", "long_name": "simulation time",
                        "standard_name": "time"})}
    data = {}
    nx, nz, nd, nu = (len(model.x_names), len(model.z_names), len(model.d_names),
                      len(model.u_names))
    rec = np.asarray(rec, dtype=float).reshape(nx + nz + nd + 2 * nu, n)
    X, ZZ, D = rec[:nx], rec[nx:nx + nz], rec[nx + nz:nx + nz + nd]
    U, DU = rec[nx + nz + nd:nx + nz + nd + nu], rec[nx + nz + nd + nu:]
    T = np.asarray(times, dtype=float).reshape(1, -1)
    rows = [k for k, name in enumerate(model.out_names) if keep is None or name in keep]
    out = np.empty((len(rows), n))
    for a in range(0, n, OUTPUT_CHUNK):
        b = min(n, a + OUTPUT_CHUNK)
        r = model.outputs_at(X[:, a:b], ZZ[:, a:b], p, D[:, a:b], U[:, a:b], DU[:, a:b],
                             T[:, a:b], OUTPUT_CHUNK)
        out[:, a:b] = r[rows] if len(rows) < r.shape[0] else r
    units_of = model.alias_units
    for k, name in zip(range(len(rows)), (model.out_names[i] for i in rows), strict=True):
        info = info_of[name]
        data[name] = xr.Variable("time", out[k], {
            "units": units_of.get(name, _cf_units(info.unit)),
            "long_name": info.description or name, "kind": info.kind, **_meaning(info)})
    data.update(_discrete_variables(model, D, keep))
    data.update(_input_variables(model, U, keep))
    data.update(_event_variables(log))
    if arrange is not None:
        data = arrange(data)
    ds = xr.Dataset(data, coords=coords)
    now = utc_now()
    ds.attrs.update({
        "title": f"fchv-dae simulation of {model.name}",
        "Conventions": "CF-1.8",
        "date_created": now,
        "history": f"{now} simulated by fchv-dae {__version__} (CasADi {options.method})",
        "model": model.name,
        "fchv_dae_version": __version__,
        "solver": f"CasADi {options.method} with located zero-crossing events",
        "solver_options": options.to_json(),
        "casadi_version": _casadi_version(),
        "parameters": json.dumps(_all_parameters(model, p), sort_keys=True),
        "n_events": len(log),
        "n_states": len(model.x_names),
        # every algebraic unknown of the flattened DAE (after alias elimination);
        # most are computed explicitly, the rest IDAS solves for
        "n_algebraics": model.n_algebraics,
        "n_solver_algebraics": len(model.z_names),
    })
    ds.attrs.update(attrs)
    return ds


def _casadi_version() -> str:
    import casadi

    return casadi.__version__


#: zlib level of :func:`save_netcdf`. Measured on an NEDC result (1181 times,
#: ~250 variables; ``benchmarks/bench_netcdf.py``): uncompressed 2.70 MB in 0.21 s of
#: CPU, level 1 1.59 MB in 0.27 s; levels 4 and 9 are no smaller but slower; reading
#: costs the same. Float results compress little (noisy low bits), constant and
#: integer variables well; a short cycle (ECE15, 196 times) is mostly fixed
#: metadata and does not shrink.
COMPRESSION_LEVEL = 1


def netcdf_encoding(ds: xr.Dataset, compress: bool = True) -> dict:
    """Per-variable netCDF4 encoding: zlib (with byte shuffle) on numeric data, and
    no ``_FillValue`` on a coordinate or its bounds (CF 5, 7.1: they have no missing
    values; xarray writes NaN as the fill value of a float one unless told not to)."""
    bounds = {ds[n].attrs["bounds"] for n in ds.coords if ds[n].attrs.get("bounds") in ds}
    enc = {name: {"_FillValue": None} for name in [*ds.coords, *bounds]
           if ds[name].dtype.kind in "fc"}
    if compress:
        for name, var in ds.data_vars.items():
            if var.dtype.kind in "fiu" and var.ndim > 0:
                enc.setdefault(name, {}).update(zlib=True, complevel=COMPRESSION_LEVEL,
                                                shuffle=True)
    return enc


#: units of a time coordinate in a file (CF 4.4: "<unit> since <date>"). Choice: the
#: Unix epoch, as the nominal date of the cycle's start; netCDF tools show it as zero
FILE_TIME_UNITS = "seconds since 1970-01-01 00:00:00"
_TIME_CALENDAR = "proleptic_gregorian"
_TIME_COMMENT = ("elapsed time since the start of the run; the reference date of the units "
                 "is nominal (CF asks a time coordinate for one)")
#: what joins the parts of a model path in a CF-safe name (CF 2.3: letters, digits and
#: underscores); a single underscore is part of the names themselves
CF_NAME_JOIN = "__"
#: the variable attribute that keeps a CF-safe variable's model path
NAME_ATTR = "fchv_dae_name"
#: the global attribute of a file whose names are CF-safe (value: :data:`CF_NAME_JOIN`)
NAMES_MARK = "fchv_dae_cf_names"


def _time_coordinates(ds: xr.Dataset) -> list[str]:
    """Coordinates in seconds: the time axis and the DP's step midpoints."""
    return [str(n) for n, v in ds.coords.items() if v.attrs.get("units") == "s"
            and v.dtype.kind == "f"]


def cf_name(name: str) -> str:
    """The CF-safe form of a model path (``part.x`` -> ``part__x``)."""
    return name.replace(".", CF_NAME_JOIN)


def to_file_form(ds: xr.Dataset, cf_names: bool = False) -> xr.Dataset:
    """``ds`` as :func:`save_netcdf` writes it (module docstring: the file form); the
    argument is left as it is."""
    ds = ds.copy(deep=False)
    for name in list(ds.variables):
        ds[name].attrs = dict(ds[name].attrs)
    times = _time_coordinates(ds)
    for name in times:
        var = ds[name]
        var.attrs.update(units=FILE_TIME_UNITS, calendar=_TIME_CALENDAR)
        var.attrs.setdefault("comment", _TIME_COMMENT)
        bounds = var.attrs.get("bounds")
        if bounds in ds.variables:
            ds[bounds].attrs = {k: v for k, v in ds[bounds].attrs.items()
                                if k not in ("long_name", "units")}
    ds = cf_complete(ds, skip=[ds[n].attrs.get("bounds") for n in times])
    if cf_names:
        rename = {n: cf_name(str(n)) for n in ds.variables if "." in str(n)}
        taken = [str(n) for n in ds.variables if n not in rename] + list(rename.values())
        for old, new in rename.items():
            if taken.count(new) > 1:
                raise ValueError(f"variable {old!r}: its CF-safe name {new!r} is taken; "
                                 f"save without cf_names")
            ds[old].attrs[NAME_ATTR] = old
        ds = ds.rename(rename)
        ds.attrs = {cf_name(k): v for k, v in ds.attrs.items()}
        ds.attrs[NAMES_MARK] = CF_NAME_JOIN
    return ds


def from_file_form(ds: xr.Dataset) -> xr.Dataset:
    """The Dataset a file's form (:func:`to_file_form`, read with ``decode_times=False``)
    was made from: seconds on the time coordinates and the model paths back."""
    for var in ds.coords.values():
        if var.attrs.get("units") != FILE_TIME_UNITS:
            continue
        var.attrs["units"] = "s"
        if var.attrs.get("calendar") == _TIME_CALENDAR:
            del var.attrs["calendar"]
        if var.attrs.get("comment") == _TIME_COMMENT:
            del var.attrs["comment"]
        bounds = var.attrs.get("bounds")
        if bounds in ds.variables:
            ds[bounds].attrs["units"] = "s"
    if ds.attrs.get(NAMES_MARK) == CF_NAME_JOIN:
        rename = {n: v.attrs.pop(NAME_ATTR) for n, v in ds.variables.items()
                  if NAME_ATTR in v.attrs}
        ds = ds.rename(rename)
        del ds.attrs[NAMES_MARK]
        ds.attrs = {k.replace(CF_NAME_JOIN, "."): v for k, v in ds.attrs.items()}
    return ds


def save_netcdf(ds: xr.Dataset, path, compress: bool = True, cf_names: bool = False) -> None:
    """Write ``ds`` to ``path`` atomically (temporary file, then rename).

    CF attributes are completed first (:func:`cf_complete`) and the time coordinates
    take their file form (:func:`to_file_form`; ``cf_names``: CF-safe variable names
    too); ``compress`` stores numeric variables zlib-compressed (lossless; see
    :data:`COMPRESSION_LEVEL`). :func:`load_netcdf` reads it back.
    """
    ds = to_file_form(ds, cf_names)
    enc = netcdf_encoding(ds, compress)
    atomic_write(path, lambda tmp: ds.to_netcdf(tmp, engine="netcdf4", encoding=enc))


def load_netcdf(path) -> xr.Dataset:
    """A file of :func:`save_netcdf` (a simulation or a DP result) read into memory, the
    file closed: the Dataset that was saved (time in seconds, model paths as names)."""
    with xr.open_dataset(path, engine="netcdf4", cache=False, decode_times=False) as ds:
        ds = ds.load()
    return from_file_form(ds)


def _all_parameters(model, p) -> dict[str, float]:
    """Every parameter value of a run, derived ones (``bind()``) included."""
    out = dict(zip(model.p_names, map(float, p), strict=True))
    if getattr(model, "derived_names", None):
        dv = np.asarray(model.derived_fun(p)).ravel()
        out.update(zip(model.derived_names, map(float, dv), strict=True))
    return out

"""Saved runs as tidy tables: one row per time, one column per variable.

>>> import fchv_dae as fd
>>> from fchv_dae.export import table
>>> t = table(fd.simulate(fd.vehicles.paper_fchv(), "ECE15"))   # a pandas DataFrame
>>> t.columns[0]
'time [s]'

The header of each column is the variable's name with its unit (``speed [m/s]``;
without brackets when the variable states no unit). A variable over another
time axis (a DP result's per-step powers over ``step``, whose ``step_time``
has CF ``bounds``) is placed on the row of its step's start: the value of the
step from t to t + dt is on the row of t, the last row is empty for it. A
variable with CF ``flag_values``/``flag_meanings`` (a controller's modes) gets a
second column ``<name>_name`` with its names. Scalars and variables of other
dimensions are left out with one warning naming them. :func:`write` writes
``.csv`` or ``.parquet`` (pandas with pyarrow) atomically.
"""

from __future__ import annotations

import warnings

import numpy as np

#: file formats :func:`write` knows, by extension
FORMATS = ("csv", "parquet")


def _header(name: str, da) -> str:
    unit = str(da.attrs.get("units", "")).strip()
    return f"{name} [{unit}]" if unit else name


def _rows(ds, dim, time):
    """Row of each element of ``dim`` in ``time`` (its coordinate's lower bounds when it
    has CF bounds), or None when its points are not among the times."""
    coord = next((c for c in ds.coords.values() if c.dims == (dim,)), None)
    if coord is None:
        return None
    x = np.asarray(coord.values, dtype=float)
    bounds = coord.attrs.get("bounds")
    if bounds in ds.variables and ds[bounds].ndim == 2:
        x = np.asarray(ds[bounds].values[:, 0], dtype=float)
    idx = np.searchsorted(time, x)
    if idx.size == 0 or idx.max() >= time.size or not np.array_equal(time[idx], x):
        return None
    return idx


def table(ds):
    """The tidy table (a :class:`pandas.DataFrame`) of a saved simulation or DP result."""
    import pandas as pd

    from .errors import ParameterError

    if not hasattr(ds, "data_vars") or "time" not in getattr(ds, "coords", {}):
        raise ParameterError(f"export: a {type(ds).__name__} is not a simulation result "
                             "(an xarray.Dataset over time)")
    time = np.asarray(ds["time"].values, dtype=float)
    columns = {_header("time", ds["time"]): time}
    bounds = {str(c.attrs["bounds"]) for c in ds.coords.values() if "bounds" in c.attrs}
    placed = {"time": np.arange(time.size)}
    left_out = []
    for name in [*(str(c) for c in ds.coords if c != "time"), *map(str, ds.data_vars)]:
        da = ds[name]
        if name in bounds or (da.ndim == 1 and da.dims[0] != "time" and name in ds.coords):
            continue  # a coordinate of another time axis, or its bounds: the rows say it
        rows = None
        if da.ndim == 1:
            if da.dims[0] not in placed:
                placed[da.dims[0]] = _rows(ds, da.dims[0], time)
            rows = placed[da.dims[0]]
        if rows is None:
            left_out.append((name, da.dims))
            continue
        columns.update(_columns(ds, name, da, rows, time.size))
    if left_out:
        _warn_left_out(left_out)
    return pd.DataFrame(columns)


def _columns(ds, name, da, rows, n) -> dict:
    """The column of ``da`` on the table's ``n`` rows (``rows``: where its values go),
    and its names column when it has CF flag meanings (the modes)."""
    from .plot import mode_names

    values = np.asarray(da.values)
    if da.dims[0] == "time":
        col = values
    else:
        numeric = values.dtype.kind in "fiub"
        col = np.full(n, np.nan if numeric else None, dtype=float if numeric else object)
        col[rows] = values
    out = {_header(name, da): col}
    names = mode_names(da)
    if names and f"{name}_name" not in ds.variables:
        out[f"{name}_name"] = [names.get(int(v), "") if v == v else ""
                               for v in np.asarray(col, dtype=float)]
    return out


def _warn_left_out(left_out) -> None:
    """One warning naming the variables not over time, grouped by their dimensions."""
    from .errors import FchvWarning

    by_dims: dict[str, list[str]] = {}
    for name, dims in left_out:
        by_dims.setdefault(", ".join(dims) or "no dimension", []).append(name)
    text = "; ".join(f"over {d}: {', '.join(n)}" for d, n in by_dims.items())
    warnings.warn(f"export: {len(left_out)} variable(s) not over time left out of the "
                  f"table ({text})", FchvWarning, stacklevel=3)


def format_of(path, fmt: str | None = None) -> str:
    """The table format of ``path``: ``fmt`` if given (it must agree with the
    extension, when the extension is one of :data:`FORMATS`), else the extension's,
    else csv."""
    import os

    from .errors import OutputError

    ext = os.path.splitext(os.fspath(path))[1].lower().lstrip(".")
    if fmt is None:
        return ext if ext in FORMATS else "csv"
    if fmt not in FORMATS:
        raise OutputError(f"unknown table format {fmt!r}; use one of {', '.join(FORMATS)}")
    if ext in FORMATS and ext != fmt:
        raise OutputError(f"{os.fspath(path)!r} ends in .{ext} but the format is {fmt}; "
                          f"name the file .{fmt} or choose --format {ext}")
    return fmt


def need_parquet() -> None:
    """OutputError (one line) unless pandas can write parquet (pyarrow installed)."""
    from .errors import OutputError

    try:
        import pyarrow  # noqa: F401
    except ImportError:
        raise OutputError("parquet needs pyarrow: pip install pyarrow (or pip install "
                          "'fchv-dae[parquet]'); or use --format csv") from None


def write(ds, path, fmt: str | None = None) -> str:
    """Write :func:`table` of ``ds`` to ``path`` as csv or parquet (``fmt``, default from
    the extension) atomically; returns the format."""
    from .files import atomic_write

    fmt = format_of(path, fmt)
    if fmt == "parquet":
        need_parquet()
    df = table(ds)
    if fmt == "csv":
        atomic_write(path, lambda tmp: df.to_csv(tmp, index=False))
    else:
        atomic_write(path, lambda tmp: df.to_parquet(tmp, index=False))
    return fmt

"""Figures of vehicle simulations: one run, or several overlaid.

>>> import fchv_dae as fd
>>> veh = fd.vehicles.paper_fchv()
>>> a = fd.simulate(veh, "ECE15")
>>> b = fd.simulate(veh, "ECE15", params={"stack.n_cells": 110})
>>> fig = fd.plot([a, b], labels=["117 cells", "110 cells"])   # a matplotlib Figure
>>> fd.plot(a, path="ece15.png")                               # doctest: +SKIP

The figure is built on :class:`matplotlib.figure.Figure` without pyplot: it
neither changes the backend of a notebook nor accumulates open figures, and
Jupyter shows the returned figure. The panels are those the vehicle declares
(:class:`fchv_dae.vehicles.presentation.Presentation`: the paper vehicle's speed,
pedal, mode, demand, sources, SOC and hydrogen), found by the name the Dataset
records (``vehicle``); a panel whose variables no dataset has is left out, and a
vehicle that declares none gets the speed and mode panels. Each variable is drawn
over its own time coordinate (a DP result's per-step powers over ``step_time``:
drawn over ``time`` they failed with "x and y must have same first dimension
(196,) (195,)") and converted from the unit it states (``units``) to SI before a
panel's scale (a DP file of an earlier fchv-dae holds its hydrogen in g, a simulation kg).
A variable with CF ``flag_values``/``flag_meanings`` (the controller's modes) is
drawn as steps with the names the dataset itself declares; the drive schedule
(``speed_ref``) dashed over the vehicle's ``speed``.
"""

from __future__ import annotations

import json

import numpy as np

from .files import atomic_write

_STYLES = ["-", "--", ":", "-."]


def _presentation(runs):
    """The panels of the first run's vehicle that any run can draw."""
    from .vehicles import presentation

    shown = presentation(runs[0])
    return [p for p in shown.panels if any(ln.variable in ds for ln in p.lines for ds in runs)]


def _x(ds, var):
    """The time coordinate of ``var`` (its own dimension's, e.g. a DP's ``step_time``)."""
    dim = ds[var].dims[0]
    if dim == "time":
        return ds["time"].values
    for c in ds.coords.values():
        if c.dims == (dim,):
            return c.values
    return np.arange(ds.sizes[dim])


#: units whose values are already those of the SI unit a panel's ``scale`` starts from
_SI_UNITS = frozenset({"", "1", "-", "s", "m", "m/s", "kg", "W", "J", "V", "A", "K",
                       "Ohm", "ohm", "Pa", "N", "rad", "rad/s", "m/s2", "m/s^2"})


def si_factor(units) -> float:
    """The factor from a variable's ``units`` to its SI unit (``g``: 1e-3, ``kW``: 1e3;
    1 for an SI unit or one pint does not know): a panel's ``scale`` starts from SI, and
    a DP file of an earlier version holds its hydrogen in g where a simulation holds kg."""
    text = str(units or "").strip()
    if text in _SI_UNITS:
        return 1.0
    try:
        from .core.units import ureg

        return float(ureg.Quantity(1.0, text).to_base_units().magnitude)
    except Exception:  # noqa: BLE001 - an unknown unit is drawn as it is
        return 1.0


def _si(ds, var):
    """``ds[var]`` in its SI unit."""
    return ds[var] * si_factor(ds[var].attrs.get("units"))


def mode_names(da) -> dict[int, str]:
    """``{value: name}`` from a flag variable's CF ``flag_values``/``flag_meanings``
    (``{}`` when it has none). Underscores of the CF spelling become spaces."""
    values = da.attrs.get("flag_values")
    meanings = da.attrs.get("flag_meanings")
    if values is None or not meanings:
        return {}
    values = np.atleast_1d(values).tolist()
    names = str(meanings).split()
    if len(names) != len(values):
        return {}
    return {int(v): n.replace("_", " ") for v, n in zip(values, names, strict=True)}


def _overrides(ds) -> str:
    try:
        p = json.loads(ds.attrs.get("user_parameters", "{}"))
    except (TypeError, ValueError):
        return ""
    return ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
                     for k, v in sorted(p.items()))


def _summary(ds) -> str:
    """The run's fuel per 100 km and its store's SOC change, as its vehicle names them."""
    from .vehicles import presentation

    shown, a = presentation(ds), ds.attrs
    parts = []
    fuel, store = shown.fuel, shown.store
    if fuel is not None and f"{fuel.key}_g_per_100km" in a:
        parts.append(f"{a[f'{fuel.key}_g_per_100km']:.1f} g {fuel.symbol}/100 km")
    if store is not None and f"{store.key}_initial" in a and f"{store.key}_final" in a:
        parts.append(f"{store.symbol} {a[f'{store.key}_initial']:.3f} -> "
                     f"{a[f'{store.key}_final']:.3f}")
    return ", ".join(parts)


def _default_labels(runs) -> list[str]:
    """What tells the runs apart: their parameter overrides, controllers, vehicle
    and cycle, or failing all, their position."""
    candidates = [
        [_overrides(ds) or "defaults" for ds in runs],
        [str(ds.attrs.get("controller", "")) for ds in runs],
        [f"{_who(ds)} on {ds.attrs.get('cycle', '?')}" for ds in runs],
    ]
    for labels in candidates:
        if all(labels) and len(set(labels)) == len(runs):
            return labels
    return [f"run {k + 1}" for k in range(len(runs))]


def _who(ds) -> str:
    """``vehicle (controller)`` as recorded in the dataset."""
    a = ds.attrs
    return str(a.get("vehicle", "vehicle")) + (f" ({a['controller']})" if a.get("controller")
                                               else "")


def plot(data, labels=None, path=None, title: str | None = None, dpi: int = 100):
    """Figure of one simulation result or several overlaid; returns the Figure.

    Parameters
    ----------
    data : xarray.Dataset or sequence of Dataset
        Results of :func:`fchv_dae.simulate` or :func:`fchv_dae.optimal` (or read
        back from netCDF).
    labels : sequence of str, optional
        One legend label per run (default: each run's ``--set``/``params``
        overrides, else vehicle and cycle, else ``run k``).
    path : str or os.PathLike, optional
        Also write the figure there (format from the extension, e.g. ``.png``,
        ``.pdf``, ``.svg``), atomically.
    title : str, optional
        Replaces the automatic title.
    """
    from matplotlib.figure import Figure

    runs, labels = _checked(data, labels)
    panels = _presentation(runs)
    fig = Figure(figsize=(11, 2.0 * len(panels) + 1.2), layout="constrained")
    axes = fig.subplots(len(panels), 1, sharex=True, squeeze=False)[:, 0]
    draw = _Drawing(runs, labels)
    for ax, panel in zip(axes, panels, strict=True):
        draw.panel(ax, panel)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title if title is not None else _title(runs, len(runs) > 1, labels))
    if path is not None:
        save_figure(fig, path, dpi=dpi)
    return fig


def _checked(data, labels):
    from .errors import ParameterError

    runs = list(data) if isinstance(data, (list, tuple)) else [data]
    if not runs:
        raise ParameterError("plot: no dataset given; pass a result of fchv_dae.simulate")
    for k, ds in enumerate(runs):
        if not hasattr(ds, "data_vars") or "time" not in getattr(ds, "coords", {}):
            raise ParameterError(f"plot: item {k} is a {type(ds).__name__}, not a simulation "
                                 "result (an xarray.Dataset over time)")
    if labels is None:
        labels = _default_labels(runs)
    labels = [str(x) for x in labels]
    if len(labels) != len(runs):
        raise ParameterError(f"plot: {len(labels)} labels for {len(runs)} datasets; give one "
                             "label per dataset")
    return runs, labels


class _Drawing:
    """Draws the panels of one figure over its runs."""

    legend_kw = {"loc": "upper left", "bbox_to_anchor": (1.005, 1.0), "fontsize": 8,
                 "frameon": False, "borderaxespad": 0.0}

    def __init__(self, runs, labels):
        import textwrap

        self.runs = runs
        self.overlay = len(runs) > 1
        self.legend_labels = [textwrap.fill(x, 32) for x in labels]

    def width(self, r, base):
        # overlaid runs: the earlier ones wider underneath, so a later run that
        # coincides with them does not hide them
        return base * (1.0 + 0.9 * (len(self.runs) - 1 - r)) if self.overlay else base

    def panel(self, ax, panel):
        first = panel.lines[0].variable
        if first == "speed":
            self.speed(ax)
        elif any(first in ds and "flag_values" in ds[first].attrs for ds in self.runs):
            self.modes(ax, first)
        else:
            self.lines(ax, panel)
        ax.set_ylabel(panel.axis)
        ax.grid(alpha=0.25)

    def speed(self, ax):
        # the schedule is drawn on top, thin and dashed, over the (wider) vehicle line:
        # where they agree both stay visible
        for r, ds in enumerate(self.runs):
            if "speed" in ds:
                ax.plot(_x(ds, "speed"), _si(ds, "speed") * 3.6,
                        color=f"C{r}" if self.overlay else "C0",
                        lw=self.width(r, 1.6) if self.overlay else 2.4, alpha=0.6, zorder=2,
                        label=self.legend_labels[r] if self.overlay else "vehicle")
        seen = set()
        for ds in self.runs:
            key = ds.attrs.get("cycle", id(ds))
            if "speed_ref" in ds and key not in seen:
                seen.add(key)
                ax.plot(_x(ds, "speed_ref"), _si(ds, "speed_ref") * 3.6, color="k", ls="--",
                        lw=0.8, zorder=3, label="schedule" if len(seen) == 1 else None)
        ax.legend(**self.legend_kw)

    def modes(self, ax, var):
        # one row per mode name: runs of different controllers (HCU and ECMS both
        # number their modes from 1) each drawn on their own names' rows
        rows: list[str] = []
        for r, ds in enumerate(self.runs):
            if var not in ds:
                continue
            own = mode_names(ds[var])
            rows += [own[v] for v in sorted(own) if own[v] not in rows]
            code = np.rint(ds[var].values).astype(int)
            y = [rows.index(own[v]) + 1 if v in own else np.nan for v in code] if own else code
            ax.step(_x(ds, var), y, where="post", lw=self.width(r, 1.1),
                    color=f"C{r}" if self.overlay else "C2")
        if rows:
            ax.set_yticks(range(1, len(rows) + 1), rows, fontsize=8)
            ax.set_ylim(0.5, len(rows) + 0.5)

    def lines(self, ax, panel):
        from matplotlib.lines import Line2D

        handles = []
        drawn = [ln for ln in panel.lines if any(ln.variable in ds for ds in self.runs)]
        for j, ln in enumerate(drawn):
            for r, ds in enumerate(self.runs):
                if ln.variable not in ds:
                    continue
                if self.overlay:
                    color, style = f"C{r}", _STYLES[j % len(_STYLES)]
                else:
                    color, style = ln.color or f"C{j}", "-"
                wide = ln.wide and not self.overlay  # a demand: wide, underneath
                ax.plot(_x(ds, ln.variable), _si(ds, ln.variable) * ln.scale, color=color,
                        ls=style, lw=2.2 if wide else self.width(r, 1.0),
                        zorder=1 if wide else 2 + j, label=None if self.overlay else ln.label,
                        drawstyle="steps-post" if ds[ln.variable].dims[0] != "time"
                        else "default")
            if self.overlay and len(drawn) > 1:
                handles.append(Line2D([], [], color="k", ls=_STYLES[j % len(_STYLES)],
                                      label=ln.label))
        if panel.zero_line:
            ax.axhline(0, color="0.7", lw=0.6, zorder=0)
        # no offset notation (an SOC held at 0.7 read as '1e-12+7e-1')
        ax.ticklabel_format(axis="y", useOffset=False)
        if handles:
            ax.legend(handles=handles, **self.legend_kw)
        elif not self.overlay and len(drawn) > 1:
            ax.legend(**self.legend_kw)


def _title(runs, overlay: bool, labels) -> str:
    vehicles = sorted({_who(ds) for ds in runs})
    cycles = sorted({str(ds.attrs.get("cycle", "?")) for ds in runs})
    head = f"{', '.join(vehicles)} on {', '.join(cycles)}"
    if overlay:
        lines = [f"{head}: {len(runs)} runs"]
        lines += [f"{lab}: {_summary(ds)}" for lab, ds in zip(labels, runs, strict=True)
                  if _summary(ds)]
        return "\n".join(lines)
    text = head + (f": {_summary(runs[0])}" if _summary(runs[0]) else "")
    over = _overrides(runs[0])
    if over:
        text += f"\nwith {over}"
    return text


def plot_variables(vehicle) -> tuple[str, ...]:
    """Dataset variables :func:`plot` draws for ``vehicle`` (kept by the CLI's
    ``--vars`` with ``--plot``)."""
    from .vehicles import presentation

    return ("speed_ref",) + tuple(presentation(vehicle).variables())


def plot_simulation(ds, path) -> None:
    """Write the figure of ``ds`` to ``path`` (kept for older scripts; see :func:`plot`)."""
    plot(ds, path=path)


def save_figure(fig, path, **kwargs) -> None:
    """``fig.savefig`` through a temporary file in the same folder, then a rename:
    an interrupted write never leaves a truncated image under ``path``."""
    atomic_write(path, lambda tmp: fig.savefig(tmp, **kwargs))

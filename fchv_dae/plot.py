"""Figures of vehicle simulations: one run, or several overlaid.

>>> import fchv_dae as fd
>>> veh = fd.vehicles.paper_fchv()
>>> a = fd.simulate(veh, "ECE15")
>>> b = fd.simulate(veh, "ECE15", params={"stack.n_cells": 110})
>>> fig = fd.plot([a, b], labels=["117 cells", "110 cells"])   # a matplotlib Figure
>>> fd.plot(a, path="ece15.png")                               # doctest: +SKIP

The figure is built on :class:`matplotlib.figure.Figure` without pyplot: it
neither changes the backend of a notebook nor accumulates open figures, and
Jupyter shows the returned figure. Panels use the friendly variables of
:func:`fchv_dae.simulate` (``speed``, ``speed_ref``, ``ap``, ``mode``,
``p_motor``, ``p_friction_brake``, ``p_fc``, ``p_batt``, ``soc``, ``h2_mass``);
a panel whose variables a dataset lacks is left out. The mode axis is labelled
with the names the dataset itself declares (CF ``flag_values`` and
``flag_meanings`` of ``mode``).
"""

from __future__ import annotations

import json

import numpy as np

from .files import atomic_write

#: panels: (title of the y axis, [(variable, label, scale)]); scale turns SI into
#: the axis unit
_PANELS = [
    ("speed [km/h]", [("speed", "vehicle", 3.6)]),
    ("AP [-]", [("ap", "pedal AP", 1.0)]),
    ("mode", [("mode", "mode", 1.0)]),
    ("demand [kW]", [("p_motor", "motor (electrical)", 1e-3),
                     ("p_friction_brake", "friction brakes (dissipated)", 1e-3)]),
    ("sources [kW]", [("p_fc", "FC stack", 1e-3), ("p_batt", "battery (> 0 discharging)", 1e-3)]),
    ("SOC [-]", [("soc", "battery SOC", 1.0)]),
    ("H$_2$ consumed [g]", [("h2_mass", "hydrogen", 1e3)]),
]
_STYLES = ["-", "--", ":", "-."]
_COLORS = {"p_motor": "0.55", "p_friction_brake": "C3", "p_fc": "C0", "p_batt": "C1"}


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
    a = ds.attrs
    parts = []
    if "h2_g_per_100km" in a:
        parts.append(f"{a['h2_g_per_100km']:.1f} g H2/100 km")
    if "soc_initial" in a and "soc_final" in a:
        parts.append(f"SOC {a['soc_initial']:.3f} -> {a['soc_final']:.3f}")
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
        Results of :func:`fchv_dae.simulate` (or read back from netCDF).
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
    from matplotlib.lines import Line2D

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
    overlay = len(runs) > 1
    import textwrap

    legend_labels = [textwrap.fill(x, 32) for x in labels]

    def width(r, base):
        # overlaid runs: the earlier ones wider underneath, so a later run that
        # coincides with them does not hide them
        return base * (1.0 + 0.9 * (len(runs) - 1 - r)) if overlay else base
    panels = [(ylabel, [v for v in vars_ if any(v[0] in ds for ds in runs)])
              for ylabel, vars_ in _PANELS]
    panels = [(y, v) for y, v in panels if v]
    fig = Figure(figsize=(11, 2.0 * len(panels) + 1.2), layout="constrained")
    axes = fig.subplots(len(panels), 1, sharex=True, squeeze=False)[:, 0]
    legend_kw = {"loc": "upper left", "bbox_to_anchor": (1.005, 1.0), "fontsize": 8,
                 "frameon": False, "borderaxespad": 0.0}
    for ax, (ylabel, vars_) in zip(axes, panels, strict=True):
        handles = []
        if vars_[0][0] == "speed":
            # the schedule is drawn on top, thin and dashed, over the (wider) vehicle
            # line: where they agree both stay visible
            for r, ds in enumerate(runs):
                if "speed" in ds:
                    ax.plot(ds.time, ds["speed"] * 3.6, color=f"C{r}" if overlay else "C0",
                            lw=width(r, 1.6) if overlay else 2.4, alpha=0.6, zorder=2,
                            label=legend_labels[r] if overlay else "vehicle")
            cycles_seen = set()
            for ds in runs:
                key = ds.attrs.get("cycle", id(ds))
                if "speed_ref" in ds and key not in cycles_seen:
                    cycles_seen.add(key)
                    ax.plot(ds.time, ds["speed_ref"] * 3.6, color="k", ls="--", lw=0.8,
                            zorder=3, label="schedule" if len(cycles_seen) == 1 else None)
            handles = None
        elif vars_[0][0] == "mode":
            # one row per mode name: runs of different controllers (HCU and ECMS both
            # number their modes from 1) each drawn on their own names' rows
            rows: list[str] = []
            for r, ds in enumerate(runs):
                if "mode" in ds:
                    own = mode_names(ds["mode"])
                    rows += [own[v] for v in sorted(own) if own[v] not in rows]
                    code = np.rint(ds["mode"].values).astype(int)
                    y = ([rows.index(own[v]) + 1 if v in own else np.nan for v in code]
                         if own else code)
                    ax.step(ds.time, y, where="post", lw=width(r, 1.1),
                            color=f"C{r}" if overlay else "C2")
            if rows:
                ax.set_yticks(range(1, len(rows) + 1), rows, fontsize=8)
                ax.set_ylim(0.5, len(rows) + 0.5)
            handles = False
        else:
            for j, (var, label, scale) in enumerate(vars_):
                for r, ds in enumerate(runs):
                    if var not in ds:
                        continue
                    if overlay:
                        color, ls = f"C{r}", _STYLES[j % len(_STYLES)]
                    else:
                        color, ls = _COLORS.get(var, f"C{j}"), "-"
                    # the demand (motor) wide and grey underneath, the rest on top
                    wide = var == "p_motor" and not overlay
                    ax.plot(ds.time, ds[var] * scale, color=color, ls=ls,
                            lw=2.2 if wide else width(r, 1.0), zorder=1 if wide else 2 + j,
                            label=label if not overlay else None)
                if overlay and len(vars_) > 1:
                    handles.append(Line2D([], [], color="k", ls=_STYLES[j % len(_STYLES)],
                                          label=label))
            if any(v[0].startswith("p_") for v in vars_):
                ax.axhline(0, color="0.7", lw=0.6, zorder=0)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.25)
        if handles is None:
            ax.legend(**legend_kw)
        elif handles is False:
            pass
        elif handles:
            ax.legend(handles=handles, **legend_kw)
        elif not overlay and len(vars_) > 1:
            ax.legend(**legend_kw)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title if title is not None else _title(runs, overlay, labels))
    if path is not None:
        save_figure(fig, path, dpi=dpi)
    return fig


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


#: Dataset variables :func:`plot` draws (kept by the CLI's ``--vars`` with ``--plot``).
PLOT_VARIABLES = ("speed_ref",) + tuple(v for _, lines in _PANELS for v, _, _ in lines)


def plot_simulation(ds, path) -> None:
    """Write the figure of ``ds`` to ``path`` (kept for older scripts; see :func:`plot`)."""
    plot(ds, path=path)


def save_figure(fig, path, **kwargs) -> None:
    """``fig.savefig`` through a temporary file in the same folder, then a rename:
    an interrupted write never leaves a truncated image under ``path``."""
    atomic_write(path, lambda tmp: fig.savefig(tmp, **kwargs))

"""``fchv sensitivity``: the exact derivative of a metric with respect to every free
parameter (or the chosen ones), sorted by elasticity (:mod:`fchv_dae.sensitivities`)."""

from __future__ import annotations

import numpy as np

from ..errors import FchvError
from .inputs import _check_outputs, _cycle, _parse_set, _vehicle
from .output import say


def report_lines(s, metric: str, top: int | None = None) -> list[str]:
    """The table of ``fchv sensitivity``: one row per parameter, the largest
    ``|elasticity|`` first (flags as numbered notes below)."""
    if metric not in s.metric.values:
        raise FchvError(f"--metric {metric!r} is not a metric of the run; it has "
                        + ", ".join(str(m) for m in s.metric.values[:12]) + ", ...")
    d = s.derivative.sel(metric=metric).values
    el = s.elasticity.sel(metric=metric).values
    order = np.argsort(-np.nan_to_num(np.abs(el), nan=-1.0), kind="stable")
    if top:
        order = order[:top]
    m = float(s.metric_value.sel(metric=metric))
    lines = [f"d({metric})/d(parameter) on {s.attrs['cycle']} ({metric} = {m:.6g}; "
             f"{s.sizes['parameter']} parameters, {s.attrs['n_events']} events; run "
             f"{s.attrs['run_seconds']:.2f} s, sensitivities {s.attrs['replay_seconds']:.2f} s)",
             f"  {'parameter':<26} {'value':>11} {'unit':<8} {'derivative':>12} "
             f"{'elasticity':>11}"]
    notes = []
    for i in order:
        name = str(s.parameter.values[i])
        flag = str(s.flag.values[i])
        mark = ""
        if flag:
            notes.append(f"  [{len(notes) + 1}] {name}: {flag}")
            mark = f" [{len(notes)}]"
        lines.append(f"  {name:<26} {float(s.value.values[i]):>11.5g} "
                     f"{str(s.unit.values[i]):<8} {d[i]:>12.5g} {el[i]:>11.4g}{mark}")
    if notes:
        lines.append("flagged (the derivative holds for small changes only):")
        lines.extend(notes)
    return lines


def bar_chart(s, metric: str, path: str, top: int = 20) -> None:
    """Horizontal bars of the elasticities, largest first (flagged ones hatched)."""
    from matplotlib.figure import Figure

    el = s.elasticity.sel(metric=metric).values
    order = np.argsort(-np.nan_to_num(np.abs(el), nan=-1.0), kind="stable")[:top][::-1]
    fig = Figure(figsize=(7.5, 0.32 * len(order) + 1.4), layout="constrained")
    ax = fig.subplots()
    names = [str(s.parameter.values[i]) for i in order]
    bars = ax.barh(names, el[order], color=["C3" if el[i] > 0 else "C0" for i in order])
    for b, i in zip(bars, order, strict=True):
        if str(s.flag.values[i]):
            b.set_hatch("//")
    ax.axvline(0.0, color="k", lw=0.8)
    ax.set_xlabel(f"elasticity of {metric} (relative change per relative change)")
    ax.set_title(f"{s.attrs['vehicle']} on {s.attrs['cycle']}: hatched = flagged")
    from ..plot import save_figure

    save_figure(fig, path)  # (atomically: an interrupted write leaves no image)


def cmd_sensitivity(a):
    from .. import sensitivity
    from ..core import save_netcdf
    from .run import _no_file_if_stopped

    _check_outputs(a)  # (before the run, as simulate's)
    if a.top is not None and a.top < 1:
        raise FchvError(f"--top {a.top}: give the number of rows to print, at least 1")
    veh = _vehicle(a)
    if a.metric is not None:  # checked before the run (minutes with every parameter)
        from ..metrics import metric_names

        known = metric_names(veh)
        if a.metric not in known:
            import difflib

            close = difflib.get_close_matches(a.metric, known, n=1)
            hint = f"did you mean {close[0]!r}? " if close else ""
            raise FchvError(f"--metric {a.metric!r} is not a metric of this vehicle's runs; "
                            f"{hint}fchv simulate prints them")
    cyc = _cycle(a.cycle, a.speed_unit)
    wrt = [p.strip() for p in a.params.split(",") if p.strip()] if a.params else None
    s = sensitivity(veh, cyc, wrt, params=_parse_set(a.set), margin=a.margin)
    if a.metric is None:  # the fuel the vehicle's presentation declares
        from .. import vehicles

        fuel = vehicles.presentation(veh).fuel
        a.metric = f"{fuel.key}_consumed_g" if fuel is not None else str(s.metric.values[0])
    lines = report_lines(s, a.metric, a.top)  # (checks --metric before any file)
    with _no_file_if_stopped() as written:
        if a.out:
            save_netcdf(s, a.out)
            written.append(a.out)
        if a.plot:
            bar_chart(s, a.metric, a.plot)
            written.append(a.plot)
        for ln in lines:
            say(ln)
        for path in written:
            say(f"wrote {path}")
    return 0

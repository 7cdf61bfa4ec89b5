"""``fchv simulate`` (one cycle or several) and ``fchv optimal``: run, then write
the files, none of them when the command is stopped."""

from __future__ import annotations

import contextlib
import os

from ..errors import FchvError
from .inputs import (
    _check_figure,
    _check_outputs,
    _cycle,
    _cycles,
    _kept_variables,
    _max_bytes,
    _parse_set,
    _partial_path,
    _vehicle,
    cycle_path,
)
from .output import _progress, _say_rows, say


def _simulate_one(a, veh, cyc, params, keep, out, prefix=""):
    """One run of ``fchv simulate``; a failed run's partial result is kept beside
    ``out`` and named in the error (``prefix``: the cycle's name, several cycles)."""
    from .. import simulate
    from ..core import save_netcdf
    from ..errors import SimulationError

    try:
        with _progress(cyc.name, unit="s") as bar:
            return simulate(veh, cyc, params=params, output_step=a.step, variables=keep,
                            max_output_bytes=_max_bytes(a), progress=bar)
    except SimulationError as exc:
        partial = getattr(exc, "partial", None)
        msg = exc.args[0] if exc.args else exc
        if out and partial is not None and partial.sizes.get("time", 0):
            kept = _partial_path(out)
            save_netcdf(partial, kept, cf_names=a.cf_names)  # (interrupted: no file)
            # one line: the error, then where its partial result is
            exc.args = (f"{prefix}{msg}; the simulation stopped at t = {exc.time:.6g} s, "
                        f"what was computed up to there is in {kept}", *exc.args[1:])
        elif prefix:
            exc.args = (f"{prefix}{msg}", *exc.args[1:])
        raise


def _saver(save, a):
    """``save`` with the file's naming (``--cf-names``)."""
    return lambda ds, path: save(ds, path, cf_names=a.cf_names)


def _write_run(ds, out, fig, written, save, announce=True):
    """Write ``ds`` to ``out`` (with ``save``) and its figure to ``fig``, each added to
    ``written`` once it exists (``announce``: say so at once). Signals wait for the
    safe points: a write abandoned by an interrupt leaves nothing, and one that lands
    after a write sees the file in ``written``."""
    from ..core import interrupts

    with interrupts.deferred():
        if out:
            save(ds, out)
            written.append(out)
            if announce:
                say(f"wrote {out}")
            interrupts.check()
        if fig:
            from ..plot import plot

            plot(ds, path=fig)
            written.append(fig)
            if announce:
                say(f"wrote {fig}")


@contextlib.contextmanager
def _no_file_if_stopped():
    """The list of files a command writes; an interrupt removes them (a stopped
    command leaves no file behind)."""
    written = []
    try:
        yield written
    except KeyboardInterrupt:
        for path in written:
            os.remove(path)
        raise


def cmd_simulate(a):
    from .. import vehicles
    from ..core import save_netcdf

    params = _parse_set(a.set)
    _check_outputs(a)
    veh = _vehicle(a)
    cycs = _cycles(a.cycle, a.speed_unit)
    if len(cycs) > 1:
        return _simulate_cycles(a, veh, cycs, params)
    cyc = cycs[0]
    ctrl = getattr(veh, "provenance", dict)().get("controller", "-")
    say(f"{a.vehicle} ({ctrl}) on {cyc.name} "
        f"({cyc.duration:.6g} s, "
        f"{cyc.distance_km:.3f} km)")
    ds = _simulate_one(a, veh, cyc, params, _kept_variables(a, veh), a.out)
    # The files first, then the summary: a reader that goes away (`| head -1`) or a
    # closed stdout cannot cost the result (say), and a signal at any moment up to the
    # last line leaves no file (tests/robust/test_write_signals.py)
    with _no_file_if_stopped() as written:
        _write_run(ds, a.out, a.plot, written, _saver(save_netcdf, a), announce=False)
        _say_rows(ds.attrs, vehicles.presentation(veh).headline)
        say("  time per mode [s]:      " + ", ".join(
            f"{k[8:-2]} {ds.attrs[k]:.0f}" for k in ds.attrs if k.startswith("time_in_")))
        _announce(written)
    return 0


def _announce(written) -> None:
    """``wrote <file>`` for each file written, the signals deferred: a stop inside it
    removes the files (:func:`_no_file_if_stopped`), after it none is lost."""
    from ..core import interrupts

    for path in written:
        say(f"wrote {path}")
    interrupts.check()


def _table_columns(shown):
    """``(metric, header, format)`` of the several-cycles table: distance, the fuel's
    consumed, corrected and per-100-km metrics, the store's final value and the
    trace error, as the vehicle's headline states them (what it lacks is left out)."""
    fuel, store = shown.fuel, shown.store
    wanted = [("distance_km", "distance")]
    if fuel is not None:
        sym = fuel.symbol or fuel.name
        wanted += [(f"{fuel.key}_consumed_g", sym), (f"{fuel.key}_corrected_g", f"{sym} corr."),
                   (f"{fuel.key}_g_per_100km", sym)]
    if store is not None:
        wanted.append((f"{store.key}_final", f"{store.symbol or store.name} end"))
    wanted += [("trace_rmse_kmh", "trace RMSE"), ("trace_max_error_kmh", "trace max")]
    quantities = {q.metric: q for q in shown.headline}
    return [(m, f"{head} [{quantities[m].unit}]" if quantities[m].unit not in ("", "-")
             else head, quantities[m].fmt) for m, head in wanted if m in quantities]


def _table_line(cells, widths) -> str:
    return f"{cells[0]:<{widths[0]}}" + "".join(
        f" {c:>{w}}" for c, w in zip(cells[1:], widths[1:], strict=True))


def _simulate_cycles(a, veh, cycs, params) -> int:
    """``fchv simulate --cycle A,B,...``: one run per cycle, each written (``--out``,
    ``--plot``: :func:`cycle_path`) as soon as it is done, then its row of the table."""
    from .. import vehicles
    from ..core import save_netcdf
    from ..files import check_output_path

    outs = {c.name: (cycle_path(a.out, c.name) if a.out else None,
                     cycle_path(a.plot, c.name) if a.plot else None) for c in cycs}
    for out, fig in outs.values():  # every file name checked before the first run
        if out:
            check_output_path(out, "--out", suffix=".nc")
        if fig:
            _check_figure(fig, "--plot")
    columns = _table_columns(vehicles.presentation(veh))
    headers = ["cycle", *(h for _, h, _ in columns)]
    widths = [max(5, *(len(c.name) for c in cycs))] + [max(len(h), 9) for h in headers[1:]]
    ctrl = getattr(veh, "provenance", dict)().get("controller", "-")
    say(f"{a.vehicle} ({ctrl}) on {len(cycs)} cycles: {', '.join(c.name for c in cycs)}")
    keep = _kept_variables(a, veh)
    with _no_file_if_stopped() as written:
        say(_table_line(headers, widths))
        for cyc in cycs:
            out, fig = outs[cyc.name]
            ds = _simulate_one(a, veh, cyc, params, keep, out, prefix=f"{cyc.name}: ")
            # saved before its row is printed
            _write_run(ds, out, fig, written, _saver(save_netcdf, a), announce=False)
            row = [cyc.name] + [fmt.format(int(ds.attrs[m]) if fmt == "{:d}" else ds.attrs[m])
                                if m in ds.attrs else "-" for m, _, fmt in columns]
            say(_table_line(row, widths))
    for path in written:
        say(f"wrote {path}")
    return 0


def cmd_optimal(a):
    from .. import vehicles
    from ..optimal import optimal, save

    _check_outputs(a)  # checked before the DP runs (seconds), not after it
    veh = _vehicle(a)
    cyc = _cycle(a.cycle, a.speed_unit)
    bounds = None
    if a.soc_min is not None or a.soc_max is not None:
        if a.soc_min is None or a.soc_max is None:
            raise FchvError("--soc-min and --soc-max go together (the SOC grid's range)")
        bounds = (a.soc_min, a.soc_max)
    opts = {}  # the vehicle's own options, only when asked (a vehicle may not take them)
    if a.wear_weight is not None:
        opts["wear_weight"] = a.wear_weight
    if a.no_start_cost:
        opts["start_cost"] = False
    if a.min_on_off:
        opts["min_on_off"] = True
    with _progress(f"DP {cyc.name}", unit="stage") as bar:
        ds = optimal(veh, cyc, params=_parse_set(a.set), soc_final=a.soc_final,
                     soc_step=a.soc_step, p_step=a.p_step, dt=a.dt, soc_bounds=bounds,
                     progress=bar, **opts)
    at = ds.attrs
    say(f"DP optimum, {a.vehicle} on {cyc.name} ({cyc.duration:.6g} s, "
        f"{at['distance_km']:.3f} km)")
    with _no_file_if_stopped() as written:  # as in cmd_simulate: the files first
        _write_run(ds, a.out, a.plot, written, _saver(save, a), announce=False)
        _say_rows(at, vehicles.presentation(veh).optimum_headline)
        _announce(written)
    return 0

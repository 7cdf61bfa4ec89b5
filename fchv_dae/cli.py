"""Command-line interface: ``fchv simulate | optimal | plot | export | cycles |
controllers | params | inspect | study``.

Every user error ends in one line on stderr (``error: <Type>: <message>``) and
exit status 2; a warning is one line ``warning: <Type>: <message>``. Ctrl-C
(SIGINT) and SIGTERM stop a command with one line and exit status 130 and 143
(128 + the signal number), without a traceback; a stopped ``simulate`` writes
no file (no ``--out``, no ``--plot`` and no ``.partial.nc``, which is kept only
for a run the solver could not finish: a stopped run is a user's decision,
not a result to inspect), nor does a stopped ``optimal``. A signal that arrives
while a file is written waits for the write's end (:func:`fchv_dae.files.atomic_write`);
one that is ignored when the command starts stays ignored.

``-q``/``--quiet`` prints errors only; ``-v`` shows the ``fchv_dae`` log (INFO),
``-vv`` also the solver's own messages (DEBUG, logger ``fchv_dae.solver``) and,
for ``study run --scheduler``, Dask's.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import re
import signal
import sys
import warnings

from . import __version__
from .errors import FchvError, Interrupted


def _say_rows(attrs, rows) -> None:
    """One aligned line per quantity of ``rows`` (a presentation's headline:
    :class:`fchv_dae.vehicles.presentation.Quantity`) the attributes hold."""
    for q in rows:
        v = attrs[q.metric]
        say(f"  {q.label:<24} {q.fmt.format(int(v) if q.fmt == '{:d}' else v):>12} {q.unit}")
        if q.if_negative and v < 0:
            say(f"    ({q.if_negative})")


def _vehicle(a):
    """The vehicle of a command: ``--vehicle`` (default the registry's
    :data:`~fchv_dae.vehicles.DEFAULT`) with ``--controller`` if given."""
    from . import vehicles

    a.vehicle = a.vehicle or vehicles.DEFAULT
    options = {"controller": a.controller} if getattr(a, "controller", None) else {}
    return vehicles.get(a.vehicle, **options)


def _parse_set(items):
    out = {}
    for it in items or []:
        if "=" not in it:
            raise FchvError(f"--set expects PATH=VALUE, got {it!r}")
        k, v = it.split("=", 1)
        try:
            out[k.strip()] = float(v)
        except ValueError:  # a quantity ("8kW", "900 kg"): converted to the parameter's
            out[k.strip()] = v.strip()  # unit by simulation.check_params
    return out


#: Python argument spellings in library messages -> the CLI option that does the same
_CLI_SPELLING = [
    (re.compile(r"\bpass speed_unit='m/s', 'km/h' or 'mph'"),
     "pass --speed-unit m/s, km/h or mph"),
    (re.compile(r"\bspeed_unit=('[^']*'|\S+)"), r"--speed-unit \1"),
    (re.compile(r"\bdrop speed_unit\b"), "drop --speed-unit"),
    (re.compile(r"\boutput_step = "), "--step "),
    (re.compile(r"use fchv_dae\.cycles\.from_csv\(path\)"), "pass its CSV path to --cycle"),
    # a --set quantity (the only string parameter values of a command)
    (re.compile(r"^parameter '([\w.]+)' = '([^']*)': "), r"--set \1=\2: "),
]


def for_cli(message: str) -> str:
    """A library error message with its Python argument names in CLI spelling.

    >>> for_cli("unknown speed_unit='kph'; use one of 'm/s', 'km/h', 'mph'")
    "unknown --speed-unit 'kph'; use one of 'm/s', 'km/h', 'mph'"
    """
    for pattern, repl in _CLI_SPELLING:
        message = pattern.sub(repl, message)
    return message


_QUIET = False
#: stdout's reader went away (``fchv simulate ... | head -1``): the command goes on
#: (its files are written), prints nothing more and exits with 141
_STDOUT_GONE = False


def _stdout_to_devnull() -> None:
    """Point stdout at devnull (its reader went away), so that neither a later print
    nor the interpreter's final flush can fail."""
    global _STDOUT_GONE
    _STDOUT_GONE = True
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    os.close(devnull)


def say(*args, **kwargs) -> None:
    """print() unless ``--quiet``; a closed stdout (BrokenPipeError) does not stop the
    command: a result is never lost for a message."""
    if not _QUIET and not _STDOUT_GONE:
        try:
            print(*args, **kwargs)
        except BrokenPipeError:
            _stdout_to_devnull()


def _progress(desc: str, unit: str = "it"):
    """A progress bar on stderr (:func:`fchv_dae.progress.progress`): none with
    ``--quiet`` or when stderr is not a terminal."""
    from .progress import progress

    return progress(desc, enabled=not _QUIET, unit=unit)


def _cycle(arg, speed_unit=None):
    from . import cycles

    if os.path.exists(arg) or arg.lower().endswith(".csv"):
        return cycles.from_csv(arg, speed_unit=speed_unit)
    return cycles.get(arg)


def _check_outputs(a):
    """Output paths checked before the simulation (a run is not lost at its end)."""
    from .files import check_output_path

    if a.out:
        check_output_path(a.out, "--out", suffix=".nc")
    if a.plot:
        _check_figure(a.plot, "--plot")
    # (--out ends in .nc, --plot in a figure format: they never name the same file)


def _check_figure(path, option: str) -> None:
    """A figure path checked before the work: writable, and a format matplotlib knows."""
    from .errors import OutputError
    from .files import check_output_path

    check_output_path(path, option)
    ext = os.path.splitext(path)[1].lower().lstrip(".")
    from matplotlib.figure import Figure

    kinds = Figure().canvas.get_supported_filetypes()
    if ext not in kinds:
        raise OutputError(f"{option} {path!r}: unknown figure format {ext or '(none)'!r}; "
                          f"end the name with one of {', '.join('.' + k for k in kinds)}")


def _partial_path(out: str) -> str:
    """``<root>.partial.nc`` beside ``out`` (the root shortened if the name would be
    too long for the file system)."""
    from .files import name_max

    root, ext = os.path.splitext(out)
    folder, base = os.path.split(root)
    tail = f".partial{ext or '.nc'}"
    limit = name_max(os.path.abspath(folder or "."))
    while base[1:] and len(os.fsencode(base + tail)) > limit:
        base = base[:-1]
    return os.path.join(folder, base + tail)


def _max_bytes(a):
    from .errors import OutputError

    mb = a.max_output_mb
    if mb is None:
        from .simulation import MAX_OUTPUT_BYTES

        return MAX_OUTPUT_BYTES
    if not mb > 0 or mb != mb:
        raise OutputError(f"--max-output-mb {mb:g} must be a positive number of megabytes")
    return mb * 1e6


def _kept_variables(a, veh):
    """``--vars`` plus what the figure draws when ``--plot`` is given (None: all)."""
    keep = a.vars
    if keep is not None and a.plot:
        from .plot import plot_variables

        keep = f"{keep},{','.join(plot_variables(veh))}"  # what the figure draws
    return keep


def _simulate_one(a, veh, cyc, params, keep, out, prefix=""):
    """One run of ``fchv simulate``; a failed run's partial result is kept beside
    ``out`` and named in the error (``prefix``: the cycle's name, several cycles)."""
    from . import simulate
    from .core import save_netcdf
    from .errors import SimulationError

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
    from .core import interrupts

    with interrupts.deferred():
        if out:
            save(ds, out)
            written.append(out)
            if announce:
                say(f"wrote {out}")
            interrupts.check()
        if fig:
            from .plot import plot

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
    from . import vehicles
    from .core import save_netcdf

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
    _say_rows(ds.attrs, vehicles.presentation(veh).headline)
    say("  time per mode [s]:      " + ", ".join(
        f"{k[8:-2]} {ds.attrs[k]:.0f}" for k in ds.attrs if k.startswith("time_in_")))
    # The summary is printed first (a signal during it stops the command before any
    # file: tests/robust/test_write_signals.py), and a closed stdout does not stop the
    # command (say): `| head -1` still writes both files
    with _no_file_if_stopped() as written:
        _write_run(ds, a.out, a.plot, written, _saver(save_netcdf, a))
    return 0


def cmd_optimal(a):
    from . import vehicles
    from .optimal import optimal, save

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
    _say_rows(at, vehicles.presentation(veh).optimum_headline)
    with _no_file_if_stopped() as written:  # as in cmd_simulate
        _write_run(ds, a.out, a.plot, written, _saver(save, a))
    return 0


def cmd_cycles(a):
    from . import cycles

    print(f"{'cycle':<8} {'duration [s]':>12} {'distance [km]':>14} {'max [km/h]':>11}  source")
    for r in cycles.summary_table():
        print(f"{r['name']:<8} {r['duration_s']:>12.0f} {r['distance_km']:>14.3f} "
              f"{r['max_speed_kmh']:>11.1f}  {r['source']}")
    return 0


def cmd_controllers(a):
    from . import hcu

    print(f"{'name':<8} {'class':<20} summary")
    for name, cls, summary in hcu.describe():
        print(f"{name:<8} {cls:<20} {summary}")
    return 0


def cmd_vehicles(a):
    from . import vehicles

    print(f"{'name':<12} summary")
    for name, summary in vehicles.describe():
        print(f"{name:<12} {summary}")
    return 0


def cmd_params(a):
    from . import vehicles
    from .errors import ParameterError
    from .paramdoc import parameter_markdown, parameter_text

    veh = _vehicle(a)
    rows = vehicles.parameter_table(veh)
    if a.filter:
        needle = a.filter.lower()
        rows = [r for r in rows if needle in r["path"].lower()]
        if not rows:
            raise ParameterError(f"--filter {a.filter!r} matches no parameter of {a.vehicle}; "
                                 "try a component name (fchv params --filter battery)")
    if a.format == "markdown":
        print(parameter_markdown(rows, a.vehicle), end="")
    else:
        print(parameter_text(rows), end="")
    return 0


def cmd_inspect(a):
    from .inspect import inspect_model

    if a.plot:  # checked before the model is built and its report printed
        _check_figure(a.plot, "--plot")
    rep = inspect_model(a.model, component=a.component, mode=a.mode,
                        controller=a.controller)
    print(rep.render(a.format))
    if a.plot:
        rep.plot_incidence(path=a.plot)
        say(f"wrote {a.plot}")
    return 0


def cmd_study(a):
    from pathlib import Path

    from . import study

    if a.action == "run":
        spec = study.Study.from_toml(a.file)
        out = a.out or Path(a.file).with_suffix(".nc").name
        with _progress(spec.name, unit="run") as bar:
            ds = study.run_study(spec, out, workers=a.workers, scheduler=a.scheduler,
                                 restart=a.restart, retry_failed=a.retry_failed,
                                 timeout=a.timeout, progress=bar)
        say(study.summary_text(ds))
        say(f"wrote {out}")
    elif a.action == "show":
        print(study.summary_text(study.load(a.file)))
    else:
        out = a.out or str(Path(a.file).with_suffix(".png"))
        _check_figure(out, "--out")  # before the archive is read and the figure drawn
        study.plot_study(study.load(a.file), out, a.x, a.y)
        say(f"wrote {out}")
    return 0


#: ``<cycle>x<n>``: a cycle driven n times back to back
_REPEAT = re.compile(r"^(?P<base>.+?)\s*[x\u00d7](?P<n>\d+)$", re.IGNORECASE)


def _cycles(arg, speed_unit=None) -> list:
    """The cycles of ``--cycle``: names or CSV paths separated by commas, each one
    possibly ``<cycle>x<n>`` (:func:`fchv_dae.cycles.repeat`). An existing file is one
    cycle whatever its name."""
    from . import cycles
    from .errors import CycleError

    if os.path.exists(arg):
        return [_cycle(arg, speed_unit)]
    parts = [p.strip() for p in arg.split(",")]
    if not all(parts):
        raise CycleError(f"--cycle {arg!r}: an empty name between commas; give names such "
                         "as NEDC,UDDS,HWFET")
    out = []
    for part in parts:
        m = _REPEAT.match(part)
        if m and not os.path.exists(part):
            out.append(cycles.repeat(_cycle(m["base"].strip(), speed_unit), int(m["n"])))
        else:
            out.append(_cycle(part, speed_unit))
    seen = set()
    for c in out:
        if c.name in seen:
            raise CycleError(f"--cycle {arg!r} names {c.name} twice; a repeat is written "
                             f"{c.name}x2")
        seen.add(c.name)
    return out


def cycle_path(path: str, cycle_name: str) -> str:
    """The file of one cycle of several: ``runs.nc`` -> ``runs_NEDC.nc`` (characters of
    the cycle name other than letters, digits, '-' and '.' become '_')."""
    root, ext = os.path.splitext(path)
    safe = re.sub(r"[^\w.-]", "_", cycle_name)
    return f"{root}_{safe}{ext}"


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
    from . import vehicles
    from .core import save_netcdf
    from .files import check_output_path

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


def _open_run(path):
    """A saved run read into memory (the file closed), or one line on what is wrong."""
    from .core.results import load_netcdf
    from .errors import OutputError

    if os.path.isdir(path):
        raise OutputError(f"{path!r} is a folder; give a .nc file written by fchv simulate "
                          "or fchv optimal")
    if not os.path.exists(path):
        raise OutputError(f"{path!r} does not exist; give a .nc file written by fchv simulate "
                          "or fchv optimal")
    try:
        ds = load_netcdf(path)
    except (OSError, ValueError) as exc:
        raise OutputError(f"{path!r} is not a readable netCDF file ({exc})") from None
    if "time" not in ds.coords:
        raise OutputError(f"{path!r} is not a saved run (no time coordinate): give a file of "
                          "fchv simulate or fchv optimal (a study archive: fchv study plot)")
    return ds


def cmd_plot(a):
    from .plot import plot

    out = a.out or os.path.splitext(a.runs[0])[0] + ".png"
    _check_figure(out, "--out")
    labels = None
    if a.labels is not None:
        labels = [x.strip() for x in a.labels.split(",")]
        if len(labels) != len(a.runs):
            raise FchvError(f"--labels: {len(labels)} labels for {len(a.runs)} runs; give one "
                            "per run, separated by commas")
    runs = [_open_run(p) for p in a.runs]
    plot(runs, labels=labels, path=out, title=a.title)
    say(f"wrote {out}")
    return 0


def cmd_export(a):
    from .export import format_of, need_parquet, write
    from .files import check_output_path

    fmt = format_of(a.out, a.format) if a.out else (a.format or "csv")
    out = a.out or os.path.splitext(a.run)[0] + f".{fmt}"
    check_output_path(out, "--out")
    if os.path.abspath(out) == os.path.abspath(a.run):
        from .errors import OutputError

        raise OutputError(f"--out {out!r} is the run itself; choose another name")
    if fmt == "parquet":
        need_parquet()
    write(_open_run(a.run), out, fmt)
    say(f"wrote {out}")
    return 0


class _Parser(argparse.ArgumentParser):
    """Usage errors in one line (argparse prints the whole usage first)."""

    def error(self, message):
        self.exit(2, f"error: {self.prog}: {message} (see {self.prog} --help)\n")


def _verbosity_options(parser, top: bool) -> None:
    # on the main parser and on every subcommand (``fchv -q simulate`` and
    # ``fchv simulate -q``); SUPPRESS keeps a subcommand from resetting the main value
    kw = {} if top else {"default": argparse.SUPPRESS}
    g = parser.add_mutually_exclusive_group()
    g.add_argument("-q", "--quiet", action="store_true", help="print errors only", **kw)
    g.add_argument("-v", "--verbose", action="count",
                   help="show progress messages (-vv: also the solver's own diagnostics)",
                   **({"default": 0} if top else kw))


def build_parser():
    p = _Parser(prog="fchv", description="fuel-cell hybrid vehicle DAE toolkit")
    p.add_argument("--version", action="version", version=f"fchv-dae {__version__}")
    _verbosity_options(p, top=True)
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser("simulate", help="simulate a vehicle over a drive cycle")
    s.add_argument("--cycle", default="NEDC",
                   help="cycle name or CSV path (default NEDC); several separated by commas "
                   "(NEDC,UDDS: one summary table, --out runs.nc writes runs_NEDC.nc, "
                   "runs_UDDS.nc), a repeat as UDDSx3 (3 times back to back, one run)")
    s.add_argument("--vehicle", help="vehicle name (default: the registry's first; see "
                   "fchv vehicles)")
    s.add_argument("--out", help="netCDF output path")
    s.add_argument("--cf-names", action="store_true",
                   help="CF-safe variable names in the file (part__x for part.x, "
                   "the path kept as an attribute; fchv plot/export read both)")
    s.add_argument("--plot", help="PNG figure path")
    s.add_argument("--set", action="append", metavar="PATH=VALUE", help="parameter value: "
                   "a number in the parameter's unit (fchv params) or a quantity, 8kW, "
                   "'900 kg'")
    s.add_argument("--step", type=float, default=1.0, help="output step [s]")
    s.add_argument("--speed-unit", choices=["m/s", "km/h", "mph"],
                   help="speed unit of a CSV cycle whose header does not state it")
    s.add_argument("--controller",
                   help="energy-management controller (default: the vehicle's; see fchv "
                   "controllers)")
    s.add_argument("--vars", metavar="NAMES",
                   help="keep only these variables (comma-separated dataset names such as "
                   "speed or model paths; fchv inspect lists them), plus those the metrics "
                   "need")
    s.add_argument("--max-output-mb", type=float, metavar="MB",
                   help="refuse a run whose results would exceed this size (default 1000 "
                   "MB; the estimate comes from --step and --vars)")
    s.set_defaults(func=cmd_simulate)
    k = sub.add_parser("controllers", help="list the energy-management controllers")
    k.set_defaults(func=cmd_controllers)
    vv = sub.add_parser("vehicles", help="list the vehicles (the registry)")
    vv.set_defaults(func=cmd_vehicles)
    o = sub.add_parser("optimal", help="dynamic-programming minimum of the hydrogen on a "
                       "drive cycle (the yardstick of the strategies)")
    o.add_argument("--cycle", default="NEDC", help="cycle name or CSV path (default NEDC)")
    o.add_argument("--vehicle", help="vehicle name (see fchv vehicles)")
    o.add_argument("--out", help="netCDF output path")
    o.add_argument("--cf-names", action="store_true",
                   help="CF-safe variable names in the file (part__x for part.x, "
                   "the path kept as an attribute; fchv plot/export read both)")
    o.add_argument("--plot", help="figure path (PNG, PDF, SVG, ...)")
    o.add_argument("--set", action="append", metavar="PATH=VALUE", help="parameter value")
    o.add_argument("--speed-unit", choices=["m/s", "km/h", "mph"],
                   help="speed unit of a CSV cycle whose header does not state it")
    o.add_argument("--soc-final", type=float, help="lowest final SOC (default: the initial)")
    o.add_argument("--soc-step", type=float, default=5e-4,
                   help="SOC grid step (default 0.0005)")
    o.add_argument("--p-step", type=float, default=50.0,
                   help="stack power grid step [W] (default 50)")
    o.add_argument("--dt", type=float, default=1.0, help="time step [s] (default 1)")
    o.add_argument("--soc-min", type=float, help="SOC grid lower bound (with --soc-max)")
    o.add_argument("--soc-max", type=float, help="SOC grid upper bound (with --soc-min)")
    o.add_argument("--wear-weight", type=float, help="weight of the stack's wear in the "
                   "objective, as hydrogen-equivalent money (a vehicle with the fuel-cell "
                   "system; default 0)")
    o.add_argument("--no-start-cost", action="store_true", help="starts free to the DP (a "
                   "vehicle with the fuel-cell system)")
    o.add_argument("--min-on-off", action="store_true", help="enforce the minimum on and off "
                   "times (a vehicle with the fuel-cell system; a timer state)")
    o.set_defaults(func=cmd_optimal)
    pl = sub.add_parser("plot", help="figure of saved runs (simulate or optimal .nc files; "
                        "several are overlaid)")
    pl.add_argument("runs", nargs="+", metavar="RUN.nc", help="saved simulation or DP result")
    pl.add_argument("-o", "--out", help="figure path (default: the first run's name with .png)")
    pl.add_argument("--labels", help="legend labels, comma-separated, one per run")
    pl.add_argument("--title", help="figure title (default: vehicle, cycle and hydrogen)")
    pl.set_defaults(func=cmd_plot)
    ex = sub.add_parser("export", help="a saved run as a tidy table (time plus one column per "
                        "variable, units in the header)")
    ex.add_argument("run", metavar="RUN.nc", help="saved simulation or DP result")
    ex.add_argument("--format", choices=["csv", "parquet"],
                    help="table format (default: from --out, else csv; parquet needs pyarrow)")
    ex.add_argument("-o", "--out", help="table path (default: the run's name with .csv or "
                    ".parquet)")
    ex.set_defaults(func=cmd_export)
    c = sub.add_parser("cycles", help="list the drive cycles")
    c.set_defaults(func=cmd_cycles)
    q = sub.add_parser("params", help="list the parameters of a vehicle")
    q.add_argument("--vehicle", help="vehicle name (see fchv vehicles)")
    q.add_argument("--filter", help="substring of the path (any case)")
    q.add_argument("--format", choices=["text", "markdown"], default="text",
                   help="markdown: the parameter reference (docs/parameters.md)")
    q.add_argument("--controller", help="controller (default: the vehicle's; see fchv "
                   "controllers)")
    q.set_defaults(func=cmd_params)
    i = sub.add_parser("inspect", help="equations, variables and structure of a model")
    i.add_argument("model", nargs="?", help="vehicle name (default: the registry's first)")
    i.add_argument("--component", help="only this component path")
    i.add_argument("--mode", help="controller mode name: equations active in that mode")
    i.add_argument("--controller", help="controller (default: the vehicle's; see fchv "
                   "controllers)")
    i.add_argument("--format", choices=["text", "latex", "markdown"], default="text")
    i.add_argument("--plot", help="incidence-matrix PNG")
    i.set_defaults(func=cmd_inspect)
    st = sub.add_parser("study", help="studies: response surfaces, sweeps, direct optimisation",
                        description="run: run or resume a study file (.toml) into an archive "
                        "(.nc); show: its summary; plot: its figure. Ctrl-C or SIGTERM stop "
                        "a run with the finished runs kept (exit 130/143); the same command "
                        "resumes.")
    st.add_argument("action", choices=["run", "show", "plot"])
    st.add_argument("file", help="study .toml (run) or archive .nc (show, plot)")
    st.add_argument("-o", "--out", help="archive path (run; default: the study file's name "
                    "with .nc, in the current folder, which must exist) or figure path (plot; "
                    "default: the archive's path with .png)")
    st.add_argument("--workers", type=int, default=1, help="local worker processes (run)")
    st.add_argument("--scheduler", help="Dask scheduler address, e.g. tcp://host:8786 (run; "
                    "needs the dask extra)")
    st.add_argument("--timeout", type=float, default=300.0,
                    help="seconds without any finished run before the workers or scheduler "
                    "count as lost and the run stops, resumable (run; default 300)")
    st.add_argument("--restart", action="store_true",
                    help="discard an existing archive at --out instead of resuming it (run)")
    st.add_argument("--retry-failed", action="store_true",
                    help="when resuming, run the failed runs again (run)")
    st.add_argument("--x", help="variable on the contour's x axis (plot; default: the first)")
    st.add_argument("--y", help="variable on the contour's y axis (plot; default: the second)")
    st.set_defaults(func=cmd_study)
    for sp_ in (s, k, o, c, q, i, st, pl, ex):
        _verbosity_options(sp_, top=False)
    return p


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    print(f"warning: {category.__name__}: {message}", file=sys.stderr)


def _terminate(signum, frame):
    raise Interrupted(signum, "terminated (SIGTERM)")


def _interrupt_in(exc):
    """The KeyboardInterrupt behind ``exc``, if a library turned one into another
    exception (CasADi: a RuntimeError naming it; a SystemError with it set)."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if isinstance(exc, KeyboardInterrupt):
            return exc
        if "KeyboardInterrupt" in str(exc):
            return KeyboardInterrupt(str(exc))
        exc = exc.__cause__ or exc.__context__
    return None


def startup_interrupted(exc) -> int | None:
    """The exit code (130 for Ctrl-C, 143 for SIGTERM; the one line printed) when
    ``exc``, raised while the package is imported, is an interrupt and the program is
    this CLI (``fchv`` or ``python -m fchv_dae.cli``), else None: the imports take
    seconds, before :func:`main` can handle it."""
    argv = list(getattr(sys, "orig_argv", sys.argv))
    cli = os.path.basename(sys.argv[0] if sys.argv else "") == "fchv" or \
        any(argv[k:k + 2] == ["-m", "fchv_dae.cli"] for k in range(len(argv)))
    stop = _interrupt_in(exc) if cli else None
    return None if stop is None else _stopped(stop)


def _stopped(exc) -> int:
    signum = getattr(exc, "signum", signal.SIGINT)
    name = "SIGTERM" if signum == getattr(signal, "SIGTERM", None) else "Ctrl-C"
    print(f"interrupted ({name}): stopped", file=sys.stderr)
    return 128 + int(signum)


def _configure_logging(quiet: bool, verbose: int):
    """A stderr handler on the ``fchv_dae`` logger for this command (removed after)."""
    level = (logging.ERROR if quiet else logging.WARNING if not verbose
             else logging.INFO if verbose == 1 else logging.DEBUG)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(name)s: %(message)s"))
    log = logging.getLogger("fchv_dae")
    log.addHandler(handler)
    old_level = log.level
    log.setLevel(level)
    return log, handler, old_level


def main(argv=None) -> int:
    global _QUIET, _STDOUT_GONE
    from .errors import StudyInterrupted

    args = build_parser().parse_args(argv)
    _QUIET = bool(args.quiet)
    log, handler, old_level = _configure_logging(args.quiet, args.verbose or 0)
    old_term = None
    if hasattr(signal, "SIGTERM") and signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
        try:
            old_term = signal.signal(signal.SIGTERM, _terminate)
        except ValueError:  # not the main thread
            pass
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _one_line_warning
            code = args.func(args)
        if not _STDOUT_GONE:
            sys.stdout.flush()  # (a closed pipe: BrokenPipeError, below)
        return 141 if _STDOUT_GONE else code
    except StudyInterrupted as exc:
        print(str(exc), file=sys.stderr)
        return exc.code
    except FchvError as exc:
        print(f"error: {type(exc).__name__}: {for_cli(str(exc))}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # the reader went away (``fchv params | head``): stop quietly, as cat does;
        # stdout is pointed at devnull so the interpreter's final flush cannot fail
        _stdout_to_devnull()
        return 141  # 128 + SIGPIPE, the shell's code for a process killed by it
    except KeyboardInterrupt as exc:
        return _stopped(exc)
    except Exception as exc:
        stop = _interrupt_in(exc)
        if stop is None:
            raise  # a bug: its traceback is wanted
        return _stopped(stop)
    finally:
        _STDOUT_GONE = False
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)
        log.removeHandler(handler)
        log.setLevel(old_level)
        _QUIET = False


def _clear_caught_interrupt() -> None:
    """CPython (3.10-3.13 checked) ends a `python -m fchv_dae.cli` process with SIGINT
    (its parent sees "killed by SIGINT", not the exit code) once a KeyboardInterrupt has
    escaped an exec() of a string anywhere, even one the program then caught: a Ctrl-C
    landing in the generated code of a dataclass or namedtuple while a library is
    imported (reported with one line, exit code 130; 3 of ~10 full test runs). A
    completed exec() of a string clears that flag (pythonrun.c, run_eval_code_obj)."""
    exec("pass")  # noqa: S102


def run() -> None:
    """The ``fchv`` command: :func:`main`, then exit with its code. Before the
    interpreter shuts down, the objects left are frozen out of the cyclic garbage
    collector (:func:`gc.freeze`): its final passes over the sympy, xarray and CasADi
    objects of a run took 0.3 s of every command that simulates (fresh process that
    imports the simulation stack: exit 0.30 -> 0.04 s). Results are written and
    closed before this point; what is still referenced is left to the operating
    system, as at any exit. From then on SIGINT and SIGTERM are ignored: the
    command has its exit code, and a signal repeated now (Ctrl-C pressed three
    times, the first one stopped the command) ended the interpreter by the signal
    instead (killed by SIGINT, or a traceback)."""
    try:
        code = main()
    except SystemExit as exc:  # (--help, a usage error; a Ctrl-C while the package
        code = exc.code  # imports a submodule: fchv_dae.__getattr__ exits with 130)
    except BaseException:  # a bug's traceback, exit code 1 (a Ctrl-C that escapes
        _clear_caught_interrupt()  # here sets the flag again, rightly)
        raise
    for s in (signal.SIGINT, getattr(signal, "SIGTERM", None)):
        if s is not None:
            signal.signal(s, signal.SIG_IGN)
    import gc

    gc.freeze()
    _clear_caught_interrupt()
    sys.exit(code)


if __name__ == "__main__":
    run()

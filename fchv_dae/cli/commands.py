"""The other commands: listings (cycles, controllers, vehicles, params), inspect,
study, and the saved runs (plot, export)."""

from __future__ import annotations

import os

from ..errors import FchvError
from .inputs import _check_figure, _vehicle
from .output import _progress, say


def cmd_cycles(a):
    from .. import cycles

    print(f"{'cycle':<8} {'duration [s]':>12} {'distance [km]':>14} {'max [km/h]':>11}  source")
    for r in cycles.summary_table():
        print(f"{r['name']:<8} {r['duration_s']:>12.0f} {r['distance_km']:>14.3f} "
              f"{r['max_speed_kmh']:>11.1f}  {r['source']}")
    return 0


def cmd_controllers(a):
    from .. import hcu

    print(f"{'name':<8} {'class':<20} summary")
    for name, cls, summary in hcu.describe():
        print(f"{name:<8} {cls:<20} {summary}")
    return 0


def cmd_vehicles(a):
    from .. import vehicles

    print(f"{'name':<12} summary")
    for name, summary in vehicles.describe():
        print(f"{name:<12} {summary}")
    return 0


def cmd_params(a):
    from .. import vehicles
    from ..errors import ParameterError
    from ..paramdoc import parameter_markdown, parameter_text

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
    from ..inspect import inspect_model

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

    from .. import study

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


def _open_run(path):
    """A saved run read into memory (the file closed), or one line on what is wrong."""
    from ..core.results import load_netcdf
    from ..errors import OutputError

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
    from ..plot import plot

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
    from ..export import format_of, need_parquet, write
    from ..files import check_output_path

    fmt = format_of(a.out, a.format) if a.out else (a.format or "csv")
    out = a.out or os.path.splitext(a.run)[0] + f".{fmt}"
    check_output_path(out, "--out")
    if os.path.abspath(out) == os.path.abspath(a.run):
        from ..errors import OutputError

        raise OutputError(f"--out {out!r} is the run itself; choose another name")
    if fmt == "parquet":
        need_parquet()
    write(_open_run(a.run), out, fmt)
    say(f"wrote {out}")
    return 0

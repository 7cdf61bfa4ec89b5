"""Command-line interface: ``fchv simulate | cycles | controllers | params | inspect |
study``."""

from __future__ import annotations

import argparse
import sys

from . import __version__
from .errors import FchvError

HEADLINE = [
    ("h2_consumed_g", "hydrogen consumed", "g", "{:.2f}"),
    ("h2_g_per_100km", "hydrogen per 100 km", "g/100km", "{:.1f}"),
    ("distance_km", "distance", "km", "{:.3f}"),
    ("h2_corrected_g", "hydrogen, SOC-corrected", "g", "{:.2f}"),
    ("soc_initial", "SOC initial", "-", "{:.4f}"),
    ("soc_final", "SOC final", "-", "{:.4f}"),
    ("trace_rmse_kmh", "trace RMSE", "km/h", "{:.3g}"),
    ("trace_max_error_kmh", "trace max error", "km/h", "{:.3g}"),
    ("energy_balance_error", "energy balance error", "-", "{:.2e}"),
    ("n_events", "events", "", "{:d}"),
]


def _parse_set(items):
    out = {}
    for it in items or []:
        if "=" not in it:
            raise FchvError(f"--set expects PATH=VALUE, got {it!r}")
        k, v = it.split("=", 1)
        try:
            out[k.strip()] = float(v)
        except ValueError:
            raise FchvError(f"--set {k}: {v!r} is not a number") from None
    return out


def _cycle(arg):
    import os

    from . import cycles

    if os.path.exists(arg) or arg.lower().endswith(".csv"):
        return cycles.from_csv(arg)
    return cycles.get(arg)


def cmd_simulate(a):
    from . import simulate, vehicles
    from .core import save_netcdf
    from .errors import SimulationError

    veh = vehicles.get(a.vehicle, controller=a.controller)
    cyc = _cycle(a.cycle)
    try:
        ds = simulate(veh, cyc, params=_parse_set(a.set), output_step=a.step)
    except SimulationError as exc:
        partial = getattr(exc, "partial", None)
        if a.out and partial is not None and partial.sizes.get("time", 0):
            import os

            root, ext = os.path.splitext(a.out)
            keep = f"{root}.partial{ext or '.nc'}"
            save_netcdf(partial, keep)
            print(f"simulation stopped at t = {exc.time:.6g} s; what was computed up to "
                  f"there is in {keep}", file=sys.stderr)
        raise
    print(f"{a.vehicle} ({a.controller}) on {cyc.name} ({cyc.duration:.0f} s, "
          f"{cyc.distance_km:.3f} km)")
    for key, label, unit, fmt in HEADLINE:
        v = ds.attrs[key]
        print(f"  {label:<24} {fmt.format(int(v) if fmt == '{:d}' else v):>12} {unit}")
    print("  time per mode [s]:      " + ", ".join(
        f"{k[8:-2]} {ds.attrs[k]:.0f}" for k in ds.attrs if k.startswith("time_in_")))
    if a.out:
        save_netcdf(ds, a.out)
        print(f"wrote {a.out}")
    if a.plot:
        from .plot import plot_simulation

        plot_simulation(ds, a.plot)
        print(f"wrote {a.plot}")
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


def cmd_params(a):
    from . import vehicles

    rows = vehicles.get(a.vehicle, controller=a.controller).parameter_table()
    for r in rows:
        if a.filter and a.filter not in r["path"]:
            continue
        print(f"{r['path']:<28} {r['default']:>14.6g} {r['unit']:<14} {r['description']}")
    return 0


def cmd_inspect(a):
    from .inspect import inspect_model

    rep = inspect_model(a.model, component=a.component, mode=a.mode,
                        controller=a.controller)
    print(rep.render(a.format))
    if a.plot:
        rep.plot_incidence(a.plot)
        print(f"wrote {a.plot}")
    return 0


def cmd_study(a):
    from pathlib import Path

    from . import study

    if a.action == "run":
        spec = study.Study.from_toml(a.file)
        out = a.out or Path(a.file).with_suffix(".nc").name
        ds = study.run_study(spec, out, workers=a.workers, scheduler=a.scheduler,
                             restart=a.restart, retry_failed=a.retry_failed,
                             timeout=a.timeout)
        print(study.summary_text(ds))
        print(f"wrote {out}")
    elif a.action == "show":
        print(study.summary_text(study.load(a.file)))
    else:
        out = a.out or str(Path(a.file).with_suffix(".png"))
        study.plot_study(study.load(a.file), out, a.x, a.y)
        print(f"wrote {out}")
    return 0


def build_parser():
    p = argparse.ArgumentParser(prog="fchv", description="fuel-cell hybrid vehicle DAE toolkit")
    p.add_argument("--version", action="version", version=f"fchv-dae {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser("simulate", help="simulate a vehicle over a drive cycle")
    s.add_argument("--cycle", default="NEDC", help="cycle name or CSV path (default NEDC)")
    s.add_argument("--vehicle", default="paper_fchv")
    s.add_argument("--out", help="netCDF output path")
    s.add_argument("--plot", help="PNG figure path")
    s.add_argument("--set", action="append", metavar="PATH=VALUE", help="parameter value")
    s.add_argument("--step", type=float, default=1.0, help="output step [s]")
    s.add_argument("--controller", default="hcu",
                   help="energy-management controller (default hcu; see fchv controllers)")
    s.set_defaults(func=cmd_simulate)
    k = sub.add_parser("controllers", help="list the energy-management controllers")
    k.set_defaults(func=cmd_controllers)
    c = sub.add_parser("cycles", help="list the drive cycles")
    c.set_defaults(func=cmd_cycles)
    q = sub.add_parser("params", help="list the parameters of a vehicle")
    q.add_argument("--vehicle", default="paper_fchv")
    q.add_argument("--filter", help="substring of the path")
    q.add_argument("--controller", default="hcu", help="controller (see fchv controllers)")
    q.set_defaults(func=cmd_params)
    i = sub.add_parser("inspect", help="equations, variables and structure of a model")
    i.add_argument("model", nargs="?", default="paper_fchv")
    i.add_argument("--component", help="only this component path")
    i.add_argument("--mode", help="controller mode name: equations active in that mode")
    i.add_argument("--controller", default="hcu", help="controller (see fchv controllers)")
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
    st.add_argument("--scheduler", help="Dask scheduler address, e.g. tcp://host:8786 (run)")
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
    return p


def main(argv=None) -> int:
    from .errors import StudyInterrupted

    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except StudyInterrupted as exc:
        print(str(exc), file=sys.stderr)
        return exc.code
    except FchvError as exc:
        print(f"error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

"""The argument parser of ``fchv``: one line per usage error."""

from __future__ import annotations

import argparse

from .. import __version__
from .commands import (
    cmd_controllers,
    cmd_cycles,
    cmd_export,
    cmd_inspect,
    cmd_params,
    cmd_plot,
    cmd_study,
    cmd_vehicles,
)
from .run import cmd_optimal, cmd_simulate
from .sensitivity import cmd_sensitivity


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
    se = sub.add_parser("sensitivity", help="exact derivatives of a metric with respect to "
                        "the parameters, through the run's events, sorted by elasticity")
    se.add_argument("--cycle", default="NEDC", help="cycle name or CSV path (default NEDC)")
    se.add_argument("--vehicle", help="vehicle name (see fchv vehicles)")
    se.add_argument("--controller", help="energy-management controller (see fchv controllers)")
    se.add_argument("--params", metavar="NAMES", help="comma-separated parameter paths "
                    "(default: every free parameter, fchv params)")
    se.add_argument("--metric", help="the metric reported (default: the vehicle's fuel "
                    "consumed; the file holds every metric)")
    se.add_argument("--set", action="append", metavar="PATH=VALUE", help="parameter value")
    se.add_argument("--margin", type=float, default=1e-3, help="relative parameter change the "
                    "flags ask about (default 0.001)")
    se.add_argument("--top", type=int, help="print only the largest N")
    se.add_argument("--out", help="netCDF path of every metric's derivatives")
    se.add_argument("--plot", help="bar chart of the elasticities (PNG, PDF, SVG, ...)")
    se.add_argument("--speed-unit", choices=["m/s", "km/h", "mph"],
                    help="speed unit of a CSV cycle whose header does not state it")
    se.set_defaults(func=cmd_sensitivity)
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

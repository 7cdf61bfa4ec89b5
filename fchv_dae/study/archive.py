"""The study archive: one netCDF file per study, plus its summary and plots.

The file opens with plain ``xarray.open_dataset(path)`` (netCDF4 engine). Layout
(dimensions in brackets; a group of variables is present once that stage is reached):

Design and runs
    ``design[run, variable]`` (natural units), ``design_coded[run, variable]``,
    ``variable_min/max/integer[variable]``, ``parameter_default[variable]`` (NaN when
    unknown), ``cycle_weight[cycle]`` (normalised), ``metrics[run, cycle, metric]``,
    ``status[run, cycle]`` (``"pending"``, ``"ok"`` or ``"failed"``),
    ``message[run, cycle]``, ``elapsed_s[run, cycle]``, ``objective_measured[run]``
    (NaN unless every cycle of the run succeeded), ``constraint_measured[run,
    constraint, cycle]``.
Baseline (default parameters, fixed ones applied)
    ``baseline_metrics[cycle, metric]``, ``baseline_status[cycle]``,
    ``baseline_message[cycle]``, ``objective_baseline``, ``constraint_baseline``.
Response surfaces (one per metric and cycle; ``response = "metric@cycle"``)
    ``coef[response, term]``, ``term_powers[term, variable]`` (exponents: the surface
    is ``sum_t coef_t prod_v x_v^powers_tv`` in coded units), ``response_metric``,
    ``response_cycle``, ``fit_n``, ``fit_r2``, ``fit_r2_adj``, ``fit_r2_pred``,
    ``fit_press``, ``fit_rmse_loo``, ``fit_rmse`` (all ``[response]``),
    ``objective_coef[term]`` and ``constraint_coef[constraint, cycle, term]``.
Optimum
    ``optimum[variable]`` (natural), ``optimum_coded``, ``optimum_relaxed`` (before
    integer rounding), ``optimum_predicted[response]`` next to
    ``optimum_confirmed[response]``, ``optimum_metrics[cycle, metric]`` (confirmation
    run), ``optimum_status/message[cycle]``, ``objective_predicted``,
    ``objective_confirmed``, ``constraint_predicted/confirmed[constraint, cycle]``.

Time series (only with ``[archive] timeseries = [...]`` in the study)
    ``ts_<name>@<cycle>[run, time_<cycle>]`` for every requested variable and cycle
    (cycles differ in length, so each has its own time dimension, coordinate
    ``time_<cycle>`` in s, present once a run on that cycle has succeeded), NaN for
    failed and pending runs, with ``units`` and ``long_name`` copied from the
    simulation result (and attributes ``timeseries_name``, ``cycle``);
    ``baseline_ts_<name>@<cycle>[time_<cycle>]``, ``optimum_ts_<name>@<cycle>``
    (confirmation run of the reported optimum) and
    ``round_confirm_ts_<name>@<cycle>[round, time_<cycle>]``. For example
    ``ds["ts_soc@NEDC"].sel(run=3)``.

Rounds of sequential response surfaces (dimension ``round``)
    ``run_round[run]`` (the round whose design added the run), ``best_run`` (best
    design run meeting every constraint, -1: none), ``round_min/max/centre[round,
    variable]`` (the region), ``round_n_design``, ``round_log_det``, ``round_fit_n/r2/
    r2_adj/r2_pred/rmse_loo[round, response]``, ``round_coef[round, response, term]``,
    ``round_optimum[round, variable]``, ``round_objective_predicted/confirmed[round]``,
    ``round_constraint_predicted/confirmed[round, constraint, cycle]``,
    ``round_confirm_metrics/status/message``, ``round_optimizer_message``,
    ``round_fit_error``; attributes ``rounds_planned``, ``trust_region_shrink`` and
    ``selected_round`` (the round the top-level fits and optimum belong to).

Attributes hold the provenance: ``study_text`` (the study file), ``study_json``
(canonical form, used to detect a changed study on resume), ``package_version``,
``created``, ``started``, ``finished`` (ISO 8601, UTC), ``stage`` and JSON strings for
structured values (netCDF attributes cannot hold booleans, None or dicts).

Writes are atomic: the file is written to a temporary file in the same directory,
flushed with ``fsync`` and moved over the old one with :func:`os.replace`, so a crash
during a write leaves the previous archive intact.
"""

from __future__ import annotations

import contextlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import xarray as xr

from fchv_dae.errors import StudyError
from fchv_dae.files import atomic_write
from fchv_dae.study.doe import PolynomialModel, to_coded
from fchv_dae.study.spec import KNOWN_METRICS

if TYPE_CHECKING:  # pragma: no cover - typing only
    from fchv_dae.study.optimise import OptimumResult, SurfaceProblem
    from fchv_dae.study.rsm import ResponseFit
    from fchv_dae.study.spec import Study

__all__ = [
    "RunRecord",
    "RoundState",
    "ArchiveState",
    "read_rounds",
    "build_dataset",
    "write_archive",
    "load_archive",
    "read_records",
    "summary_text",
    "plot_study",
    "package_version",
    "series_var",
]

FINISHED = ("ok", "failed")


@dataclass
class RunRecord:
    """Outcome of one evaluation.

    Attributes
    ----------
    status : {"pending", "ok", "failed"}
    message : str
        Error message of a failed run ("" otherwise).
    metrics : dict
        Metric values (floats).
    elapsed : float
        Wall time of the evaluation [s] (NaN when unknown).
    series : dict
        Requested time series ``{name: 1-D float array}`` on :attr:`time`.
    time : numpy.ndarray or None
        Time [s] of the series (``None``: no series).
    series_attrs : dict
        ``{name: {"units": ..., "long_name": ...}}`` from the simulation result.
    """

    status: str = "pending"
    message: str = ""
    metrics: dict[str, float] = field(default_factory=dict)
    elapsed: float = math.nan
    series: dict[str, np.ndarray] = field(default_factory=dict)
    time: np.ndarray | None = None
    series_attrs: dict[str, dict[str, Any]] = field(default_factory=dict)

    @property
    def finished(self) -> bool:
        """The run ended (successfully or not)."""
        return self.status in FINISHED


@dataclass
class RoundState:
    """One round of sequential response-surface optimisation.

    Attributes
    ----------
    index : int
        Round number (0: the design over the whole box).
    lo, hi : numpy.ndarray
        The round's region (trust region) in natural units.
    centre : numpy.ndarray or None
        The point the region is centred on (``None`` for round 0).
    rows : list of int
        Run rows of the round's design (a point simulated before is not repeated).
    log_det : float
        ``log det(X'X)`` of the round's design in the region's own coded units.
    fits, problem, optimum, optimum_natural, confirm, fit_error
        As in :class:`ArchiveState`, for this round (``optimum`` is ``None`` for a
        round read back from an archive and not yet recomputed).
    """

    index: int
    lo: np.ndarray
    hi: np.ndarray
    centre: np.ndarray | None = None
    rows: list[int] = field(default_factory=list)
    log_det: float = math.nan
    fits: dict[tuple[str, str], ResponseFit] = field(default_factory=dict)
    fit_error: str = ""
    problem: SurfaceProblem | None = None
    optimum: OptimumResult | None = None
    optimum_natural: np.ndarray | None = None
    confirm: dict[str, RunRecord] = field(default_factory=dict)


@dataclass
class ArchiveState:
    """Everything the runner knows about a study; :func:`build_dataset` writes it.

    The top-level ``fits``, ``problem``, ``optimum``, ``optimum_natural`` and
    ``confirm`` are those of the reported round (:attr:`selected_round`); ``rounds``
    holds every round.
    """

    study: Study
    natural: np.ndarray
    integer: np.ndarray
    design_method: str
    log_det: float
    records: dict[tuple[int, str], RunRecord] = field(default_factory=dict)
    baseline: dict[str, RunRecord] = field(default_factory=dict)
    defaults: dict[str, Any] = field(default_factory=dict)
    fits: dict[tuple[str, str], ResponseFit] = field(default_factory=dict)
    fit_error: str = ""
    problem: SurfaceProblem | None = None
    optimum: OptimumResult | None = None
    optimum_natural: np.ndarray | None = None
    confirm: dict[str, RunRecord] = field(default_factory=dict)
    created: str = ""
    started: str = ""
    finished: str = ""
    stage: str = "running"
    backend: str = ""
    run_round: list[int] = field(default_factory=list)
    rounds: list[RoundState] = field(default_factory=list)
    selected_round: int = -1


def package_version() -> str:
    """Installed version of fchv-dae (``"unknown"`` when not installed).

    Examples
    --------
    >>> isinstance(package_version(), str)
    True
    """
    from importlib import metadata

    try:
        return metadata.version("fchv-dae")
    except metadata.PackageNotFoundError:
        pass
    try:
        import fchv_dae

        return str(getattr(fchv_dae, "__version__", "unknown"))
    except Exception:  # pragma: no cover - defensive
        return "unknown"


def _str_array(values: Any) -> np.ndarray:
    return np.array([str(v) for v in np.ravel(values)], dtype=object).reshape(np.shape(values))


def build_dataset(state: ArchiveState) -> xr.Dataset:
    """The archive dataset of a study state (see the module docstring for the layout)."""
    study = state.study
    names = study.variable_names
    cycles = study.cycle_names
    n = state.natural.shape[0]
    lo = np.array([float(v.min) for v in study.variables])
    hi = np.array([float(v.max) for v in study.variables])

    seen: set[str] = set()
    for rec in [*state.records.values(), *state.baseline.values(), *state.confirm.values()]:
        seen.update(rec.metrics)
    metrics = list(KNOWN_METRICS) + sorted(seen - set(KNOWN_METRICS))

    def table(recs: Mapping[str, RunRecord]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        values = np.full((len(cycles), len(metrics)), np.nan)
        status = np.full(len(cycles), "pending", dtype=object)
        message = np.full(len(cycles), "", dtype=object)
        for i, c in enumerate(cycles):
            rec = recs.get(c)
            if rec is None:
                continue
            status[i] = rec.status
            message[i] = rec.message
            for j, m in enumerate(metrics):
                if m in rec.metrics:
                    values[i, j] = rec.metrics[m]
        return values, status, message

    values = np.full((n, len(cycles), len(metrics)), np.nan)
    status = np.full((n, len(cycles)), "pending", dtype=object)
    message = np.full((n, len(cycles)), "", dtype=object)
    elapsed = np.full((n, len(cycles)), np.nan)
    for r in range(n):
        recs = {c: state.records[(r, c)] for c in cycles if (r, c) in state.records}
        values[r], status[r], message[r] = table(recs)
        for i, c in enumerate(cycles):
            if c in recs:
                elapsed[r, i] = recs[c].elapsed

    defaults = np.array(
        [_float_or_nan(state.defaults.get(p)) for p in names], dtype=float
    )
    ds = _Builder(
        {
            "run": np.arange(n),
            "variable": _str_array(names),
            "cycle": _str_array(cycles),
            "metric": _str_array(metrics),
        }
    )
    ds["design"] = (("run", "variable"), state.natural.astype(float))
    ds["design_coded"] = (("run", "variable"), to_coded(state.natural, lo, hi))
    ds["variable_min"] = ("variable", lo)
    ds["variable_max"] = ("variable", hi)
    ds["variable_integer"] = ("variable", state.integer.astype(np.int8))
    ds["parameter_default"] = ("variable", defaults)
    ds["cycle_weight"] = ("cycle", np.array([study.weights[c] for c in cycles]))
    ds["metrics"] = (("run", "cycle", "metric"), values)
    ds["status"] = (("run", "cycle"), status)
    ds["message"] = (("run", "cycle"), message)
    ds["elapsed_s"] = (("run", "cycle"), elapsed)
    run_round = np.zeros(n, dtype=np.int32)
    run_round[: len(state.run_round)] = np.asarray(state.run_round[:n], dtype=np.int32)
    ds["run_round"] = ("run", run_round)
    ds["run_round"].attrs["description"] = "optimisation round whose design added the run"
    ds["design"].attrs["description"] = "design points in natural units"
    ds["design_coded"].attrs["description"] = "design points in coded units [-1, 1]"
    ds["status"].attrs["description"] = "pending, ok or failed"

    # measured objective / constraints per run
    n_con = len(study.constraints)
    obj_meas = np.full(n, np.nan)
    con_meas = np.full((n, n_con, len(cycles)), np.nan)
    for r in range(n):
        if all(status[r, i] == "ok" for i in range(len(cycles))):
            by_cycle = _metrics_by_cycle(values[r], cycles, metrics)
            try:
                obj_meas[r] = study.objective_value(by_cycle)
                con_meas[r] = study.constraint_margins(by_cycle)
            except KeyError:
                pass
    ds["objective_measured"] = ("run", obj_meas)
    if n_con:
        ds = ds.assign_coords(constraint=np.arange(n_con))
        ds["constraint_expr"] = ("constraint", _str_array([c.expr for c in study.constraints]))
        ds["constraint_name"] = (
            "constraint",
            _str_array([c.name or "" for c in study.constraints]),
        )
        ds["constraint_measured"] = (("run", "constraint", "cycle"), con_meas)

    if state.baseline:
        b_values, b_status, b_message = table(state.baseline)
        ds["baseline_metrics"] = (("cycle", "metric"), b_values)
        ds["baseline_status"] = ("cycle", b_status)
        ds["baseline_message"] = ("cycle", b_message)
        obj_b, con_b = _objective_of(study, b_values, b_status, cycles, metrics)
        ds["objective_baseline"] = obj_b
        if n_con:
            ds["constraint_baseline"] = (("constraint", "cycle"), con_b)

    if state.fits:
        _add_fits(ds, state)

    if state.optimum is not None and state.optimum_natural is not None:
        opt = state.optimum
        ds["optimum"] = ("variable", state.optimum_natural.astype(float))
        ds["optimum_coded"] = ("variable", np.asarray(opt.x, dtype=float))
        ds["optimum_relaxed"] = (
            "variable",
            lo + (np.asarray(opt.relaxed_x, dtype=float) + 1.0) * 0.5 * (hi - lo),
        )
        ds["objective_predicted"] = float(opt.fun)
        if n_con:
            ds["constraint_predicted"] = (
                ("constraint", "cycle"),
                np.asarray(opt.margins, dtype=float).reshape(n_con, len(cycles)),
            )
        if state.fits:
            ds["optimum_predicted"] = (
                "response",
                np.array([float(f.predict(opt.x[None, :])[0]) for f in state.fits.values()]),
            )
        if state.confirm:
            c_values, c_status, c_message = table(state.confirm)
            ds["optimum_metrics"] = (("cycle", "metric"), c_values)
            ds["optimum_status"] = ("cycle", c_status)
            ds["optimum_message"] = ("cycle", c_message)
            obj_c, con_c = _objective_of(study, c_values, c_status, cycles, metrics)
            ds["objective_confirmed"] = obj_c
            if n_con:
                ds["constraint_confirmed"] = (("constraint", "cycle"), con_c)
            if state.fits:
                confirmed = []
                for metric, cycle in state.fits:
                    i, j = cycles.index(cycle), metrics.index(metric)
                    confirmed.append(c_values[i, j] if c_status[i] == "ok" else np.nan)
                ds["optimum_confirmed"] = ("response", np.array(confirmed, dtype=float))

    best = best_feasible_run(obj_meas, con_meas, study.objective.sense)
    ds["best_run"] = np.int32(-1 if best is None else best)
    ds["best_run"].attrs["description"] = (
        "design run with the best measured objective among those meeting every constraint "
        "(-1: none)"
    )
    if state.rounds:
        _add_rounds(ds, state, metrics)
    if study.archive.timeseries:
        _add_series(ds, state)

    optimizer_info: dict[str, Any] = {}
    if state.optimum is not None:
        optimizer_info = {
            "method": "SLSQP",
            "success": bool(state.optimum.success),
            "feasible": bool(state.optimum.feasible),
            "message": state.optimum.message,
            "n_starts": int(state.optimum.n_starts),
        }
    ds.attrs.update(
        {
            "title": f"fchv-dae study {study.name}",
            "study_name": study.name,
            "vehicle": study.vehicle,
            "study_text": study.text,
            "study_json": study.to_json(),
            "objective_sense": study.objective.sense,
            "objective_expr": study.objective.expr,
            "design_method": state.design_method,
            "design_model": study.design.model,
            "design_log_det": float(state.log_det),
            "package_version": package_version(),
            "created": state.created,
            "started": state.started,
            "finished": state.finished,
            "stage": state.stage,
            "fit_error": state.fit_error,
            "optimizer_json": json.dumps(optimizer_info),
            "backend": state.backend,
            "fixed_json": json.dumps(dict(study.fixed)),
            "rounds_planned": int(study.optimizer.rounds),
            "trust_region_shrink": float(study.optimizer.shrink),
            "selected_round": int(state.selected_round),
            "Conventions": "CF-1.8",
        }
    )
    return ds.dataset()


class _Builder:
    """Collects variables like a Dataset does, then builds one Dataset in one go.

    (Assigning ~80 variables one by one to an ``xarray.Dataset`` aligns each of them
    and cost most of a checkpoint.)
    """

    def __init__(self, coords: Mapping[str, Any]) -> None:
        self.coords: dict[str, np.ndarray] = {k: np.asarray(v) for k, v in coords.items()}
        self.coord_attrs: dict[str, dict[str, Any]] = {}
        self.vars: dict[str, xr.Variable] = {}
        self.attrs: dict[str, Any] = {}

    def __setitem__(self, name: str, value: Any) -> None:
        if isinstance(value, tuple):
            dims, data = value
            dims = (dims,) if isinstance(dims, str) else tuple(dims)
            self.vars[name] = xr.Variable(dims, np.asarray(data))
        else:
            self.vars[name] = xr.Variable((), np.asarray(value))

    def __getitem__(self, name: str) -> xr.Variable:
        if name in self.vars:
            return self.vars[name]
        return xr.Variable((name,), self.coords[name])

    def __contains__(self, name: str) -> bool:
        return name in self.vars or name in self.coords

    def assign_coords(self, **coords: Any) -> _Builder:
        self.coords.update({k: np.asarray(v) for k, v in coords.items()})
        return self

    @property
    def sizes(self) -> dict[str, int]:
        return {k: int(v.shape[0]) for k, v in self.coords.items()}

    def dataset(self) -> xr.Dataset:
        coords = {k: (k, v, self.coord_attrs.get(k, {})) for k, v in self.coords.items()}
        return xr.Dataset(self.vars, coords=coords, attrs=self.attrs)


def best_feasible_run(
    objective: np.ndarray, margins: np.ndarray | None, sense: str = "minimize"
) -> int | None:
    """Index of the best measured objective among runs meeting every constraint.

    Parameters
    ----------
    objective : numpy.ndarray
        Measured objective per run (NaN: the run is incomplete).
    margins : numpy.ndarray or None
        Constraint margins per run (any shape ``(n, ...)``; ``>= 0`` holds).
    sense : {"minimize", "maximize"}

    Examples
    --------
    >>> best_feasible_run(np.array([3.0, 1.0, 2.0, np.nan]),
    ...                   np.array([[0.1], [-0.1], [0.0], [1.0]]))
    2
    """
    objective = np.asarray(objective, dtype=float)
    ok = np.isfinite(objective)
    if margins is not None and np.size(margins):
        m = np.asarray(margins, dtype=float).reshape(objective.size, -1)
        ok &= np.all(m >= 0, axis=1)
    if not ok.any():
        return None
    value = -objective if sense == "maximize" else objective
    return int(np.flatnonzero(ok)[np.argmin(value[ok])])


def _response_keys(study: Study) -> list[tuple[str, str]]:
    return [(m, c) for m in study.response_metrics for c in study.cycle_names]


def _add_rounds(ds: _Builder, state: ArchiveState, metrics: list[str]) -> None:
    """Per-round variables (dimension ``round``) of sequential RSM."""
    study = state.study
    cycles = study.cycle_names
    rounds = state.rounds
    R, k = len(rounds), len(study.variables)
    n_con = len(study.constraints)
    ds.coords["round"] = np.arange(R)
    box = np.full((2, R, k), np.nan)
    centre = np.full((R, k), np.nan)
    opt = np.full((R, k), np.nan)
    log_det = np.full(R, np.nan)
    n_design = np.zeros(R, dtype=np.int32)
    pred = np.full(R, np.nan)
    conf = np.full(R, np.nan)
    con_pred = np.full((R, n_con, len(cycles)), np.nan)
    con_conf = np.full((R, n_con, len(cycles)), np.nan)
    c_values = np.full((R, len(cycles), len(metrics)), np.nan)
    c_status = np.full((R, len(cycles)), "pending", dtype=object)
    c_message = np.full((R, len(cycles)), "", dtype=object)
    fit_error = np.full(R, "", dtype=object)
    opt_message = np.full(R, "", dtype=object)
    keys = _response_keys(study)
    with_fits = "term" in ds.coords
    p = ds.sizes["term"] if with_fits else 0
    stats = {s: np.full((R, len(keys)), np.nan) for s in ("n", "r2", "r2_adj", "r2_pred",
                                                          "rmse_loo")}
    coef = np.full((R, len(keys), p), np.nan)
    for r, rnd in enumerate(rounds):
        box[0, r], box[1, r] = rnd.lo, rnd.hi
        if rnd.centre is not None:
            centre[r] = rnd.centre
        log_det[r] = rnd.log_det
        n_design[r] = len(rnd.rows)
        fit_error[r] = rnd.fit_error
        for q, key in enumerate(keys):
            fit = rnd.fits.get(key)
            if fit is None:
                continue
            for stat in stats:
                stats[stat][r, q] = getattr(fit, stat)
            if with_fits and fit.coef.size == p:
                coef[r, q] = fit.coef
        if rnd.optimum_natural is not None:
            opt[r] = rnd.optimum_natural
        if rnd.optimum is not None:
            pred[r] = float(rnd.optimum.fun)
            opt_message[r] = rnd.optimum.message
            if n_con:
                con_pred[r] = np.asarray(rnd.optimum.margins, dtype=float).reshape(
                    n_con, len(cycles)
                )
        for i, c in enumerate(cycles):
            rec = rnd.confirm.get(c)
            if rec is None:
                continue
            c_status[r, i], c_message[r, i] = rec.status, rec.message
            for j, m in enumerate(metrics):
                if m in rec.metrics:
                    c_values[r, i, j] = rec.metrics[m]
        conf[r], con_r = _objective_of(study, c_values[r], c_status[r], cycles, metrics)
        if n_con:
            con_conf[r] = con_r
    ds["round_min"] = (("round", "variable"), box[0])
    ds["round_max"] = (("round", "variable"), box[1])
    ds["round_min"].attrs["description"] = "region (trust region) of the round, natural units"
    ds["round_centre"] = (("round", "variable"), centre)
    ds["round_log_det"] = ("round", log_det)
    ds["round_n_design"] = ("round", n_design)
    ds["round_optimum"] = (("round", "variable"), opt)
    ds["round_objective_predicted"] = ("round", pred)
    ds["round_objective_confirmed"] = ("round", conf)
    ds["round_optimizer_message"] = ("round", _str_array(opt_message))
    ds["round_fit_error"] = ("round", _str_array(fit_error))
    ds["round_confirm_metrics"] = (("round", "cycle", "metric"), c_values)
    ds["round_confirm_status"] = (("round", "cycle"), c_status)
    ds["round_confirm_message"] = (("round", "cycle"), c_message)
    if n_con:
        ds["round_constraint_predicted"] = (("round", "constraint", "cycle"), con_pred)
        ds["round_constraint_confirmed"] = (("round", "constraint", "cycle"), con_conf)
    if with_fits and "response" in ds.coords and [
        str(x) for x in ds["response"].values
    ] == [f"{m}@{c}" for m, c in keys]:
        for stat, values in stats.items():
            ds[f"round_fit_{stat}"] = (("round", "response"), values)
        ds["round_coef"] = (("round", "response", "term"), coef)


#: Attributes of a simulation variable copied to its archived time series.
SERIES_ATTRS = ("units", "long_name")


def series_var(name: str, cycle: str, prefix: str = "") -> str:
    """Archive variable of time series ``name`` on ``cycle``.

    Examples
    --------
    >>> series_var("soc", "NEDC"), series_var("battery.v", "UDDS", "baseline_")
    ('ts_soc@NEDC', 'baseline_ts_battery.v@UDDS')
    """
    return f"{prefix}ts_{name}@{cycle}"


def _on_grid(rec: RunRecord, name: str, time: np.ndarray) -> np.ndarray:
    """``rec``'s series ``name`` on ``time`` (NaN where it has none)."""
    values = rec.series.get(name)
    if values is None or rec.time is None:
        return np.full(time.size, np.nan)
    values = np.asarray(values, dtype=float)
    t = np.asarray(rec.time, dtype=float)
    if t.shape == time.shape and np.allclose(t, time, rtol=0, atol=1e-9):
        return values
    if t.size == 0:  # pragma: no cover - defensive
        return np.full(time.size, np.nan)
    return np.interp(time, t, values, left=np.nan, right=np.nan)


def _add_series(ds: _Builder, state: ArchiveState) -> None:
    """``ts_<name>@<cycle>`` variables (see the module docstring)."""
    study = state.study
    names = list(study.archive.timeseries)
    n = state.natural.shape[0]
    rounds = state.rounds
    for cycle in study.cycle_names:
        recs = [state.records.get((r, cycle)) for r in range(n)]
        extra = [state.baseline.get(cycle), state.confirm.get(cycle)]
        extra += [rnd.confirm.get(cycle) for rnd in rounds]
        with_series = [
            rec for rec in [*recs, *extra]
            if rec is not None and rec.status == "ok" and rec.time is not None
        ]
        if not with_series:
            continue  # the time axis of the cycle is not known yet
        dim = f"time_{cycle}"
        time = np.asarray(with_series[0].time, dtype=float)
        ds.coords[dim] = time
        ds.coord_attrs[dim] = {"units": "s", "long_name": f"time on {cycle}"}

        def column(rec: RunRecord | None, name: str, grid: np.ndarray = time) -> np.ndarray:
            if rec is None or rec.status != "ok":
                return np.full(grid.size, np.nan)
            return _on_grid(rec, name, grid)

        for name in names:
            attrs: dict[str, Any] = {}
            for rec in with_series:
                if name in rec.series_attrs:
                    attrs = {k: v for k, v in rec.series_attrs[name].items()
                             if k in SERIES_ATTRS}
                    break
            attrs |= {"timeseries_name": name, "cycle": cycle}
            var = series_var(name, cycle)
            ds[var] = (("run", dim), np.array([column(rec, name) for rec in recs],
                                              dtype=float).reshape(n, time.size))
            ds[var].attrs.update(attrs)
            if state.baseline:
                var = series_var(name, cycle, "baseline_")
                ds[var] = (dim, column(state.baseline.get(cycle), name))
                ds[var].attrs.update(attrs)
            if state.confirm and state.optimum_natural is not None:
                var = series_var(name, cycle, "optimum_")
                ds[var] = (dim, column(state.confirm.get(cycle), name))
                ds[var].attrs.update(attrs)
            if rounds:
                var = series_var(name, cycle, "round_confirm_")
                ds[var] = (("round", dim), np.array(
                    [column(rnd.confirm.get(cycle), name) for rnd in rounds], dtype=float
                ).reshape(len(rounds), time.size))
                ds[var].attrs.update(attrs)


def _attach_series(ds: xr.Dataset, rec: RunRecord, cycle: str, prefix: str,
                   index: int | None) -> None:
    """Put the archived series of a finished run back into ``rec`` (for resuming)."""
    if rec.status != "ok" or f"time_{cycle}" not in ds.coords:
        return
    found = False
    for var in ds.data_vars:
        name = str(var)
        if not name.startswith(f"{prefix}ts_") or not name.endswith(f"@{cycle}"):
            continue
        series = str(ds[var].attrs.get("timeseries_name", name[len(prefix) + 3:
                                                                 -len(cycle) - 1]))
        values = ds[var].values if index is None else ds[var].values[index]
        rec.series[series] = np.asarray(values, dtype=float).copy()
        rec.series_attrs[series] = {k: ds[var].attrs[k] for k in SERIES_ATTRS
                                    if k in ds[var].attrs}
        found = True
    if found:
        rec.time = np.asarray(ds[f"time_{cycle}"].values, dtype=float).copy()


def read_rounds(
    ds: xr.Dataset,
) -> tuple[list[int], list[tuple[np.ndarray | None, dict[str, RunRecord], np.ndarray,
                                 np.ndarray]]]:
    """Run rounds and, per archived round, its optimum, finished confirmation runs and
    region ``(optimum, confirm, lo, hi)``.

    An archive written before rounds existed has one round: its ``optimum`` and
    ``optimum_*`` confirmation.
    """
    n = ds.sizes["run"]
    run_round = (
        [int(v) for v in ds["run_round"].values] if "run_round" in ds else [0] * n
    )
    cycles = [str(c) for c in ds["cycle"].values]
    metrics = [str(m) for m in ds["metric"].values]
    out: list[tuple[np.ndarray | None, dict[str, RunRecord], np.ndarray, np.ndarray]] = []
    if "round_optimum" in ds:
        for r in range(ds.sizes["round"]):
            x = np.asarray(ds["round_optimum"].values[r], dtype=float)
            recs: dict[str, RunRecord] = {}
            for i, c in enumerate(cycles):
                st = str(ds["round_confirm_status"].values[r, i])
                if st in FINISHED:
                    recs[c] = RunRecord(
                        st, str(ds["round_confirm_message"].values[r, i]),
                        _row_metrics(ds["round_confirm_metrics"].values[r, i], metrics),
                    )
                    _attach_series(ds, recs[c], c, "round_confirm_", r)
            out.append((x if np.all(np.isfinite(x)) else None, recs,
                        np.asarray(ds["round_min"].values[r], dtype=float),
                        np.asarray(ds["round_max"].values[r], dtype=float)))
    else:
        _, _, _, confirm, optimum = read_records(ds)
        if optimum is not None:
            out.append((optimum, confirm, np.asarray(ds["variable_min"].values, dtype=float),
                        np.asarray(ds["variable_max"].values, dtype=float)))
    return run_round, out


def _float_or_nan(value: Any) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def _metrics_by_cycle(
    values: np.ndarray, cycles: list[str], metrics: list[str]
) -> dict[str, dict[str, float]]:
    out: dict[str, dict[str, float]] = {}
    for i, c in enumerate(cycles):
        row = values[i]
        out[c] = {m: float(row[j]) for j, m in enumerate(metrics) if np.isfinite(row[j])}
    return out


def _objective_of(
    study: Study, values: np.ndarray, status: np.ndarray, cycles: list[str], metrics: list[str]
) -> tuple[float, np.ndarray]:
    n_con = len(study.constraints)
    if not all(s == "ok" for s in status):
        return math.nan, np.full((n_con, len(cycles)), np.nan)
    by_cycle = _metrics_by_cycle(values, cycles, metrics)
    try:
        return study.objective_value(by_cycle), study.constraint_margins(by_cycle)
    except KeyError:
        return math.nan, np.full((n_con, len(cycles)), np.nan)


def _add_fits(ds: _Builder, state: ArchiveState) -> None:
    fits = list(state.fits.values())
    keys = list(state.fits)
    model = fits[0].model
    responses = [f"{m}@{c}" for m, c in keys]
    ds.coords["response"] = _str_array(responses)
    ds.coords["term"] = _str_array(model.term_names)
    ds["response_metric"] = ("response", _str_array([m for m, _ in keys]))
    ds["response_cycle"] = ("response", _str_array([c for _, c in keys]))
    ds["coef"] = (("response", "term"), np.array([f.coef for f in fits], dtype=float))
    ds["coef"].attrs["description"] = "response-surface coefficients in coded units"
    ds["term_powers"] = (("term", "variable"), model.powers.astype(np.int32))
    for stat in ("n", "r2", "r2_adj", "r2_pred", "press", "rmse_loo", "rmse"):
        dtype = np.int32 if stat == "n" else float
        ds[f"fit_{stat}"] = ("response", np.array([getattr(f, stat) for f in fits], dtype=dtype))
    if state.problem is not None:
        ds["objective_coef"] = ("term", np.asarray(state.problem.objective_coef, dtype=float))
        n_con = len(state.study.constraints)
        if n_con:
            coef = np.asarray(state.problem.constraint_coef, dtype=float).reshape(
                n_con, len(state.study.cycles), model.n_terms
            )
            ds["constraint_coef"] = (("constraint", "cycle", "term"), coef)


def write_archive(ds: xr.Dataset, path: str | Path) -> Path:
    """Write ``ds`` to ``path`` atomically (temp file, fsync, :func:`os.replace`).

    Parameters
    ----------
    ds : xarray.Dataset
        The archive.
    path : str or pathlib.Path
        Target file (``.nc``); its directory is created if missing.

    Returns
    -------
    pathlib.Path
        The path written.

    Examples
    --------
    >>> import tempfile
    >>> p = Path(tempfile.mkdtemp()) / "a.nc"
    >>> _ = write_archive(xr.Dataset({"x": ("i", [1.0, 2.0])}), p)
    >>> load_archive(p)["x"].values.tolist()
    [1.0, 2.0]
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    from fchv_dae.core.results import cf_complete

    ds = cf_complete(ds.copy(deep=False))  # CF-1.8 history, date_created, long_name

    def write(tmp):
        with _local_io():
            ds.to_netcdf(tmp, engine="netcdf4", format="NETCDF4")

    atomic_write(path, write, fsync=True)
    return path


def _local_io() -> contextlib.AbstractContextManager:
    """Plain thread locks for file I/O even while a Dask client is the default scheduler.

    xarray guards netCDF access with a *distributed* lock when a ``distributed.Client``
    is active, which costs a scheduler round trip per variable; the archive holds
    in-memory numpy data only, so the synchronous scheduler's local locks suffice.
    """
    try:
        import dask
    except ImportError:  # pragma: no cover - dask is a dependency
        return contextlib.nullcontext()
    return dask.config.set(scheduler="synchronous")


def load_archive(path: str | Path) -> xr.Dataset:
    """Read a study archive fully into memory (the file is closed on return).

    Raises
    ------
    StudyError
        The file is missing or not a readable netCDF file.
    """
    path = Path(path)
    if not path.exists():
        raise StudyError(f"study archive {str(path)!r}: no such file; run the study first")
    try:
        with _local_io(), xr.open_dataset(path, engine="netcdf4") as ds:
            return ds.load()
    except (OSError, ValueError) as exc:
        raise StudyError(
            f"study archive {str(path)!r}: cannot be read as netCDF ({exc}); move it away "
            f"or restart the study"
        ) from None


def read_records(
    ds: xr.Dataset,
) -> tuple[list[dict[str, float]], dict[tuple[int, str], RunRecord], dict[str, RunRecord],
           dict[str, RunRecord], np.ndarray | None]:
    """Finished runs stored in an archive (for resuming).

    Returns
    -------
    points : list of dict
        Design points ``{variable: value}`` (natural units), by run index.
    records : dict
        ``{(run, cycle): RunRecord}`` of finished runs.
    baseline, confirm : dict
        ``{cycle: RunRecord}`` of finished baseline and confirmation runs.
    optimum : numpy.ndarray or None
        The optimum the confirmation runs belong to.
    """
    names = [str(v) for v in ds["variable"].values]
    cycles = [str(c) for c in ds["cycle"].values]
    metrics = [str(m) for m in ds["metric"].values]
    design = np.asarray(ds["design"].values, dtype=float).reshape(-1, len(names))
    points = [dict(zip(names, row.tolist(), strict=True)) for row in design]
    records: dict[tuple[int, str], RunRecord] = {}
    values = ds["metrics"].values
    status = ds["status"].values
    message = ds["message"].values
    elapsed = ds["elapsed_s"].values
    for r in range(design.shape[0]):
        for i, c in enumerate(cycles):
            st = str(status[r, i])
            if st in FINISHED:
                records[(r, c)] = RunRecord(
                    st, str(message[r, i]), _row_metrics(values[r, i], metrics),
                    float(elapsed[r, i]),
                )
                _attach_series(ds, records[(r, c)], c, "", r)

    def cycle_records(prefix: str) -> dict[str, RunRecord]:
        out: dict[str, RunRecord] = {}
        if f"{prefix}_status" not in ds:
            return out
        for i, c in enumerate(cycles):
            st = str(ds[f"{prefix}_status"].values[i])
            if st in FINISHED:
                out[c] = RunRecord(
                    st, str(ds[f"{prefix}_message"].values[i]),
                    _row_metrics(ds[f"{prefix}_metrics"].values[i], metrics),
                )
                _attach_series(ds, out[c], c, f"{prefix}_", None)
        return out

    optimum = np.asarray(ds["optimum"].values, dtype=float) if "optimum" in ds else None
    return points, records, cycle_records("baseline"), cycle_records("optimum"), optimum


def _row_metrics(row: np.ndarray, metrics: list[str]) -> dict[str, float]:
    return {m: float(v) for m, v in zip(metrics, row, strict=True) if np.isfinite(v)}


# --------------------------------------------------------------------------- presentation


def _fmt(value: Any, digits: int = 5) -> str:
    try:
        v = float(value)
    except (TypeError, ValueError):
        return str(value)
    if not math.isfinite(v):
        return "-" if math.isnan(v) else str(v)
    if v != 0 and (abs(v) >= 1e6 or abs(v) < 1e-3):
        return f"{v:.{digits - 1}e}"
    return f"{v:.{digits}g}"


def _scalar(ds: xr.Dataset, name: str) -> float:
    return float(ds[name].values) if name in ds else math.nan


def summary_text(ds: xr.Dataset) -> str:
    """A readable summary of a study archive.

    Design size, failures, fit statistics, and the optimum next to the baseline
    (default parameters) and the best design run.

    Examples
    --------
    >>> print(summary_text(load_archive("study.nc")))  # doctest: +SKIP
    """
    a = ds.attrs
    cycles = [str(c) for c in ds["cycle"].values]
    names = [str(v) for v in ds["variable"].values]
    weights = ds["cycle_weight"].values
    status = ds["status"].values
    lines = [
        f"Study {a.get('study_name', '?')!r}: vehicle {a.get('vehicle', '?')}, cycles "
        + ", ".join(f"{c} (weight {w:.3g})" for c, w in zip(cycles, weights, strict=True)),
        f"Stage: {a.get('stage', '?')}; started {a.get('started', '?')}, finished "
        f"{a.get('finished') or '-'}; fchv-dae {a.get('package_version', '?')}",
    ]
    n_runs = ds.sizes["run"]
    n_terms = ds.sizes.get("term")
    lines.append(
        f"Design: {a.get('design_method', '?')}, {a.get('design_model', '?')} model"
        + (f" ({n_terms} terms)" if n_terms else "")
        + f", {n_runs} points x {len(cycles)} cycle(s) = {status.size} runs, "
        f"{len(names)} variables, log det(X'X) = {_fmt(a.get('design_log_det'))}"
    )
    n_ok = int(np.sum(status == "ok"))
    n_failed = int(np.sum(status == "failed"))
    n_pending = int(status.size - n_ok - n_failed)
    lines.append(f"Runs: {n_ok} ok, {n_failed} failed, {n_pending} pending")
    shown = 0
    for r in range(n_runs):
        for i, c in enumerate(cycles):
            if status[r, i] == "failed" and shown < 10:
                lines.append(f"  run {r} on {c} failed: {ds['message'].values[r, i]}")
                shown += 1
    if n_failed > shown:
        lines.append(f"  ... and {n_failed - shown} more failures")
    series = sorted({str(ds[v].attrs.get("timeseries_name")) for v in ds.data_vars
                     if str(v).startswith("ts_") and "timeseries_name" in ds[v].attrs})
    if series:
        axes = ", ".join(f"{c} {ds.sizes[f'time_{c}']} samples" for c in cycles
                         if f"time_{c}" in ds.dims)
        lines.append(f"Time series per run: {', '.join(series)} ({axes}; ds['ts_<name>@<cycle>'])")
    if a.get("fit_error"):
        lines.append(f"Fit failed: {a['fit_error']}")

    if "coef" in ds:
        lines.append("")
        lines.append("Response surfaces (coded units):")
        lines.append(
            f"  {'response':<34} {'n':>4} {'R2':>8} {'adj R2':>8} {'pred R2':>8} "
            f"{'LOO RMSE':>10}"
        )
        for k, resp in enumerate(ds["response"].values):
            lines.append(
                f"  {str(resp):<34} {int(ds['fit_n'].values[k]):>4} "
                f"{_fmt(ds['fit_r2'].values[k], 4):>8} {_fmt(ds['fit_r2_adj'].values[k], 4):>8} "
                f"{_fmt(ds['fit_r2_pred'].values[k], 4):>8} "
                f"{_fmt(ds['fit_rmse_loo'].values[k], 4):>10}"
            )

    if "round" in ds.dims and ds.sizes["round"] and "round_objective_confirmed" in ds:
        lines.extend(_rounds_text(ds, names))

    obj_meas = ds["objective_measured"].values
    best_run = None
    if "best_run" in ds:
        best_run = int(ds["best_run"].values) if int(ds["best_run"].values) >= 0 else None
    elif np.isfinite(obj_meas).any():
        order = np.where(np.isfinite(obj_meas), obj_meas, np.nan)
        if a.get("objective_sense") == "maximize":
            order = -order
        if "constraint_measured" in ds:
            feasible = np.all(ds["constraint_measured"].values >= 0, axis=(1, 2))
            if feasible.any():
                order = np.where(feasible, order, np.nan)
        if np.isfinite(order).any():
            best_run = int(np.nanargmin(order))

    if "optimum" in ds:
        info = json.loads(a.get("optimizer_json") or "{}")
        lines.append("")
        n_rounds = ds.sizes.get("round", 1)
        selected = int(a.get("selected_round", 0))
        lines.append(
            (f"Optimum of round {selected} of {n_rounds} " if n_rounds > 1 else "Optimum ")
            + f"(SQP/{info.get('method', 'SLSQP')}, "
            f"{'feasible' if info.get('feasible') else 'INFEASIBLE'} on the surfaces, "
            f"{'converged' if info.get('success') else 'not converged'}, "
            f"{info.get('n_starts', '?')} starts):"
        )
        lines.append(
            f"  {'variable':<24} {'optimum':>12} {'baseline':>12} {'best run':>12} "
            f"{'min':>10} {'max':>10}"
        )
        for v, name in enumerate(names):
            best = ds["design"].values[best_run, v] if best_run is not None else math.nan
            lines.append(
                f"  {name:<24} {_fmt(ds['optimum'].values[v]):>12} "
                f"{_fmt(ds['parameter_default'].values[v]):>12} {_fmt(best):>12} "
                f"{_fmt(ds['variable_min'].values[v]):>10} {_fmt(ds['variable_max'].values[v]):>10}"
            )
    lines.append("")
    sense = a.get("objective_sense", "minimize")
    pred = _scalar(ds, "objective_predicted")
    conf = _scalar(ds, "objective_confirmed")
    base = _scalar(ds, "objective_baseline")
    best_val = obj_meas[best_run] if best_run is not None else math.nan
    err = (conf - pred) / abs(conf) * 100 if math.isfinite(conf) and conf != 0 else math.nan
    lines.append(f"Objective: {sense} {a.get('objective_expr', '?')} (weight-averaged)")
    lines.append(
        f"  predicted {_fmt(pred)}, confirmed {_fmt(conf)}"
        + (f" (prediction error {err:+.2f} %)" if math.isfinite(err) else "")
        + f", baseline {_fmt(base)}"
        + (f", best design run {best_run}: {_fmt(best_val)}" if best_run is not None else "")
    )
    better = (lambda x, y: x < y) if sense != "maximize" else (lambda x, y: x > y)
    conf_ok = math.isfinite(conf) and not (
        "constraint_confirmed" in ds and bool(np.any(ds["constraint_confirmed"].values < 0))
    )
    if math.isfinite(conf) and not conf_ok:
        lines.append("  the confirmed optimum VIOLATES a constraint (see below)")
    if math.isfinite(conf) and math.isfinite(base) and base != 0:
        note = ""
        if "constraint_baseline" in ds:
            violated = int(np.sum(ds["constraint_baseline"].values < 0))
            if violated:
                note = f" (the baseline violates {violated} constraint(s))"
        verdict = "better than" if better(conf, base) else "NOT better than"
        lines.append(
            f"  confirmed optimum vs baseline (default parameters): "
            f"{(conf - base) / abs(base) * 100:+.2f} %, {verdict} the baseline{note}"
        )
    if best_run is not None and math.isfinite(conf) and (
        better(best_val, conf) or not conf_ok
    ):
        run_round = int(ds["run_round"].values[best_run]) if "run_round" in ds else 0
        lines.append(
            f"  NOTE: design run {best_run} (round {run_round}) meets every constraint and "
            f"measured {_fmt(best_val)}"
            + (f", {abs(best_val - conf) / abs(conf) * 100:.2f} % better than the confirmed "
               f"optimum" if better(best_val, conf) else "")
            + "; the response surfaces did not locate the best point (see the fit "
            "statistics): consider that run, more rounds or more points"
        )
    if "constraint" in ds.dims:
        lines.append("Constraints (margin >= 0 holds):")
        for j, expr in enumerate(ds["constraint_expr"].values):
            for i, c in enumerate(cycles):
                parts = []
                for label, var in (
                    ("predicted", "constraint_predicted"),
                    ("confirmed", "constraint_confirmed"),
                    ("baseline", "constraint_baseline"),
                ):
                    if var in ds:
                        parts.append(f"{label} {_fmt(ds[var].values[j, i])}")
                lines.append(f"  {expr} on {c}: " + (", ".join(parts) or "-"))
    if "optimum_predicted" in ds:
        lines.append("Responses at the optimum:")
        lines.append(f"  {'response':<34} {'predicted':>12} {'confirmed':>12}")
        conf_vals = (
            ds["optimum_confirmed"].values
            if "optimum_confirmed" in ds
            else np.full(ds.sizes["response"], np.nan)
        )
        for k, resp in enumerate(ds["response"].values):
            lines.append(
                f"  {str(resp):<34} {_fmt(ds['optimum_predicted'].values[k]):>12} "
                f"{_fmt(conf_vals[k]):>12}"
            )
        if "optimum_status" in ds:
            for i, c in enumerate(cycles):
                if str(ds["optimum_status"].values[i]) == "failed":
                    lines.append(
                        f"  confirmation on {c} failed: {ds['optimum_message'].values[i]}"
                    )
    return "\n".join(lines) + "\n"


def _plot_convergence(ax: Any, ds: xr.Dataset) -> None:
    """Measured objective per run by round, the best feasible so far, the confirmed
    optima (stars) and the baseline (dashed)."""
    obj = ds["objective_measured"].values
    n = obj.size
    feasible = np.isfinite(obj)
    if "constraint_measured" in ds:
        feasible &= np.all(ds["constraint_measured"].values.reshape(n, -1) >= 0, axis=1)
    rounds = ds["run_round"].values if "run_round" in ds else np.zeros(n, dtype=int)
    order = np.argsort(rounds, kind="stable")  # the order the runs were designed in
    x = np.arange(n)
    colours = ["C0", "C1", "C2", "C3", "C4", "C5"]
    for r in np.unique(rounds):
        idx = np.flatnonzero(rounds[order] == r)
        rows = order[idx]
        c = colours[int(r) % len(colours)]
        ax.plot(x[idx][feasible[rows]], obj[rows][feasible[rows]], "o", ms=4, color=c,
                label=f"round {int(r)} runs")
        ax.plot(x[idx][~feasible[rows]], obj[rows][~feasible[rows]], "o", ms=4, mfc="none",
                color=c)
    sign = -1.0 if ds.attrs.get("objective_sense") == "maximize" else 1.0
    best = np.where(feasible[order], sign * obj[order], np.inf)
    running = np.minimum.accumulate(best) if n else best
    if np.isfinite(running).any():
        ax.step(x, np.where(np.isfinite(running), sign * running, np.nan), "k-", lw=0.8,
                where="post", label="best feasible run")
    if "round_objective_confirmed" in ds:
        for r, value in enumerate(ds["round_objective_confirmed"].values):
            last = np.flatnonzero(rounds[order] <= r)
            xr_ = (last.max() + 0.5) if last.size else 0.0
            ax.plot(xr_, value, "r*", ms=11, label="confirmed optimum" if r == 0 else None)
    if "objective_baseline" in ds and np.isfinite(float(ds["objective_baseline"])):
        ax.axhline(float(ds["objective_baseline"]), color="0.4", ls="--", lw=0.9,
                   label="baseline (defaults)")
    finite = obj[np.isfinite(obj)]
    if finite.size >= 4:  # keep the interesting end in view: a few runs are far off
        q1, q3 = np.percentile(finite, [25, 75])
        ref = [float(ds["objective_baseline"])] if "objective_baseline" in ds else []
        lo_, hi_ = float(finite.min()), float(q3 + 3.0 * (q3 - q1))
        lo_, hi_ = min([lo_, *ref]), max([min(hi_, float(finite.max())), *ref])
        pad = 0.05 * (hi_ - lo_) or 1.0
        ax.set_ylim(lo_ - pad, hi_ + pad)
    ax.set_xlabel("run (hollow: a constraint violated)")
    ax.set_ylabel(str(ds.attrs.get("objective_expr", "objective")))
    ax.set_title("convergence", fontsize=9)
    ax.legend(fontsize=7)


def _rounds_text(ds: xr.Dataset, names: list[str]) -> list[str]:
    a = ds.attrs
    R = ds.sizes["round"]
    lines = [
        "",
        f"Sequential response surfaces: {R} round(s) done of {a.get('rounds_planned', R)} "
        f"(trust region x{_fmt(a.get('trust_region_shrink', math.nan), 3)} per round), "
        f"reported: round {a.get('selected_round', '?')}",
    ]
    run_round = ds["run_round"].values if "run_round" in ds else np.zeros(ds.sizes["run"])
    for r in range(R):
        region = ", ".join(
            f"{name} [{_fmt(ds['round_min'].values[r, v])}, {_fmt(ds['round_max'].values[r, v])}]"
            for v, name in enumerate(names)
        )
        lines.append(
            f"  round {r}: {int(ds['round_n_design'].values[r])} design points "
            f"({int(np.sum(run_round == r))} new runs); region {region}"
        )
        if str(ds["round_fit_error"].values[r]):
            lines.append(f"    fit failed: {ds['round_fit_error'].values[r]}")
            continue
        if "round_fit_r2" in ds:
            fits = []
            for k, resp in enumerate(ds["response"].values):
                r2 = ds["round_fit_r2"].values[r, k]
                if not math.isfinite(r2):
                    continue
                fits.append(
                    f"{resp} n={int(ds['round_fit_n'].values[r, k])} "
                    f"R2={_fmt(r2, 3)} predR2={_fmt(ds['round_fit_r2_pred'].values[r, k], 3)} "
                    f"LOO-RMSE={_fmt(ds['round_fit_rmse_loo'].values[r, k], 3)}"
                )
            for text in fits:
                lines.append(f"    fit {text}")
        pred = ds["round_objective_predicted"].values[r]
        conf = ds["round_objective_confirmed"].values[r]
        feasible = ""
        if "round_constraint_confirmed" in ds and math.isfinite(conf):
            ok = bool(np.all(ds["round_constraint_confirmed"].values[r] >= 0))
            feasible = ", constraints met" if ok else ", a constraint VIOLATED"
        lines.append(
            f"    SQP optimum: predicted {_fmt(pred)}, confirmed {_fmt(conf)}{feasible}"
        )
    return lines


def _surface(ds: xr.Dataset) -> PolynomialModel:
    names = [str(v) for v in ds["variable"].values]
    return PolynomialModel.from_powers(ds["term_powers"].values, names)


def plot_study(ds: xr.Dataset, path: str | Path) -> Path:
    """Plot a finished study to an image file (matplotlib, Agg canvas).

    Panels: for every response, the surface's prediction against the simulated value at
    each successful run (with the confirmation run starred); for every variable, the
    objective surface along that variable through the optimum, the other variables held
    at the optimum, predicted-infeasible stretches shaded.

    Parameters
    ----------
    ds : xarray.Dataset
        A study archive with response surfaces (``coef``).
    path : str or pathlib.Path
        Output file; the format follows the suffix (``.png``, ``.pdf``, ``.svg``).

    Returns
    -------
    pathlib.Path
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if "coef" not in ds:
        raise StudyError(
            f"plot: the archive has no response surfaces yet (stage "
            f"{ds.attrs.get('stage', '?')!r}); finish the study first"
        )
    model = _surface(ds)
    names = list(model.names)
    cycles = [str(c) for c in ds["cycle"].values]
    metrics = [str(m) for m in ds["metric"].values]
    status = ds["status"].values
    shown, constant = [], []
    for k, resp in enumerate(str(r) for r in ds["response"].values):
        i = cycles.index(str(ds["response_cycle"].values[k]))
        j = metrics.index(str(ds["response_metric"].values[k]))
        sim = ds["metrics"].values[status[:, i] == "ok", i, j]
        sim = sim[np.isfinite(sim)]
        is_constant = sim.size and np.ptp(sim) <= 1e-12 * max(float(np.abs(sim).max()), 1e-300)
        (constant if is_constant else shown).append((k, resp))
    # the reported round's region: its surfaces were fitted to the runs inside it
    lo_full = ds["variable_min"].values
    hi_full = ds["variable_max"].values
    sel = int(ds.attrs.get("selected_round", 0))
    if "round_min" in ds and 0 <= sel < ds.sizes["round"]:
        r_lo, r_hi = ds["round_min"].values[sel], ds["round_max"].values[sel]
    else:
        r_lo, r_hi = lo_full, hi_full
    tol = 1e-9 * np.maximum(np.abs(r_hi - r_lo), 1e-300)
    design = ds["design"].values
    in_region = np.all((design >= r_lo - tol) & (design <= r_hi + tol), axis=1)
    region_note = "" if np.all(in_region) else f" (runs in round {sel}'s region)"
    n_panels = len(shown) + (len(names) if "optimum_coded" in ds else 0) + 1
    ncols = min(4, max(1, n_panels))
    nrows = math.ceil(n_panels / ncols)
    fig = Figure(figsize=(4.0 * ncols, 3.4 * nrows), layout="constrained")
    FigureCanvasAgg(fig)
    X = model.matrix(ds["design_coded"].values)
    panel = 0
    for k, resp in shown:
        panel += 1
        ax = fig.add_subplot(nrows, ncols, panel)
        metric = str(ds["response_metric"].values[k])
        cycle = str(ds["response_cycle"].values[k])
        i, j = cycles.index(cycle), metrics.index(metric)
        ok = (status[:, i] == "ok") & in_region
        sim = ds["metrics"].values[ok, i, j]
        pred = X[ok] @ ds["coef"].values[k]
        ax.plot(sim, pred, "o", ms=4, label="design runs")
        if "optimum_confirmed" in ds and np.isfinite(ds["optimum_confirmed"].values[k]):
            ax.plot(
                ds["optimum_confirmed"].values[k], ds["optimum_predicted"].values[k], "r*",
                ms=12, label="optimum",
            )
        finite = np.concatenate([sim, pred])
        finite = finite[np.isfinite(finite)]
        if finite.size:
            lo_, hi_ = float(finite.min()), float(finite.max())
            if hi_ - lo_ <= 1e-9 * max(abs(hi_), 1e-300):  # a constant response
                pad = 0.01 * max(abs(hi_), 1.0)
                lo_, hi_ = lo_ - pad, hi_ + pad
                ax.set_xlim(lo_, hi_)
                ax.set_ylim(lo_, hi_)
            ax.plot([lo_, hi_], [lo_, hi_], "k--", lw=0.8)
        ax.ticklabel_format(useOffset=False)
        ax.set_xlabel(f"simulated {metric}")
        ax.set_ylabel("predicted")
        ax.set_title(f"{resp}  R²={_fmt(ds['fit_r2'].values[k], 4)}{region_note}", fontsize=9)
        ax.legend(fontsize=7)
    if "optimum_coded" in ds and "objective_coef" in ds:
        x_opt = ds["optimum_coded"].values
        lo = ds["variable_min"].values
        hi = ds["variable_max"].values
        obj = ds["objective_coef"].values
        con = (
            ds["constraint_coef"].values.reshape(-1, model.n_terms)
            if "constraint_coef" in ds
            else np.zeros((0, model.n_terms))
        )
        for v, name in enumerate(names):
            panel += 1
            ax = fig.add_subplot(nrows, ncols, panel)
            t = np.linspace(to_coded(r_lo[v], lo[v], hi[v]), to_coded(r_hi[v], lo[v], hi[v]),
                            201)
            pts = np.repeat(x_opt[None, :], t.size, axis=0)
            pts[:, v] = t
            F = model.matrix(pts)
            natural = lo[v] + (t + 1.0) * 0.5 * (hi[v] - lo[v])
            ax.plot(natural, F @ obj, "b-", lw=1.5)
            if con.shape[0]:
                # a margin within round-off of zero (an active constraint) is feasible
                tol = 1e-9 * np.maximum(np.abs(con).sum(axis=1), 1e-300)
                infeasible = np.any(F @ con.T < -tol, axis=1)
                if infeasible.any():
                    ymin, ymax = ax.get_ylim()
                    ax.fill_between(natural, ymin, ymax, where=infeasible, color="0.85",
                                    label="predicted infeasible")
                    ax.set_ylim(ymin, ymax)
                    ax.legend(fontsize=7)
            ax.axvline(float(ds["optimum"].values[v]), color="r", lw=0.8)
            ax.set_xlabel(name)
            ax.set_ylabel(f"{ds.attrs.get('objective_expr', 'objective')}")
            ax.set_title("objective slice through the optimum", fontsize=9)
    panel += 1
    _plot_convergence(fig.add_subplot(nrows, ncols, panel), ds)
    title = f"study {ds.attrs.get('study_name', '')}"
    if constant:
        title += "  (constant, not shown: " + ", ".join(r for _, r in constant) + ")"
    fig.suptitle(title)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    from ..plot import save_figure

    save_figure(fig, path, dpi=110)
    return path

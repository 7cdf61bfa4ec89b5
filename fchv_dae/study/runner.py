"""Run a study: evaluations, checkpoints, fits, SQP and the confirmation run.

:func:`run_study` does, in order:

1. validates the study (parameter paths and cycle names too) -- nothing runs before;
2. generates the design (deterministic for a given study and seed);
3. reads the archive at ``out_path`` if there is one: runs already finished there
   (matched by design-point values and cycle) are kept and not repeated; a changed
   study definition is an error unless ``restart=True``;
4. evaluates every missing (design point, cycle) pair, and the baseline (default
   parameters) on every cycle, serially, in a local process pool (``workers > 1``) or
   on Dask (``scheduler`` address or ``client``). A run that raises is recorded as
   ``"failed"`` with its message and the study goes on. The archive is rewritten
   atomically after every finished run, so an interrupted study resumes where it
   stopped;
5. fits a response surface for every metric of the objective and constraints on
   every cycle (failed runs excluded), minimises the fitted objective subject to the
   fitted constraints by multi-start SQP (integer variables: floor/ceil neighbours of
   the relaxed optimum), and
6. evaluates the optimum on every cycle (the confirmation run), recording predicted
   and confirmed metrics side by side;
7. with ``optimizer.rounds > 1`` (sequential response surfaces), repeats 2-6 in a trust
   region: round ``r`` has a new design (seed ``design.seed + r``) in ``shrink**r`` of
   the box centred on the best feasible point simulated so far (design or confirmation
   run; the baseline is a reference only), moved inside the box; a point simulated
   before is not simulated again. Its surfaces are fitted (in the coded units of the
   whole box) to every successful run inside the region, and SQP stays in the region.
   The reported optimum is the round whose confirmation meets the constraints with the
   best objective; every round is archived.

The evaluation function is injectable: ``evaluate(params, cycle_name, vehicle) ->
{metric: value}``, or an :class:`xarray.Dataset` like :func:`fchv_dae.simulate`'s (the
metrics are its numeric attributes; needed when the study archives time series, see
``[archive] timeseries``). The default, :func:`simulate_metrics` (or
:func:`simulate_dataset` when time series are archived), imports fchv_dae's simulator
only when called. It must be picklable (a module-level function) for process pools and
Dask. The requested series are extracted (and resampled) in the worker, so only them
travel back with the metrics.
"""

from __future__ import annotations

import contextlib
import dataclasses
import difflib
import functools
import math
import pickle
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from fchv_dae.errors import StudyError
from fchv_dae.study.archive import (
    SERIES_ATTRS,
    ArchiveState,
    RoundState,
    RunRecord,
    build_dataset,
    load_archive,
    read_records,
    read_rounds,
    write_archive,
)
from fchv_dae.study.doe import PolynomialModel, generate_design, to_coded, to_natural
from fchv_dae.study.optimise import combine_surfaces, optimise_surfaces
from fchv_dae.study.rsm import ResponseFit, fit_response
from fchv_dae.study.spec import Study, resolve_known_paths

__all__ = ["Evaluator", "run_study", "simulate_metrics", "simulate_dataset", "evaluate_run",
           "extract_series", "trust_region"]

#: ``evaluate(params, cycle_name, vehicle) -> {metric: value}`` or an ``xarray.Dataset``
Evaluator = Callable[[dict[str, float], str, str], "Mapping[str, float] | xr.Dataset"]

#: Task key: ("design", run index, cycle), ("baseline", -1, cycle) or ("confirm", -1, cycle)
TaskKey = tuple[str, int, str]


@functools.lru_cache(maxsize=8)
def _vehicle_model(vehicle: str) -> Any:
    from fchv_dae import vehicles

    return vehicles.get(vehicle)


@functools.lru_cache(maxsize=16)
def _drive_cycle(name: str) -> Any:
    from fchv_dae import cycles

    return cycles.get(name)


def simulate_metrics(params: dict[str, float], cycle_name: str, vehicle: str) -> dict[str, float]:
    """Default evaluator: simulate ``vehicle`` on ``cycle_name`` and return the metrics.

    Imports fchv_dae's simulator on first use (models and cycles are cached per
    process) and returns every numeric attribute of the result dataset
    (``h2_consumed_g``, ``soc_final``, ...).

    Parameters
    ----------
    params : dict
        Parameter values by path.
    cycle_name : str
        Drive-cycle name.
    vehicle : str
        Vehicle name.

    Returns
    -------
    dict
        ``{metric: float}``.
    """
    return _numeric_attrs(simulate_dataset(params, cycle_name, vehicle))


def simulate_dataset(params: dict[str, float], cycle_name: str, vehicle: str) -> xr.Dataset:
    """Evaluator returning the whole simulation result (for archived time series).

    Like :func:`simulate_metrics` (same simulation, same metrics: the dataset's numeric
    attributes), but returns :func:`fchv_dae.simulate`'s dataset; :func:`evaluate_run`
    takes the metrics and the requested series from it in the worker.
    """
    import fchv_dae

    return fchv_dae.simulate(_vehicle_model(vehicle), _drive_cycle(cycle_name), dict(params))


def _numeric_attrs(result: xr.Dataset) -> dict[str, float]:
    out: dict[str, float] = {}
    for key, value in result.attrs.items():
        if isinstance(value, bool | np.bool_):
            out[key] = float(value)
            continue
        try:
            out[key] = float(value)
        except (TypeError, ValueError):
            continue
    return out


class _SeriesError(Exception):
    """A requested time series cannot be taken from the evaluation result."""


def extract_series(
    result: xr.Dataset, names: Iterable[str], step: float | None = None
) -> tuple[np.ndarray, dict[str, np.ndarray], dict[str, dict[str, Any]]]:
    """The time series ``names`` of a simulation result, resampled to ``step``.

    Parameters
    ----------
    result : xarray.Dataset
        A dataset like :func:`fchv_dae.simulate` returns (one-dimensional variables over
        a numeric time coordinate).
    names : iterable of str
        Variable names.
    step : float, optional
        Resampling step [s] from the first to the last time (the last time is always
        included). Linear interpolation; integer and boolean variables hold the previous
        value. ``None``: the result's own times.

    Returns
    -------
    time : numpy.ndarray
    series : dict
        ``{name: float array on time}``.
    attrs : dict
        ``{name: {"units": ..., "long_name": ...}}``.

    Raises
    ------
    ValueError
        A name that is not a one-dimensional numeric variable (with close matches).

    Examples
    --------
    >>> ds = xr.Dataset({"soc": ("time", [0.7, 0.6, 0.65], {"units": "1"})},
    ...                 coords={"time": [0.0, 1.0, 2.0]})
    >>> t, s, a = extract_series(ds, ["soc"], 0.5)
    >>> t.tolist(), s["soc"].round(3).tolist(), a
    ([0.0, 0.5, 1.0, 1.5, 2.0], [0.7, 0.65, 0.6, 0.625, 0.65], {'soc': {'units': '1'}})
    """
    time: np.ndarray | None = None
    dim: str | None = None
    series: dict[str, np.ndarray] = {}
    attrs: dict[str, dict[str, Any]] = {}
    available = [str(v) for v in result.data_vars]
    for name in names:
        if name not in result.data_vars:
            close = difflib.get_close_matches(name, available, n=3)
            hint = f"did you mean {' or '.join(map(repr, close))}? " if close else ""
            raise _SeriesError(
                f"time series {name!r} (archive.timeseries) is not a variable of the "
                f"simulation result; {hint}fix the name in [archive] (e.g. speed, soc, "
                f"h2_mass, p_fc, or a model path such as battery.v)"
            )
        var = result[name]
        if var.ndim != 1 or var.dims[0] not in result.coords or (
            dim is not None and var.dims[0] != dim
        ):
            raise _SeriesError(
                f"time series {name!r} (archive.timeseries) has dimensions {var.dims}, not "
                f"the simulation time alone; archive a variable over time"
            )
        if not (np.issubdtype(var.dtype, np.number) or var.dtype == bool):
            raise _SeriesError(
                f"time series {name!r} (archive.timeseries) is not numeric ({var.dtype})"
            )
        if time is None:
            dim = var.dims[0]
            time = np.asarray(result[dim].values, dtype=float)
        values = np.asarray(var.values)
        series[name] = values
        attrs[name] = {k: var.attrs[k] for k in SERIES_ATTRS if k in var.attrs}
    if time is None:
        return np.zeros(0), {}, {}
    if step is None:
        return time, {k: v.astype(float) for k, v in series.items()}, attrs
    grid = np.arange(time[0], time[-1] + 1e-9 * max(step, 1.0), step)
    if grid[-1] < time[-1] - 1e-9:
        grid = np.append(grid, time[-1])
    out = {}
    for name, values in series.items():
        if np.issubdtype(values.dtype, np.integer) or values.dtype == bool:
            idx = np.clip(np.searchsorted(time, grid + 1e-9, side="right") - 1, 0,
                          time.size - 1)
            out[name] = values[idx].astype(float)
        else:
            out[name] = np.interp(grid, time, values.astype(float))
    return grid, out, attrs


def evaluate_run(
    evaluate: Evaluator,
    params: dict[str, float],
    cycle: str,
    vehicle: str,
    required: tuple[str, ...] = (),
    series: tuple[str, ...] = (),
    series_step: float | None = None,
) -> RunRecord:
    """Run one evaluation and turn its outcome into a :class:`RunRecord`.

    ``evaluate`` returns ``{metric: value}`` or an :class:`xarray.Dataset` (its numeric
    attributes are the metrics; the time series ``series`` are taken from its variables
    by :func:`extract_series`, resampled to ``series_step``).

    An exception becomes a ``"failed"`` record with ``"<ErrorType>: <message>"``; so
    does a result that lacks a ``required`` metric or has it non-finite, or lacks a
    requested time series.
    ``KeyboardInterrupt`` and ``SystemExit`` propagate (the study stops; finished runs
    stay in the archive).

    Examples
    --------
    >>> evaluate_run(lambda p, c, v: {"h2_consumed_g": p["x"] ** 2}, {"x": 3.0}, "NEDC",
    ...              "v").metrics
    {'h2_consumed_g': 9.0}
    >>> evaluate_run(lambda p, c, v: 1 / 0, {}, "NEDC", "v").message
    'ZeroDivisionError: division by zero'
    """
    t0 = time.perf_counter()
    t_series, values, attrs = None, {}, {}
    try:
        raw = evaluate(dict(params), cycle, vehicle)
        if isinstance(raw, xr.Dataset):
            metrics = _numeric_attrs(raw)
        else:
            metrics = {}
            for key, value in dict(raw).items():
                try:
                    metrics[str(key)] = float(value)
                except (TypeError, ValueError):
                    continue
    except Exception as exc:
        return RunRecord("failed", f"{type(exc).__name__}: {exc}", {}, time.perf_counter() - t0)
    if series:
        try:
            if not isinstance(raw, xr.Dataset):
                raise _SeriesError(
                    f"time series {', '.join(map(repr, series))} requested (archive."
                    f"timeseries) but the evaluator returned only metrics; return the "
                    f"simulation's xarray.Dataset (as simulate_dataset does)"
                )
            t_series, values, attrs = extract_series(raw, series, series_step)
        except _SeriesError as exc:
            return RunRecord("failed", str(exc), metrics, time.perf_counter() - t0)
        except Exception as exc:
            return RunRecord("failed", f"time series: {type(exc).__name__}: {exc}", metrics,
                             time.perf_counter() - t0)
    elapsed = time.perf_counter() - t0
    for name in required:
        if name not in metrics:
            return RunRecord(
                "failed", f"metric {name!r} missing from the evaluation result", metrics, elapsed
            )
        if not math.isfinite(metrics[name]):
            return RunRecord("failed", f"metric {name!r} is {metrics[name]}", metrics, elapsed)
    return RunRecord("ok", "", metrics, elapsed, values, t_series, attrs)


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


def _point_key(values: Iterable[float]) -> tuple[float, ...]:
    return tuple(float(f"{float(v):.12g}") for v in values)


# --------------------------------------------------------------------------- execution


def _progress_bar(total: int, progress: bool, desc: str) -> Any:
    from tqdm import tqdm

    disable = (not progress) or not (hasattr(sys.stderr, "isatty") and sys.stderr.isatty())
    return tqdm(total=total, desc=desc, unit="run", file=sys.stderr, disable=disable, leave=True)


def _execute(
    tasks: list[tuple[TaskKey, dict[str, float], str]],
    evaluate: Evaluator,
    vehicle: str,
    required: tuple[str, ...],
    on_done: Callable[[TaskKey, RunRecord], None],
    workers: int,
    client: Any,
    progress: bool,
    desc: str,
    series: tuple[str, ...] = (),
    series_step: float | None = None,
) -> None:
    """Evaluate ``tasks`` and call ``on_done`` (in this thread) as each one finishes."""
    if not tasks:
        return
    bar = _progress_bar(len(tasks), progress, desc)
    try:
        for key, record in _results(tasks, evaluate, vehicle, required, workers, client,
                                    series, series_step):
            on_done(key, record)
            bar.update(1)
    finally:
        bar.close()


def _results(
    tasks: list[tuple[TaskKey, dict[str, float], str]],
    evaluate: Evaluator,
    vehicle: str,
    required: tuple[str, ...],
    workers: int,
    client: Any,
    series: tuple[str, ...] = (),
    series_step: float | None = None,
) -> Iterator[tuple[TaskKey, RunRecord]]:
    if client is not None:
        from distributed import as_completed

        futures = {
            client.submit(
                evaluate_run, evaluate, params, cycle, vehicle, required, series,
                series_step, pure=False,
            ): key
            for key, params, cycle in tasks
        }
        try:
            for fut in as_completed(list(futures)):
                yield futures[fut], fut.result()
        finally:
            client.cancel([f for f in futures if not f.done()])
        return
    if workers <= 1:
        for key, params, cycle in tasks:
            yield key, evaluate_run(evaluate, params, cycle, vehicle, required, series,
                                    series_step)
        return
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    pool = ProcessPoolExecutor(max_workers=workers)
    try:
        futures = {
            pool.submit(evaluate_run, evaluate, params, cycle, vehicle, required, series,
                        series_step): key
            for key, params, cycle in tasks
        }
        try:
            for fut in as_completed(futures):
                yield futures[fut], fut.result()
        except BrokenProcessPool as exc:
            raise StudyError(
                f"a worker process died ({exc}); the finished runs are in the archive: run "
                f"the study again to resume, with workers=1 to find the run that kills it"
            ) from None
    finally:
        pool.shutdown(wait=False, cancel_futures=True)


@contextlib.contextmanager
def _dask_client(scheduler: str | None, client: Any) -> Iterator[Any]:
    if client is not None:
        yield client
        return
    if scheduler is None:
        yield None
        return
    from distributed import Client

    own = Client(scheduler)
    try:
        yield own
    finally:
        own.close()


# --------------------------------------------------------------------------- the study


def run_study(
    study: Study | str | Path,
    out_path: str | Path,
    workers: int = 1,
    scheduler: str | None = None,
    client: Any = None,
    evaluate: Evaluator | None = None,
    progress: bool = True,
    *,
    restart: bool = False,
    retry_failed: bool = False,
    known_paths: Any = None,
    known_cycles: Any = None,
) -> xr.Dataset:
    """Run (or resume) a study and return its archive dataset.

    Parameters
    ----------
    study : Study, str or pathlib.Path
        The study, or a TOML file/text for :meth:`Study.from_toml`.
    out_path : str or pathlib.Path
        Archive file (netCDF). An existing archive of the same study is resumed.
    workers : int
        ``1``: evaluate in this process, one run after another; ``> 1``: a local
        :class:`~concurrent.futures.ProcessPoolExecutor` with that many processes.
    scheduler : str, optional
        Address of a Dask scheduler (``"tcp://host:8786"``); a client is opened and
        closed by this call.
    client : distributed.Client, optional
        An existing Dask client (takes precedence over ``scheduler`` and ``workers``).
    evaluate : callable, optional
        ``evaluate(params, cycle_name, vehicle) -> {metric: value}`` or an
        :class:`xarray.Dataset` (metrics: its numeric attributes; required when the study
        archives time series); default :func:`simulate_metrics`, or
        :func:`simulate_dataset` when ``[archive] timeseries`` is set. Must be picklable
        for pools and Dask.
    progress : bool
        Show a tqdm progress bar on stderr (only when stderr is a terminal).
    restart : bool
        Start over: ignore and overwrite an existing archive at ``out_path`` (needed
        when the study definition changed or the file is unreadable; without it, an
        archive of the same study is resumed).
    retry_failed : bool
        When resuming, evaluate again the runs that failed before (by default a failed
        run is finished, like a successful one, and is not repeated).
    known_paths : iterable, mapping or callable, optional
        Parameter paths to validate against (a mapping also gives the defaults shown
        next to the optimum); default: the vehicle registry's parameter table.
    known_cycles : iterable or callable, optional
        Cycle names to validate against; default: the cycle registry.

    Returns
    -------
    xarray.Dataset
        The archive (also written to ``out_path``); see :mod:`fchv_dae.study.archive`.

    Raises
    ------
    StudyError
        Invalid study, a changed study without ``restart``, an unreadable archive, or
        too few successful runs to fit the model (the runs are archived first).

    Examples
    --------
    >>> import tempfile
    >>> study = Study.from_dict({
    ...     "study": {"name": "demo", "vehicle": "toy", "cycles": ["NEDC"], "baseline": False},
    ...     "variables": {"hcu.p_threshold": {"min": 2000.0, "max": 10000.0}},
    ...     "objective": {"minimize": "h2_consumed_g"},
    ...     "design": {"model": "quadratic", "points": 5}})
    >>> def toy(params, cycle, vehicle):
    ...     return {"h2_consumed_g": 100 + ((params["hcu.p_threshold"] - 6500) / 1000) ** 2}
    >>> ds = run_study(study, tempfile.mkdtemp() + "/demo.nc", evaluate=toy, progress=False,
    ...                known_paths=["hcu.p_threshold"], known_cycles=["NEDC"])
    >>> round(float(ds["optimum"][0]), 3), round(float(ds["objective_confirmed"]), 6)
    (6500.0, 100.0)
    """
    if not isinstance(study, Study):
        study = Study.from_toml(study)
    study.validate()
    defaults = resolve_known_paths(known_paths, study.vehicle)
    study.check(defaults, known_cycles)
    series = tuple(study.archive.timeseries)
    series_step = study.archive.timeseries_step
    if evaluate is None:
        evaluate = simulate_dataset if series else simulate_metrics
    out_path = Path(out_path)
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise StudyError(f"workers: must be an integer >= 1, got {workers!r}")

    if workers > 1 and client is None and scheduler is None:
        try:
            pickle.dumps(evaluate)
        except Exception as exc:
            raise StudyError(
                f"evaluate: {evaluate!r} cannot be pickled ({exc}), so it cannot run in a "
                f"process pool; use a module-level function, or workers=1"
            ) from None

    d = study.design
    o = study.optimizer
    names = study.variable_names
    full_lo = np.array([float(v.min) for v in study.variables])
    full_hi = np.array([float(v.max) for v in study.variables])
    integer = np.array([bool(v.integer) for v in study.variables])
    started = _now()
    state = ArchiveState(
        study=study,
        natural=np.zeros((0, len(names))),
        integer=integer,
        design_method=d.method,
        log_det=math.nan,
        defaults={p: defaults.get(p) for p in names},
        created=started,
        started=started,
    )
    prior_rounds = _resume(state, out_path, restart, retry_failed)
    required = tuple(study.response_metrics)

    def checkpoint() -> None:
        write_archive(build_dataset(state), out_path)

    def on_done(key: TaskKey, record: RunRecord) -> None:
        kind, index, cycle = key
        if kind == "design":
            state.records[(index, cycle)] = record
        elif kind == "baseline":
            state.baseline[cycle] = record
        else:
            state.rounds[index].confirm[cycle] = record
        checkpoint()

    with _dask_client(scheduler, client) as dask_client:
        state.backend = (
            "dask" if dask_client is not None else ("process-pool" if workers > 1 else "serial")
        )

        def execute(tasks: list, desc: str) -> None:
            _execute(tasks, evaluate, study.vehicle, required, on_done, workers, dask_client,
                     progress, f"{study.name}: {desc}", series, series_step)

        for r in range(o.rounds):
            if r == 0:
                lo, hi, centre = full_lo.copy(), full_hi.copy(), None
            else:
                centre = _incumbent(study, state, r - 1)
                if centre is None:
                    break  # no complete run at all: nothing to centre on
                lo, hi = trust_region(study, centre, o.shrink**r)
            design = generate_design(
                _region_variables(study, lo, hi), d.method, d.model, study.n_points,
                d.seed + r, d.levels, d.starts, d.replicates,
            )
            rnd = RoundState(index=r, lo=lo, hi=hi, centre=centre, log_det=design.log_det)
            rnd.rows = [_row_for(state, row, r) for row in design.natural]
            if r == 0:
                state.log_det = design.log_det
            prior_opt, prior_confirm = prior_rounds[r] if r < len(prior_rounds) else (None, {})
            if r < len(state.rounds):
                state.rounds[r] = rnd
            else:
                state.rounds.append(rnd)
            checkpoint()

            tasks: list[tuple[TaskKey, dict[str, float], str]] = []
            if r == 0 and study.baseline:
                for cycle in study.cycle_names:
                    if cycle not in state.baseline:
                        tasks.append((("baseline", -1, cycle), dict(study.fixed), cycle))
            for row in rnd.rows:
                for cycle in study.cycle_names:
                    if (row, cycle) not in state.records:
                        params = {**study.fixed, **_as_params(study, state.natural[row])}
                        tasks.append((("design", row, cycle), params, cycle))
            execute(tasks, "design runs" if o.rounds == 1 else f"round {r + 1} runs")

            # ---- response surfaces on every run inside the round's region
            try:
                rnd.fits = _fit_all(study, state, lo, hi, r)
            except StudyError as exc:
                rnd.fit_error = str(exc)
                if r == 0:
                    state.fits = {}
                    state.fit_error = str(exc)
                    state.stage = "fit-failed"
                    state.finished = _now()
                    checkpoint()
                    raise
                checkpoint()
                break  # a later round that cannot be fitted ends the sequence
            rnd.problem = combine_surfaces(study, rnd.fits)

            # ---- SQP within the region
            rnd.optimum = _optimise(study, state, rnd)
            x_nat = to_natural(rnd.optimum.x, full_lo, full_hi)
            x_nat[integer] = np.round(x_nat[integer])
            rnd.optimum_natural = np.clip(x_nat, lo, hi)
            if prior_opt is not None and np.allclose(prior_opt, rnd.optimum_natural,
                                                     rtol=1e-9, atol=0):
                rnd.confirm = dict(prior_confirm)
            _select(state, len(state.rounds) - 1)
            state.stage = "fitted"
            checkpoint()

            # ---- confirmation
            opt_params = {**study.fixed, **_as_params(study, rnd.optimum_natural)}
            execute(
                [(("confirm", r, c), opt_params, c) for c in study.cycle_names
                 if c not in rnd.confirm],
                "confirmation" if o.rounds == 1 else f"round {r + 1} confirmation",
            )
        # archived rounds beyond the last one done now (it stopped early) are stale
        del state.rounds[_last_done(state) + 1:]
    _select(state, _best_round(study, state))
    state.stage = "complete"
    state.finished = _now()
    ds = build_dataset(state)
    write_archive(ds, out_path)
    return ds


def _as_params(study: Study, row: np.ndarray) -> dict[str, float]:
    out: dict[str, Any] = {}
    for var, value in zip(study.variables, row, strict=True):
        out[var.path] = int(round(float(value))) if var.integer else float(value)
    return out


# --------------------------------------------------------------------------- rounds


def trust_region(study: Study, centre: np.ndarray, fraction: float) -> tuple[np.ndarray,
                                                                              np.ndarray]:
    """The region of a later round: ``fraction`` of the box, centred on ``centre``.

    Each variable's range is ``fraction * (max - min)`` wide and centred on ``centre``,
    moved (not cut) to lie inside ``[min, max]``. An integer variable's region has
    integer ends and spans at least 2 (3 values: a quadratic needs them), or 1 for a
    linear or interaction model.

    Examples
    --------
    >>> from fchv_dae.study.spec import Objective, CycleSpec, Variable
    >>> s = Study("x", "v", (CycleSpec("NEDC"),), (Variable("a", 0.0, 1.0),
    ...           Variable("n", 80, 160, integer=True)), Objective("h2_consumed_g"))
    >>> lo, hi = trust_region(s, np.array([0.9, 117.0]), 0.5)
    >>> lo.tolist(), hi.tolist()
    ([0.5, 97.0], [1.0, 137.0])
    """
    full_lo = np.array([float(v.min) for v in study.variables])
    full_hi = np.array([float(v.max) for v in study.variables])
    half = 0.5 * fraction * (full_hi - full_lo)
    lo = np.asarray(centre, dtype=float) - half
    hi = np.asarray(centre, dtype=float) + half
    min_span = 2.0 if study.design.model == "quadratic" else 1.0
    for i, v in enumerate(study.variables):
        if v.integer:
            lo[i], hi[i] = math.floor(lo[i] + 1e-9), math.ceil(hi[i] - 1e-9)
            while hi[i] - lo[i] < min_span:
                lo[i], hi[i] = lo[i] - 0.5, hi[i] + 0.5
                lo[i], hi[i] = math.floor(lo[i]), math.ceil(hi[i])
        width = hi[i] - lo[i] if v.integer else 2.0 * half[i]
        if width >= full_hi[i] - full_lo[i]:
            lo[i], hi[i] = full_lo[i], full_hi[i]
        elif lo[i] < full_lo[i]:
            lo[i], hi[i] = full_lo[i], full_lo[i] + width
        elif hi[i] > full_hi[i]:
            lo[i], hi[i] = full_hi[i] - width, full_hi[i]
    return lo, hi


def _region_variables(study: Study, lo: np.ndarray, hi: np.ndarray) -> list:
    out = []
    for v, a, b in zip(study.variables, lo, hi, strict=True):
        if v.integer:
            a, b = int(round(a)), int(round(b))
        out.append(dataclasses.replace(v, min=a, max=b))
    return out


def _row_for(state: ArchiveState, point: np.ndarray, round_index: int) -> int:
    """Row of ``point`` in the run table: an existing row at that point, or a new one."""
    key = _point_key(point)
    for r in range(state.natural.shape[0]):
        if _point_key(state.natural[r]) == key:
            if r < len(state.run_round):
                state.run_round[r] = min(state.run_round[r], round_index)
            return r
    state.natural = np.vstack([state.natural, np.asarray(point, dtype=float)[None, :]])
    state.run_round.append(round_index)
    return state.natural.shape[0] - 1


def _measured(study: Study, recs: list[RunRecord | None]) -> tuple[float, float] | None:
    """``(objective, violation)`` of a point simulated on every cycle, else ``None``."""
    if not all(rec is not None and rec.status == "ok" for rec in recs):
        return None
    by_cycle = {c: rec.metrics for c, rec in zip(study.cycle_names, recs, strict=True)}
    try:
        value = study.objective_value(by_cycle)
        margins = study.constraint_margins(by_cycle)
    except KeyError:
        return None
    violation = float(np.max(np.maximum(-margins, 0.0), initial=0.0))
    sense = -1.0 if study.objective.sense == "maximize" else 1.0
    return sense * value, violation


def _incumbent(study: Study, state: ArchiveState, upto: int) -> np.ndarray | None:
    """Best point simulated by rounds <= ``upto``: feasible first, then the best objective.

    Candidates are the design runs and the confirmation runs of the study (the baseline
    is a reference, not a candidate). Ties go to the earlier point.
    """
    best: tuple[tuple[bool, float, float], np.ndarray] | None = None
    rows = np.flatnonzero(_in_region(state, np.full(len(study.variables), -np.inf),
                                     np.full(len(study.variables), np.inf), upto))
    candidates: list[tuple[np.ndarray, list[RunRecord | None]]] = [
        (state.natural[r], [state.records.get((int(r), c)) for c in study.cycle_names])
        for r in rows
    ]
    for rnd in state.rounds[: upto + 1]:
        if rnd.optimum_natural is not None:
            candidates.append(
                (rnd.optimum_natural, [rnd.confirm.get(c) for c in study.cycle_names])
            )
    for point, recs in candidates:
        measured = _measured(study, recs)
        if measured is None:
            continue
        value, violation = measured
        rank = (violation > 0, violation, value)
        if best is None or rank < best[0]:
            best = (rank, np.asarray(point, dtype=float))
    return None if best is None else best[1].copy()


def _best_round(study: Study, state: ArchiveState) -> int:
    """The round whose confirmed optimum is reported: feasible, then best objective."""
    best, best_rank = -1, None
    for rnd in state.rounds:
        if rnd.optimum is None:
            continue
        measured = _measured(study, [rnd.confirm.get(c) for c in study.cycle_names])
        rank = (True, 0.0, math.inf) if measured is None else (
            measured[1] > 0, measured[1], measured[0]
        )
        if best_rank is None or rank < best_rank:
            best, best_rank = rnd.index, rank
    return best


def _last_done(state: ArchiveState) -> int:
    done = [r.index for r in state.rounds if r.rows]
    return max(done) if done else -1


def _select(state: ArchiveState, index: int) -> None:
    """Make round ``index`` the reported one (top-level fits, optimum, confirmation)."""
    state.selected_round = index
    if index < 0:
        return
    rnd = state.rounds[index]
    state.fits, state.fit_error = rnd.fits, ""
    state.problem, state.optimum = rnd.problem, rnd.optimum
    state.optimum_natural, state.confirm = rnd.optimum_natural, rnd.confirm


def _resume(
    state: ArchiveState, out_path: Path, restart: bool, retry_failed: bool = False
) -> list[tuple[np.ndarray | None, dict[str, RunRecord]]]:
    """Load the finished runs of an existing archive into ``state``.

    Every archived run row is kept (with its records unless it failed and
    ``retry_failed``); the rounds' designs then find them by their point. Returns, per
    archived round, its optimum and confirmation runs (reused when the recomputed
    optimum is the same point).
    """
    if restart or not out_path.exists():
        return []
    study = state.study
    try:
        old = load_archive(out_path)
    except StudyError as exc:
        raise StudyError(f"{exc} (or pass restart=True to overwrite it)") from None
    old_json = old.attrs.get("study_json")
    if old_json != study.to_json():
        raise StudyError(
            f"study archive {str(out_path)!r} belongs to a different study definition "
            f"({_changed_tables(old_json, study)} changed); pass restart=True (fchv study "
            f"run --restart) to discard it, or choose another output path"
        )
    points, records, baseline, _, _ = read_records(old)
    run_round, rounds = read_rounds(old)
    state.created = str(old.attrs.get("created") or state.created)
    names = study.variable_names
    state.natural = np.array([[p[n] for n in names] for p in points], dtype=float).reshape(
        len(points), len(names)
    )
    state.run_round = list(run_round)
    for key, rec in records.items():
        if retry_failed and rec.status == "failed":
            continue
        state.records[key] = rec
    keep = (lambda rec: rec.status == "ok") if retry_failed else (lambda rec: True)
    state.baseline.update({c: rec for c, rec in baseline.items() if keep(rec)})
    prior = []
    for r, (x, recs, lo, hi) in enumerate(rounds):
        recs = {c: rec for c, rec in recs.items() if keep(rec)}
        prior.append((x, recs))
        # kept (and written by every checkpoint) until the round is done again
        state.rounds.append(RoundState(index=r, lo=lo, hi=hi, optimum_natural=x,
                                       confirm=dict(recs)))
    return prior


def _changed_tables(old_json: Any, study: Study) -> str:
    import json

    try:
        old = json.loads(old_json)
    except (TypeError, ValueError):
        return "the archive has no study definition"
    new = study.to_dict()
    changed = [k for k in sorted(set(old) | set(new)) if old.get(k) != new.get(k)]
    return ", ".join(f"[{k}]" for k in changed) or "its text"


def _in_region(
    state: ArchiveState, lo: np.ndarray, hi: np.ndarray, upto: int | None = None
) -> np.ndarray:
    """Rows whose point lies in ``[lo, hi]`` (to round-off), added by rounds <= ``upto``.

    (A resumed study holds later rounds' rows already; round ``r`` must not see them, or
    it would not be the same round as in the run that was interrupted.)
    """
    tol = 1e-9 * np.maximum(np.abs(hi - lo), 1e-300)
    nat = state.natural
    inside = np.all((nat >= lo - tol) & (nat <= hi + tol), axis=1)
    if upto is not None:
        rounds = np.zeros(nat.shape[0], dtype=int)
        rounds[: len(state.run_round)] = state.run_round[: nat.shape[0]]
        inside &= rounds <= upto
    return inside


def _fit_all(
    study: Study, state: ArchiveState, lo: np.ndarray | None = None,
    hi: np.ndarray | None = None, upto: int | None = None,
) -> dict[tuple[str, str], ResponseFit]:
    """Fit every response on the successful runs inside ``[lo, hi]`` (default: all) that
    rounds up to ``upto`` added.

    The fits are in coded units of the study's whole box, whatever the region (a
    quadratic stays a quadratic under the affine change of units).
    """
    full_lo = np.array([float(v.min) for v in study.variables])
    full_hi = np.array([float(v.max) for v in study.variables])
    coded = to_coded(state.natural, full_lo, full_hi)
    inside = (
        np.ones(state.natural.shape[0], dtype=bool) if lo is None or hi is None
        else _in_region(state, lo, hi, upto)
    )
    model = PolynomialModel(study.design.model, study.variable_names)
    fits: dict[tuple[str, str], ResponseFit] = {}
    for metric in study.response_metrics:
        for cycle in study.cycle_names:
            rows, ys = [], []
            for r in np.flatnonzero(inside):
                rec = state.records.get((int(r), cycle))
                if rec is not None and rec.status == "ok" and metric in rec.metrics:
                    rows.append(int(r))
                    ys.append(rec.metrics[metric])
            if not rows:
                raise StudyError(
                    f"response {metric}@{cycle}: every run on {cycle} failed; see the "
                    f"messages in the archive (fchv study show) and fix the cause"
                )
            fits[(metric, cycle)] = fit_response(
                coded[rows], np.array(ys), model, f"{metric}@{cycle}"
            )
    return fits


def _optimise(study: Study, state: ArchiveState, rnd: RoundState):  # -> OptimumResult
    full_lo = np.array([float(v.min) for v in study.variables])
    full_hi = np.array([float(v.max) for v in study.variables])
    coded = to_coded(state.natural, full_lo, full_hi)
    inside = _in_region(state, rnd.lo, rnd.hi, rnd.index)
    n = coded.shape[0]
    n_con = len(study.constraints)
    objective = np.full(n, np.nan)
    margins = np.full((n, n_con * len(study.cycles)), np.nan)
    for r in np.flatnonzero(inside):
        recs = [state.records.get((int(r), c)) for c in study.cycle_names]
        if all(rec is not None and rec.status == "ok" for rec in recs):
            by_cycle = {c: rec.metrics for c, rec in zip(study.cycle_names, recs, strict=True)}
            try:
                objective[r] = study.objective_value(by_cycle)
                margins[r] = study.constraint_margins(by_cycle).ravel()
            except KeyError:
                continue
    complete = np.isfinite(objective)
    bounds_coded = np.column_stack([to_coded(rnd.lo, full_lo, full_hi),
                                    to_coded(rnd.hi, full_lo, full_hi)])
    if complete.any():
        sense = -1.0 if study.objective.sense == "maximize" else 1.0
        violation = np.where(complete, np.nanmax(np.maximum(-margins, 0.0), axis=1,
                                                 initial=0.0), np.inf)
        order = np.lexsort((sense * np.where(complete, objective, np.inf), violation > 0))
        order = [r for r in order if complete[r]][: study.optimizer.starts]
        starts = coded[order]
        obj_scale = float(np.nanstd(objective[complete])) or float(
            np.nanmean(np.abs(objective[complete]))
        ) or 1.0
        con_scales = [
            float(np.nanstd(margins[complete, j])) or 1.0 for j in range(margins.shape[1])
        ]
    else:
        starts = bounds_coded.mean(axis=1)[None, :]
        obj_scale, con_scales = 1.0, [1.0] * margins.shape[1]
    discrete = [
        to_coded(np.arange(int(round(a)), int(round(b)) + 1, dtype=float), v.min, v.max)
        if v.integer
        else None
        for v, a, b in zip(study.variables, rnd.lo, rnd.hi, strict=True)
    ]
    assert rnd.problem is not None
    return optimise_surfaces(
        rnd.problem,
        starts,
        discrete=discrete,
        maxiter=study.optimizer.maxiter,
        ftol=study.optimizer.ftol,
        objective_scale=obj_scale,
        constraint_scales=con_scales,
        bounds=[tuple(b) for b in bounds_coded],
    )

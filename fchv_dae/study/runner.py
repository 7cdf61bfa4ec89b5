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
   and confirmed metrics side by side.

The evaluation function is injectable: ``evaluate(params, cycle_name, vehicle) ->
{metric: value}``. The default, :func:`simulate_metrics`, imports fchv_dae's simulator
only when called. It must be picklable (a module-level function) for process pools and
Dask.
"""

from __future__ import annotations

import contextlib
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
    ArchiveState,
    RunRecord,
    build_dataset,
    load_archive,
    read_records,
    write_archive,
)
from fchv_dae.study.doe import PolynomialModel, generate_design, to_coded, to_natural
from fchv_dae.study.optimise import combine_surfaces, optimise_surfaces
from fchv_dae.study.rsm import ResponseFit, fit_response
from fchv_dae.study.spec import Study, resolve_known_paths

__all__ = ["Evaluator", "run_study", "simulate_metrics", "evaluate_run"]

#: ``evaluate(params, cycle_name, vehicle) -> {metric: value}``
Evaluator = Callable[[dict[str, float], str, str], Mapping[str, float]]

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
    import fchv_dae

    result = fchv_dae.simulate(_vehicle_model(vehicle), _drive_cycle(cycle_name), dict(params))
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


def evaluate_run(
    evaluate: Evaluator,
    params: dict[str, float],
    cycle: str,
    vehicle: str,
    required: tuple[str, ...] = (),
) -> RunRecord:
    """Run one evaluation and turn its outcome into a :class:`RunRecord`.

    An exception becomes a ``"failed"`` record with ``"<ErrorType>: <message>"``; so
    does a result that lacks a ``required`` metric or has it non-finite.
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
    try:
        raw = evaluate(dict(params), cycle, vehicle)
        metrics = {}
        for key, value in dict(raw).items():
            try:
                metrics[str(key)] = float(value)
            except (TypeError, ValueError):
                continue
    except Exception as exc:
        return RunRecord("failed", f"{type(exc).__name__}: {exc}", {}, time.perf_counter() - t0)
    elapsed = time.perf_counter() - t0
    for name in required:
        if name not in metrics:
            return RunRecord(
                "failed", f"metric {name!r} missing from the evaluation result", metrics, elapsed
            )
        if not math.isfinite(metrics[name]):
            return RunRecord("failed", f"metric {name!r} is {metrics[name]}", metrics, elapsed)
    return RunRecord("ok", "", metrics, elapsed)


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
) -> None:
    """Evaluate ``tasks`` and call ``on_done`` (in this thread) as each one finishes."""
    if not tasks:
        return
    bar = _progress_bar(len(tasks), progress, desc)
    try:
        for key, record in _results(tasks, evaluate, vehicle, required, workers, client):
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
) -> Iterator[tuple[TaskKey, RunRecord]]:
    if client is not None:
        from distributed import as_completed

        futures = {
            client.submit(
                evaluate_run, evaluate, params, cycle, vehicle, required, pure=False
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
            yield key, evaluate_run(evaluate, params, cycle, vehicle, required)
        return
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    pool = ProcessPoolExecutor(max_workers=workers)
    try:
        futures = {
            pool.submit(evaluate_run, evaluate, params, cycle, vehicle, required): key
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
        ``evaluate(params, cycle_name, vehicle) -> {metric: value}``; default
        :func:`simulate_metrics`. Must be picklable for pools and Dask.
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
    if evaluate is None:
        evaluate = simulate_metrics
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
    design = generate_design(
        study.variables, d.method, d.model, study.n_points, d.seed, d.levels, d.starts,
        d.replicates,
    )
    started = _now()
    state = ArchiveState(
        study=study,
        natural=design.natural.copy(),
        integer=design.integer.copy(),
        design_method=design.method,
        log_det=design.log_det,
        defaults={p: defaults.get(p) for p in study.variable_names},
        created=started,
        started=started,
    )
    prior_optimum = _resume(state, out_path, restart, retry_failed)

    required = tuple(study.response_metrics)
    point_dicts = [_as_params(study, row) for row in state.natural]

    def checkpoint() -> None:
        write_archive(build_dataset(state), out_path)

    def on_done(key: TaskKey, record: RunRecord) -> None:
        kind, run, cycle = key
        if kind == "design":
            state.records[(run, cycle)] = record
        elif kind == "baseline":
            state.baseline[cycle] = record
        else:
            state.confirm[cycle] = record
        checkpoint()

    tasks: list[tuple[TaskKey, dict[str, float], str]] = []
    if study.baseline:
        for cycle in study.cycle_names:
            if cycle not in state.baseline:
                tasks.append((("baseline", -1, cycle), dict(study.fixed), cycle))
    for r, point in enumerate(point_dicts):
        for cycle in study.cycle_names:
            if (r, cycle) not in state.records:
                tasks.append((("design", r, cycle), {**study.fixed, **point}, cycle))

    with _dask_client(scheduler, client) as dask_client:
        state.backend = (
            "dask" if dask_client is not None else ("process-pool" if workers > 1 else "serial")
        )
        checkpoint()
        _execute(tasks, evaluate, study.vehicle, required, on_done, workers, dask_client,
                 progress, f"{study.name}: design runs")

        # ---- response surfaces
        try:
            state.fits = _fit_all(study, state)
        except StudyError as exc:
            state.fits = {}
            state.fit_error = str(exc)
            state.stage = "fit-failed"
            state.finished = _now()
            checkpoint()
            raise
        state.fit_error = ""
        state.problem = combine_surfaces(study, state.fits)
        state.stage = "fitted"

        # ---- SQP
        state.optimum = _optimise(study, state)
        lo = np.array([float(v.min) for v in study.variables])
        hi = np.array([float(v.max) for v in study.variables])
        x_nat = to_natural(state.optimum.x, lo, hi)
        x_nat[state.integer] = np.round(x_nat[state.integer])
        state.optimum_natural = x_nat
        if prior_optimum is None or not np.allclose(prior_optimum, x_nat, rtol=1e-9, atol=0):
            state.confirm = {}
        checkpoint()

        # ---- confirmation
        opt_params = {**study.fixed, **_as_params(study, x_nat)}
        confirm_tasks = [
            (("confirm", -1, c), opt_params, c)
            for c in study.cycle_names
            if c not in state.confirm
        ]
        _execute(confirm_tasks, evaluate, study.vehicle, required, on_done, workers,
                 dask_client, progress, f"{study.name}: confirmation")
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


def _resume(
    state: ArchiveState, out_path: Path, restart: bool, retry_failed: bool = False
) -> np.ndarray | None:
    """Merge the finished runs of an existing archive into ``state``."""
    if restart or not out_path.exists():
        return None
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
    points, records, baseline, confirm, optimum = read_records(old)
    state.created = str(old.attrs.get("created") or state.created)
    names = study.variable_names
    pool: dict[tuple[tuple[float, ...], str], list[RunRecord]] = {}
    for (r, cycle), rec in records.items():
        if retry_failed and rec.status == "failed":
            continue
        key = (_point_key(points[r][n] for n in names), cycle)
        pool.setdefault(key, []).append(rec)
    for r, row in enumerate(state.natural):
        pk = _point_key(row)
        for cycle in study.cycle_names:
            bucket = pool.get((pk, cycle))
            if bucket:
                state.records[(r, cycle)] = bucket.pop(0)
    # finished runs at points the design no longer has: keep them as extra rows
    extra_rows: list[tuple[tuple[float, ...], dict[str, RunRecord]]] = []
    for (pk, cycle), bucket in pool.items():
        for rec in bucket:
            row = next((recs for key, recs in extra_rows if key == pk and cycle not in recs),
                       None)
            if row is None:
                row = {}
                extra_rows.append((pk, row))
            row[cycle] = rec
    for pk, recs in extra_rows:
        r = state.natural.shape[0]
        state.natural = np.vstack([state.natural, np.array(pk, dtype=float)[None, :]])
        for cycle, rec in recs.items():
            state.records[(r, cycle)] = rec
    keep = (lambda rec: rec.status == "ok") if retry_failed else (lambda rec: True)
    state.baseline.update({c: rec for c, rec in baseline.items() if keep(rec)})
    state.confirm.update({c: rec for c, rec in confirm.items() if keep(rec)})
    return optimum


def _changed_tables(old_json: Any, study: Study) -> str:
    import json

    try:
        old = json.loads(old_json)
    except (TypeError, ValueError):
        return "the archive has no study definition"
    new = study.to_dict()
    changed = [k for k in sorted(set(old) | set(new)) if old.get(k) != new.get(k)]
    return ", ".join(f"[{k}]" for k in changed) or "its text"


def _fit_all(study: Study, state: ArchiveState) -> dict[tuple[str, str], ResponseFit]:
    lo = np.array([float(v.min) for v in study.variables])
    hi = np.array([float(v.max) for v in study.variables])
    coded = to_coded(state.natural, lo, hi)
    model = PolynomialModel(study.design.model, study.variable_names)
    n = state.natural.shape[0]
    fits: dict[tuple[str, str], ResponseFit] = {}
    for metric in study.response_metrics:
        for cycle in study.cycle_names:
            rows, ys = [], []
            for r in range(n):
                rec = state.records.get((r, cycle))
                if rec is not None and rec.status == "ok" and metric in rec.metrics:
                    rows.append(r)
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


def _optimise(study: Study, state: ArchiveState):  # -> OptimumResult
    lo = np.array([float(v.min) for v in study.variables])
    hi = np.array([float(v.max) for v in study.variables])
    coded = to_coded(state.natural, lo, hi)
    n = coded.shape[0]
    n_con = len(study.constraints)
    objective = np.full(n, np.nan)
    margins = np.full((n, n_con * len(study.cycles)), np.nan)
    for r in range(n):
        recs = [state.records.get((r, c)) for c in study.cycle_names]
        if all(rec is not None and rec.status == "ok" for rec in recs):
            by_cycle = {c: rec.metrics for c, rec in zip(study.cycle_names, recs, strict=True)}
            try:
                objective[r] = study.objective_value(by_cycle)
                margins[r] = study.constraint_margins(by_cycle).ravel()
            except KeyError:
                continue
    complete = np.isfinite(objective)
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
        starts = np.zeros((1, len(study.variables)))
        obj_scale, con_scales = 1.0, [1.0] * margins.shape[1]
    discrete = [
        to_coded(np.arange(int(v.min), int(v.max) + 1, dtype=float), v.min, v.max)
        if v.integer
        else None
        for v in study.variables
    ]
    assert state.problem is not None
    return optimise_surfaces(
        state.problem,
        starts,
        discrete=discrete,
        maxiter=study.optimizer.maxiter,
        ftol=study.optimizer.ftol,
        objective_scale=obj_scale,
        constraint_scales=con_scales,
    )

"""One executor path: every evaluation goes through a :class:`concurrent.futures.Executor`.

``workers == 1``: in process (futures run on submit); ``workers > 1``: a process pool whose
workers die with their parent (Linux ``PR_SET_PDEATHSIG`` plus a thread that exits when the
parent changes: a ``kill -9`` leaves no worker holding memory or the parent's
stdout/stderr); Dask (the ``dask`` extra): ``Client(scheduler).get_executor()``. Evaluation
errors become ``failed`` records in the worker; anything else a future raises (dead worker,
lost scheduler) is a :class:`StudyError`, as is no evaluation finishing for ``timeout`` s
(default 300 s: ~100 NEDC runs; with every Dask worker gone, tasks would wait forever).
Finished runs are archived and the same command resumes.
"""

from __future__ import annotations

import contextlib
import functools
import numbers
import os
import signal
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ProcessPoolExecutor, wait
from typing import Any

from fchv_dae.errors import StudyError

TIMEOUT = 300.0


@functools.lru_cache(maxsize=8)
def vehicle_model(vehicle: str, controller: str | None) -> Any:
    """The vehicle (cached per process); ``controller`` passed only when given."""
    from fchv_dae import vehicles

    return vehicles.get(vehicle, controller=controller) if controller else vehicles.get(vehicle)


def simulate_metrics(params: dict, cycle: str, vehicle: str, controller: str | None) -> dict:
    """Default evaluator: simulate and return the numeric metrics (``simulate().attrs``).
    The run keeps only the variables the metrics read (``variables=[]``: the same
    metrics, 2 % less time per paper NEDC run than the Dataset of every variable)."""
    import fchv_dae

    ds = fchv_dae.simulate(vehicle_model(vehicle, controller), fchv_dae.cycles.get(cycle), params,
                           variables=[])
    return {k: float(v) for k, v in ds.attrs.items() if isinstance(v, numbers.Real)}


def simulate_metrics_and_gradients(params: dict, cycle: str, vehicle: str,
                                   controller: str | None, wrt: tuple[str, ...] = (),
                                   wanted: tuple[str, ...] = ()) -> dict:
    """The evaluator of a gradient study (``kind = "direct"``, ``gradient = "exact"``):
    the metrics of one run and, for each metric of ``wanted``, its exact derivative with
    respect to each parameter of ``wrt`` (:func:`fchv_dae.sensitivity`) as the metric
    ``d__<metric>__<i>`` (``i``: the parameter's position in ``wrt``)."""
    import fchv_dae

    s = fchv_dae.sensitivity(vehicle_model(vehicle, controller), fchv_dae.cycles.get(cycle),
                             list(wrt), params=params)
    out = {str(m): float(v) for m, v in zip(s.metric.values, s.metric_value.values,
                                            strict=True)}
    d = s.derivative
    for m in wanted:
        for i in range(len(wrt)):
            out[f"d__{m}__{i}"] = float(d.values[i, list(s.metric.values).index(m)])
    return out


def evaluate_one(evaluate: Callable, params: dict, cycle: str, vehicle: str,
                 controller: str | None) -> tuple[str, str, dict, float]:
    """Run one evaluation in a worker: ``(status, message, metrics, elapsed_s)``; an
    evaluator that raises, or returns a value that is no number or a name that is no
    metric name (:func:`~fchv_dae.study.spec.metric_name_ok`), gives a failed run."""
    from fchv_dae.study.spec import metric_name_ok

    t0 = time.perf_counter()
    try:
        with _warnings_named(params, cycle):
            out = {str(k): float(v) for k, v in dict(evaluate(dict(params), cycle, vehicle,
                                                              controller)).items()}
        bad = [k for k in out if not metric_name_ok(k)]
        if bad:
            raise StudyError(f"the evaluator returned {bad[0]!r}, which is not a metric name "
                             f"(an identifier, or energy_<term>_J)")
        return "ok", "", out, time.perf_counter() - t0
    except Exception as exc:
        return "failed", f"{type(exc).__name__}: {exc}"[:500], {}, time.perf_counter() - t0


def run_label(params: dict, cycle: str) -> str:
    """The run a message belongs to: its cycle and design point."""
    def value(v):
        return f"{v:.6g}" if isinstance(v, numbers.Real) else str(v)

    return f"run {cycle} " + (", ".join(f"{k}={value(v)}" for k, v in sorted(params.items()))
                              or "(defaults)")


@contextlib.contextmanager
def _warnings_named(params: dict, cycle: str) -> Iterator[None]:
    """Warnings of one evaluation re-issued with the run they belong to (in a worker,
    several runs' warnings reached the terminal with nothing to tell them apart)."""
    import warnings

    caught: list = []
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            yield
    finally:
        label = run_label(params, cycle)
        for w in caught:
            warnings.warn_explicit(f"{label}: {w.message}", w.category, w.filename, w.lineno)


class InlineExecutor(Executor):
    """Runs each call on submit, in this process (``workers = 1``)."""

    def submit(self, fn, /, *args, **kwargs) -> Future:
        fut: Future = Future()
        fut.set_result(fn(*args, **kwargs))
        return fut


def _watch_parent(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(0.5)
    os._exit(1)


def _worker_init(parent: int) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    with contextlib.suppress(Exception):
        import ctypes

        ctypes.CDLL(None).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    if os.getppid() != parent:
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()


def _start_method() -> Any:
    """``fork`` on Linux, whatever the interpreter's default (Python 3.14 made it
    ``forkserver`` there): a forked worker inherits the study's imports and model, and
    its parent is the study, which :func:`_worker_init` requires (under ``forkserver``
    the parent is the fork server, and every worker exited at once: each evaluation was
    lost). Elsewhere the default (``spawn`` on macOS and Windows: there the parent is the
    study too)."""
    import multiprocessing
    import sys

    return multiprocessing.get_context("fork") if sys.platform.startswith("linux") else None


def _import_what_workers_share() -> None:
    """Import, before the workers are forked, what each would import on its own: xarray
    looks for the duck-array libraries it knows (dask.array when Dask is installed,
    0.46 s) at the first Variable a process creates, which every worker's first run
    and the study's first checkpoint did each; a worker forked after it inherits them
    (paper study with Dask installed, two workers: 11.4 -> 10.7 s, medians of 2
    alternating; without Dask a Variable costs microseconds here)."""
    import numpy as np
    import xarray as xr

    xr.Variable("x", np.zeros(1))


@contextlib.contextmanager
def _dask_quiet() -> Iterator[None]:
    """Dask's own log records (``distributed.*``, ``tornado.*``) dropped while the study's
    client runs, unless the ``fchv_dae`` log is at DEBUG (``-vv``): a lost scheduler made
    ``distributed.client`` print a 37-line traceback before the study's one-line error."""
    import logging

    if logging.getLogger("fchv_dae").isEnabledFor(logging.DEBUG):
        yield
        return
    names = ["distributed", "tornado"] + [n for n in logging.root.manager.loggerDict
                                          if n.startswith(("distributed.", "tornado."))]
    old = {n: logging.getLogger(n).level for n in names}
    for n in names:
        logging.getLogger(n).setLevel(logging.CRITICAL + 1)
    try:
        yield
    finally:
        for n, level in old.items():
            logging.getLogger(n).setLevel(level)


@contextlib.contextmanager
def executor(workers: int = 1, scheduler: str | None = None, client: Any = None
             ) -> Iterator[Executor]:
    """The executor for ``workers`` local processes, a Dask scheduler or client (a
    client passed in keeps its logging; the study's own client logs nothing, see
    :func:`_dask_quiet`)."""
    if client is not None or scheduler:
        with contextlib.ExitStack() as stack:
            try:
                from distributed import Client
                if client is None:
                    stack.enter_context(_dask_quiet())
                own = None if client is not None else Client(scheduler, timeout="30s")
            except ImportError:
                raise StudyError("--scheduler needs Dask, which is not installed: pip install "
                                 "'fchv-dae[dask]'") from None
            except (OSError, TimeoutError) as exc:
                raise StudyError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
            try:
                yield (client or own).get_executor(pure=False)
            finally:
                with contextlib.suppress(Exception):
                    own and own.close(timeout=5)
        return
    if workers <= 1:
        yield InlineExecutor()
        return
    _import_what_workers_share()
    pool = ProcessPoolExecutor(workers, mp_context=_start_method(), initializer=_worker_init,
                               initargs=(os.getpid(),))
    try:
        yield pool
    finally:
        procs = list(getattr(pool, "_processes", {}).values())  # to stop runs in flight now
        pool.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            with contextlib.suppress(Exception):
                p.kill()
                p.join(5)


class Interrupted(BaseException):
    """Ctrl-C or SIGTERM arrived (``args[0]``: the signal); raised between evaluations."""


_STOP: list[int] = []


def _on_signal(signum: int, frame: Any) -> None:
    if _STOP and signum == signal.SIGINT:
        raise KeyboardInterrupt  # a second Ctrl-C: stop at once
    _STOP.append(signum)


@contextlib.contextmanager
def interrupts() -> Iterator[None]:
    """Turn SIGINT/SIGTERM into a flag that :func:`run` checks (a handler that raised
    could land in a finalizer, where Python ignores the exception). A signal that is
    ignored (``SIG_IGN``, inherited, e.g. from ``nohup`` or a shell's background job)
    stays ignored, as in a simulation (:mod:`fchv_dae.core.interrupts`)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _STOP.clear()
    old = {s: signal.signal(s, _on_signal) for s in (signal.SIGINT, signal.SIGTERM)
           if signal.getsignal(s) is not signal.SIG_IGN}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def check_interrupt() -> None:
    """Raise :class:`Interrupted` if a signal arrived (between evaluations, and once
    more at the end of a study)."""
    if _STOP:
        raise Interrupted(_STOP[0])


def run(ex: Executor, tasks: list[tuple[Any, tuple]], on_done: Callable[[Any, tuple], None],
        timeout: float = TIMEOUT) -> None:
    """Submit ``evaluate_one(*args)`` per task; call ``on_done(key, result)`` as each ends."""
    futures: dict[Future, Any] = {}
    pending: set[Future] = set()
    last = time.monotonic()

    def finish(done: set[Future]) -> None:
        for fut in done:
            try:
                result = fut.result()
            except Exception as exc:
                raise StudyError(f"an evaluation was lost ({type(exc).__name__}: {exc}); "
                                 f"a worker died or the scheduler went away; the finished "
                                 f"runs are in the archive, run again to resume") from None
            on_done(futures[fut], result)

    try:
        for key, args in tasks:
            check_interrupt()
            fut = ex.submit(evaluate_one, *args)
            futures[fut] = key
            if fut.done():  # the in-process executor: record each run as it ends
                finish({fut})
            else:
                pending.add(fut)
        while pending:
            done, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
            finish(done)
            check_interrupt()
            if done:
                last = time.monotonic()
            elif time.monotonic() - last > timeout:
                raise StudyError(f"no evaluation finished in {timeout:g} s ({len(pending)} "
                                 f"waiting): the workers or the scheduler are lost; the "
                                 f"finished runs are in the archive, run again to resume")
    finally:
        for fut in pending:
            fut.cancel()

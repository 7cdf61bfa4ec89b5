"""The study-kind protocol and :func:`run_study`.

A kind is one module ``fchv_dae/study/kind_<name>.py`` (``kind = "<name>"``) with
``Options`` (a pydantic model of its own TOML tables), ``planned(study) -> int`` (the
evaluations it expects, for the interrupt message) and ``run(study, ctx)``: the method as
plain sequential code on a :class:`Context`, whose ``evaluate(points, role, round)`` runs
points on every cycle in parallel, skipping those the archive holds (so a rerun resumes;
``defer=True`` submits them with the next call's points),
and whose ``put`` (and ``store.set_attr``) leave results for the report. The schema core, the store
and the report know no kind (the store checks a run's ``role`` against
:data:`~fchv_dae.study.store.ROLES`, the roles the kinds ask for: a new kind's role goes
there). Kinds here: ``rsm`` (Xuan, Kim & Kim 2011), ``sweep``, ``direct``.
"""

from __future__ import annotations

import signal
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from fchv_dae.errors import StudyError, StudyInterrupted
from fchv_dae.study import execute
from fchv_dae.study.records import point_id
from fchv_dae.study.spec import Study, kind_module
from fchv_dae.study.store import COMPLETE, STATUS, UNFINISHED, Store, now


class Context:
    """What a kind sees of a running study."""

    def __init__(self, study: Study, store: Store, ex: Any, evaluate: Any, timeout: float,
                 progress: Any = None, planned: int = 0):
        self.study, self.store, self.ex, self.fn, self.timeout = study, store, ex, evaluate, timeout
        self._deferred: list = []  # tasks submitted with the next evaluate (defer=True)
        # progress(runs done, planned, counts) as each run is archived (resumed ones count)
        self.progress, self.planned = progress, planned
        self.counts = {"ok": 0, "failed": 0, "invalid": 0}
        for r in store.records.values():
            self.counts[r["status"]] = self.counts.get(r["status"], 0) + 1
        if progress is not None:
            progress(len(store.records), max(planned, len(store.records)), dict(self.counts))

    def _check(self, status: str, msg: str, metrics: dict) -> tuple[str, str]:
        return (status, msg) if status != "ok" else self.study.judge(metrics)

    def evaluate(self, points: list[np.ndarray | None], role: str, rnd: int = 0,
                 defer: bool = False, fn=None) -> list[dict[str, dict]] | None:
        """Records ``{cycle: record}`` of each point; runs only what the archive lacks.

        ``defer``: submit the points with the next call's instead of waiting for them
        now (returns None); for a run nothing before that call depends on, such as the
        baseline, which then shares the workers with the first design instead of running
        alone (paper study, two workers: 0.29 s of a 10 s study). ``fn``: the evaluator of these
        points (default the study's)."""
        s, tasks, keys = self.study, [], []
        queued = {t[0][0] for t in self._deferred}
        for p in points:
            keys.append({c: f"{c}@{point_id(p)}" for c in s.cycles})
            x = {} if p is None else dict(zip(s.variable_names, map(float, p), strict=True))
            for c, key in keys[-1].items():
                if key not in self.store.records and key not in queued:
                    queued.add(key)
                    tasks.append(((key, c, x, role, rnd),
                                  (fn or self.fn, s.params(p), c, s.vehicle, s.controller)))
        if defer:
            self._deferred += tasks
            return None
        tasks, self._deferred = self._deferred + tasks, []

        def done(task: tuple, result: tuple) -> None:
            key, cycle, x, role, rnd = task
            status, msg = self._check(result[0], result[1], result[2])
            old = self.store.records.get(key)  # (a failed run retried: counted once)
            if old is not None and self.progress is not None:
                self.counts[old["status"]] -= 1
            self.store.add({"key": key, "status": status, "message": msg, "role": role,
                            "round": rnd, "cycle": cycle, "elapsed_s": result[3], "x": x,
                            "metrics": result[2]})
            if self.progress is not None:
                self.counts[status] = self.counts.get(status, 0) + 1
                n = len(self.store.records)
                self.progress(n, max(self.planned, n), dict(self.counts))

        execute.run(self.ex, tasks, done, self.timeout)
        return [{c: self.store.records[k] for c, k in ks.items()} for ks in keys]

    def flush(self) -> None:
        """Run what :meth:`evaluate` deferred and nothing has run since."""
        if self._deferred:
            self.evaluate([], "", 0)

    def measure(self, recs: dict[str, dict]) -> tuple[float, float] | None:
        """``(objective in minimise sense, worst violation)`` of a point, or ``None``."""
        if any(r["status"] != "ok" for r in recs.values()):
            return None
        obj, margins = self.study.measure({c: r["metrics"] for c, r in recs.items()})
        sign = -1.0 if self.study.sense == "maximize" else 1.0
        return sign * obj, float(np.max(np.maximum(-margins, 0.0), initial=0.0))

    def put(self, name: str, dims: tuple[str, ...], values: Any, units: str, long_name: str,
            coords: dict | None = None) -> None:
        coords = {k: v for k, v in (coords or {}).items() if k in dims}
        self.store.put(name, xr.DataArray(np.asarray(values), dims=dims, coords=coords,
                                          attrs={"units": units, "long_name": long_name}))


def run_study(study: Study | str | Path, out: str | Path, workers: int = 1,
              scheduler: str | None = None, client: Any = None, evaluate: Any = None,
              restart: bool = False, retry_failed: bool = False,
              timeout: float = execute.TIMEOUT, progress: Any = None) -> xr.Dataset:
    """Run or resume a study into the archive ``out``; return the archive's Dataset.

    ``evaluate(params, cycle, vehicle, controller) -> {metric: value}`` replaces the
    simulator (default :func:`~fchv_dae.study.execute.simulate_metrics`; picklable for
    ``workers > 1`` and Dask). Ctrl-C or SIGTERM raise :class:`StudyInterrupted` (exit
    code 130 / 143) after the finished runs are consolidated into the archive.
    ``progress(done, planned, counts)``, if given, is called as each run is archived
    (``counts``: runs ``ok``, ``failed``, ``invalid``; :mod:`fchv_dae.progress`).
    """
    if not isinstance(study, Study):
        study = Study.from_toml(study)
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= 256:
        raise StudyError(f"--workers: must be an integer from 1 to 256, got {workers!r}")
    t = study.check()
    var_attrs = {v.path: {"units": t[v.path]["unit"], "long_name": t[v.path]["description"],
                          "valid_min": v.min, "valid_max": v.max, "integer": int(v.integer)}
                 for v in study.variables}
    kind, store = kind_module(study.kind), None
    planned, finished = kind.planned(study), False
    try:
        with execute.interrupts(), Store(out, study, var_attrs, restart,
                                         retry_failed) as store:
            was = store.attrs.get(STATUS)
            # every checkpoint says so until the study finishes (Ctrl-C, SIGTERM, kill -9)
            store.attrs[STATUS] = UNFINISHED
            with execute.executor(workers, scheduler, client) as ex:
                ctx = Context(study, store, ex, evaluate or execute.simulate_metrics, timeout,
                              progress, planned)
                kind.run(study, ctx)
                ctx.flush()
            finished = True
            if store.dirty or was != COMPLETE:
                store.set_attr(STATUS, COMPLETE)
                store.set_attr("finished", now())
            else:  # resumed with nothing to do: the archive is left as it is
                store.attrs[STATUS] = was
            ds = store.dataset()
        execute.check_interrupt()  # a signal in the last phase: said, not lost
        return ds
    except (KeyboardInterrupt, execute.Interrupted) as exc:
        n = 0 if store is None else len(store.records)
        code = 128 + (exc.args[0] if isinstance(exc, execute.Interrupted) else signal.SIGINT)
        if finished:
            what = (f"interrupted as the study finished: its {n} runs and results are in "
                    f"the archive (nothing to resume)")
        elif n >= planned:
            what = (f"interrupted after all {n} runs, before the study's results were "
                    f"complete; run the same command to finish them (no run is repeated)")
        else:
            what = f"interrupted after {n} of {planned} runs; run the same command to resume"
        raise StudyInterrupted(what, code) from None

"""``kind = "direct"``: scipy's SLSQP straight on the simulator.

To check a surrogate's optimum: no surface, every function value is a simulation on
every cycle. SLSQP's gradients are, by default (``gradient = "exact"``), the exact
derivatives of the objective and the constraints through the run's events
(:func:`fchv_dae.sensitivity`, one run per point and cycle; the metrics are linear
in the objective and constraints, so their derivatives are the metrics' own). With
``gradient = "finite"``, or an evaluator of the caller's (which gives no derivatives),
they are forward differences of ``step`` (coded units, i.e. a fraction of half each
range), simulated as one parallel batch with the point itself: ``k + 1`` runs per point.
The objective is divided by its magnitude at the start. Continuous variables only (fix
an integer one in ``[fixed]``). A failed or invalid run ends the study with its message.
The objective at each iterate is the round history. ``[optimizer]``: method (slsqp),
maxiter, ftol, gradient (exact, finite), step (finite differences; default 0.02;
choice: 1 % of each range, well above the simulator's noise), start (``{ path = value
}``, default the box centre).

Measured (studies/direct_nedc_check.toml: two thresholds on NEDC, 8 iterates, 2
workers, this 2-core machine, two runs each): exact gradients 10 runs (one per iterate,
the baseline, the confirmation) to 35.4007 g at (0.2579, 7.420 m/s) in 19.0-20.3 s;
finite differences 28 runs to 35.4001 g at (0.2565, 7.390 m/s) in 4.9-5.3 s. The
same optimum (0.002 %) in 2.8x fewer runs, but 3.8x the wall time: a run with its
sensitivities costs ~10 runs (the replay, :mod:`fchv_dae.core.solver.sensitivity`,
is Python per interval; benchmarks/bench_sensitivity.py), and one point per iterate
leaves the second worker idle where the differences' three runs share both.
"""

from __future__ import annotations

import functools
from typing import Literal

import numpy as np
from pydantic import Field, ValidationInfo, model_validator
from scipy.optimize import minimize

from fchv_dae.errors import StudyError
from fchv_dae.study import doe, execute
from fchv_dae.study.kinds import Context, point_id
from fchv_dae.study.spec import Model, Study
from fchv_dae.study.store import metric_units


class Optimizer(Model):
    method: Literal["slsqp"] = "slsqp"
    maxiter: int = Field(20, ge=1, le=1000)
    ftol: float = Field(1e-4, gt=0.0)
    gradient: Literal["exact", "finite"] = "exact"
    step: float = Field(0.02, gt=0.0, le=0.5)
    start: dict[str, float] = {}


class Options(Model):
    optimizer: Optimizer = Optimizer()

    @model_validator(mode="after")
    def _check(self, info: ValidationInfo) -> Options:
        vs = (info.context or {}).get("variables", {})
        if any(v.integer for v in vs.values()):
            raise ValueError("direct needs continuous variables: fix integer ones in [fixed] "
                             "or use kind = \"rsm\"")
        if any(p not in vs or not vs[p].min <= x <= vs[p].max for p, x in
               self.optimizer.start.items()):
            raise ValueError("optimizer.start: a name is not a variable or a value is outside "
                             "its range")
        return self


def planned(study: Study) -> int:
    k, o = len(study.variables), study.options.optimizer
    per = 1 if o.gradient == "exact" else k + 1
    return (o.maxiter * per + 1 + int(study.baseline)) * len(study.cycles)


def _metrics_of(recs: dict[str, dict]) -> dict[str, dict]:
    """The metrics of a point's records by cycle; a failed or invalid run ends the study."""
    bad = [r for r in recs.values() if r["status"] != "ok"]
    if bad:
        raise StudyError(f"direct: the run {bad[0]['key']} is {bad[0]['status']} "
                         f"({bad[0]['message']}); narrow the box or move the start")
    return {c: r["metrics"] for c, r in recs.items()}


def _wanted(study: Study) -> tuple[str, ...]:
    """The metrics the objective and the constraints read."""
    names = set(study.objective.metrics)
    for _, m in study.constraints:
        names.update(m.metrics)
    return tuple(sorted(names))


def run(study: Study, ctx: Context) -> None:
    o = study.options.optimizer
    flo, fhi = study.bounds
    k, sign = len(flo), -1.0 if study.sense == "maximize" else 1.0
    if study.baseline:
        ctx.evaluate([None], "baseline", 0, defer=True)
    start = np.array([o.start.get(v.path, 0.5 * (v.min + v.max)) for v in study.variables])
    it, history, cache = [0], [], {}
    exact = o.gradient == "exact" and ctx.fn is execute.simulate_metrics
    half = (np.asarray(fhi, float) - np.asarray(flo, float)) / 2  # dx/dz
    if exact:
        wanted = _wanted(study)
        exact_fn = functools.partial(execute.simulate_metrics_and_gradients,
                                     wrt=tuple(study.variable_names), wanted=wanted)

    def values(z: np.ndarray) -> tuple:
        z = np.clip(z, -1.0, 1.0)
        if point_id(z) in cache:
            return cache[point_id(z)]
        if exact:
            return _exact(z)
        steps = [np.eye(k)[i] * (o.step if z[i] + o.step <= 1 else -o.step) for i in range(k)]
        pts, vals = [z] + [z + s for s in steps], []
        for recs in ctx.evaluate([doe.to_natural(p, flo, fhi) for p in pts], "direct", it[0]):
            f, g = study.measure(_metrics_of(recs))
            vals.append((sign * f, g.ravel()))
        f0, g0 = vals[0]
        df = np.array([(v[0] - f0) / s.sum() for v, s in zip(vals[1:], steps, strict=True)])
        dg = np.array([(v[1] - g0) / s.sum() for v, s in zip(vals[1:], steps, strict=True)])
        cache[point_id(z)] = (f0, g0, df, dg.reshape(k, -1).T)
        return cache[point_id(z)]

    def _exact(z: np.ndarray) -> tuple:
        by = _metrics_of(ctx.evaluate([doe.to_natural(z, flo, fhi)], "direct", it[0],
                                      fn=exact_fn)[0])
        f0, g0 = study.measure(by)
        df, dg = np.zeros(k), []
        for i in range(k):  # (linear in the metrics: the moved metrics give the slope)
            moved = {c: {**m, **{w: m[w] + m[f"d__{w}__{i}"] for w in wanted}}
                     for c, m in by.items()}
            fi, gi = study.measure(moved)
            df[i] = sign * (fi - f0) * half[i]
            dg.append((gi.ravel() - g0.ravel()) * half[i])
        cache[point_id(z)] = (sign * f0, g0.ravel(), df, np.array(dg).reshape(k, -1).T)
        return cache[point_id(z)]

    z0 = doe.to_coded(start, flo, fhi)
    scale = abs(values(z0)[0]) or 1.0
    cons = [{"type": "ineq", "fun": lambda z, j=j: values(z)[1][j],
             "jac": lambda z, j=j: values(z)[3][j]} for j in range(values(z0)[1].size)]

    def step_done(z: np.ndarray, *_: object) -> None:
        history.append(sign * values(z)[0])
        it[0] += 1

    res = minimize(lambda z: values(z)[0] / scale, z0, method="SLSQP",
                   jac=lambda z: values(z)[2] / scale, bounds=[(-1.0, 1.0)] * k,
                   constraints=cons, callback=step_done,
                   options={"maxiter": o.maxiter, "ftol": o.ftol})
    x = doe.to_natural(np.clip(res.x, -1.0, 1.0), flo, fhi)
    ctx.evaluate([x], "confirm", it[0])
    ctx.put("confirmed", ("rounds",), history or [sign * values(res.x)[0]],
            metric_units(study.objective.metrics[0]), "objective simulated at each iterate")
    ctx.store.set_attr("optimum", point_id(x))
    ctx.store.set_attr("optimizer_message", str(res.message))

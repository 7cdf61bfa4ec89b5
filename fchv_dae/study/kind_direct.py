"""``kind = "direct"``: scipy's SLSQP (or COBYLA) straight on the simulator.

To check a surrogate's optimum: no surface, every function value is a simulation on
every cycle. SLSQP's gradients are forward differences of ``step`` (coded units, i.e. a
fraction of half each range), simulated as one parallel batch with the point itself. The
objective is divided by its magnitude at the start. Continuous variables only (fix an
integer one in ``[fixed]``). A failed or invalid run ends the study with its message.
The objective at each iterate is the round history. Table::

    [optimizer]
    method = "slsqp"      # or "cobyla" (no gradients)
    maxiter = 20
    ftol = 1e-4
    step = 0.02           # choice: 1 % of each range, well above the simulator's noise
    start = { "hcu.v_threshold" = 5.0 }   # default: the centre of the box
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field, ValidationInfo, model_validator
from scipy.optimize import minimize

from fchv_dae.errors import StudyError
from fchv_dae.study import doe
from fchv_dae.study.kinds import Context, point_id
from fchv_dae.study.spec import Model, Study
from fchv_dae.study.store import metric_units


class Optimizer(Model):
    method: Literal["slsqp", "cobyla"] = "slsqp"
    maxiter: int = Field(20, ge=1, le=1000)
    ftol: float = Field(1e-4, gt=0.0)
    step: float = Field(0.02, gt=0.0, le=0.5)
    start: dict[str, float] = {}


class Options(Model):
    optimizer: Optimizer = Optimizer()

    @model_validator(mode="after")
    def _check(self, info: ValidationInfo) -> Options:
        variables = (info.context or {}).get("variables", {})
        for p, v in variables.items():
            if v.integer:
                raise ValueError(f"variable {p!r} is an integer; direct needs continuous "
                                 f"variables: fix it in [fixed] or use kind = \"rsm\"")
        for p, x in self.optimizer.start.items():
            if p not in variables or not variables[p].min <= x <= variables[p].max:
                raise ValueError(f"optimizer.start: {p!r} is not a variable or is outside "
                                 f"its range")
        return self


def planned(study: Study) -> int:
    k, o = len(study.variables), study.options.optimizer
    per = 1 if o.method == "cobyla" else k + 1
    return (o.maxiter * per + 1 + int(study.baseline)) * len(study.cycles)


def run(study: Study, ctx: Context) -> None:
    o = study.options.optimizer
    flo, fhi = study.bounds
    k, sign = len(flo), -1.0 if study.sense == "maximize" else 1.0
    if study.baseline:
        ctx.evaluate([None], "baseline", 0)
    start = np.array([o.start.get(v.path, 0.5 * (v.min + v.max)) for v in study.variables])
    it, history, cache = [0], [], {}

    def values(z: np.ndarray) -> tuple:
        z = np.clip(z, -1.0, 1.0)
        if point_id(z) in cache:
            return cache[point_id(z)]
        steps = [] if o.method == "cobyla" else [
            np.eye(k)[i] * (o.step if z[i] + o.step <= 1.0 else -o.step) for i in range(k)]
        pts = [z] + [z + s for s in steps]
        vals = []
        for recs in ctx.evaluate([doe.to_natural(p, flo, fhi) for p in pts], "direct", it[0]):
            bad = [r for r in recs.values() if r["status"] != "ok"]
            if bad:
                raise StudyError(f"direct: the run {bad[0]['key']} is {bad[0]['status']} "
                                 f"({bad[0]['message']}); narrow the box or move the start")
            f, g = study.measure({c: r["metrics"] for c, r in recs.items()})
            vals.append((sign * f, g.ravel()))
        f0, g0 = vals[0]
        df = np.array([(v[0] - f0) / s.sum() for v, s in zip(vals[1:], steps, strict=True)])
        dg = np.array([(v[1] - g0) / s.sum() for v, s in zip(vals[1:], steps, strict=True)])
        cache[point_id(z)] = (f0, g0, df, dg.reshape(k, -1).T if steps else None)
        return cache[point_id(z)]

    z0 = doe.to_coded(start, flo, fhi)
    scale = abs(values(z0)[0]) or 1.0
    n_con = values(z0)[1].size
    cons = [{"type": "ineq", "fun": lambda z, j=j: values(z)[1][j],
             **({"jac": lambda z, j=j: values(z)[3][j]} if o.method == "slsqp" else {})}
            for j in range(n_con)]

    def step_done(z: np.ndarray, *_: object) -> None:
        history.append(sign * values(z)[0])
        it[0] += 1

    res = minimize(lambda z: values(z)[0] / scale, z0, method=o.method.upper(),
                   jac=(lambda z: values(z)[2] / scale) if o.method == "slsqp" else None,
                   bounds=[(-1.0, 1.0)] * k, constraints=cons, callback=step_done,
                   options={"maxiter": o.maxiter} | ({"ftol": o.ftol} if o.method == "slsqp"
                                                     else {"tol": o.ftol}))
    x = doe.to_natural(np.clip(res.x, -1.0, 1.0), flo, fhi)
    ctx.evaluate([x], "confirm", it[0])
    ctx.put("confirmed", ("rounds",), history or [sign * values(res.x)[0]],
            metric_units(study.objective.metrics[0]), "objective simulated at each iterate")
    ctx.set_attr("optimum", point_id(x))
    ctx.set_attr("optimizer_message", str(res.message))

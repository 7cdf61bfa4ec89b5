"""``kind = "rsm"``: D-optimal design, quadratic response surfaces and SQP in rounds.

The method of Xuan, Kim & Kim (2011). Round 0: a design over the whole box (seed
``design.seed``), the baseline (vehicle defaults, ``[fixed]`` applied), a response surface
per metric of the objective and constraints and per cycle (``ok`` runs only), multi-start
SQP on them (starts: the best design points; integer variables by floor/ceil of the
relaxed optimum) and a confirmation run at the optimum. Round ``r > 0`` (``rounds``): a
new design (seed ``+ r``) in ``shrink**r`` of the box centred on the best point simulated
so far (feasible first; design or confirmation), moved inside the box; its surfaces are
fitted (in the coded units of the whole box) to the design runs of rounds ``<= r`` inside
that region and SQP stays in it. A point simulated before is not simulated again. The
reported optimum is the round whose confirmation meets the constraints best, then has the
best objective. Tables: ``[design]`` (method d-optimal | full-factorial | latin-hypercube,
model linear | interaction | quadratic, points (default twice the terms), seed, levels,
starts, replicates) and ``[optimizer]`` (rounds, shrink, starts, maxiter, ftol).
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field, ValidationInfo, model_validator

from fchv_dae.errors import StudyError
from fchv_dae.study import doe
from fchv_dae.study.kinds import Context, point_id
from fchv_dae.study.optimise import fit, sqp_minimize
from fchv_dae.study.spec import Model, Study
from fchv_dae.study.store import metric_units


class Design(Model):
    method: Literal["d-optimal", "full-factorial", "latin-hypercube"] = "d-optimal"
    model: Literal["linear", "interaction", "quadratic"] = "quadratic"
    points: int | None = Field(None, ge=2, le=10_000)
    seed: int = Field(0, ge=0)
    levels: int = Field(5, ge=2, le=101)
    starts: int = Field(10, ge=1, le=1000)
    replicates: bool = False


class Optimizer(Model):
    method: Literal["sqp", "slsqp"] = "sqp"
    starts: int = Field(5, ge=1, le=100)
    maxiter: int = Field(200, ge=1, le=100_000)
    ftol: float = Field(1e-10, gt=0.0)
    rounds: int = Field(1, ge=1, le=20)
    shrink: float = Field(0.5, gt=0.0, lt=1.0)


class Options(Model):
    design: Design = Design()
    optimizer: Optimizer = Optimizer()

    @model_validator(mode="after")
    def _fits(self, info: ValidationInfo) -> Options:
        variables = list((info.context or {}).get("variables", {}).values())
        d, p = self.design, doe.n_terms(self.design.model, len(variables))
        n, grid = n_points(self, variables), doe.grid_size(variables, d.levels)
        if n < p:
            raise ValueError(f"design.points: {n} points cannot fit the {p} terms of the "
                             f"{d.model} model; set points >= {p} (about {2 * p} is good)")
        if d.method != "latin-hypercube" and (grid > doe.MAX_CANDIDATES or (
                d.method == "d-optimal" and not d.replicates and n > grid)):
            raise ValueError(f"design.levels: {grid} grid points for {n} design points (at "
                             f"most {doe.MAX_CANDIDATES}); change levels or points")
        if d.model == "quadratic" and d.method != "latin-hypercube" and any(
                doe.levels(v, d.levels).size < 3 for v in variables):
            raise ValueError("design.levels: a quadratic needs >= 3 levels per variable")
        return self


def n_points(o: Options, variables: list) -> int:
    """The design's points: ``design.points``, by default twice the model's terms, at
    most the level grid of a d-optimal design without replicates when that grid holds
    the terms (one variable, quadratic: 5 levels for the default 6 points gave
    "5 grid points for 6 design points")."""
    d = o.design
    grid = doe.grid_size(variables, d.levels)
    if d.method == "full-factorial":
        return grid
    if d.points:
        return d.points
    p = doe.n_terms(d.model, len(variables))
    if d.method == "d-optimal" and not d.replicates and p <= grid < 2 * p:
        return grid
    return 2 * p


def planned(study: Study) -> int:
    o = study.options
    n = n_points(o, study.variables) * o.optimizer.rounds + o.optimizer.rounds
    return (n + int(study.baseline)) * len(study.cycles)


def trust_region(study: Study, centre: np.ndarray, fraction: float) -> tuple[np.ndarray,
                                                                              np.ndarray]:
    """``fraction`` of the box centred on ``centre``, moved (not cut) inside the box;
    integer variables get integer ends spanning at least 2 (1 for a non-quadratic)."""
    flo, fhi = study.bounds
    half = 0.5 * fraction * (fhi - flo)
    lo, hi = centre - half, centre + half
    span = 2.0 if study.options.design.model == "quadratic" else 1.0
    for i, v in enumerate(study.variables):
        if v.integer:
            lo[i], hi[i] = math.floor(lo[i] + 1e-9), math.ceil(hi[i] - 1e-9)
            while hi[i] - lo[i] < span:
                lo[i], hi[i] = math.floor(lo[i] - 0.5), math.ceil(hi[i] + 0.5)
        width = hi[i] - lo[i] if v.integer else 2.0 * half[i]
        if width >= fhi[i] - flo[i]:
            lo[i], hi[i] = flo[i], fhi[i]
        elif lo[i] < flo[i]:
            lo[i], hi[i] = flo[i], flo[i] + width
        elif hi[i] > fhi[i]:
            lo[i], hi[i] = fhi[i] - width, fhi[i]
    return lo, hi


def _rank(ctx: Context, recs: dict) -> tuple:
    m = ctx.measure(recs)
    return (True, math.inf, math.inf) if m is None else (m[1] > 0, m[1], m[0])


def run(study: Study, ctx: Context) -> None:
    d, o = study.options.design, study.options.optimizer
    flo, fhi = study.bounds
    model = doe.PolynomialModel(d.model, study.variable_names)
    responses = [(m, c) for m in study.responses for c in study.cycles]
    if study.baseline:
        ctx.evaluate([None], "baseline", 0, defer=True)
    rows: list = []  # (round, point) of every design point, once; confirms: (point, recs)
    confirms: list = []
    history: dict = {n: [] for n in ("obj", "con", "lo", "hi", "opt", "pred", "conf", "r2",
                                     "r2p", "n")}
    for r in range(o.rounds):
        lo, hi = flo.copy(), fhi.copy()
        if r > 0:
            cands = [(p, recs) for _, p, recs in _design(ctx, rows, r - 1)] + confirms
            best = min(cands, key=lambda c: _rank(ctx, c[1]))  # ties: the earlier point
            if ctx.measure(best[1]) is None:
                break
            lo, hi = trust_region(study, best[0].astype(float), o.shrink ** r)
        inside, coded = _design_round(study, ctx, rows, r, lo, hi)
        try:
            fits = _fits(model, responses, inside, coded)
        except StudyError:
            if r == 0:
                ctx.store.consolidate()
                raise
            break  # a later round that cannot be fitted ends the sequence
        _optimum_round(study, ctx, model, responses, fits, inside, coded, lo, hi, r,
                       confirms, history)
        ctx.store.consolidate()
    _results(study, ctx, model, responses, history, confirms)


def _design_round(study: Study, ctx: Context, rows: list, r: int, lo, hi):
    """Round ``r``'s design in the region ``lo``-``hi`` (new points added to ``rows``)
    run; the design points of every round so far inside the region, with their records,
    and their coded coordinates."""
    d = study.options.design
    flo, fhi = study.bounds
    region = [v.model_copy(update={"min": a, "max": b})
              for v, a, b in zip(study.variables, lo, hi, strict=True)]
    pts = doe.generate(region, d.method, d.model, n_points(study.options, region),
                       d.seed + r, d.levels, d.starts, d.replicates)
    seen = {point_id(p) for _, p in rows}
    rows += [(r, p) for p in pts if point_id(p) not in seen]
    ctx.evaluate(list(pts), "design", r)
    tol = 1e-9 * np.maximum(hi - lo, 1e-300)
    inside = [(p, recs) for _, p, recs in _design(ctx, rows, r)
              if np.all((p >= lo - tol) & (p <= hi + tol))]
    coded = doe.to_coded(np.array([p for p, _ in inside]).reshape(-1, len(study.variables)),
                         flo, fhi)
    return inside, coded


def _fits(model, responses, inside, coded) -> dict:
    """A surface per response and cycle on the valid runs; StudyError where none is."""
    fits = {}
    for m, c in responses:
        use = [i for i, (_, recs) in enumerate(inside) if recs[c]["status"] == "ok"]
        if not use:
            raise StudyError(f"response {m}@{c}: no valid run; see `fchv study show`")
        fits[m, c] = fit(coded[use], [inside[i][1][c]["metrics"][m] for i in use],
                         model, f"{m}@{c}")
    return fits


def _optimum_round(study: Study, ctx: Context, model, responses, fits, inside, coded, lo,
                   hi, r: int, confirms: list, history: dict) -> None:
    """SQP on the round's surfaces from its best runs, the optimum confirmed by a run;
    the round's surfaces, region, optimum, prediction and fits added to ``history``."""
    o = study.options.optimizer
    flo, fhi = study.bounds
    integer = np.array([v.integer for v in study.variables])
    # ---- the objective and constraint surfaces (linear in the term vector)
    one = np.eye(model.n_terms)[0]

    def surface(e, c):
        return e.const * one + sum(a * fits[mm, c].coef for mm, a in e.coefs)

    obj = sum(w * surface(study.objective, c) for c, w in study.weights.items())
    con = np.array([surface(mg, c) for _, mg in study.constraints for c in study.cycles]
                   ).reshape(-1, model.n_terms)
    sign = -1.0 if study.sense == "maximize" else 1.0
    order, s_obj, s_con = _starts_and_scales(study, ctx, inside, con.shape[0])
    c_obj, c_con = sign * obj / abs(s_obj), con / s_con[:, None]
    bounds = np.column_stack([doe.to_coded(lo, flo, fhi), doe.to_coded(hi, flo, fhi)])
    res = sqp_minimize(
        lambda x: float(model.matrix(x)[0] @ c_obj),
        coded[order] if order else bounds.mean(axis=1)[None, :], [tuple(b) for b in bounds],
        [lambda x, row=row: float(model.matrix(x)[0] @ row) for row in c_con],
        grad=lambda x: model.jacobian(x).T @ c_obj,
        constraint_grads=[lambda x, row=row: model.jacobian(x).T @ row for row in c_con],
        discrete=[doe.to_coded(np.arange(round(a), round(b) + 1.0), v.min, v.max)
                  if v.integer else None for v, a, b in zip(study.variables, lo, hi,
                                                             strict=True)],
        maxiter=o.maxiter, ftol=o.ftol)
    x = doe.to_natural(res.x, flo, fhi)
    x[integer] = np.round(x[integer])
    x = np.clip(x, lo, hi)
    recs = ctx.evaluate([x], "confirm", r)[0]
    confirms.append((x, recs))
    got = ctx.measure(recs)
    confirmed = math.nan if got is None else sign * got[0]
    row = (obj, con, bounds[:, 0], bounds[:, 1], doe.to_coded(x, flo, fhi),
           float(model.matrix(res.x)[0] @ obj), confirmed,
           *([getattr(fits[rc], a) for rc in responses] for a in ("r2", "r2_pred", "n")))
    for key, val in zip(history, row, strict=True):
        history[key].append(val)


def _starts_and_scales(study: Study, ctx: Context, inside, n_con: int):
    """SQP starts (the best complete runs, feasible first) and the objective's and the
    margins' scales (their spread over the complete runs; 1 where there is none)."""
    meas = [ctx.measure(recs) for _, recs in inside]
    ok = [i for i, mm in enumerate(meas) if mm is not None]
    got = [study.measure({c: rr["metrics"] for c, rr in inside[i][1].items()}) for i in ok]
    vals, marg = np.array([g[0] for g in got]), np.array([g[1].ravel() for g in got])
    order = sorted(ok, key=lambda i: (meas[i][1] > 0, meas[i][0]))[: study.options.optimizer.starts]
    s_obj = (float(np.std(vals)) or float(np.mean(np.abs(vals))) or 1.0) if ok else 1.0
    s_con = np.array([(float(np.std(marg[:, j])) or 1.0) if ok else 1.0
                      for j in range(n_con)])
    return order, s_obj, s_con


def _design(ctx: Context, rows: list, upto: int) -> list:
    mine = [t for t in rows if t[0] <= upto]
    return [(*t, rec) for t, rec in zip(mine, ctx.evaluate([p for _, p in mine], "design",
                                                             upto), strict=True)]


def _results(study: Study, ctx: Context, model, responses, h, confirms) -> None:
    best = min(range(len(confirms)), key=lambda i: _rank(ctx, confirms[i][1]))
    u = metric_units(study.objective.metrics[0])
    co = {"variable": study.variable_names, "term": model.term_names,
          "constraint": [f"{n}@{c}" for n, _ in study.constraints for c in study.cycles],
          "response": [f"{m}@{c}" for m, c in responses]}
    put = ctx.put
    put("surface_powers", ("term", "variable"), model.powers, "1",
        "exponent of each coded variable in each term", co)
    put("objective_coef", ("rounds", "term"), h["obj"], u, "fitted objective surface", co)
    put("constraint_coef", ("rounds", "constraint", "term"),
        np.array(h["con"]).reshape(len(h["obj"]), len(co["constraint"]), model.n_terms), "1",
        "fitted constraint margins (>= 0 holds), in the units of each expression", co)
    for key, name, long in (("lo", "region_min", "trust region lower end"),
                            ("hi", "region_max", "trust region upper end"),
                            ("opt", "optimum_coded", "optimum")):
        put(name, ("rounds", "variable"), h[key], "1", f"{long}, coded units", co)
    put("predicted", ("rounds",), h["pred"], u, "objective predicted by the surfaces")
    put("confirmed", ("rounds",), h["conf"], u, "objective simulated at the optimum")
    for key, name in (("r2", "fit_r2"), ("r2p", "fit_r2_pred"), ("n", "fit_n")):
        put(name, ("rounds", "response"), h[key], "1", name.replace("_", " "), co)
    ctx.store.set_attr("optimum", point_id(confirms[best][0]))
    ctx.store.set_attr("selected_round", best)

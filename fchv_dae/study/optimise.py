"""SQP on response surfaces, with integer variables.

:func:`sqp_minimize` is a multi-start wrapper of scipy's SLSQP (sequential least-squares
quadratic programming) for ``min f(x)`` subject to ``g_j(x) >= 0`` and a box. Variables
that may only take discrete values (integer design variables, expressed in coded units)
are first relaxed to continuous; at the relaxed optimum every floor/ceil combination of
the discrete variables is then tried, the continuous variables being re-optimised with
the discrete ones fixed, and the best feasible combination wins.

:func:`combine_surfaces` and :func:`optimise_surfaces` turn the fitted responses of a
study (one fit per metric and cycle) into that problem: the objective is the
weight-averaged objective expression over the cycles and every constraint holds on every
cycle. All surfaces share one polynomial model, so both are linear in the term vector
``f(x)`` and each is stored as a coefficient vector over the terms.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from scipy.optimize import minimize

from fchv_dae.errors import StudyError
from fchv_dae.study.doe import PolynomialModel

if TYPE_CHECKING:  # pragma: no cover - typing only
    from fchv_dae.study.rsm import ResponseFit
    from fchv_dae.study.spec import Study

__all__ = [
    "OptimumResult",
    "SurfaceProblem",
    "sqp_minimize",
    "combine_surfaces",
    "optimise_surfaces",
]

Func = Callable[[np.ndarray], float]
Grad = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class OptimumResult:
    """Result of :func:`sqp_minimize`.

    Attributes
    ----------
    x : numpy.ndarray
        Best point (discrete variables at allowed values).
    fun : float
        Objective at ``x``.
    margins : numpy.ndarray
        Constraint values ``g_j(x)`` (``>= 0`` is feasible).
    feasible : bool
        All margins ``>= -feas_tol``.
    success : bool
        The SQP run that produced ``x`` reported convergence.
    message : str
        What happened (SQP message, rounding summary).
    relaxed_x : numpy.ndarray
        Continuous optimum before the discrete variables were rounded.
    n_starts : int
        Number of SQP starts.
    """

    x: np.ndarray
    fun: float
    margins: np.ndarray
    feasible: bool
    success: bool
    message: str
    relaxed_x: np.ndarray
    n_starts: int


def _run_slsqp(
    fun: Func,
    grad: Grad | None,
    constraints: Sequence[Func],
    constraint_grads: Sequence[Grad] | None,
    x0: np.ndarray,
    bounds: np.ndarray,
    free: np.ndarray,
    maxiter: int,
    ftol: float,
) -> tuple[np.ndarray, bool, str]:
    """SLSQP over the ``free`` coordinates; the others stay at ``x0``."""
    x0 = np.clip(np.asarray(x0, dtype=float), bounds[:, 0], bounds[:, 1])
    if not free.any():
        return x0, True, "all variables fixed"

    def full(z: np.ndarray) -> np.ndarray:
        x = x0.copy()
        x[free] = z
        return x

    def f(z: np.ndarray) -> float:
        return float(fun(full(z)))

    jac = None
    if grad is not None:

        def jac(z: np.ndarray) -> np.ndarray:
            return np.asarray(grad(full(z)), dtype=float)[free]

    cons = []
    for j, g in enumerate(constraints):
        entry: dict = {"type": "ineq", "fun": (lambda z, g=g: float(g(full(z))))}
        if constraint_grads is not None:
            dg = constraint_grads[j]
            entry["jac"] = lambda z, dg=dg: np.asarray(dg(full(z)), dtype=float)[free]
        cons.append(entry)
    res = minimize(
        f,
        x0[free],
        jac=jac,
        method="SLSQP",
        bounds=[tuple(b) for b in bounds[free]],
        constraints=cons,
        options={"maxiter": int(maxiter), "ftol": float(ftol)},
    )
    x = full(np.clip(res.x, bounds[free, 0], bounds[free, 1]))
    return x, bool(res.success), str(res.message)


def _neighbour_values(value: float, allowed: np.ndarray) -> list[float]:
    allowed = np.sort(np.asarray(allowed, dtype=float))
    eps = 1e-9 * max(1.0, float(np.max(np.abs(allowed))))
    below = allowed[allowed <= value + eps]
    above = allowed[allowed >= value - eps]
    out = []
    if below.size:
        out.append(float(below[-1]))
    if above.size and (not out or abs(float(above[0]) - out[0]) > eps):
        out.append(float(above[0]))
    return out


def sqp_minimize(
    fun: Func,
    starts: np.ndarray,
    bounds: Sequence[tuple[float, float]],
    constraints: Sequence[Func] = (),
    grad: Grad | None = None,
    constraint_grads: Sequence[Grad] | None = None,
    discrete: Sequence[np.ndarray | None] | None = None,
    maxiter: int = 200,
    ftol: float = 1e-10,
    feas_tol: float = 1e-7,
) -> OptimumResult:
    """Minimise ``fun`` subject to ``g(x) >= 0`` for each ``g`` in ``constraints``.

    Parameters
    ----------
    fun : callable
        Objective ``f(x) -> float``.
    starts : numpy.ndarray
        Start points (``m x k``); each is clipped into the box.
    bounds : sequence of (float, float)
        Box ``lo <= x <= hi``.
    constraints : sequence of callable
        Inequalities ``g(x) >= 0``.
    grad, constraint_grads : callable, optional
        Gradients (finite differences otherwise).
    discrete : sequence of (array or None), optional
        Allowed values of each variable (``None``: continuous).
    maxiter, ftol : int, float
        SLSQP options.
    feas_tol : float
        A margin ``>= -feas_tol`` counts as satisfied.

    Returns
    -------
    OptimumResult

    Examples
    --------
    >>> res = sqp_minimize(lambda x: (x[0] - 1) ** 2 + (x[1] - 2) ** 2,
    ...                    np.array([[0.0, 0.0]]), [(-5, 5), (-5, 5)],
    ...                    constraints=[lambda x: 2 - x[0] - x[1]])
    >>> np.round(res.x, 6).tolist(), res.feasible
    ([0.5, 1.5], True)
    >>> res = sqp_minimize(lambda x: (x[0] - 1.3) ** 2, np.array([[0.0]]), [(0, 3)],
    ...                    discrete=[np.arange(4.0)])
    >>> res.x.tolist()
    [1.0]
    """
    bounds_arr = np.asarray(bounds, dtype=float).reshape(-1, 2)
    k = bounds_arr.shape[0]
    starts = np.atleast_2d(np.asarray(starts, dtype=float))
    if starts.shape[1] != k:
        raise StudyError(f"optimizer: start points have {starts.shape[1]} columns, need {k}")
    if discrete is None:
        discrete = [None] * k
    discrete_mask = np.array([d is not None for d in discrete])
    constraints = list(constraints)

    def margins(x: np.ndarray) -> np.ndarray:
        return np.array([float(g(x)) for g in constraints])

    def rank(x: np.ndarray) -> tuple[float, float]:
        m = margins(x)
        violation = float(max(0.0, -m.min())) if m.size else 0.0
        return (violation if violation > feas_tol else 0.0, float(fun(x)))

    all_free = np.ones(k, dtype=bool)
    relaxed: list[tuple[tuple[float, float], np.ndarray, bool, str]] = []
    for x0 in starts:
        x, ok, msg = _run_slsqp(
            fun, grad, constraints, constraint_grads, x0, bounds_arr, all_free, maxiter, ftol
        )
        relaxed.append((rank(x), x, ok, msg))
    relaxed.sort(key=lambda item: item[0])
    _, x_rel, ok_rel, msg_rel = relaxed[0]

    best_x, best_ok, best_msg = x_rel, ok_rel, f"SLSQP: {msg_rel}"
    if discrete_mask.any():
        options = [
            _neighbour_values(x_rel[i], discrete[i]) if discrete_mask[i] else [None]
            for i in range(k)
        ]
        tried = []
        for combo in itertools.product(*options):
            x0 = x_rel.copy()
            for i, value in enumerate(combo):
                if value is not None:
                    x0[i] = value
            x, ok, msg = _run_slsqp(
                fun, grad, constraints, constraint_grads, x0, bounds_arr, ~discrete_mask,
                maxiter, ftol,
            )
            tried.append((rank(x), x, ok, msg))
            # the start itself competes: with the discrete variables fixed, a constraint
            # active to round-off (margin -1e-17) that only they move has a zero gradient,
            # and SLSQP can then wander off the optimum while "restoring" it
            x0 = np.clip(x0, bounds_arr[:, 0], bounds_arr[:, 1])
            tried.append((rank(x0), x0, ok_rel, "the relaxed optimum, rounded"))
        tried.sort(key=lambda item: item[0])
        _, best_x, best_ok, msg = tried[0]
        best_msg = (
            f"SLSQP (relaxed): {msg_rel}; {len(tried)} floor/ceil combinations of the "
            f"discrete variables checked, best: {msg}"
        )
    m = margins(best_x)
    feasible = bool(m.size == 0 or m.min() >= -feas_tol)
    if not feasible:
        best_msg += "; no point satisfies the constraints (least violation returned)"
    return OptimumResult(
        x=best_x,
        fun=float(fun(best_x)),
        margins=m,
        feasible=feasible,
        success=best_ok,
        message=best_msg,
        relaxed_x=x_rel,
        n_starts=int(starts.shape[0]),
    )


@dataclass(frozen=True)
class SurfaceProblem:
    """The study's optimisation problem on its response surfaces.

    Attributes
    ----------
    model : PolynomialModel
        Shared model (coded variables).
    objective_coef : numpy.ndarray
        Objective in its own sense (``p`` values): ``J(x) = objective_coef @ f(x)``.
    sense : {"minimize", "maximize"}
    constraint_coef : numpy.ndarray
        ``(n_constraints * n_cycles) x p``: margin ``g(x) = row @ f(x) >= 0``.
    constraint_labels : list of (int, str)
        ``(constraint index, cycle)`` of each row.
    """

    model: PolynomialModel
    objective_coef: np.ndarray
    sense: str
    constraint_coef: np.ndarray
    constraint_labels: list[tuple[int, str]] = field(default_factory=list)

    def objective(self, x_coded: np.ndarray) -> float:
        """Predicted objective (in its own sense) at one coded point."""
        return float(self.model.matrix(x_coded)[0] @ self.objective_coef)

    def margins(self, x_coded: np.ndarray) -> np.ndarray:
        """Predicted constraint margins at one coded point."""
        return self.constraint_coef @ self.model.matrix(x_coded)[0]


def combine_surfaces(study: Study, fits: Mapping[tuple[str, str], ResponseFit]) -> SurfaceProblem:
    """Build the objective and constraint surfaces from per-(metric, cycle) fits.

    Parameters
    ----------
    study : Study
        Gives the objective, constraints and cycle weights.
    fits : mapping
        ``{(metric, cycle): ResponseFit}`` for every metric of
        :attr:`Study.response_metrics` and every cycle.

    Returns
    -------
    SurfaceProblem
    """
    any_fit = next(iter(fits.values()))
    model = any_fit.model
    p = model.n_terms
    intercept = np.zeros(p)
    intercept[0] = 1.0  # the first term is the constant

    def coef_of(expr, cycle: str) -> np.ndarray:
        vec = expr.const * intercept
        for metric, a in expr.coefs:
            key = (metric, cycle)
            if key not in fits:
                raise StudyError(f"no response surface for metric {metric!r} on cycle {cycle!r}")
            vec = vec + a * fits[key].coef
        return vec

    obj = np.zeros(p)
    for cycle, w in study.weights.items():
        obj = obj + w * coef_of(study.objective.linear, cycle)
    rows, labels = [], []
    for j, con in enumerate(study.constraints):
        for cycle in study.cycle_names:
            rows.append(coef_of(con.margin, cycle))
            labels.append((j, cycle))
    con_coef = np.array(rows, dtype=float).reshape(len(rows), p)
    return SurfaceProblem(model, obj, study.objective.sense, con_coef, labels)


def optimise_surfaces(
    problem: SurfaceProblem,
    starts: np.ndarray,
    discrete: Sequence[np.ndarray | None] | None = None,
    maxiter: int = 200,
    ftol: float = 1e-10,
    objective_scale: float = 1.0,
    constraint_scales: Sequence[float] | None = None,
    bounds: Sequence[tuple[float, float]] | None = None,
) -> OptimumResult:
    """Optimise a :class:`SurfaceProblem` over the coded box ``[-1, 1]^k``.

    ``bounds`` (coded units) replaces that box by a smaller one, e.g. the trust region
    of a later round of sequential response-surface optimisation.

    The objective and each constraint are divided by a typical magnitude
    (``objective_scale``, ``constraint_scales``, e.g. their spread over the design) so
    that SLSQP sees quantities of order one; the result reports unscaled values, the
    objective in its own sense (a maximised objective is reported as is).

    Examples
    --------
    >>> m = PolynomialModel("quadratic", ["x", "y"])   # 1, x, y, xy, x^2, y^2
    >>> obj = np.array([5.0, -2.0, -4.0, 0.0, 1.0, 1.0]) # (x-1)^2 + (y-2)^2
    >>> con = np.array([[2.0, -1.0, -1.0, 0.0, 0.0, 0.0]])  # 2 - x - y >= 0
    >>> prob = SurfaceProblem(m, obj, "minimize", con, [(0, "c")])
    >>> res = optimise_surfaces(prob, np.zeros((1, 2)))
    >>> np.round(res.x, 6).tolist()   # y is capped by the box at 1
    [1.0, 1.0]
    """
    model = problem.model
    k = len(model.names)
    sign = -1.0 if problem.sense == "maximize" else 1.0
    s_obj = objective_scale if objective_scale and math.isfinite(objective_scale) else 1.0
    n_con = problem.constraint_coef.shape[0]
    if constraint_scales is None:
        constraint_scales = [1.0] * n_con
    s_con = np.array(
        [s if s and math.isfinite(s) and s > 0 else 1.0 for s in constraint_scales], dtype=float
    )
    c_obj = sign * problem.objective_coef / abs(s_obj)
    c_con = problem.constraint_coef / s_con[:, None] if n_con else problem.constraint_coef

    def fun(x: np.ndarray) -> float:
        return float(model.matrix(x)[0] @ c_obj)

    def grad(x: np.ndarray) -> np.ndarray:
        return model.jacobian(x).T @ c_obj

    cons = [lambda x, row=row: float(model.matrix(x)[0] @ row) for row in c_con]
    cgrads = [lambda x, row=row: model.jacobian(x).T @ row for row in c_con]
    res = sqp_minimize(
        fun,
        starts,
        [(-1.0, 1.0)] * k if bounds is None else bounds,
        constraints=cons,
        grad=grad,
        constraint_grads=cgrads,
        discrete=discrete,
        maxiter=maxiter,
        ftol=ftol,
    )
    margins = problem.margins(res.x) if n_con else np.zeros(0)
    return OptimumResult(
        x=res.x,
        fun=problem.objective(res.x),
        margins=margins,
        feasible=res.feasible,
        success=res.success,
        message=res.message,
        relaxed_x=res.relaxed_x,
        n_starts=res.n_starts,
    )

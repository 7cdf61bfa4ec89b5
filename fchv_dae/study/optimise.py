"""Response surfaces (least squares in coded units) and multi-start SLSQP.

``R^2 = 1 - SSE/SST``; the hat-matrix diagonal ``h_ii`` (from a thin QR, ``sum_j Q_ij^2``)
gives the leave-one-out residuals ``e_i / (1 - h_ii)`` without refitting, hence
``PRESS``, the leave-one-out RMSE ``sqrt(PRESS/n)`` and the predicted
``R^2 = 1 - PRESS/SST`` (``nan`` for a constant response; PRESS ``inf`` when a run has
``h_ii = 1``).

:func:`sqp_minimize` minimises ``f(x)`` subject to ``g_j(x) >= 0`` in a box with scipy's
SLSQP from several starts. Variables restricted to discrete values are first relaxed;
at the relaxed optimum every floor/ceil combination of them is tried (the continuous
variables re-optimised with them fixed, and the rounded point itself competing) and the
best feasible combination wins.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from fchv_dae.errors import StudyError
from fchv_dae.study.doe import PolynomialModel

Func = Callable[[np.ndarray], float]


@dataclass(frozen=True)
class Fit:
    """A fitted surface: ``coef`` per term of ``model``, on ``n`` runs."""

    name: str
    model: PolynomialModel
    coef: np.ndarray
    n: int
    r2: float
    r2_pred: float
    rmse_loo: float

    def predict(self, x_coded: np.ndarray) -> np.ndarray:
        return self.model.matrix(x_coded) @ self.coef


def fit(x_coded: np.ndarray, y: np.ndarray, model: PolynomialModel, name: str = "y") -> Fit:
    """Least-squares fit of ``y`` on the terms of ``model``.

    >>> m = PolynomialModel("quadratic", ["x"])
    >>> x = np.array([[-1.0], [0.0], [0.5], [1.0]])
    >>> f = fit(x, 3 + 2 * x[:, 0] - x[:, 0] ** 2, m)
    >>> np.round(f.coef, 12).tolist(), round(f.r2, 12)
    ([3.0, 2.0, -1.0], 1.0)
    """
    X = model.matrix(x_coded)
    y = np.asarray(y, dtype=float).ravel()
    n, p = X.shape
    if n < p:
        raise StudyError(f"response {name}: only {n} usable runs for the {p} model terms; "
                         f"add design points (design.points) or fix the failed runs")
    Q, R = np.linalg.qr(X, mode="reduced")
    diag = np.abs(np.diag(R))
    if diag.min() <= 1e-10 * max(diag.max(), 1.0):
        raise StudyError(f"response {name}: the {n} usable runs cannot separate the {p} "
                         f"model terms (too many failed or invalid runs, or too few levels)")
    coef = np.linalg.solve(R, Q.T @ y)
    resid = y - X @ coef
    h = np.clip(np.einsum("ij,ij->i", Q, Q), 0.0, 1.0)
    sse, sst = float(resid @ resid), float(np.sum((y - y.mean()) ** 2))
    tiny = 1e-12 * max(float(y @ y), 1e-300)
    press = math.inf if np.any(1.0 - h <= 1e-10) else float(np.sum((resid / (1 - h)) ** 2))
    return Fit(name, model, coef, n,
               r2=(1.0 if sse <= tiny else 0.0) if sst <= tiny else 1.0 - sse / sst,
               r2_pred=1.0 - press / sst if sst > tiny and math.isfinite(press) else math.nan,
               rmse_loo=math.sqrt(press / n))


@dataclass(frozen=True)
class Optimum:
    x: np.ndarray
    fun: float
    margins: np.ndarray
    feasible: bool
    message: str


def _slsqp(fun, grad, cons, cgrads, x0, bounds, free, maxiter, ftol):
    x0 = np.clip(np.asarray(x0, dtype=float), bounds[:, 0], bounds[:, 1])
    if not free.any():
        return x0, "all variables fixed"

    def full(z):
        x = x0.copy()
        x[free] = z
        return x

    constraints = [{"type": "ineq", "fun": lambda z, g=g: float(g(full(z))),
                    **({"jac": lambda z, d=d: np.asarray(d(full(z)))[free]} if d else {})}
                   for g, d in zip(cons, cgrads, strict=True)]
    res = minimize(lambda z: float(fun(full(z))), x0[free], method="SLSQP",
                   jac=(lambda z: np.asarray(grad(full(z)))[free]) if grad else None,
                   bounds=[tuple(b) for b in bounds[free]], constraints=constraints,
                   options={"maxiter": int(maxiter), "ftol": float(ftol)})
    return full(np.clip(res.x, bounds[free, 0], bounds[free, 1])), str(res.message)


def _neighbours(value: float, allowed: np.ndarray) -> list[float]:
    allowed = np.sort(np.asarray(allowed, dtype=float))
    eps = 1e-9 * max(1.0, float(np.max(np.abs(allowed))))
    below, above = allowed[allowed <= value + eps], allowed[allowed >= value - eps]
    out = [float(below[-1])] if below.size else []
    if above.size and (not out or abs(float(above[0]) - out[0]) > eps):
        out.append(float(above[0]))
    return out


def sqp_minimize(fun: Func, starts: np.ndarray, bounds: Sequence[tuple[float, float]],
                 constraints: Sequence[Func] = (), grad=None, constraint_grads=None,
                 discrete: Sequence[np.ndarray | None] | None = None, maxiter: int = 200,
                 ftol: float = 1e-10, feas_tol: float = 1e-7) -> Optimum:
    """Minimise ``fun`` subject to ``g(x) >= 0`` for ``g`` in ``constraints``.

    >>> sqp_minimize(lambda x: (x[0] - 1.3) ** 2, np.zeros((1, 1)), [(0, 3)],
    ...              discrete=[np.arange(4.0)]).x.tolist()
    [1.0]
    """
    b = np.asarray(bounds, dtype=float).reshape(-1, 2)
    k = b.shape[0]
    cons = list(constraints)
    cgrads = list(constraint_grads) if constraint_grads else [None] * len(cons)
    discrete = list(discrete) if discrete is not None else [None] * k
    mask = np.array([d is not None for d in discrete])

    def margins(x):
        return np.array([float(g(x)) for g in cons])

    def rank(x):
        m = margins(x)
        v = float(max(0.0, -m.min())) if m.size else 0.0
        return (v if v > feas_tol else 0.0, float(fun(x)))

    tried = []
    for x0 in np.atleast_2d(starts):
        x, msg = _slsqp(fun, grad, cons, cgrads, x0, b, np.ones(k, bool), maxiter, ftol)
        tried.append((rank(x), x, msg))
    tried.sort(key=lambda t: t[0])
    best, message = tried[0][1], f"SLSQP: {tried[0][2]}"
    if mask.any():
        relaxed, combos = best, []
        options = [_neighbours(relaxed[i], discrete[i]) if mask[i] else [None] for i in range(k)]
        for combo in itertools.product(*options):
            x0 = relaxed.copy()
            for i, value in enumerate(combo):
                if value is not None:
                    x0[i] = value
            x, msg = _slsqp(fun, grad, cons, cgrads, x0, b, ~mask, maxiter, ftol)
            combos.append((rank(x), x, msg))
            # the rounded point competes too: a constraint active to round-off that only
            # the fixed variables move has a zero gradient and SLSQP may wander off
            x0 = np.clip(x0, b[:, 0], b[:, 1])
            combos.append((rank(x0), x0, "the relaxed optimum, rounded"))
        combos.sort(key=lambda t: t[0])
        best = combos[0][1]
        message += f"; {len(combos)} roundings of the integer variables tried: {combos[0][2]}"
    m = margins(best)
    feasible = bool(m.size == 0 or m.min() >= -feas_tol)
    return Optimum(best, float(fun(best)), m, feasible,
                   message + ("" if feasible else "; no feasible point (least violation)"))

"""Multi-start SLSQP with integer variables.

:func:`sqp_minimize` minimises ``f(x)`` subject to ``g_j(x) >= 0`` in a box with scipy's
SLSQP from several starts. Variables restricted to discrete values are first relaxed;
at the relaxed optimum every floor/ceil combination of them is tried (the continuous
variables re-optimised with them fixed, and the rounded point itself competing) and the
best feasible combination wins.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

Func = Callable[[np.ndarray], float]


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

    >>> r = sqp_minimize(lambda x: (x[0] - 1) ** 2 + (x[1] - 2) ** 2, np.zeros((1, 2)),
    ...                  [(-5, 5), (-5, 5)], constraints=[lambda x: 2 - x[0] - x[1]])
    >>> np.round(r.x, 6).tolist(), r.feasible
    ([0.5, 1.5], True)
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

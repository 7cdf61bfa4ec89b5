"""Design of experiments: coded variables, polynomial models and point selection.

Designs work in *coded* units, each variable spanning ``[-1, 1]``:
``coded = (natural - centre) / half_range``. Models in ``k`` variables: ``linear``
(``1, x_i``), ``interaction`` (plus ``x_i x_j``), ``quadratic`` (plus ``x_i^2``,
``(k+1)(k+2)/2`` terms); each term is a row of exponents (:attr:`PolynomialModel.powers`),
so an archived surface is rebuilt from its exponent table.

D-optimal designs are chosen from the level grid by Fedorov exchange (Fedorov 1972;
Atkinson, Donev & Tobias 2007, ch. 12): from a random design, the swap of a design point
for a candidate that raises ``det(X'X)`` most is made until none raises it by more than a
relative 1e-9, with the determinant ratio of every swap at once,
``(1 + d(x_j))(1 - d(x_i)) + d(x_i, x_j)^2``, ``d(a, b) = f(a)' M^-1 f(b)``; the best of
several random starts is kept. pyDOE3's ``doe_optimal`` was not used: it never lets a
candidate enter twice (8 runs of a first-order model in 2 factors: ``det X'X`` 288 on a
3x3 grid instead of 512), has no seed and rebuilds the model matrix per trial swap
(seconds instead of milliseconds for the paper's design). Its maximin LHS is used.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from fchv_dae.errors import StudyError

MODELS = ("linear", "interaction", "quadratic")
#: Largest candidate grid (or full factorial) accepted.
MAX_CANDIDATES = 200_000


def n_terms(model: str, k: int) -> int:
    """Terms of a model in ``k`` variables. ``n_terms("quadratic", 4) == 15``."""
    return {"linear": 1 + k, "interaction": 1 + k + k * (k - 1) // 2,
            "quadratic": (k + 1) * (k + 2) // 2}[model]


class PolynomialModel:
    """A polynomial in coded variables; term order: 1, linear, interactions, squares.

    >>> m = PolynomialModel("quadratic", ["a", "b"])
    >>> m.term_names, m.matrix(np.array([[0.5, -1.0]])).tolist()
    (['1', 'a', 'b', 'a*b', 'a^2', 'b^2'], [[1.0, 0.5, -1.0, -0.5, 0.25, 1.0]])
    """

    def __init__(self, model: str, names: Sequence[str], powers: np.ndarray | None = None):
        k = len(names)
        self.names = list(names)
        if powers is None:
            eye = np.eye(k, dtype=int)
            rows = [np.zeros(k, dtype=int), *eye]
            if model in ("interaction", "quadratic"):
                rows += [eye[i] + eye[j] for i, j in itertools.combinations(range(k), 2)]
            if model == "quadratic":
                rows += [2 * e for e in eye]
            powers = np.array(rows, dtype=int)
        self.powers = np.asarray(powers, dtype=int).reshape(-1, k)
        self.term_names = ["*".join(n if e == 1 else f"{n}^{e}" for n, e in zip(names, row,
                                    strict=True) if e) or "1" for row in self.powers]

    @property
    def n_terms(self) -> int:
        return int(self.powers.shape[0])

    def matrix(self, x: np.ndarray) -> np.ndarray:
        """Model matrix (``n x n_terms``) of coded points (``n x k``)."""
        x = np.atleast_2d(np.asarray(x, dtype=float))
        return np.prod(x[:, None, :] ** self.powers[None, :, :], axis=2)

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        """``d f(x) / d x`` (``n_terms x k``) at one point."""
        x = np.asarray(x, dtype=float).ravel()
        jac = np.zeros((self.n_terms, x.size))
        for i in range(x.size):
            p = self.powers.copy()
            e = p[:, i].copy()
            p[:, i] = np.maximum(e - 1, 0)
            jac[:, i] = e * np.prod(x[None, :] ** p, axis=1)
        return jac


def to_coded(x: Any, lo: Any, hi: Any) -> np.ndarray:
    return (np.asarray(x, float) - 0.5 * np.add(lo, hi, dtype=float)) / (0.5 * np.subtract(
        hi, lo, dtype=float))


def to_natural(x: Any, lo: Any, hi: Any) -> np.ndarray:
    return 0.5 * np.add(lo, hi, dtype=float) + np.asarray(x, float) * 0.5 * np.subtract(
        hi, lo, dtype=float)


def levels(var: Any, n: int) -> np.ndarray:
    """``n`` (or ``var.levels``) equally spaced values, rounded (and unique) for integers."""
    values = np.linspace(float(var.min), float(var.max), int(var.levels or n))
    return np.unique(np.round(values)) if var.integer else values


def grid_size(variables: Sequence[Any], n: int) -> int:
    return math.prod(levels(v, n).size for v in variables)


def candidate_grid(variables: Sequence[Any], n: int) -> np.ndarray:
    """The full level grid in coded units (``N x k``)."""
    if grid_size(variables, n) > MAX_CANDIDATES:
        raise StudyError(f"design.levels: the level grid has more than {MAX_CANDIDATES} "
                         f"points; lower design.levels or use method = \"latin-hypercube\"")
    per = [to_coded(levels(v, n), v.min, v.max) for v in variables]
    return np.array(list(itertools.product(*per)), dtype=float).reshape(-1, len(per))


def log_det(x_coded: np.ndarray, model: PolynomialModel) -> float:
    """``log det(X'X)`` of a design, ``-inf`` when (numerically) singular."""
    X = model.matrix(x_coded)
    sign, ld = np.linalg.slogdet(X.T @ X)
    s = np.linalg.svd(X, compute_uv=False)
    return float(ld) if sign > 0 and s[-1] > 1e-10 * max(s[0], 1.0) else -math.inf


def d_optimal(cand: np.ndarray, n: int, model: PolynomialModel, seed: int = 0,
              starts: int = 10, replicates: bool = False, max_iter: int = 1000) -> np.ndarray:
    """Sorted indices of ``n`` rows of ``cand`` maximising ``det(X'X)`` (Fedorov exchange).

    >>> m = PolynomialModel("quadratic", ["x"])
    >>> cand = np.linspace(-1, 1, 5)[:, None]
    >>> cand[d_optimal(cand, 3, m, seed=1), 0].tolist()
    [-1.0, 0.0, 1.0]
    """
    F = model.matrix(cand)
    N, p = F.shape
    if n < p or (not replicates and n > N) or np.linalg.matrix_rank(F) < p:
        raise StudyError(f"design: {n} points from {N} candidates cannot estimate the {p} "
                         f"model terms; set design.points >= {p} and enough design.levels")
    rng = np.random.default_rng(seed)
    best, best_ld = None, -math.inf
    for _ in range(max(1, starts)):
        idx = rng.integers(0, N, size=n) if replicates else rng.choice(N, size=n, replace=False)
        for _ in range(max_iter):
            A = np.linalg.inv(F[idx].T @ F[idx] + 1e-8 * n * np.eye(p))
            FA = F @ A
            d = np.einsum("ij,ij->i", FA, F)
            ratio = (1.0 + d)[None, :] * (1.0 - d[idx])[:, None] + (FA[idx] @ F.T) ** 2
            if not replicates:
                ratio[:, idx] = -np.inf
            i, j = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
            if not ratio[i, j] > 1.0 + 1e-9:
                break
            idx[i] = j
        ld = log_det(cand[idx], model)
        if best is None or ld > best_ld + 1e-12:
            best, best_ld = idx.copy(), ld
    return np.sort(best)


def generate(variables: Sequence[Any], method: str, model: str, points: int | None,
             seed: int = 0, n_levels: int = 5, starts: int = 10,
             replicates: bool = False) -> np.ndarray:
    """Design points in natural units (``n x k``; integer variables rounded).

    ``method``: ``d-optimal`` (on the level grid, for ``model``), ``full-factorial`` (the
    level grid) or ``latin-hypercube`` (maximin, pyDOE3)."""
    lo = np.array([float(v.min) for v in variables])
    hi = np.array([float(v.max) for v in variables])
    if method == "latin-hypercube":
        from pyDOE3 import lhs

        coded = 2.0 * lhs(len(variables), samples=points, criterion="maximin", iterations=20,
                          seed=seed) - 1.0
    else:
        coded = candidate_grid(variables, n_levels)
        if method == "d-optimal":
            poly = PolynomialModel(model, [str(i) for i in range(len(variables))])
            coded = coded[d_optimal(coded, int(points), poly, seed, starts, replicates)]
    natural = to_natural(coded, lo, hi)
    integer = np.array([bool(v.integer) for v in variables])
    natural[:, integer] = np.clip(np.round(natural[:, integer]), lo[integer], hi[integer])
    return natural

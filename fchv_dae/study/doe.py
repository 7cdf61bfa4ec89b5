"""Design of experiments: coded variables, polynomial models and point selection.

Every design works in *coded* units, where each variable spans ``[-1, 1]``::

    coded = (natural - centre) / half_range,   centre = (min + max) / 2,
                                               half_range = (max - min) / 2

Three polynomial models are offered (``k`` variables):

``linear``
    ``1, x_i`` -- ``1 + k`` terms.
``interaction``
    ``linear`` plus every two-factor product ``x_i x_j`` -- ``1 + k + k(k-1)/2`` terms.
``quadratic``
    ``interaction`` plus every square ``x_i^2`` -- ``(k + 1)(k + 2)/2`` terms.

Each term is a monomial stored as a row of exponents (:attr:`PolynomialModel.powers`),
which makes the model matrix, its derivative and an archived surface trivial to rebuild.

D-optimal designs are chosen from a candidate grid by the Fedorov exchange algorithm
(Fedorov 1972; Atkinson, Donev & Tobias 2007, ch. 12): starting from a random design,
the one swap of a design point for a candidate point that raises ``det(X'X)`` most is
made, until no swap raises it by more than a relative ``1e-9``; several random starts
are made and the design with the largest ``log det(X'X)`` is kept. The determinant ratio
of every possible swap is evaluated at once with the update formula

``det(M') / det(M) = (1 + d(x_j)) (1 - d(x_i)) + d(x_i, x_j)^2``

with ``d(a, b) = f(a)' M^{-1} f(b)`` and ``d(a) = d(a, a)``.

pyDOE3's ``doe_optimal`` module was examined and not used: its exchange algorithms
never let a candidate enter the design twice, so whenever the D-optimal exact design
replicates a point (for example 8 runs of a first-order model in two factors: every
corner twice, ``det X'X = 512``) it returns a worse design (``det X'X = 288`` on a 3x3
grid) and it fails with an ``IndexError`` when more points than candidates are asked
for; it also has no interaction-only model, no random starts or seed, starts from a
greedy build whose first ``p`` picks are ties broken by candidate order, and rebuilds
the full model matrix for every trial swap (seconds instead of milliseconds for a
30-run, 4-factor quadratic design). Its ``lhs`` (Latin hypercube) is used.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from fchv_dae.errors import StudyError

if TYPE_CHECKING:  # pragma: no cover - typing only
    from fchv_dae.study.spec import Variable

__all__ = [
    "MODEL_KINDS",
    "DESIGN_METHODS",
    "MAX_CANDIDATES",
    "PolynomialModel",
    "Design",
    "n_terms",
    "to_coded",
    "to_natural",
    "variable_levels",
    "candidate_grid",
    "log_det_information",
    "d_optimal_indices",
    "latin_hypercube",
    "generate_design",
]

#: Polynomial models understood by :class:`PolynomialModel`.
MODEL_KINDS = ("linear", "interaction", "quadratic")
#: Point-selection methods understood by :func:`generate_design`.
DESIGN_METHODS = ("d-optimal", "full-factorial", "latin-hypercube")
#: Largest candidate grid accepted by the D-optimal exchange.
MAX_CANDIDATES = 200_000


def n_terms(kind: str, n_vars: int) -> int:
    """Number of terms of a polynomial model.

    Parameters
    ----------
    kind : {"linear", "interaction", "quadratic"}
        Model kind.
    n_vars : int
        Number of variables ``k``.

    Returns
    -------
    int
        ``1 + k``, ``1 + k + k(k-1)/2`` or ``(k+1)(k+2)/2``.

    Examples
    --------
    >>> n_terms("quadratic", 4)
    15
    >>> n_terms("interaction", 3), n_terms("linear", 3)
    (7, 4)
    """
    if kind not in MODEL_KINDS:
        raise StudyError(
            f"design.model: unknown model {kind!r}; use one of {', '.join(MODEL_KINDS)}"
        )
    p = 1 + n_vars
    if kind in ("interaction", "quadratic"):
        p += n_vars * (n_vars - 1) // 2
    if kind == "quadratic":
        p += n_vars
    return p


class PolynomialModel:
    """A polynomial response-surface model in coded variables.

    Parameters
    ----------
    kind : {"linear", "interaction", "quadratic"}
        Which terms to include.
    names : sequence of str
        Variable names, in column order of the coded points.

    Attributes
    ----------
    powers : numpy.ndarray
        Integer array ``(n_terms, n_vars)``: exponent of each variable in each term.
        Term order: intercept, linear terms, two-factor interactions, squares.
    term_names : list of str
        ``"1"``, ``"a"``, ``"a*b"``, ``"a^2"``.

    Examples
    --------
    >>> m = PolynomialModel("quadratic", ["a", "b"])
    >>> m.term_names
    ['1', 'a', 'b', 'a*b', 'a^2', 'b^2']
    >>> m.matrix(np.array([[0.5, -1.0]])).tolist()
    [[1.0, 0.5, -1.0, -0.5, 0.25, 1.0]]
    """

    def __init__(self, kind: str, names: Sequence[str]):
        k = len(names)
        n_terms(kind, k)  # validates kind
        self.kind = kind
        self.names = list(names)
        rows: list[np.ndarray] = [np.zeros(k, dtype=int)]
        for i in range(k):
            row = np.zeros(k, dtype=int)
            row[i] = 1
            rows.append(row)
        if kind in ("interaction", "quadratic"):
            for i, j in itertools.combinations(range(k), 2):
                row = np.zeros(k, dtype=int)
                row[i] = row[j] = 1
                rows.append(row)
        if kind == "quadratic":
            for i in range(k):
                row = np.zeros(k, dtype=int)
                row[i] = 2
                rows.append(row)
        self.powers = np.array(rows, dtype=int).reshape(len(rows), k)
        self.term_names = [_term_name(row, self.names) for row in self.powers]

    @classmethod
    def from_powers(cls, powers: np.ndarray, names: Sequence[str]) -> PolynomialModel:
        """Rebuild a model from an exponent table (as stored in an archive).

        Examples
        --------
        >>> m = PolynomialModel.from_powers(np.array([[0], [1], [2]]), ["x"])
        >>> m.term_names
        ['1', 'x', 'x^2']
        """
        model = cls.__new__(cls)
        model.kind = "custom"
        model.names = list(names)
        model.powers = np.asarray(powers, dtype=int).reshape(-1, len(model.names))
        model.term_names = [_term_name(row, model.names) for row in model.powers]
        return model

    @property
    def n_terms(self) -> int:
        """Number of terms (columns of the model matrix)."""
        return int(self.powers.shape[0])

    def matrix(self, x: np.ndarray) -> np.ndarray:
        """Model matrix ``X`` (``n x n_terms``) of coded points ``x`` (``n x n_vars``)."""
        x = np.atleast_2d(np.asarray(x, dtype=float))
        out = np.ones((x.shape[0], self.n_terms))
        for j, row in enumerate(self.powers):
            for i, e in enumerate(row):
                if e:
                    out[:, j] *= x[:, i] ** e
        return out

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        """Derivative ``d f(x) / d x`` (``n_terms x n_vars``) of the term vector at one point."""
        x = np.asarray(x, dtype=float).ravel()
        jac = np.zeros((self.n_terms, x.size))
        for j, row in enumerate(self.powers):
            for i, e in enumerate(row):
                if not e:
                    continue
                value = e * x[i] ** (e - 1)
                for m, em in enumerate(row):
                    if m != i and em:
                        value *= x[m] ** em
                jac[j, i] = value
        return jac


def _term_name(row: np.ndarray, names: Sequence[str]) -> str:
    parts = []
    for name, e in zip(names, row, strict=True):
        if e == 1:
            parts.append(name)
        elif e > 1:
            parts.append(f"{name}^{int(e)}")
    return "*".join(parts) if parts else "1"


def to_coded(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Natural units to coded units ``[-1, 1]``.

    Examples
    --------
    >>> to_coded(np.array([80.0, 120.0, 160.0]), np.array(80.0), np.array(160.0)).tolist()
    [-1.0, 0.0, 1.0]
    """
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    return (np.asarray(x, dtype=float) - 0.5 * (lo + hi)) / (0.5 * (hi - lo))


def to_natural(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Coded units ``[-1, 1]`` to natural units.

    Examples
    --------
    >>> to_natural(np.array([-1.0, 0.5]), np.array(2.0), np.array(12.0)).tolist()
    [2.0, 9.5]
    """
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    return 0.5 * (lo + hi) + np.asarray(x, dtype=float) * 0.5 * (hi - lo)


def variable_levels(var: Variable, levels: int) -> np.ndarray:
    """Candidate levels of one variable in natural units.

    A continuous variable gets ``levels`` equally spaced values from ``min`` to
    ``max``; an integer variable gets the same values rounded to integers (duplicates
    removed), so a narrow integer range yields all of its integers. ``var.levels``,
    when set, overrides ``levels``.

    Examples
    --------
    >>> from fchv_dae.study.spec import Variable
    >>> variable_levels(Variable("stack.n_cells", 80, 160, integer=True), 5).tolist()
    [80.0, 100.0, 120.0, 140.0, 160.0]
    >>> variable_levels(Variable("n", 0, 2, integer=True), 5).tolist()
    [0.0, 1.0, 2.0]
    """
    n = int(var.levels) if getattr(var, "levels", None) else int(levels)
    values = np.linspace(float(var.min), float(var.max), n)
    if var.integer:
        values = np.unique(np.round(values))
    return values


def candidate_grid(variables: Sequence[Variable], levels: int) -> np.ndarray:
    """Full grid of candidate levels, in coded units (``n_candidates x n_vars``).

    Examples
    --------
    >>> from fchv_dae.study.spec import Variable
    >>> candidate_grid([Variable("a", 0, 1), Variable("b", 0, 1)], 2).tolist()
    [[-1.0, -1.0], [-1.0, 1.0], [1.0, -1.0], [1.0, 1.0]]
    """
    per_var = []
    total = 1
    for var in variables:
        nat = variable_levels(var, levels)
        per_var.append(to_coded(nat, var.min, var.max))
        total *= nat.size
    if total > MAX_CANDIDATES:
        raise StudyError(
            f"design.levels: the candidate grid has {total} points (more than "
            f"{MAX_CANDIDATES}); lower design.levels or a variable's levels, or use "
            f'method = "latin-hypercube"'
        )
    return np.array(list(itertools.product(*per_var)), dtype=float).reshape(total, len(per_var))


def log_det_information(x_coded: np.ndarray, kind: str | PolynomialModel) -> float:
    """``log det(X'X)`` of a design (``-inf`` when singular): the D-criterion.

    Examples
    --------
    >>> corners = np.array([[-1, -1], [-1, 1], [1, -1], [1, 1]], dtype=float)
    >>> round(log_det_information(corners, "linear"), 6) == round(math.log(64.0), 6)
    True
    """
    x_coded = np.atleast_2d(np.asarray(x_coded, dtype=float))
    model = kind if isinstance(kind, PolynomialModel) else PolynomialModel(
        kind, [f"x{i}" for i in range(x_coded.shape[1])]
    )
    X = model.matrix(x_coded)
    sign, logdet = np.linalg.slogdet(X.T @ X)
    if sign <= 0:
        return -math.inf
    # a numerically singular matrix has a tiny, noise-level determinant
    scale = np.linalg.svd(X, compute_uv=False)
    if scale[-1] <= 1e-10 * max(scale[0], 1.0):
        return -math.inf
    return float(logdet)


def d_optimal_indices(
    candidates: np.ndarray,
    n_points: int,
    model: PolynomialModel,
    seed: int = 0,
    n_starts: int = 10,
    replicates: bool = False,
    max_iter: int = 1000,
) -> tuple[np.ndarray, float]:
    """Choose ``n_points`` rows of ``candidates`` maximising ``log det(X'X)``.

    Fedorov exchange from ``n_starts`` random initial designs (see the module docstring).

    Parameters
    ----------
    candidates : numpy.ndarray
        Candidate points in coded units (``N x k``).
    n_points : int
        Design size ``n``; at least the number of model terms.
    model : PolynomialModel
        The model whose coefficients are to be estimated.
    seed : int
        Seed of the random initial designs (the result is reproducible).
    n_starts : int
        Number of random starts.
    replicates : bool
        Whether a candidate may appear more than once. For a deterministic simulator a
        replicate costs a run and adds no information, hence the default ``False``.
    max_iter : int
        Largest number of exchanges per start.

    Returns
    -------
    indices : numpy.ndarray
        Sorted row indices into ``candidates`` (repeated indices when replicated).
    log_det : float
        ``log det(X'X)`` of the chosen design.

    Examples
    --------
    >>> m = PolynomialModel("quadratic", ["x"])
    >>> cand = np.linspace(-1, 1, 5)[:, None]
    >>> idx, ld = d_optimal_indices(cand, 3, m, seed=1)
    >>> cand[idx, 0].tolist()
    [-1.0, 0.0, 1.0]
    """
    candidates = np.atleast_2d(np.asarray(candidates, dtype=float))
    n_cand = candidates.shape[0]
    p = model.n_terms
    if n_points < p:
        raise StudyError(
            f"design.points: {n_points} points cannot estimate the {p} terms of the "
            f"{model.kind} model; set design.points >= {p}"
        )
    if not replicates and n_points > n_cand:
        raise StudyError(
            f"design.points: {n_points} points but only {n_cand} distinct candidates; "
            f"raise design.levels, lower design.points or set design.replicates = true"
        )
    F = model.matrix(candidates)
    if np.linalg.matrix_rank(F) < p:
        raise StudyError(
            f"design.levels: the candidate grid cannot estimate the {model.kind} model "
            f"(too few levels of some variable); use at least 3 levels for a quadratic model"
        )
    rng = np.random.default_rng(seed)
    ridge = 1e-8 * n_points
    best_idx: np.ndarray | None = None
    best_ld = -math.inf
    for _ in range(max(1, int(n_starts))):
        if replicates:
            idx = rng.integers(0, n_cand, size=n_points)
        else:
            idx = rng.choice(n_cand, size=n_points, replace=False)
        idx = _fedorov(F, idx, ridge, replicates, max_iter)
        ld = log_det_information(candidates[idx], model)
        if ld > best_ld + 1e-12 or best_idx is None:
            best_ld, best_idx = ld, idx
    assert best_idx is not None
    return np.sort(best_idx), best_ld


def _fedorov(
    F: np.ndarray, idx: np.ndarray, ridge: float, replicates: bool, max_iter: int
) -> np.ndarray:
    """Fedorov exchange on candidate model rows ``F`` from design indices ``idx``."""
    idx = idx.copy()
    p = F.shape[1]
    n_cand = F.shape[0]
    for _ in range(max_iter):
        Xd = F[idx]
        M = Xd.T @ Xd + ridge * np.eye(p)
        A = np.linalg.inv(M)
        FA = F @ A
        d_cand = np.einsum("ij,ij->i", FA, F)  # d(x_j) for every candidate
        d_des = d_cand[idx]
        cross = FA[idx] @ F.T  # d(x_i, x_j): design row i, candidate j
        ratio = (1.0 + d_cand)[None, :] * (1.0 - d_des)[:, None] + cross**2
        if not replicates:
            used = np.zeros(n_cand, dtype=bool)
            used[idx] = True
            ratio[:, used] = -np.inf
        i, j = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
        if not ratio[i, j] > 1.0 + 1e-9:
            break
        idx[i] = j
    return idx


def latin_hypercube(n_vars: int, n_points: int, seed: int = 0) -> np.ndarray:
    """Maximin Latin hypercube in coded units (``n_points x n_vars``), via pyDOE3.

    Each variable's ``n_points`` values fall one in each of ``n_points`` equal strata of
    ``[-1, 1]``.

    Examples
    --------
    >>> x = latin_hypercube(2, 4, seed=3)
    >>> sorted(np.floor((x[:, 0] + 1) / 2 * 4).astype(int).tolist())
    [0, 1, 2, 3]
    """
    from pyDOE3 import lhs

    unit = lhs(n_vars, samples=n_points, criterion="maximin", iterations=20, seed=seed)
    return 2.0 * np.asarray(unit, dtype=float) - 1.0


@dataclass(frozen=True)
class Design:
    """A design: points in coded and natural units.

    Attributes
    ----------
    names : list of str
        Variable paths (column order).
    coded : numpy.ndarray
        ``n x k`` coded points.
    natural : numpy.ndarray
        ``n x k`` natural points (integer variables hold integral floats).
    integer : numpy.ndarray
        Boolean mask of integer variables.
    method, model : str
        How the points were chosen and for which model.
    log_det : float
        ``log det(X'X)`` of the design for ``model``.
    """

    names: list[str]
    coded: np.ndarray
    natural: np.ndarray
    integer: np.ndarray
    method: str
    model: str
    log_det: float

    @property
    def n_points(self) -> int:
        """Number of design points."""
        return int(self.coded.shape[0])

    def points(self) -> list[dict[str, Any]]:
        """The points as dicts ``{path: value}``; integer variables as ``int``.

        Examples
        --------
        >>> from fchv_dae.study.spec import Variable
        >>> d = generate_design([Variable("n", 1, 3, integer=True)], "full-factorial",
        ...                     "linear", levels=3)
        >>> d.points()
        [{'n': 1}, {'n': 2}, {'n': 3}]
        """
        out = []
        for row in self.natural:
            point: dict[str, Any] = {}
            for name, value, is_int in zip(self.names, row, self.integer, strict=True):
                point[name] = int(round(value)) if is_int else float(value)
            out.append(point)
        return out


def generate_design(
    variables: Sequence[Variable],
    method: str = "d-optimal",
    model: str = "quadratic",
    points: int | None = None,
    seed: int = 0,
    levels: int = 5,
    n_starts: int = 10,
    replicates: bool = False,
) -> Design:
    """Generate a design for ``variables``.

    Parameters
    ----------
    variables : sequence of Variable
        Objects with ``path``, ``min``, ``max``, ``integer`` and ``levels``.
    method : {"d-optimal", "full-factorial", "latin-hypercube"}
        ``d-optimal``: Fedorov exchange on the level grid; ``full-factorial``: the whole
        grid (``points`` ignored); ``latin-hypercube``: maximin LHS, integer variables
        rounded to their nearest integer.
    model : {"linear", "interaction", "quadratic"}
        Model the design must estimate (used by ``d-optimal`` and for ``log_det``).
    points : int, optional
        Number of points (required for ``d-optimal`` and ``latin-hypercube``).
    seed : int
        Random seed.
    levels : int
        Grid levels per variable (a variable's own ``levels`` overrides it).
    n_starts : int
        Random starts of the exchange algorithm.
    replicates : bool
        Allow repeated points in a D-optimal design.

    Returns
    -------
    Design

    Examples
    --------
    >>> from fchv_dae.study.spec import Variable
    >>> vs = [Variable("a", 0.0, 1.0), Variable("b", 10.0, 20.0)]
    >>> d = generate_design(vs, "d-optimal", "linear", points=4, levels=3, seed=0)
    >>> sorted(map(tuple, d.natural.tolist()))
    [(0.0, 10.0), (0.0, 20.0), (1.0, 10.0), (1.0, 20.0)]
    """
    names = [v.path for v in variables]
    lo = np.array([float(v.min) for v in variables])
    hi = np.array([float(v.max) for v in variables])
    integer = np.array([bool(v.integer) for v in variables])
    poly = PolynomialModel(model, names)
    if method == "d-optimal":
        if points is None:
            raise StudyError("design.points: required for a d-optimal design; set it")
        cand = candidate_grid(variables, levels)
        idx, _ = d_optimal_indices(cand, int(points), poly, seed, n_starts, replicates)
        coded = cand[idx]
    elif method == "full-factorial":
        coded = candidate_grid(variables, levels)
    elif method == "latin-hypercube":
        if points is None:
            raise StudyError("design.points: required for a latin-hypercube design; set it")
        coded = latin_hypercube(len(variables), int(points), seed)
    else:
        raise StudyError(
            f"design.method: unknown method {method!r}; use one of {', '.join(DESIGN_METHODS)}"
        )
    natural = to_natural(coded, lo, hi)
    if integer.any():
        natural[:, integer] = np.clip(np.round(natural[:, integer]), lo[integer], hi[integer])
        coded = to_coded(natural, lo, hi)
    return Design(
        names=names,
        coded=coded,
        natural=natural,
        integer=integer,
        method=method,
        model=model,
        log_det=log_det_information(coded, poly),
    )

"""Design of experiments: models, candidate grids, D-optimal exchange, LHS."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from fchv_dae.errors import StudyError
from fchv_dae.study.doe import (
    PolynomialModel,
    candidate_grid,
    d_optimal_indices,
    generate_design,
    latin_hypercube,
    log_det_information,
    n_terms,
    to_coded,
    to_natural,
    variable_levels,
)
from fchv_dae.study.spec import Variable


def test_term_counts_and_names():
    assert [n_terms(k, 4) for k in ("linear", "interaction", "quadratic")] == [5, 11, 15]
    m = PolynomialModel("interaction", ["a", "b", "c"])
    assert m.term_names == ["1", "a", "b", "c", "a*b", "a*c", "b*c"]
    with pytest.raises(StudyError, match="design.model"):
        PolynomialModel("cubic", ["a"])


def test_model_matrix_and_jacobian_match_finite_differences():
    m = PolynomialModel("quadratic", ["a", "b", "c"])
    x = np.array([0.3, -0.7, 0.45])
    row = m.matrix(x[None, :])[0]
    a, b, c = x
    assert np.allclose(row, [1, a, b, c, a * b, a * c, b * c, a * a, b * b, c * c])
    jac = m.jacobian(x)
    h = 1e-6
    for i in range(3):
        e = np.zeros(3)
        e[i] = h
        fd = (m.matrix((x + e)[None, :])[0] - m.matrix((x - e)[None, :])[0]) / (2 * h)
        assert np.allclose(jac[:, i], fd, atol=1e-8)


def test_coding_round_trip():
    lo, hi = np.array([80.0, 2000.0]), np.array([160.0, 10800.0])
    x = np.array([[100.0, 5000.0], [160.0, 2000.0]])
    assert np.allclose(to_natural(to_coded(x, lo, hi), lo, hi), x)
    assert np.allclose(to_coded(np.array([lo, hi]), lo, hi), [[-1, -1], [1, 1]])


def test_quadratic_one_factor_three_points_is_minus_one_zero_one():
    d = generate_design([Variable("x", -1.0, 1.0)], "d-optimal", "quadratic", 3, seed=4)
    assert sorted(d.coded[:, 0].tolist()) == [-1.0, 0.0, 1.0]


def test_first_order_two_factors_four_points_are_the_corners():
    vs = [Variable("a", 0.0, 2.0), Variable("b", 5.0, 6.0)]
    d = generate_design(vs, "d-optimal", "linear", 4, seed=0, levels=5)
    assert sorted(map(tuple, d.coded.tolist())) == [(-1, -1), (-1, 1), (1, -1), (1, 1)]
    assert sorted(map(tuple, d.natural.tolist())) == [(0, 5), (0, 6), (2, 5), (2, 6)]
    assert d.log_det == pytest.approx(np.log(64.0))  # X'X = 4 I


def test_replicated_d_optimal_design_puts_every_corner_twice():
    vs = [Variable("a", -1.0, 1.0), Variable("b", -1.0, 1.0)]
    d = generate_design(vs, "d-optimal", "linear", 8, seed=2, levels=3, replicates=True)
    corners, counts = np.unique(d.coded, axis=0, return_counts=True)
    assert np.all(np.abs(corners) == 1) and counts.tolist() == [2, 2, 2, 2]
    assert np.exp(d.log_det) == pytest.approx(512.0)


def test_d_optimal_beats_random_designs():
    vs = [Variable(n, 0.0, 1.0) for n in "abc"]
    model = PolynomialModel("quadratic", list("abc"))
    cand = candidate_grid(vs, 5)
    idx, ld = d_optimal_indices(cand, 15, model, seed=3, n_starts=5)
    assert ld == pytest.approx(log_det_information(cand[idx], model))
    rng = np.random.default_rng(0)
    random_lds = [
        log_det_information(cand[rng.choice(len(cand), 15, replace=False)], model)
        for _ in range(200)
    ]
    assert ld >= max(random_lds)
    # no single exchange improves it (it is a Fedorov local optimum)
    for i, j in itertools.product(range(15), range(0, len(cand), 7)):
        if j in idx:
            continue
        trial = idx.copy()
        trial[i] = j
        assert log_det_information(cand[trial], model) <= ld + 1e-9


def test_d_optimal_is_reproducible_from_the_seed():
    vs = [Variable("a", 0.0, 1.0), Variable("b", 0.0, 1.0)]
    d1 = generate_design(vs, "d-optimal", "quadratic", 9, seed=7)
    d2 = generate_design(vs, "d-optimal", "quadratic", 9, seed=7)
    assert np.array_equal(d1.coded, d2.coded)


def test_integer_levels_are_respected():
    vs = [Variable("n", 80, 160, integer=True), Variable("p", 0.0, 1.0)]
    assert variable_levels(vs[0], 4).tolist() == [80, 107, 133, 160]
    for method in ("d-optimal", "latin-hypercube", "full-factorial"):
        d = generate_design(vs, method, "quadratic", 10, seed=1, levels=4)
        n = d.natural[:, 0]
        assert np.all(n == np.round(n)) and n.min() >= 80 and n.max() <= 160
        assert all(isinstance(p["n"], int) for p in d.points())
        assert all(isinstance(p["p"], float) for p in d.points())
        assert np.allclose(d.coded, to_coded(d.natural, [80, 0.0], [160, 1.0]))
        if method != "latin-hypercube":
            assert set(n.tolist()) <= {80, 107, 133, 160}
    narrow = Variable("k", 0, 2, integer=True)
    assert variable_levels(narrow, 7).tolist() == [0, 1, 2]


def test_full_factorial_is_the_whole_grid():
    vs = [Variable("a", 0.0, 1.0), Variable("n", 1, 3, integer=True)]
    d = generate_design(vs, "full-factorial", "interaction", levels=3)
    assert d.n_points == 9 and len(np.unique(d.natural, axis=0)) == 9


def test_latin_hypercube_fills_every_stratum_once():
    x = latin_hypercube(3, 10, seed=5)
    assert x.shape == (10, 3) and np.all(np.abs(x) <= 1)
    for j in range(3):
        strata = np.floor((x[:, j] + 1) / 2 * 10).astype(int)
        assert sorted(strata.tolist()) == list(range(10))


def test_design_errors():
    m = PolynomialModel("quadratic", ["a", "b"])
    cand = candidate_grid([Variable("a", 0.0, 1.0), Variable("b", 0.0, 1.0)], 3)
    with pytest.raises(StudyError, match="cannot estimate the 6 terms"):
        d_optimal_indices(cand, 5, m)
    with pytest.raises(StudyError, match="only 9 distinct candidates"):
        d_optimal_indices(cand, 10, m)
    two_level = candidate_grid([Variable("a", 0.0, 1.0), Variable("b", 0.0, 1.0)], 2)
    with pytest.raises(StudyError, match="at least 3 levels"):
        d_optimal_indices(two_level, 8, m, replicates=True)
    with pytest.raises(StudyError, match="design.method"):
        generate_design([Variable("a", 0.0, 1.0)], "box-behnken", "linear", 3)

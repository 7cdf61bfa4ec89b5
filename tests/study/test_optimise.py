"""SQP on surfaces, with integer variables."""

from __future__ import annotations

import numpy as np
import pytest

from fchv_dae.study.doe import PolynomialModel
from fchv_dae.study.optimise import SurfaceProblem, optimise_surfaces, sqp_minimize


def test_known_constrained_optimum():
    res = sqp_minimize(
        lambda x: (x[0] - 1) ** 2 + (x[1] - 2) ** 2,
        np.array([[-3.0, 4.0], [2.0, -2.0]]),
        [(-5.0, 5.0), (-5.0, 5.0)],
        constraints=[lambda x: 2.0 - x[0] - x[1]],
    )
    assert res.feasible and res.success
    assert np.allclose(res.x, [0.5, 1.5], atol=1e-6)
    assert res.fun == pytest.approx(0.5, abs=1e-9)
    assert res.margins[0] == pytest.approx(0.0, abs=1e-8)


def test_integer_variable_checks_floor_and_ceil_neighbours():
    # relaxed optimum (2.5, 0.9) on n + y = 3.4; n = 3 forces y <= 0.4 (objective 0.52),
    # n = 2 allows y = 1 (objective 0.36): the floor wins although 2.5 rounds to either.
    res = sqp_minimize(
        lambda x: (x[0] - 2.6) ** 2 + (x[1] - 1.0) ** 2,
        np.array([[0.0, 0.0]]),
        [(0.0, 5.0), (0.0, 5.0)],
        constraints=[lambda x: 3.4 - x[0] - x[1]],
        discrete=[np.arange(6.0), None],
    )
    assert np.allclose(res.relaxed_x, [2.5, 0.9], atol=1e-6)
    assert res.x[0] == 2.0 and res.x[1] == pytest.approx(1.0, abs=1e-6)
    assert res.fun == pytest.approx(0.36, abs=1e-8) and res.feasible


def test_rounding_to_nearest_would_be_infeasible():
    # relaxed n = 1.8 rounds to 2, which violates n <= 1.8; the floor 1 is feasible
    res = sqp_minimize(
        lambda x: (x[0] - 3.0) ** 2,
        np.array([[0.0]]),
        [(0.0, 4.0)],
        constraints=[lambda x: 1.8 - x[0]],
        discrete=[np.arange(5.0)],
    )
    assert res.x.tolist() == [1.0] and res.feasible


def test_two_integer_variables_on_a_coded_grid():
    allowed = (np.arange(80, 161) - 120) / 40.0  # integers 80..160 in coded units
    res = sqp_minimize(
        lambda x: (x[0] - 0.3127) ** 2 + (x[1] + 0.5063) ** 2,
        np.zeros((1, 2)),
        [(-1, 1), (-1, 1)],
        discrete=[allowed, allowed],
    )
    assert np.allclose(res.x * 40 + 120, [133.0, 100.0])


def test_infeasible_problem_is_reported():
    res = sqp_minimize(
        lambda x: x[0] ** 2, np.array([[0.0]]), [(0.0, 1.0)],
        constraints=[lambda x: x[0] - 2.0],
    )
    assert not res.feasible and "no point satisfies" in res.message
    assert res.x[0] == pytest.approx(1.0, abs=1e-6)


def test_optimise_surfaces_maximise_with_scaling():
    m = PolynomialModel("quadratic", ["x", "y"])  # 1, x, y, xy, x^2, y^2
    # maximise 1000 * (1 - (x - 0.2)^2 - (y + 0.4)^2) s.t. 0.01 * (x - 0.1) <= 0
    obj = 1000 * np.array([1 - 0.04 - 0.16, 0.4, -0.8, 0.0, -1.0, -1.0])
    con = np.array([[0.001, -0.01, 0.0, 0.0, 0.0, 0.0]])
    prob = SurfaceProblem(m, obj, "maximize", con, [(0, "A")])
    res = optimise_surfaces(prob, np.array([[0.9, 0.9], [-0.5, 0.0]]), objective_scale=1000,
                            constraint_scales=[0.01])
    assert np.allclose(res.x, [0.1, -0.4], atol=1e-6)
    assert res.fun == pytest.approx(1000 * (1 - 0.01), rel=1e-9)

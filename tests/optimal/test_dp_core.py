"""The generic DP solver on problems with a known optimum."""

import numpy as np
import pytest

from fchv_dae.optimal import dynamic_programming, reachable, rollout
from fchv_dae.optimal.dp import interp_uniform


def _storage_problem(a, d, dt, u_grid, x_grid, kappa):
    """Store x' = x + (u - d_k) dt, cost a_k u^2, final x >= x0 (penalty kappa)."""

    def trans(k, x):
        xn = x[:, None] + (u_grid[None, :] - d[k]) * dt
        c = np.broadcast_to(a[k] * u_grid[None, :] ** 2 * dt, xn.shape)
        return xn, c

    def terminal(x0):
        return lambda x: kappa * np.maximum(x0 - x, 0.0)

    return trans, terminal


def test_equal_marginal_cost_quadratic():
    """Convex quadratic cost a_k u^2 with a storage that must end where it started.

    Lagrange: 2 a_k u_k = lambda for every k (equal marginal cost), with
    sum u_k dt = sum d_k dt, so u_k = D / (a_k sum 1/a_j) and the minimum is
    J* = D^2 / (dt sum 1/a_k) with D = sum d_k dt.
    """
    rng = np.random.default_rng(1)
    n, dt = 40, 1.0
    a = rng.uniform(0.5, 2.0, n)
    d = rng.uniform(0.0, 4.0, n)
    D = d.sum() * dt
    u_star = D / (a * np.sum(1 / a) * dt)
    j_star = D**2 / (dt * np.sum(1 / a))
    u_grid = np.linspace(0.0, 8.0, 801)
    x_grid = np.linspace(-20.0, 20.0, 801)
    trans, terminal = _storage_problem(a, d, dt, u_grid, x_grid, kappa=1e3)
    res = dynamic_programming(x_grid, n, trans, terminal(0.0))
    x, u, cost = rollout(res, 0.0, trans)
    # the control grid step 0.01 and the state interpolation bound the error (2nd order)
    assert cost.sum() == pytest.approx(j_star, rel=2e-4)
    assert res.value(0, np.array([0.0]))[0] == pytest.approx(j_star, rel=2e-4)
    np.testing.assert_allclose(u_grid[u], u_star, atol=0.03)
    assert x[-1] >= -1e-9


def test_state_bound_is_respected():
    """An upper state bound forces an earlier, flatter use (the optimum shifts)."""
    n = 10
    a = np.ones(n)
    d = np.zeros(n)
    d[-1] = 5.0                      # all the demand at the end; storage must be filled
    u_grid = np.linspace(0.0, 5.0, 501)
    x_grid = np.linspace(0.0, 2.0, 201)  # the storage holds at most 2
    trans, terminal = _storage_problem(a, d, 1.0, u_grid, x_grid, kappa=1e3)
    res = dynamic_programming(x_grid, n, trans, terminal(0.0))
    x, u, cost = rollout(res, 0.0, trans)
    assert x.max() <= 2.0 + 1e-9
    # analytic: fill 2 in the first 9 steps (u = 2/9) and serve 3 in the last (u = 3)
    j_star = 9 * (2 / 9) ** 2 + 3.0**2
    assert cost.sum() == pytest.approx(j_star, rel=2e-3)


def test_interp_uniform_out_of_range_and_nan_are_infeasible():
    t = np.array([0.0, 1.0, np.inf, 3.0])
    out = interp_uniform(t, 0.0, 1.0, np.array([0.5, -0.1, 3.1, np.nan, 1.5, 3.0]))
    assert out[0] == 0.5 and np.isinf(out[1:5]).all() and out[5] == 3.0


def test_reachable_range():
    u_grid = np.linspace(-1.0, 1.0, 3)

    def trans(k, x):
        xn = x[:, None] + u_grid[None, :]
        return xn, np.zeros_like(xn)

    lo, hi, fail = reachable(0.0, 5, trans, -3.0, 2.0)
    assert fail is None and lo[-1] == -3.0 and hi[-1] == 2.0

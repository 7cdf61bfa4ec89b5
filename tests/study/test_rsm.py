"""Response-surface fits and their statistics."""

from __future__ import annotations

import numpy as np
import pytest

from fchv_dae.errors import StudyError
from fchv_dae.study.doe import PolynomialModel, candidate_grid
from fchv_dae.study.rsm import fit_response
from fchv_dae.study.spec import Variable

NAMES = ["a", "b", "c"]


def _grid():
    return candidate_grid([Variable(n, 0.0, 1.0) for n in NAMES], 3)


def test_recovers_a_known_quadratic_exactly():
    model = PolynomialModel("quadratic", NAMES)
    rng = np.random.default_rng(1)
    truth = rng.normal(size=model.n_terms)
    x = _grid()
    y = model.matrix(x) @ truth
    fit = fit_response(x, y, model, "h2")
    assert np.allclose(fit.coef, truth, atol=1e-12)
    assert fit.r2 == pytest.approx(1.0) and fit.r2_adj == pytest.approx(1.0)
    assert fit.press == pytest.approx(0.0, abs=1e-18)
    assert fit.coefficients()["a*b"] == pytest.approx(truth[model.term_names.index("a*b")])
    xt = rng.uniform(-1, 1, size=(5, 3))
    assert np.allclose(fit.predict(xt), model.matrix(xt) @ truth)
    g = fit.gradient(xt[0])
    h = 1e-6
    fd = [(fit.predict(xt[:1] + h * e) - fit.predict(xt[:1] - h * e))[0] / (2 * h)
          for e in np.eye(3)]
    assert np.allclose(g, fd, atol=1e-7)


def test_press_and_loo_rmse_match_brute_force_leave_one_out():
    model = PolynomialModel("quadratic", NAMES)
    rng = np.random.default_rng(2)
    x = _grid()
    y = 3 + x[:, 0] - 2 * x[:, 1] ** 2 + 0.5 * x[:, 0] * x[:, 2] + rng.normal(0, 0.1, len(x))
    fit = fit_response(x, y, model)
    loo = []
    for i in range(len(x)):
        keep = np.arange(len(x)) != i
        Xk = model.matrix(x[keep])
        b, *_ = np.linalg.lstsq(Xk, y[keep], rcond=None)
        loo.append(y[i] - model.matrix(x[i : i + 1])[0] @ b)
    press = float(np.sum(np.square(loo)))
    assert fit.press == pytest.approx(press, rel=1e-9)
    assert fit.rmse_loo == pytest.approx(np.sqrt(press / len(x)), rel=1e-9)
    sst = np.sum((y - y.mean()) ** 2)
    sse = np.sum((y - model.matrix(x) @ fit.coef) ** 2)
    n, p = len(x), model.n_terms
    assert fit.r2 == pytest.approx(1 - sse / sst)
    assert fit.r2_adj == pytest.approx(1 - (sse / (n - p)) / (sst / (n - 1)))
    assert fit.r2_pred == pytest.approx(1 - press / sst)
    assert 0.9 < fit.r2 < 1.0 and fit.r2_pred < fit.r2


def test_saturated_fit_has_no_press():
    model = PolynomialModel("linear", ["a"])
    fit = fit_response(np.array([[-1.0], [1.0]]), [1.0, 2.0], model)
    assert fit.r2 == pytest.approx(1.0) and np.isinf(fit.press) and np.isnan(fit.r2_adj)


def test_fit_errors():
    model = PolynomialModel("quadratic", NAMES)
    x = _grid()
    with pytest.raises(StudyError, match="only 5 usable runs for the 10 model terms"):
        fit_response(x[:5], np.ones(5), model, "h2@NEDC")
    with pytest.raises(StudyError, match="rank deficient"):
        two_a = x[x[:, 0] != 0.0]  # two levels of a: a^2 is aliased with the intercept
        fit_response(two_a, np.ones(len(two_a)), model)
    with pytest.raises(StudyError, match="non-finite"):
        fit_response(x, np.full(len(x), np.nan), model)

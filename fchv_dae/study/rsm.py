"""Response surfaces: least-squares polynomial fits in coded units, with statistics.

``R^2 = 1 - SSE/SST``; the hat-matrix diagonal ``h_ii`` (from a thin QR, ``sum_j Q_ij^2``)
gives the leave-one-out residuals ``e_i / (1 - h_ii)`` without refitting, hence
``PRESS``, the leave-one-out RMSE ``sqrt(PRESS/n)`` and the predicted
``R^2 = 1 - PRESS/SST`` (``nan`` for a constant response; PRESS ``inf`` when a run has
``h_ii = 1``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fchv_dae.errors import StudyError
from fchv_dae.study.doe import PolynomialModel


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

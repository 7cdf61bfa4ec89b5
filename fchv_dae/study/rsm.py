"""Response surfaces: least-squares polynomial fits in coded units, with statistics.

For a response ``y`` (``n`` runs) and model matrix ``X`` (``n x p``) the coefficients
``b`` minimise ``|y - X b|``. Statistics:

* ``R^2 = 1 - SSE / SST`` and adjusted ``R^2 = 1 - (SSE / (n - p)) / (SST / (n - 1))``;
* the hat matrix ``H = X (X'X)^{-1} X'`` (diagonal from a thin QR factorisation,
  ``h_ii = sum_j Q_ij^2``) gives the leave-one-out residuals ``e_i / (1 - h_ii)``
  without refitting, so ``PRESS = sum (e_i / (1 - h_ii))^2``, the leave-one-out RMSE
  ``sqrt(PRESS / n)`` and the predicted ``R^2 = 1 - PRESS / SST``.

A run with ``h_ii = 1`` (a point the fit must pass through, e.g. ``n = p``) has no
leave-one-out prediction; PRESS is then ``inf``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fchv_dae.errors import StudyError
from fchv_dae.study.doe import PolynomialModel

__all__ = ["ResponseFit", "fit_response"]


@dataclass(frozen=True)
class ResponseFit:
    """A fitted polynomial response surface.

    Attributes
    ----------
    name : str
        Response name.
    model : PolynomialModel
        The model (terms) in coded variables.
    coef : numpy.ndarray
        Coefficients, one per term (``model.term_names``).
    n, p : int
        Number of runs used and of terms.
    r2, r2_adj, r2_pred : float
        ``R^2``, adjusted ``R^2`` (``nan`` when ``n == p``) and predicted ``R^2`` from
        PRESS (``nan`` when the response is constant).
    press, rmse_loo, rmse : float
        PRESS, leave-one-out RMSE ``sqrt(PRESS/n)`` and the residual RMSE
        ``sqrt(SSE/n)``.
    fitted, leverage : numpy.ndarray
        Fitted values and hat-matrix diagonal at the runs used.
    """

    name: str
    model: PolynomialModel
    coef: np.ndarray
    n: int
    p: int
    r2: float
    r2_adj: float
    r2_pred: float
    press: float
    rmse_loo: float
    rmse: float
    fitted: np.ndarray
    leverage: np.ndarray

    @property
    def terms(self) -> list[str]:
        """Term names."""
        return list(self.model.term_names)

    def coefficients(self) -> dict[str, float]:
        """Coefficients by term name.

        Examples
        --------
        >>> m = PolynomialModel("linear", ["x"])
        >>> fit_response(np.array([[-1.0], [0.0], [1.0]]), [1.0, 2.0, 3.0], m).coefficients()
        {'1': 2.0, 'x': 1.0}
        """
        return {t: float(c) for t, c in zip(self.model.term_names, self.coef, strict=True)}

    def predict(self, x_coded: np.ndarray) -> np.ndarray:
        """Predicted response at coded points (``m x k``); returns ``m`` values."""
        return self.model.matrix(x_coded) @ self.coef

    def gradient(self, x_coded: np.ndarray) -> np.ndarray:
        """Gradient of the surface at one coded point (``k`` values)."""
        return self.model.jacobian(x_coded).T @ self.coef


def fit_response(
    x_coded: np.ndarray,
    y: Sequence[float] | np.ndarray,
    model: PolynomialModel,
    name: str = "y",
) -> ResponseFit:
    """Least-squares fit of ``y`` on the terms of ``model``.

    Parameters
    ----------
    x_coded : numpy.ndarray
        Runs in coded units (``n x k``).
    y : array_like
        Response at each run (``n`` finite values).
    model : PolynomialModel
        Terms to fit.
    name : str
        Response name (used in messages).

    Returns
    -------
    ResponseFit

    Raises
    ------
    StudyError
        Fewer runs than terms, non-finite responses, or a rank-deficient model matrix.

    Examples
    --------
    >>> m = PolynomialModel("quadratic", ["x"])
    >>> x = np.array([[-1.0], [0.0], [0.5], [1.0]])
    >>> fit = fit_response(x, 3 + 2 * x[:, 0] - x[:, 0] ** 2, m)
    >>> np.round(fit.coef, 12).tolist(), round(fit.r2, 12)
    ([3.0, 2.0, -1.0], 1.0)
    """
    x_coded = np.atleast_2d(np.asarray(x_coded, dtype=float))
    y = np.asarray(y, dtype=float).ravel()
    X = model.matrix(x_coded)
    n, p = X.shape
    if y.size != n:
        raise StudyError(f"response {name!r}: {y.size} values for {n} runs")
    if not np.all(np.isfinite(y)):
        raise StudyError(f"response {name!r}: non-finite values; exclude those runs")
    if n < p:
        raise StudyError(
            f"response {name!r}: only {n} usable runs for the {p} model terms; add design "
            f"points (design.points) or fix the failed runs"
        )
    Q, R = np.linalg.qr(X, mode="reduced")
    diag = np.abs(np.diag(R))
    if diag.min() <= 1e-10 * max(diag.max(), 1.0):
        raise StudyError(
            f"response {name!r}: the model matrix of the {n} usable runs is rank deficient; "
            f"the runs cannot separate all {p} terms (too many failed runs or too few levels)"
        )
    coef = np.linalg.solve(R, Q.T @ y)
    fitted = X @ coef
    resid = y - fitted
    leverage = np.clip(np.einsum("ij,ij->i", Q, Q), 0.0, 1.0)
    sse = float(resid @ resid)
    sst = float(np.sum((y - y.mean()) ** 2))
    tiny = 1e-12 * max(float(y @ y), 1e-300)
    if sst <= tiny:
        r2 = 1.0 if sse <= tiny else 0.0
        r2_adj = r2 if n > p else math.nan
    else:
        r2 = 1.0 - sse / sst
        r2_adj = 1.0 - (sse / (n - p)) / (sst / (n - 1)) if n > p else math.nan
    one_minus_h = 1.0 - leverage
    if np.any(one_minus_h <= 1e-10):
        press = math.inf
    else:
        press = float(np.sum((resid / one_minus_h) ** 2))
    rmse_loo = math.sqrt(press / n) if math.isfinite(press) else math.inf
    r2_pred = 1.0 - press / sst if sst > tiny and math.isfinite(press) else math.nan
    return ResponseFit(
        name=name,
        model=model,
        coef=coef,
        n=n,
        p=p,
        r2=float(r2),
        r2_adj=float(r2_adj),
        r2_pred=float(r2_pred),
        press=press,
        rmse_loo=rmse_loo,
        rmse=math.sqrt(sse / n),
        fitted=fitted,
        leverage=leverage,
    )

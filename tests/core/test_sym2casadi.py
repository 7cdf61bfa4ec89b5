"""The sympy-to-CasADi translation: powers.

Reference: the same expression evaluated by sympy itself (mpmath, 30 digits) at
points spanning six decades; 4 ulp of double precision allowed (a sqrt and a
product or a division: each correctly rounded, a few roundings in all)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import sympy as sp

from fchv_dae.core.sym2casadi import SympyToCasadi

a = sp.Symbol("a", positive=True)
POINTS = [1e-3, 0.37, 1.0, 2.0, 17.5, 4.2e3]


@pytest.mark.parametrize("expr", [a ** sp.Rational(-1, 2), a ** sp.Rational(3, 2),
                                  a ** sp.Rational(-3, 2), a ** sp.Rational(5, 2),
                                  1 / sp.sqrt(a**2 + 0.01), sp.sqrt(a)])
def test_half_integer_powers_use_sqrt(expr):
    """A half-integer power is a sqrt and products (C's pow() is ~20x the cost of
    sqrt on this machine and was 2.6 % of a UDDS run): no pow in the expression or
    its derivative, and the values those of sympy's to a few ulp."""
    x = ca.SX.sym("a")
    out = SympyToCasadi({a: x})(expr)
    f = ca.Function("f", [x], [out, ca.jacobian(out, x)])
    for text in (str(out), str(f.call([x])[1])):
        assert "pow(" not in text, text
    for v in POINTS:
        ref = float(sp.N(expr.subs(a, v), 30))
        dref = float(sp.N(sp.diff(expr, a).subs(a, v), 30))
        val, dval = (float(r) for r in f(v))
        assert val == pytest.approx(ref, rel=4 * np.finfo(float).eps)
        assert dval == pytest.approx(dref, rel=8 * np.finfo(float).eps)


def test_other_rational_powers_keep_pow():
    """A third power (not a sqrt) stays a pow; its value is still sympy's."""
    x = ca.SX.sym("a")
    out = SympyToCasadi({a: x})(a ** sp.Rational(1, 3))
    assert "pow(" in str(out)
    f = ca.Function("f", [x], [out])
    for v in POINTS:
        assert float(f(v)) == pytest.approx(v ** (1 / 3), rel=4 * np.finfo(float).eps)

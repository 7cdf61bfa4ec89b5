"""The first step of a call from a table kink (SolverOptions.kink_step0).

Reference: a first-order lag ``tau x' = u - x`` behind a 1 Hz piecewise-linear input,
whose solution on each segment is closed-form: with ``u = u_a + b (t - a)``,
``x(t) = u(t) - b tau + (x(a) - u_a + b tau) exp(-(t - a) / tau)``. With ``tau`` = 1 ms
every kink starts a transient 1000 times faster than the segment, as the tyre slip
does on the vehicle."""

import numpy as np
import pytest
import sympy as sp

from fchv_dae.core import (
    Component,
    Input,
    Parameter,
    SolverOptions,
    System,
    Variable,
    compile_model,
    der,
)
from fchv_dae.core.casadi_backend import KINK
from fchv_dae.errors import ParameterError

from .conftest import counted_steps
from .test_kinks import _load_model, identical, needs_cc


class Lag(Component):
    """``tau der(x) = u - x``."""

    x = Variable(0.0, "1", "the lagging value")
    u = Input(unit="1", description="the value followed")
    tau = Parameter(1e-3, "s", "time constant")

    def equations(self):
        return [sp.Eq(self.tau * der(self.x), self.u - self.x)]


def _lag(kink_step0, t, u):
    s = System("s", lag=Lag())
    s.lag.set_table("u", t, u)
    return compile_model(s, SolverOptions(reltol=1e-6, abstol=1e-8, jit=False,
                                          kink_step0=kink_step0))


def _exact(t, u, tau):
    x = np.zeros_like(t)
    for i in range(len(t) - 1):
        h = t[i + 1] - t[i]
        b = (u[i + 1] - u[i]) / h
        x[i + 1] = u[i + 1] - b * tau + (x[i] - u[i] + b * tau) * np.exp(-h / tau)
    return x


@pytest.mark.parametrize("kink_step0", [None, 3e-3, 0.3])
def test_a_first_step_from_kinks_keeps_the_answer(kink_step0):
    t = np.arange(0.0, 31.0)
    u = np.random.default_rng(3).uniform(-1.0, 1.0, t.size)
    m = _lag(kink_step0, t, u)
    keys = []
    integrator = m._integrator
    m._integrator = lambda k: keys.append(k) or integrator(k)
    with counted_steps(m) as n:
        ds = m.simulate(t)
    # the transient has decayed by exp(-1000) at each segment's end, so the error does
    # not accumulate: each end value is within the local tolerance, reltol * |x| + abstol
    # (<= 2e-6), of the closed form; 1e-5 allows a few steps' worth. (0.3: a first step
    # 300 time constants long, which the step control must reject and shorten.)
    np.testing.assert_allclose(ds["lag.x"].values, _exact(t, u, 1e-3), rtol=0, atol=1e-5)
    assert n["calls"] == 30  # one call per segment
    # the calls from the 29 kinks (the first segment starts at none) through their own
    # integrator when a first step is given
    assert keys == [1] + [KINK if kink_step0 else 1] * 29
    if kink_step0 == 0.3:
        assert n["rejected"] >= 29, n


@needs_cc
def test_the_runs_and_the_loop_start_kinks_alike(monkeypatch):
    # runs of kink segments take the same first step as the loop's calls from a kink,
    # so the Datasets stay identical (tests/core/test_kinks.py)
    m, t = _load_model(True, kink_step0=3e-3)
    on = m.simulate(t)
    assert m._kinks is not None and KINK in m._steppers
    monkeypatch.setattr(m, "_kinks", None)
    off = m.simulate(t)
    assert identical(on, off)
    plain, _ = _load_model(True)
    ref = plain.simulate(t)
    assert not identical(on, ref)  # (another first step: other numbers ...)
    np.testing.assert_allclose(on["load.v"].values, ref["load.v"].values, rtol=1e-9)


@pytest.mark.parametrize("bad", [0, 1, -1e-3, 2.0, float("nan"), True, "3e-3"])
def test_a_first_step_that_is_no_fraction_is_refused(bad):
    with pytest.raises(ParameterError, match=r"SolverOptions\.kink_step0 = .* in \(0, 1\)"):
        SolverOptions(kink_step0=bad)

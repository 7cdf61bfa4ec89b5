"""Derived parameters: System.bind(target, expression of other parameters)."""

import json

import numpy as np
import pytest

from fchv_dae.components.electrical import Capacitor, ConstantVoltage, Ground, Resistor
from fchv_dae.core import Component, Parameter, System, compile_model, flatten
from fchv_dae.errors import ModelError, ParameterError


class Scales(Component):
    """Unit-carrying constants, so that the bindings below are dimensionally whole."""

    tau = Parameter(0.1, "s", "time constant R*C")
    ohm = Parameter(1.0, "ohm", "one ohm")
    f_per_ohm = Parameter(1.0, "F/ohm", "one farad per ohm")
    v_per_f = Parameter(1.0, "V/F", "one volt per farad")


def rc(bind=True):
    s = System("rc", src=ConstantVoltage(V=10.0), r=Resistor(R=100.0),
               c=Capacitor(C=1e-3, v0=0.0), gnd=Ground(), u=Scales())
    s.connect(s.src.p, s.r.p)
    s.connect(s.r.n, s.c.p)
    s.connect(s.c.n, s.src.n, s.gnd.p)
    if bind:
        # time constant fixed at R*C = 0.1 s whatever R: C = 0.1 s / R
        s.bind(s.c.C, s.u.tau / s.r.R)
    return s


def test_bound_parameter_follows_its_source():
    m = compile_model(rc())
    t = np.linspace(0.0, 0.3, 31)
    for R in (50.0, 400.0):
        ds = m.simulate(t, params={"r.R": R})
        # v_c = V (1 - exp(-t / RC)) with RC = 0.1 s for every R
        np.testing.assert_allclose(ds["c.v"].values, 10.0 * (1 - np.exp(-t / 0.1)),
                                   atol=1e-6)
        assert json.loads(ds.attrs["parameters"])["c.C"] == pytest.approx(0.1 / R)


def test_bound_parameter_is_not_free():
    flat = flatten(rc())
    assert "c.C" not in flat.parameters and "c.C" in flat.derived
    assert flat.info["c.C"].kind == "derived"
    assert flat.info["c.C"].default == pytest.approx(1e-3)
    assert flat.counts()["derived"] == 1
    m = compile_model(rc())
    with pytest.raises(ParameterError, match=r"'c.C' is derived .*set r.R, u.tau instead"):
        m.simulate(np.linspace(0, 1, 3), params={"c.C": 2e-3})


def test_bound_parameter_bounds_are_checked():
    s = rc(bind=False)
    s.bind(s.c.C, (s.r.R * 1e-5 - 1e-3 * s.u.ohm) * s.u.f_per_ohm)  # negative for R < 100
    with pytest.raises(ParameterError, match=r"c.C.*outside its bounds.*derived"):
        compile_model(s).simulate(np.linspace(0, 1, 3), params={"r.R": 50.0})


def test_bad_bindings_are_model_errors():
    s = rc(bind=False)
    s.bind(s.c.C, s.r.i)  # a variable, not a parameter
    with pytest.raises(ModelError, match="r.i are not parameters"):
        flatten(s)
    s = rc(bind=False)
    s.bind(s.c.C, 1e-5 * s.r.R * s.u.f_per_ohm)
    s.bind(s.r.R, 1e5 * s.c.C / s.u.f_per_ohm)
    with pytest.raises(ModelError, match="cyclic parameter bindings"):
        flatten(s)
    s = rc(bind=False)
    s.bind(s.c.v, 1.0)
    with pytest.raises(ModelError, match="c.v is not a parameter"):
        flatten(s)
    with pytest.raises(ModelError, match="parameter symbol"):
        s.bind(2.0, 1.0)


def test_chained_binding_names_the_free_sources():
    s = rc()
    s.bind(s.c.v0, 1000.0 * s.c.C * s.u.v_per_f)  # v0 -> C -> R
    m = compile_model(s)
    with pytest.raises(ParameterError, match=r"'c.v0' is derived .*set r.R, u.tau, u.v_per_f "
                                             "instead"):
        m.simulate(np.linspace(0, 1, 3), params={"c.v0": 1.0})
    ds = m.simulate(np.array([0.0, 1e-9]), params={"r.R": 200.0})
    assert float(ds["c.v"][0]) == pytest.approx(1000.0 * 0.1 / 200.0)


def test_derived_default_outside_bounds_is_an_error():
    s = rc(bind=False)
    s.bind(s.c.C, (1e-5 * s.r.R - 1e-2 * s.u.ohm) * s.u.f_per_ohm)  # -0.009 F at R = 100
    with pytest.raises(ParameterError, match=r"c.C.*outside its bounds"):
        compile_model(s).simulate(np.linspace(0, 1, 3))

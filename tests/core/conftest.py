import contextlib

import numpy as np
import pytest

from fchv_dae.components.electrical import (
    Capacitor,
    ConstantVoltage,
    Ground,
    HysteresisSwitch,
    Resistor,
)
from fchv_dae.core import System
from fchv_dae.core.solver import codegen

needs_cc = pytest.mark.skipif(codegen.compiler() is None, reason="no C compiler on the PATH")


def identical(a, b):
    """Datasets equal in every value and attribute but the time they were made."""
    a, b = a.copy(), b.copy()
    for ds in (a, b):
        for k in ("date_created", "history"):
            ds.attrs.pop(k, None)
    return a.identical(b)


def rc_circuit(R=100.0, C=1e-3, V=10.0):
    rc = System("rc", src=ConstantVoltage(V=V), r=Resistor(R=R), c=Capacitor(C=C, v0=0.0),
                gnd=Ground())
    rc.connect(rc.src.p, rc.r.p)
    rc.connect(rc.r.n, rc.c.p)
    rc.connect(rc.c.n, rc.src.n, rc.gnd.p)
    return rc


def hysteresis_circuit():
    """10 V source -> switch -> R1=100 -> C=1 mF || R2=400; switch opens at 6 V, closes at 4 V.

    Closed: Thevenin 8 V, tau_on = C*(R1||R2) = 0.08 s. Open: tau_off = C*R2 = 0.4 s.
    """
    s = System("h", src=ConstantVoltage(V=10.0), sw=HysteresisSwitch(v_high=6.0, v_low=4.0),
               r1=Resistor(R=100.0), r2=Resistor(R=400.0), c=Capacitor(C=1e-3), gnd=Ground())
    s.connect(s.src.p, s.sw.p)
    s.connect(s.sw.n, s.r1.p)
    s.connect(s.r1.n, s.c.p, s.r2.p, s.sw.s_p)
    s.connect(s.src.n, s.c.n, s.r2.n, s.gnd.p, s.sw.s_n)
    return s


@pytest.fixture
def rc():
    return rc_circuit()


@pytest.fixture
def hyst():
    return hysteresis_circuit()


@contextlib.contextmanager
def counted_steps(model):
    """Within the block ``model``'s integrators are called the usual CasADi way (an
    evaluation through a buffer keeps no statistics) and counted: yields a dict of
    ``calls``, ``steps`` and ``rejected`` steps (the model's runs of kink segments off:
    the loop makes their integrator calls). For a model on the virtual machine
    (``jit=False``: a compiled integrator keeps no statistics either; it takes the
    same steps)."""
    count = {"calls": 0, "steps": 0, "rejected": 0}
    build = model._integrator
    # the runs of kink segments call the same integrator inside their own Function:
    # left out here, so that the loop makes (and counts) those calls itself
    model._compile_library()
    kinks, model._kinks = model._kinks, None

    def counted(k):
        f = build(k).f

        def call(*a):
            res = f(*a, *[np.zeros(f.nnz_in(i)) for i in range(len(a), f.n_in())])
            st = f.stats()
            count["calls"] += 1
            count["steps"] += st.get("nsteps", st.get("n_steps", 0))  # (IDAS, Rosenbrock)
            count["rejected"] += st.get("n_reject", 0)
            return [np.array(r).ravel(order="F") for r in res]

        return call

    model._integrator = counted
    try:
        yield count
    finally:
        del model._integrator
        model._kinks = kinks

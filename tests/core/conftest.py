import pytest

from fchv_dae.components.electrical import (
    Capacitor,
    ConstantVoltage,
    Ground,
    HysteresisSwitch,
    Resistor,
)
from fchv_dae.core import System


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

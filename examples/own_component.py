"""Writing your own component: a supercapacitor with series resistance.

    python examples/own_component.py

A component declares its quantities (parameters, variables, connectors) as class
attributes and its physics as sympy equations; ``connect`` joins components
acausally (equal potentials, currents summing to zero). The model below charges
the supercapacitor from a 2.7 V source through a 50 mOhm wire and compares the
simulated voltage with the exact exponential.
"""

import numpy as np
import sympy as sp

import fchv_dae as fd
from fchv_dae.components.electrical import ConstantVoltage, Ground, OnePort, Resistor
from fchv_dae.core import POSITIVE, Parameter, System, Variable, der, simulate


class Supercapacitor(OnePort):
    """Capacitance C behind an equivalent series resistance R_esr.

    Equations: v = v_c + R_esr * i;  C * der(v_c) = i.
    """

    C = Parameter(100.0, "F", "capacitance (choice: a 100 F, 2.7 V cell)", bounds=POSITIVE)
    R_esr = Parameter(0.01, "ohm", "equivalent series resistance (choice)", bounds=(0.0, None))
    v_c = Variable(0.0, "V", "voltage across the capacitance (a state)")

    def equations(self):
        return super().equations() + [
            sp.Eq(self.v, self.v_c + self.R_esr * self.i),
            sp.Eq(self.C * der(self.v_c), self.i),
        ]


bench = System("supercap_bench", src=ConstantVoltage(V=2.7), wire=Resistor(R=0.05),
               cap=Supercapacitor(), gnd=Ground())
bench.connect(bench.src.p, bench.wire.p)
bench.connect(bench.wire.n, bench.cap.p)
bench.connect(bench.cap.n, bench.src.n, bench.gnd.p)

print(fd.inspect(bench, component="cap").structure_text())
t = np.linspace(0.0, 30.0, 61)
res = simulate(bench, t)  # xarray.Dataset: res["cap.v_c"], res["cap.i"], ...
tau = 100.0 * (0.05 + 0.01)  # C * (R_wire + R_esr)
exact = 2.7 * (1.0 - np.exp(-t / tau))
err = float(np.max(np.abs(res["cap.v_c"].values - exact)))
print(f"v_c(30 s) = {float(res['cap.v_c'][-1]):.4f} V (exact {exact[-1]:.4f} V); "
      f"largest error {err:.1e} V")
assert err < 1e-4, err

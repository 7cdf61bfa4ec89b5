"""Transmission: variable-ratio gear and differential (paper 2.4, Fig. 6-7).

Both are ideal (lossless, massless):
they relate speeds and torques algebraically, so they add no state and cannot
create a higher-index constraint.
"""

from __future__ import annotations

import sympy as sp

from ..core import (
    Component,
    Constant,
    Flange,
    Parameter,
    Port,
    RealInput,
    RealOutput,
    Variable,
)


class VariableRatioGear(Component):
    """Gear with ratio ``max(ratio0 - v_kmh * ratio_slope, ratio_min)``.

    Paper Fig. 6/7: ``-1/30*u(1)+5`` with u the vehicle speed in km/h.
    ``w_a = ratio * w_b`` and ``tau_b = -ratio * tau_a`` (power conserved).
    Connectors: flange_a (motor side), flange_b (wheel side), speed (RealInput,
    vehicle speed [m/s]), ratio_out (RealOutput: the variable ``ratio``).
    """

    flange_a = Port(Flange, "input (motor side)")
    flange_b = Port(Flange, "output (differential side)")
    speed = RealInput("vehicle speed", unit="m/s")
    ratio_out = RealOutput("current ratio", of="ratio")

    ratio0 = Parameter(5.0, "1", "ratio at standstill (paper Fig. 7)", bounds=(0.1, 50.0))
    ratio_slope = Parameter(1 / 30, "h/km", "ratio decrease per km/h (paper Fig. 7)",
                            bounds=(0.0, 1.0))
    ratio_min = Parameter(0.5, "1", "lower limit of the ratio above 135 km/h (choice)",
                          bounds=(1e-3, 50.0))
    kmh_per_mps = Constant(3.6, "(km/h)/(m/s)", "unit conversion")

    ratio = Variable(5.0, "1", "gear ratio w_a/w_b")

    def equations(self):
        return [
            sp.Eq(self.ratio, sp.Max(self.ratio0 - self.ratio_slope * self.kmh_per_mps
                                     * self.speed, self.ratio_min)),
            sp.Eq(self.flange_a.w, self.ratio * self.flange_b.w),
            sp.Eq(self.flange_b.tau, -self.ratio * self.flange_a.tau),
        ]


class Differential(Component):
    """Open differential: ``w_c = (w_1 + w_2)/2``, ``tau_1 = tau_2 = -tau_c/2``.

    Connectors: flange_c (carrier, input), flange_1, flange_2 (outputs).
    """

    flange_c = Port(Flange, "carrier (input)")
    flange_1 = Port(Flange, "output 1")
    flange_2 = Port(Flange, "output 2")

    def equations(self):
        return [
            sp.Eq(2 * self.flange_c.w, self.flange_1.w + self.flange_2.w),
            sp.Eq(self.flange_1.tau, self.flange_2.tau),
            sp.Eq(self.flange_c.tau + self.flange_1.tau + self.flange_2.tau, 0),
        ]

"""Fuel cell alone: the reference of a non-hybrid fuel-cell vehicle.

The stack follows the bus load, ``P_fc = P_motor/eta_fc``, so the battery
current is zero (the battery converter only holds the bus voltage); the DC-link
limit is what the stack alone can deliver, ``eta_fc P_max``, so a cycle whose
peaks need more is followed with a trace miss (the metrics say how large). No
regeneration: braking is all friction (a fuel cell cannot take energy back).
Its hydrogen against the hybrid strategies' is what hybridisation saves.
"""

from __future__ import annotations

import sympy as sp

from ..core import Assign, Discrete
from .interface import PEDAL_MODES, EnergyController


class FuelCellAlone(EnergyController):
    """Stack follows the load, no battery use (see the module docstring)."""

    controller_name = "fc_alone"
    summary = "no hybridisation: the stack follows the load, no regeneration (reference)"

    mode = Discrete(3, "1", "operating mode", labels=PEDAL_MODES, role="mode")

    def equations(self):
        brake, stop = sp.Eq(self.mode, 2), sp.Eq(self.mode, 3)
        return super().equations() + [
            sp.Eq(self.tau_ref, sp.Piecewise((0, stop), (0, brake),
                                             (self.ap.u * self.t_avail, True))),
            sp.Eq(self.brake_torque, sp.Piecewise((self.brake_demand, brake), (0, True))),
            sp.Eq(self.p_fc_want, self.follow_load()),
            sp.Eq(self.p_dc_max, self.eta_fc_path * self.p_fc_max.u),
            sp.Eq(self.motor_enable, sp.Piecewise((0, stop), (1, True))),
        ]

    def events(self):
        return super().events() + [Assign(self.mode, self.pedal_mode(), "mode (pedal and speed)")]

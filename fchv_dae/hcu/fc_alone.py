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

from ..core import Discrete
from .interface import PEDAL_MODES, EnergyController


class FuelCellAlone(EnergyController):
    """Stack follows the load, no battery use (see the module docstring)."""

    controller_name = "fc_alone"
    summary = "no hybridisation: the stack follows the load, no regeneration (reference)"

    mode = Discrete(3, "1", "operating mode", labels=PEDAL_MODES, role="mode")

    def equations(self):
        brake, stop = self.pedal_conditions()
        return super().equations() + [
            *self.drive_and_brake(brake, stop, regen=False),
            sp.Eq(self.p_fc_want, self.follow_load()),
            sp.Eq(self.p_dc_max, self.eta_fc_path * self.p_fc_max.u),
        ]

    def events(self):
        return super().events() + [self.pedal_mode()]

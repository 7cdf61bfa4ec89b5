"""NiMH battery: the paper's Shepherd-type generic model (paper Fig. 3-4).

Simulink generic battery model, 2007 form (Tremblay, Dessaint & Dekkiche,
IEEE VPPC 2007), one equation for charge and discharge, constant internal
resistance (the paper's assumptions).

Equations::

    d(it)/dt = i/3600                   it: extracted charge [A*h], i > 0 discharging
    Q        = q_factor * Q_rated       (paper's SOC equation: Q = 1.05 * 6.5 A*h)
    E        = E0 - K Q/(Q - it) + A exp(-B it)
    V_batt   = E - R i
    SOC      = 1 - it/Q                 (fraction; the paper plots 100*SOC in %)
    P_dis    = max(v_min (E - v_min)/R, 0)   discharge power capability (output)
    P_chg    = max(v_max (v_max - E)/R, 0) clip((1 - SOC)/soc_taper, 0, 1)
                                        charge power capability (output)

``P_dis`` is the power the pack delivers with its terminal voltage held at the
cut-off ``v_min`` (the HPPC definition of discharge power capability). The
terminal power ``V i = (E - R i) i`` has a fold at the matched load
``E^2/(4R)`` (``i = E/(2R)``, ``V = E/2``): beyond it the battery equations have
no solution. With ``v_min > E/2`` the capability stays below the fold, so a
controller that keeps the battery power under ``P_dis`` keeps a root.

``P_chg`` mirrors it at the highest terminal voltage ``v_max`` while charging,
and falls linearly to zero over the last ``soc_taper`` of charge (the
constant-voltage end of a charge), so a controller that respects it can never
fill the pack past SOC 1. Terminal events stop the simulation with
:class:`~fchv_dae.errors.TerminalEventError` when SOC falls to ``soc_min``
(before ``Q - it`` reaches zero and ``E`` becomes singular) or rises past 1 (a
controller ignored the charge capability).

Connectors: p, n (Pin; discharge current flows out of p), soc_out, p_dis_max_out,
p_chg_max_out, e_out, r_out (RealSignal outputs; the last two let a model-based
controller predict the battery current). States: it [A*h],
e_chem [J] (open-circuit energy delivered, integral of E*i), e_loss [J]
(R*i^2). Parameters: E0 [V], R [ohm], K [V], A [V], B [1/(A*h)], Q_rated
[A*h], q_factor [-], soc0 [-], soc_min [-], v_min [V], v_max [V], soc_taper [-].
"""

from __future__ import annotations

import sympy as sp

from ..core import (
    Component,
    Constant,
    Parameter,
    Pin,
    Port,
    RealSignal,
    Variable,
    When,
    der,
)


class Battery(Component):
    """Generic NiMH battery of the paper (200 V nominal, 6.5 A*h rated)."""

    p = Port(Pin, "positive terminal")
    n = Port(Pin, "negative terminal")
    soc_out = Port(RealSignal, "state of charge [-]", unit="1")
    p_dis_max_out = Port(RealSignal, "discharge power capability at v_min [W]", unit="W")
    p_chg_max_out = Port(RealSignal, "charge power capability at v_max [W]", unit="W")
    e_out = Port(RealSignal, "no-load voltage E [V] (for model-based controllers)", unit="V")
    r_out = Port(RealSignal, "internal resistance R [ohm] (for model-based controllers)",
                 unit="ohm")

    E0 = Parameter(214.023, "V", "battery constant voltage (paper Fig. 4)", bounds=(1.0, 2000.0))
    R = Parameter(0.69076, "ohm", "internal resistance (paper Fig. 4)", bounds=(1e-6, 100.0))
    K = Parameter(3.125, "V", "polarisation voltage (paper Fig. 4)", bounds=(0.0, 500.0))
    A = Parameter(24.0, "V", "exponential zone amplitude (paper Fig. 4)", bounds=(0.0, 500.0))
    B = Parameter(2.3077, "1/(A*h)", "exponential zone time constant inverse (paper Fig. 4)",
                  bounds=(0.0, 1e3))
    Q_rated = Parameter(6.5, "A*h", "rated capacity (paper Table 1)", bounds=(0.01, 1e4))
    q_factor = Parameter(1.05, "1", "maximum/rated capacity (paper SOC equation)",
                         bounds=(1.0, 2.0))
    soc0 = Parameter(0.7, "1", "initial state of charge (choice: 70 %, mid-way between the "
                     "HCU's SOC_low and SOC_up)", bounds=(0.0, 1.0))
    soc_min = Parameter(0.01, "1", "SOC at which the simulation stops: battery empty (choice)",
                        bounds=(0.0, 1.0))
    v_min = Parameter(150.0, "V", "minimum terminal voltage under load (cut-off) for the "
                      "discharge power capability (choice: 0.75 x 200 V nominal, the lowest "
                      "voltage of the paper's Fig. 4 discharge curve); must stay above E/2 "
                      "(~105 V), the matched-load fold", bounds=(1.0, 2000.0))
    v_max = Parameter(255.0, "V", "highest terminal voltage while charging, for the charge "
                      "power capability (choice: 1.53 V per NiMH cell x 167 cells of the "
                      "200 V pack)", bounds=(1.0, 2000.0))
    soc_taper = Parameter(0.05, "1", "last share of charge over which the charge capability "
                          "falls to zero (choice: constant-voltage end of charge)",
                          bounds=(1e-3, 0.5))
    s_per_h = Constant(3600.0, "s/h", "seconds per hour")

    # nominal: choice, 1 A h (15 % of the paper's 6.5 A h: SOC to 4.5e-7 per step at
    # the vehicle's reltol 3e-6)
    it = Variable(lambda c: (1 - c.soc0) * c.q_factor * c.Q_rated, "A*h",
                  "extracted charge", nominal=1.0)
    # nominals of i and v: choice, their order on the packaged cycles (|i| RMS 8-32 A,
    # v ~210 V): the Rosenbrock method holds the current to reltol * 20 A (6e-5 A at
    # the vehicle's 3e-6) instead of abstol 1e-8 A where it crosses zero (7-8 % fewer
    # step attempts per cycle with the other electrical nominals, H2 within 2e-8,
    # measured at reltol 1e-6)
    i = Variable(0.0, "A", "battery current (> 0 discharging)", nominal=20.0)
    v = Variable(210.0, "V", "terminal voltage V_batt", role="v_batt", nominal=200.0)
    e = Variable(210.0, "V", "no-load voltage E")
    soc = Variable(0.7, "1", "battery state of charge", role="soc")
    p_elec = Variable(0.0, "W", "terminal power V_batt*i (> 0 discharging)", role="p_batt")
    p_dis_max = Variable(12980.0, "W", "discharge power capability v_min*(E - v_min)/R")
    p_chg_max = Variable(9000.0, "W", "charge power capability v_max*(v_max - E)/R, tapered")
    e_chem = Variable(0.0, "J", "no-load energy delivered: integral of E*i", energy="released")
    e_loss = Variable(0.0, "J", "resistive loss: integral of R*i^2", energy="loss")

    @property
    def Q(self):
        """Maximum capacity Q = q_factor * Q_rated [A*h] (a sympy expression)."""
        return self.q_factor * self.Q_rated

    def equations(self):
        Q, it, i = self.Q, self.it, self.i
        return [
            sp.Eq(self.p.i + self.n.i, 0),
            sp.Eq(self.i, -self.p.i),
            sp.Eq(self.v, self.p.v - self.n.v),
            sp.Eq(self.s_per_h * der(it), i),
            sp.Eq(self.e, self.E0 - self.K * Q / (Q - it) + self.A * sp.exp(-self.B * it)),
            sp.Eq(self.v, self.e - self.R * i),
            sp.Eq(self.soc, 1 - it / Q),
            sp.Eq(self.p_elec, self.v * i),
            sp.Eq(der(self.e_chem), self.e * i),
            sp.Eq(der(self.e_loss), self.R * i**2),
            sp.Eq(self.soc_out.u, self.soc),
            sp.Eq(self.p_dis_max, sp.Max(self.v_min * (self.e - self.v_min) / self.R, 0)),
            sp.Eq(self.p_dis_max_out.u, self.p_dis_max),
            sp.Eq(self.p_chg_max, sp.Max(self.v_max * (self.v_max - self.e) / self.R, 0)
                  * sp.Min(1, sp.Max(0, (1 - self.soc) / self.soc_taper))),
            sp.Eq(self.p_chg_max_out.u, self.p_chg_max),
            sp.Eq(self.e_out.u, self.e),
            sp.Eq(self.r_out.u, self.R),
        ]

    def assertions(self):
        return [(self.soc0 > self.soc_min, "the initial SOC (battery.soc0) must be above the "
                 "empty limit battery.soc_min"),
                (self.v_min < self.v_max, "battery.v_min must be below battery.v_max")]

    def events(self):
        return [When("battery empty: soc<soc_min", self.soc - self.soc_min, -1,
                     terminal="the battery is empty (SOC reached soc_min); lower the load, "
                              "raise battery.soc0 or enlarge the fuel-cell share"),
                When("battery full: soc>1", self.soc - 1, +1,
                     terminal="the battery is full (SOC reached 1): the controller charged it "
                              "beyond its charge capability battery.p_chg_max")]

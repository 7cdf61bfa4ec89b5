"""The fuel-cell hybrid vehicle of Xuan, Kim & Kim (2011): its assembly
(``paper_fchv()``), its presentation (:data:`PRESENTATION`) and the hooks the
generic layers call (parameter paths, the charge limit, the value of battery
energy; the DP's quasi-static model in :mod:`.fchv_quasi_static` and
:mod:`.fchv_optimum`).

Every parameter is reachable by a dotted path (``stack.n_cells``,
``battery.soc0``, ``body.mass``, ``hcu.ap_threshold``, ...); ``vehicle.mass``
is accepted as a synonym of ``body.mass``. :meth:`FCHV.parameter_table` lists them
with units, defaults and descriptions.

>>> import fchv_dae as fd
>>> veh = fd.vehicles.paper_fchv()
>>> rows = {r["path"]: r for r in veh.parameter_table()}
>>> rows["stack.n_cells"]["default"], rows["hcu.ap_threshold"]["unit"]
(117.0, '1')
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..components.battery import Battery
from ..components.dcdc import BidirectionalConverter, UnidirectionalConverter
from ..components.driveline import Differential, VariableRatioGear
from ..components.driver import Driver
from ..components.electrical import Ground
from ..components.fuel_cell import LHV_H2, FuelCellStack
from ..components.motor import PMSM
from ..components.vehicle import RigidWheel, VehicleBody, Wheel
from ..core import System
from ..errors import ParameterError
from ..hcu import EnergyController
from ..hcu import get as controller_class
from .fchv_fc_system import fuel_cell_system
from .parameters import parameter_table
from .presentation import GENERIC, Fuel, Line, Panel, Presentation, Quantity, Store

#: synonyms accepted in parameter paths
PATH_SYNONYMS = {"vehicle.": "body."}

#: how the runs of this vehicle are reported (fchv_dae.vehicles.presentation)
#: a negative SOC-corrected hydrogen explained (``fchv optimal --soc-final 0.95``)
_CORRECTED_NEG = ("below 0: the battery ended with more charge than it started, worth "
                  "more hydrogen than the run consumed; the correction credits that charge")

PRESENTATION = Presentation(
    fuel=Fuel(role="h2_mass", key="h2", name="hydrogen", lhv=LHV_H2, symbol="H2"),
    store=Store(role="soc", key="soc", name="battery", symbol="SOC"),
    lead=("speed", "speed_ref", "ap", "mode", "soc", "p_fc", "p_batt", "p_motor",
          "p_friction_brake", "h2_mass"),
    panels=(
        Panel("speed [km/h]", (Line("speed", "vehicle", 3.6),)),
        Panel("AP [-]", (Line("ap", "pedal AP"),)),
        Panel("mode", (Line("mode", "mode"),)),
        Panel("demand [kW]", (Line("p_motor", "motor (electrical)", 1e-3, "0.55", wide=True),
                              Line("p_friction_brake", "friction brakes (dissipated)", 1e-3,
                                   "C3")), zero_line=True),
        Panel("sources [kW]", (Line("p_fc", "FC stack", 1e-3, "C0"),
                               Line("p_batt", "battery (> 0 discharging)", 1e-3, "C1")),
              zero_line=True),
        Panel("SOC [-]", (Line("soc", "battery SOC"),)),
        Panel("H$_2$ consumed [g]", (Line("h2_mass", "hydrogen", 1e3),)),
    ),
    headline=(
        Quantity("h2_consumed_g", "hydrogen consumed", "g", "{:.2f}"),
        Quantity("h2_g_per_100km", "hydrogen per 100 km", "g/100km", "{:.1f}"),
        Quantity("distance_km", "distance", "km", "{:.3f}"),
        Quantity("h2_corrected_g", "hydrogen, SOC-corrected", "g", "{:.2f}", _CORRECTED_NEG),
        Quantity("soc_initial", "SOC initial", "-", "{:.4f}"),
        Quantity("soc_final", "SOC final", "-", "{:.4f}"),
        *GENERIC.headline[1:],
    ),
    optimum_headline=(
        Quantity("h2_consumed_g", "hydrogen consumed", "g", "{:.3f}"),
        Quantity("h2_corrected_g", "hydrogen, SOC-corrected", "g", "{:.3f}", _CORRECTED_NEG),
        Quantity("h2_g_per_100km", "hydrogen per 100 km", "g/100km", "{:.1f}"),
        Quantity("soc_initial", "SOC initial", "-", "{:.4f}"),
        Quantity("soc_final", "SOC final", "-", "{:.4f}"),
        Quantity("soc_step", "SOC grid step", "-", "{:.2g}"),
        Quantity("p_step_w", "stack power step", "W", "{:.4g}"),
        Quantity("run_time_s", "run time", "s", "{:.2f}"),
    ),
    metric_ranges={"soc_initial": (0.0, 1.0), "soc_final": (0.0, 1.0)},
)




#: rows in both headline tables of ``paper_fchv(fc_system="bop")``
_STARTS = Quantity("fc_starts", "FC starts", "-", "{:.0f}")
_LOSS = Quantity("fc_degradation_pct", "FC voltage loss", "%", "{:.5f}")
_COST = Quantity("running_cost", "running cost", "$", "{:.3f}")

#: the presentation of ``paper_fchv(fc_system="bop")``: the paper's, with the
#: fuel-cell system's lifetime and running cost in the headline
PRESENTATION_BOP = dataclasses.replace(
    PRESENTATION,
    headline=PRESENTATION.headline[:6] + (
        _STARTS,
        Quantity("fc_load_cycles", "FC load cycles", "-", "{:.1f}"),
        _LOSS,
        Quantity("fc_degradation_start_pct", "  by starts", "%", "{:.5f}"),
        Quantity("fc_degradation_load_pct", "  by load changes", "%", "{:.5f}"),
        Quantity("fc_degradation_idle_pct", "  by idling", "%", "{:.5f}"),
        Quantity("fc_degradation_high_pct", "  by high power", "%", "{:.5f}"),
        Quantity("h2_cost", "hydrogen cost", "$", "{:.3f}"),
        Quantity("fc_degradation_cost", "stack wear", "$", "{:.3f}"),
        _COST,
    ) + PRESENTATION.headline[6:],
    optimum_headline=PRESENTATION.optimum_headline[:3] + (
        _STARTS,
        _LOSS,
        Quantity("fc_degradation_load_pct", "  load changes (post hoc)", "%", "{:.5f}"),
        _COST,
        Quantity("fc_min_on_violations", "on-spells < t_min_on", "-", "{:.0f}"),
        Quantity("fc_min_off_violations", "off-spells < t_min_off", "-", "{:.0f}"),
        Quantity("wear_weight", "wear weight", "-", "{:.3g}"),
    ) + PRESENTATION.optimum_headline[3:],
    metric_ranges={**PRESENTATION.metric_ranges, "fc_degradation_pct": (0.0, 100.0),
                   "running_cost": (0.0, float("inf"))},
)


class FCHV(System):
    """Fuel-cell hybrid vehicle: stack + one-way DC/DC, battery + two-way DC/DC on a
    500 V bus, PMSM, variable-ratio gear, differential, two wheels, body, driver and
    an energy-management controller (any :class:`~fchv_dae.hcu.EnergyController`).
    """

    presentation = PRESENTATION

    @staticmethod
    def resolve_path(path: str) -> str:
        """Map a user path to the model's (``vehicle.mass`` -> ``body.mass``)."""
        for a, b in PATH_SYNONYMS.items():
            if path.startswith(a):
                return b + path[len(a):]
        return path

    @property
    def energy_controller(self) -> EnergyController:
        """The vehicle's energy-management controller component."""
        (ctrl,) = [c for c in self.children.values() if isinstance(c, EnergyController)]
        return ctrl

    def assertions(self):
        return self.energy_controller.stack_assertions(self.stack)

    def advisories(self):
        return self.energy_controller.stack_advisories(self.stack)

    def soc_charge_limit(self, values: dict) -> float:
        """The SOC above which the vehicle's strategies charge no more: the
        controller's SOC_up (``<controller>.soc_high``; the interface's charge cap),
        the upper end of the DP's SOC range."""
        return float(values[f"{self.energy_controller.path}.soc_high"])

    def fuel_per_joule_idle(self, ds, values: dict) -> float | None:
        """Hydrogen [kg] per joule of battery energy for a run in which the stack
        delivered almost nothing (the charge correction's value then): the stack on
        its static curve ``V(i) = e_oc - tafel ln(i/i0) - r i`` (its declared outputs,
        at the run's start) at the power that delivers the battery's net energy
        over the run's duration, ``N M_H2 / (2 F V)`` per joule at that current. None
        when the Dataset lacks the stack's curve (a ``variables=`` selection)."""
        st = self.stack
        names = [f"{st.path}.{n}" for n in ("e_oc", "tafel", "i0", "r_out", "v_lhv_out")]
        e_name = [n for n in ds.variables if ds.variables[n].attrs.get("energy_role")
                  == "released"]
        if any(n not in ds.variables for n in names) or not e_name:
            return None
        e_oc, tafel, i0, r, v_lhv = (float(ds.variables[n].values[0]) for n in names)
        duration = float(ds.time.values[-1] - ds.time.values[0])
        released = sum(float(ds.variables[n].values[-1] - ds.variables[n].values[0])
                       for n in e_name)
        power = abs(released) / max(duration, 1.0)
        i = np.geomspace(max(i0, 1e-6), 1e4, 4001)
        p_curve = (e_oc - tafel * np.log(i / i0) - r * i) * i
        top = int(np.argmax(p_curve))  # the curve's rising branch, up to its peak power
        if power > p_curve[top]:
            return None
        k = min(int(np.searchsorted(p_curve[:top + 1], power)), top)
        volts = p_curve[k] / i[k]
        lhv = float(st.value("dH0")) / float(st.value("M_H2"))  # J/kg
        return v_lhv / volts / lhv  # N M_H2/(2 F V) = 1/(eta LHV), eta = V/v_lhv

    # ------------------------------------------------ the DP (fchv_dae.optimal)
    def optimum(self, cycle, params: dict | None = None, **options):
        """:func:`fchv_dae.optimal` for this vehicle (:mod:`.fchv_optimum`)."""
        from .fchv_optimum import optimal

        return optimal(self, cycle, params=params, **options)

    def replay(self, cycle, p_fc, params: dict | None = None, **options) -> dict:
        """:func:`fchv_dae.optimal.replay` for this vehicle (:mod:`.fchv_replay`)."""
        from .fchv_replay import replay

        return replay(self, cycle, p_fc, params=params, **options)

    @staticmethod
    def simulate_optimum(dp, params: dict | None = None, cycle=None):
        """:func:`fchv_dae.optimal.simulate_optimum` for this vehicle."""
        from .fchv_replay import simulate_optimum

        return simulate_optimum(dp, params=params, cycle=cycle)

    def tune_to_cycle(self, run):
        """The run of :func:`fchv_dae.simulate`, tuned to the whole cycle where the
        controller needs it (:meth:`EnergyController.tune_to_cycle`)."""
        return self.energy_controller.tune_to_cycle(run)

    def path_hint(self, path: str) -> str | None:
        """Why ``path`` is not a parameter here, when it belongs to another
        registered controller (``ecms.s0`` on the HCU vehicle); else None."""
        from ..hcu import REGISTRY

        head = path.split(".", 1)[0]
        if head in self.children or head not in REGISTRY:
            return None
        mine = type(self.energy_controller).controller_name or "controller"
        return (f"unknown parameter {path!r}: {head!r} is another controller, this vehicle "
                f"runs {mine!r}; select it with --controller {head} "
                f"(Python: paper_fchv(controller={head!r}))")

    def provenance(self) -> dict:
        """Dataset attributes that say what was simulated (the controller)."""
        ctrl = self.energy_controller
        return {"controller": type(ctrl).controller_name or type(ctrl).__name__,
                "controller_class": f"{type(ctrl).__module__}.{type(ctrl).__qualname__}"}

    def expected_ranges(self) -> dict:
        """End-of-run ranges (sympy of parameters) the metrics check: the final SOC
        within the controller's window."""
        return {"soc_final": self.energy_controller.soc_window()}

    def parameter_table(self) -> list[dict]:
        """Every parameter: path, default, unit, description, bounds
        (:func:`fchv_dae.vehicles.parameter_table`)."""
        return parameter_table(self)


def _controller(controller) -> EnergyController:
    if isinstance(controller, EnergyController):
        if controller._parent is not None:
            raise ParameterError("controller: this controller instance is already part of a "
                                 "vehicle; pass a new instance (or its name)")
        return controller
    if isinstance(controller, str):
        return controller_class(controller)()
    if isinstance(controller, type) and issubclass(controller, EnergyController):
        return controller()
    raise ParameterError(f"controller = {controller!r}: give a registered name "
                         "(fchv controllers), an EnergyController subclass or an instance")


#: the fuel-cell systems of paper_fchv(fc_system=...)
FC_SYSTEMS = ("bare", "bop")


def paper_fchv(n_cells: int = 117, controller="hcu", tyres: str = "slip",
               fc_system: str = "bare") -> FCHV:
    """The paper's FCHV (Table 1, Table 2, Fig. 9).

    ``controller``: a registered name (``"hcu"``, the paper's HCU, default;
    ``"ecms"``; see ``fchv controllers``), an
    :class:`~fchv_dae.hcu.EnergyController` subclass or instance. Its parameters
    are reached under its registered name (``hcu.ap_threshold``,
    ``ecms.s0``), or ``controller.`` for an unregistered one.

    ``fc_system``: ``"bare"`` (default: the paper's bare stack, no limits) or
    ``"bop"`` (the fuel-cell system as on a car: air supply, cooling and auxiliary
    loads on the stack, start/stop with minimum times, a start cost and a power slew
    limit between the controller and the converter, and the stack's lifetime:
    :mod:`fchv_dae.components.fuel_cell_system`, :mod:`fchv_dae.hcu.operating_limits`).

    ``tyres``: ``"slip"`` (default: a Pacejka tyre per axle, wheel speed and
    vehicle speed are two states) or ``"rigid"`` (no slip: the wheels, of the
    same inertia, roll with the body; a higher-index DAE reduced by the core).
    """
    wheels = {"slip": Wheel, "rigid": RigidWheel}
    if tyres not in wheels:
        raise ParameterError(f"paper_fchv(tyres={tyres!r}): tyres must be one of "
                             f"{', '.join(map(repr, wheels))}")
    if fc_system not in FC_SYSTEMS:
        raise ParameterError(f"paper_fchv(fc_system={fc_system!r}): fc_system must be one of "
                             f"{', '.join(map(repr, FC_SYSTEMS))}")
    ctrl = _controller(controller)
    cname = type(ctrl).controller_name or "controller"
    v = FCHV(
        "paper_fchv",
        stack=FuelCellStack.paper(n_cells=n_cells),
        fc_conv=UnidirectionalConverter(),
        battery=Battery(),
        batt_conv=BidirectionalConverter(),
        motor=PMSM(),
        gear=VariableRatioGear(),
        diff=Differential(),
        wheel_f=wheels[tyres](),
        wheel_r=wheels[tyres](),
        body=VehicleBody(),
        driver=Driver(),
        gnd_fc=Ground(),
        gnd_batt=Ground(),
        gnd_bus=Ground(),
    )
    v.add(cname, ctrl)
    c = v.connect
    if fc_system == "bop":
        fuel_cell_system(v, ctrl)
        v.presentation = PRESENTATION_BOP
    else:
        c(v.stack.p_nominal_out, ctrl.p_fc_nominal)
        c(v.stack.p_max_out, ctrl.p_fc_max)
        c(ctrl.p_fc_ref_out, v.fc_conv.p_ref)
        c(ctrl.p_dc_max_out, v.motor.p_dc_max)
    # electrical: two low-side circuits and the 500 V bus
    c(v.stack.p, v.fc_conv.lp)
    c(v.stack.n, v.fc_conv.ln, v.gnd_fc.p)
    c(v.battery.p, v.batt_conv.lp)
    c(v.battery.n, v.batt_conv.ln, v.gnd_batt.p)
    c(v.fc_conv.hp, v.batt_conv.hp, v.motor.p)
    c(v.fc_conv.hn, v.batt_conv.hn, v.motor.n, v.gnd_bus.p)
    # mechanical
    c(v.motor.flange, v.gear.flange_a)
    c(v.gear.flange_b, v.diff.flange_c)
    c(v.diff.flange_1, v.wheel_f.flange)
    c(v.diff.flange_2, v.wheel_r.flange)
    c(v.wheel_f.body, v.wheel_r.body, v.body.body)
    # signals: the controller interface (fchv_dae.hcu.interface)
    c(v.body.speed_out, v.gear.speed, ctrl.speed, v.driver.speed)
    c(v.body.fz_out, v.wheel_f.fz, v.wheel_r.fz)
    c(v.body.beta_out, v.driver.beta)
    c(v.driver.ap_out, ctrl.ap)
    c(v.battery.soc_out, ctrl.soc)
    c(v.battery.p_dis_max_out, ctrl.p_batt_dis)
    c(v.battery.p_chg_max_out, ctrl.p_batt_chg)
    c(v.battery.e_out, ctrl.batt_e)
    c(v.battery.r_out, ctrl.batt_r)
    c(v.motor.t_max_out, ctrl.t_max)
    c(v.motor.p_elec_out, ctrl.p_motor)
    c(v.motor.w_out, ctrl.w_motor)
    c(v.gear.ratio_out, ctrl.ratio)
    c(v.stack.e_oc_out, ctrl.fc_e_oc)
    c(v.stack.tafel_out, ctrl.fc_tafel)
    c(v.stack.i0_out, ctrl.fc_i0)
    c(v.stack.r_out, ctrl.fc_r)
    c(v.stack.v_lhv_out, ctrl.fc_v_lhv)
    c(ctrl.tau_ref_out, v.motor.tau_ref)
    c(ctrl.brake_out, v.wheel_f.brake, v.wheel_r.brake)
    c(ctrl.motor_enable_out, v.motor.enable)
    c(ctrl.f_drive_max_out, v.driver.f_drive_max)
    # the driver's and the controller's copies of vehicle data follow the vehicle
    # (exact relations: the same formulas gave their documented defaults)
    b = v.bind
    b(v.driver.m_est, v.body.mass + (v.wheel_f.Iw + v.wheel_r.Iw) / v.wheel_f.re ** 2)
    b(v.driver.c_aero_est, v.body.cd * v.body.area * v.body.rho / 2)
    b(v.driver.f_roll_est, v.body.crr * v.body.mass * v.body.g)
    b(v.driver.w_est, v.body.mass * v.body.g)
    b(ctrl.wheel_radius, v.wheel_f.re)
    b(ctrl.brake_torque_max, v.driver.f_brake_max * v.wheel_f.re)
    b(ctrl.hold_torque, v.driver.f_brake_max * v.wheel_f.re)
    b(ctrl.eta_batt_path, v.batt_conv.eta)
    b(ctrl.eta_fc_path, v.fc_conv.eta)
    return v

"""The dynamic-programming optimum of the hydrogen consumption on a drive cycle.

State: battery SOC on a uniform grid. Control: the stack's electrical power on
a uniform grid over ``[0, P_max]`` (0 = fuel cell off). Stage cost: the
hydrogen mass the stack consumes over the step. Constraint: final SOC at least
the target (the initial SOC unless given), enforced by a terminal penalty
``kappa * max(target - SOC_N, 0)`` with ``kappa`` ten times the largest
hydrogen value of a unit of SOC (charging the battery from the stack at its
worst efficiency), so falling short is never cheaper than charging, and the
cost-to-go stays finite for the interpolation; the target is checked reachable
first. Infeasible (SOC, power) pairs (battery beyond its discharge or charge
capability, SOC outside the grid) cost infinity.

Time: steps of ``dt`` along the cycle. The powertrain's demand (motor power,
regenerative range) is control independent and is averaged over each step by
Gauss-Legendre quadrature of the quasi-static chain at ``n_quad`` points; the
battery's SOC update uses the step-mean battery power and the no-load voltage
at the start of the step (explicit Euler: the voltage changes by < 0.01 % per
step).

A vehicle with the fuel-cell system (``paper_fchv(fc_system="bop")``) has the problem
of :mod:`.fchv_onoff` instead: the state (SOC, on), the control the *net* system power
(the stack's less its balance of plant's) or off, the objective hydrogen plus a start's
purge and, weighted by ``wear_weight``, the stack's wear as hydrogen-equivalent money.
The bare vehicle's problem and its results are those above, bit for bit.

>>> import fchv_dae as fd
>>> ds = fd.optimal(fd.vehicles.paper_fchv(), "ECE15", soc_step=2e-3, p_step=500.0)
>>> ds.attrs["soc_final"] >= ds.attrs["soc_target"] - 1e-9
True
"""

from __future__ import annotations

import json
import math
import time as _time

import numpy as np
import xarray as xr

from .. import __version__
from ..core.results import utc_now
from ..errors import GridError, InfeasibleCycleError, UnreachableTargetError
from ..optimal.dp import DPResult, dynamic_programming, reachable, rollout
from .fchv_onoff import OnOff
from .fchv_quasi_static import Problem, QuasiStaticFCHV, _controls


def _resolve(vehicle, cycle, params):
    from .. import cycles as _cycles
    from ..core import cached_model
    from ..simulation import check_params, vehicle_options

    if isinstance(cycle, str):
        cycle = _cycles.get(cycle)
    model = cached_model(vehicle, vehicle_options(vehicle))
    user, values = check_params(model, params)
    return cycle, user, values


def _soc_grid(soc0, target, step, lo, hi):
    if not (math.isfinite(step) and step > 0):
        raise GridError(f"soc_step = {step} must be a positive fraction")
    if not lo < hi:
        raise GridError(f"soc_bounds = ({lo}, {hi}): the lower bound must be below the upper")
    for name, s in (("initial SOC", soc0), ("soc_final", target)):
        if not lo <= s <= hi:
            raise GridError(f"{name} = {s:.4f} lies outside the SOC grid [{lo:.4f}, {hi:.4f}]")
    # the grid holds the target: the terminal penalty's kink at the target is then a
    # grid node, so its interpolation is exact (anchored at the initial SOC, a target
    # between two nodes made the optimum end up to 3 steps above it: ECE15 to 0.70004
    # ended at 0.7015, +1.3 % of hydrogen)
    n_lo = int(math.floor((target - lo) / step + 1e-9))
    n_hi = int(math.floor((hi - target) / step + 1e-9))
    if n_lo + n_hi + 1 < 5:
        raise GridError(f"soc_step = {step:g} is too coarse: the SOC range [{lo:.4f}, "
                        f"{hi:.4f}] holds {n_lo + n_hi + 1} grid points, at least 5 needed")
    return target + step * np.arange(-n_lo, n_hi + 1)


def optimal(vehicle, cycle, params: dict | None = None, soc_final: float | None = None,
            soc_step: float = 5e-4, p_step: float = 50.0, dt: float = 1.0,
            soc_bounds: tuple[float, float] | None = None, soc_window: float = 0.05,
            n_quad: int = 2, wear_weight: float = 0.0, start_cost: bool = True,
            min_on_off: bool = False, progress=None) -> xr.Dataset:
    """Minimum-hydrogen operation of ``vehicle`` on ``cycle`` by dynamic programming.

    Parameters
    ----------
    vehicle : FCHV
        For example ``fchv_dae.vehicles.paper_fchv()``; its component equations
        and parameter values define the quasi-static model.
    cycle : DriveCycle or str
        A cycle or a name for :func:`fchv_dae.cycles.get`.
    params : dict, optional
        Parameter values by dotted path, as for :func:`fchv_dae.simulate`.
    soc_final : float, optional
        Lowest admissible final SOC (default: the initial SOC ``battery.soc0``).
    soc_step : float
        SOC grid step [-] (default 0.0005: halving it and ``p_step`` changes the
        hydrogen by < 0.1 % on ECE15 and NEDC).
    p_step : float
        Largest stack power step of the control grid [W] (default 50).
    dt : float
        Time step [s] (default 1).
    soc_bounds : (float, float), optional
        SOC range of the grid, inside the battery's range ``battery.soc_min`` to 1.
        Default: the SOC range of a coarse solution over the range the vehicle's
        strategies may use (``battery.soc_min`` to the SOC above which no strategy
        charges, the controller's ``soc_high``: 0.8 by default; the initial and
        final SOC always inside), four times the steps, ``soc_window`` either side,
        widened automatically while the optimum reaches its edge. The charge limit
        is the strategies' own rule (the controller interface caps every charge
        at SOC_up), so the optimum is the best any of them could reach; before,
        the grid went to a full battery and WLTC 3b's optimum charged to 0.89,
        which no strategy may.
    soc_window : float
        Margin of the default SOC window around the coarse solution (default 0.05).
    n_quad : int
        Gauss-Legendre points per step for the powertrain demand (default 2).
    wear_weight : float
        Only for a vehicle with the fuel-cell system (:mod:`.fchv_onoff`): the weight
        ``w`` of the stack's wear in the objective, as hydrogen-equivalent money
        (default 0: hydrogen alone).
    start_cost : bool
        Only for a vehicle with the fuel-cell system: count a start's purge hydrogen
        (and, with ``wear_weight``, its wear) in the objective (default True); False
        makes starts free to the DP (the run still reports what they cost).
    min_on_off : bool
        Only for a vehicle with the fuel-cell system: enforce the operating limits'
        minimum on and off times with a timer state (default False: reported as
        violations, not enforced; :mod:`.fchv_onoff`).
    progress : callable, optional
        ``progress(done, total)`` after each stage of each backward pass (the coarse
        one, then the fine one, again when the window widens: :mod:`fchv_dae.progress`).

    Returns
    -------
    xarray.Dataset
        ``soc``, ``h2_mass`` (cumulative) on ``time``; ``p_fc``, ``p_batt``,
        ``p_batt_bus``, ``p_motor``, ``i_fc``, ``i_batt`` per step; the totals,
        grid settings and parameter values in the attributes.
    """
    t_start = _time.perf_counter()
    cycle, user, values = _resolve(vehicle, cycle, params)
    qs = QuasiStaticFCHV(vehicle, values)
    prob = Problem(qs, cycle, dt=dt, n_quad=n_quad)
    soc0 = float(values[f"{qs.battery.path}.soc0"])
    target = soc0 if soc_final is None else float(soc_final)
    if not math.isfinite(target):
        raise GridError(f"soc_final = {soc_final} must be a finite fraction")
    lo, hi = _grid_range(vehicle, values, qs, soc0, target, soc_bounds)
    _soc_grid(soc0, target, float(soc_step), lo, hi)  # argument checks
    ctl = _controller(vehicle, qs, prob, p_step, wear_weight, start_cost, min_on_off)
    p, i_fc, fc_bus = ctl.p, ctl.i_fc, ctl.fc_bus
    trans = ctl.trans

    # a single step's largest SOC change must span grid steps, else the DP cannot see it
    it0, e0, _, _ = qs.battery_state(np.array([soc0]))
    d_full = abs(float(qs.soc_after(it0, qs.battery_current(
        e0, qs.bus_to_battery(-fc_bus[-1:])), prob.h.max())[0]) - soc0)
    if soc_step > d_full:
        raise GridError(f"soc_step = {soc_step:g} is too coarse: one {prob.h.max():g} s step "
                        f"at full stack power changes the SOC by {d_full:.2g}; use soc_step "
                        f"<= {d_full:.2g}")
    prob.battery_grid(np.array([lo, hi]), hi)
    _check_reachable(prob, trans, soc0, target, lo, hi, cycle, tol=0.01 * float(soc_step))
    # terminal penalty: 10x the largest hydrogen value of one unit of SOC (hydrogen per
    # joule at the bus at the stack's worst point, times the cells' energy per unit SOC
    # at their highest voltage, over a converter-and-battery path efficiency >= 0.5)
    q_ah = float(qs.battery_state(np.array([0.0]))[0][0])
    e_max = float(np.max(qs.battery_state(np.linspace(lo, hi, 101))[1]))
    worst = ctl.worst_cost_per_joule()  # g/J at the bus
    kappa = 10.0 * worst * e_max * q_ah * 3600.0 / 0.5

    def terminal(s):
        return kappa * np.maximum(target - np.asarray(s, float), 0.0)

    # the SOC window: the given bounds, or the SOC range of a coarse solution over the
    # battery's whole range (4x the steps) +- soc_window, widened (doubled margin) while
    # the optimum comes within two grid steps of an edge that is not a physical limit
    width = float(soc_window)
    if not (math.isfinite(width) and width > 0):
        raise GridError(f"soc_window = {soc_window} must be a positive fraction")
    t_dp = _time.perf_counter()
    if soc_bounds is None:
        sub = ctl.coarse_controls()
        c_step = min(4 * float(soc_step), 0.8 * d_full)
        grid = _soc_grid(soc0, target, c_step, lo, hi)
        prob.battery_grid(grid, grid[-1])
        coarse = ctl.solve(grid, terminal, sub, progress)
        try:
            s_c = ctl.roll(coarse, soc0, sub)[0]
            span = (min(s_c.min(), soc0, target), max(s_c.max(), soc0, target))
        except ValueError:
            # the coarse controls (every 4th power) cannot follow a cycle at the
            # powertrain's limit: the fine pass then takes the battery's whole range
            span = (lo, hi)
    found, width = _solve_in_window(prob, ctl, terminal, soc0, target, float(soc_step), lo,
                                    hi, span if soc_bounds is None else None, width,
                                    cycle, p, progress)
    grid, res, soc, u, cost = found
    t_dp = _time.perf_counter() - t_dp
    ds = _dataset(prob, res, soc, u, ctl.hydrogen(u, cost), p, i_fc, fc_bus, soc0, target,
                  kappa)
    h = grid[1] - grid[0]
    lam = _value_of_soc(ctl, res, grid, soc0)
    ds.attrs.update({
        # to the initial SOC, as the simulator's metric (not to soc_final's target)
        "h2_corrected_g": ds.attrs["h2_consumed_g"] + lam * (soc0 - ds.attrs["soc_final"]),
        "h2_value_of_soc_g": lam,
        "soc_step": float(h), "n_soc": int(grid.size), "soc_window": width,
        "soc_grid_min": float(grid[0]),
        "soc_grid_max": float(grid[-1]), "p_step_w": float(p[1] - p[0]),
        "n_power": int(p.size), "p_fc_max_w": float(p[-1]), "dt_s": float(dt),
        "n_quad": int(n_quad), "terminal_penalty_g_per_soc": kappa,
        "charge_limit": int(qs.has_charge_limit),
        "cycle": cycle.name, "cycle_source": cycle.source,
        "vehicle": getattr(vehicle, "_name", "vehicle"),
        "fchv_dae_version": __version__,
        "user_parameters": json.dumps(user, sort_keys=True),
        # "parameters", as a simulation's file (until 0.1: "parameter_values", still read)
        "parameters": json.dumps({k: float(v) for k, v in sorted(values.items())}),
        "run_time_s": _time.perf_counter() - t_start, "dp_time_s": t_dp,
    })
    ctl.report(ds, u, cost)
    return ds


def _grid_range(vehicle, values, qs, soc0, target, soc_bounds) -> tuple[float, float]:
    """The SOC range of the grid: ``soc_bounds`` checked against the battery's range,
    or the battery's lowest SOC to the strategies' charge limit (the initial and
    final SOC always inside)."""
    phys = (float(values[f"{qs.battery.path}.soc_min"]), 1.0)
    if soc_bounds is not None:
        lo, hi = (float(b) for b in soc_bounds)
        if lo < phys[0] or hi > phys[1]:
            raise GridError(f"soc_bounds = ({lo}, {hi}) must lie inside the battery's range "
                            f"[{phys[0]}, {phys[1]}] (battery.soc_min to a full battery)")
        return lo, hi
    limit = getattr(vehicle, "soc_charge_limit", None)
    top = min(phys[1], float(limit(values))) if limit is not None else phys[1]
    return phys[0], max(top, soc0, target)


def _controller(vehicle, qs, prob, p_step, wear_weight, start_cost, min_on_off):
    """The DP's controls: the stack's power alone, or with the fuel-cell system its
    on/off state too (:mod:`.fchv_onoff`)."""
    if qs.fc_system is None:
        if wear_weight != 0.0 or start_cost is not True or min_on_off:
            raise GridError(f"wear_weight, start_cost and min_on_off are options of a "
                            f"vehicle with the "
                            f"fuel-cell system; {getattr(vehicle, '_name', 'this vehicle')} "
                            "has none")
        return _Plain(prob, *_controls(qs, float(p_step)))
    return OnOff(prob, qs.fc_system, float(p_step), wear_weight, start_cost, min_on_off)


def _solve_in_window(prob, ctl, terminal, soc0, target, soc_step, lo, hi, span, width,
                     cycle, p, progress):
    """The fine DP on the SOC window ``span`` +- ``width`` (``span`` None: the grid's
    whole range ``lo``-``hi``), the window doubled while the optimum comes within two
    grid steps of an edge that is not a limit; ``(found, width)``, ``found`` =
    ``(grid, result, soc, controls, cost)``."""
    solved = set()  # the grids solved: a window that cannot widen further ends the loop
    found = None
    while True:
        wlo, whi = (lo, hi) if span is None else (
            max(lo, span[0] - width), min(hi, span[1] + width))
        grid = _soc_grid(soc0, target, soc_step, wlo, whi)
        if (grid.size, float(grid[0])) in solved:
            break  # the window cannot widen further: the optimum is at a limit
        solved.add((grid.size, float(grid[0])))
        prob.battery_grid(grid, grid[-1])  # the window caps the charge (friction brakes)
        res = ctl.solve(grid, terminal, progress=progress)
        try:
            found = (grid, res, *ctl.roll(res, soc0))
        except ValueError:
            found = None
            if span is not None:
                width = max(whi - wlo, hi - lo)  # no path in the window: the whole range
                continue
            break
        soc = found[2]
        edge = 2 * soc_step
        # an edge within half a step of a limit is that limit (the grid is built in whole
        # steps from the target: 0.7 + 200 x 0.0005 = 0.7999999999999999 < 0.8 kept the
        # window widening forever once the optimum reached a charge limit of 0.8)
        touch = ((grid[0] > lo + soc_step / 2 and soc.min() < grid[0] + edge)
                 or (grid[-1] < hi - soc_step / 2 and soc.max() > grid[-1] - edge))
        if span is None or not touch:
            break
        width *= 2
    if found is None:
        raise InfeasibleCycleError(
            f"{cycle.name} cannot be followed from SOC {soc0:.3f} with the battery within "
            f"its limits on the SOC grid [{grid[0]:.4f}, {grid[-1]:.4f}] (steps "
            f"{soc_step:g}, {p[1] - p[0]:.0f} W): the cycle is at the powertrain's limit; "
            "a finer grid (soc_step, p_step) may find a path")
    return found, width


def _value_of_soc(ctl, res, grid, soc0) -> float:
    """The optimum's marginal value of charge at the initial SOC [g per unit SOC]: the
    slope of the initial cost-to-go over the three grid points around it (NaN where one
    is infeasible)."""
    h = grid[1] - grid[0]
    j0 = ctl.initial_cost_to_go(res)
    k0 = int(round((soc0 - grid[0]) / h))
    sl = j0[max(k0 - 1, 0):k0 + 2]
    return float(-(sl[-1] - sl[0]) / (h * (len(sl) - 1))) if np.all(np.isfinite(sl)) else \
        float("nan")


class _Plain:
    """The controls of a vehicle without the fuel-cell system: the stack's power grid, the
    stage cost its hydrogen (the calls of the solver exactly as before the on/off state:
    the bare vehicle's optimum is bit-identical)."""

    def __init__(self, prob, p, i_fc, mdot, fc_bus):
        self.prob, self.p, self.i_fc, self.mdot, self.fc_bus = prob, p, i_fc, mdot, fc_bus

    def trans(self, k, soc):
        return self.prob.transition(k, soc, self.fc_bus, self.mdot)

    def worst_cost_per_joule(self):
        return float(np.max(self.mdot[1:] * 1e3 / self.fc_bus[1:]))

    def coarse_controls(self):
        return np.unique(np.r_[np.arange(0, self.p.size, 4), self.p.size - 1])

    def solve(self, grid, terminal, sub=None, progress=None):
        trans = self.trans if sub is None else (lambda k, x: self.prob.transition(
            k, x, self.fc_bus[sub], self.mdot[sub]))
        res = dynamic_programming(grid, self.prob.n_steps, trans, terminal, progress)
        res = _ExactTerminal(res.grid, res.cost_to_go, terminal)
        return res

    def roll(self, res, soc0, sub=None):
        trans = self.trans if sub is None else (lambda k, x: self.prob.transition(
            k, x, self.fc_bus[sub], self.mdot[sub]))
        return rollout(res, soc0, trans)

    def hydrogen(self, u, cost):
        return cost

    def initial_cost_to_go(self, res):
        return res.cost_to_go[0]

    def report(self, ds, u, cost):
        pass


class _ExactTerminal(DPResult):
    """A DP result whose last stage uses the exact terminal cost (not interpolated)."""

    def __init__(self, grid, cost_to_go, terminal):
        super().__init__(grid, cost_to_go)
        self._terminal = terminal

    def value(self, k, x):
        if k == self.n_steps:
            x = np.asarray(x, float)
            out = self._terminal(x)
            return np.where((x >= self.grid[0] - 1e-12) & (x <= self.grid[-1] + 1e-12),
                            out, np.inf)
        return super().value(k, x)


def _check_reachable(prob, trans, soc0, target, lo, hi, cycle, tol=1e-12):
    """UnreachableTargetError unless ``target`` is within ``tol`` of the reachable
    final SOC. ``tol`` (a hundredth of the SOC grid step): the greedy highest path
    stays inside [lo, hi] with the discrete controls, so it ends a few 1e-6 below a
    target at the top of the range (the charge limit, SOC_up), which was refused with
    "the reachable final SOC is [0.6586, 0.8000]" for soc_final = 0.8."""
    s_min, s_max, k_fail = reachable(soc0, prob.n_steps, trans, lo, hi)
    if k_fail is not None:
        k = k_fail
        s = float(s_max[k])
        _, _, p_dis, _ = prob.qs.battery_state(np.array([s]))
        avail = float(prob.qs.fc_to_bus(prob.qs.p_fc_max) + prob.qs.battery_to_bus(p_dis)[0])
        raise InfeasibleCycleError(
            f"{cycle.name} cannot be followed from SOC {soc0:.3f}: at t = {prob.t[k]:.0f} s "
            f"the motor asks {prob.p_motor_lo[k] / 1e3:.1f} kW of the bus, the stack at full "
            f"power and the battery at SOC {s:.3f} can give {avail / 1e3:.1f} kW")
    reach_hi = float(s_max[-1])
    # the greedy lowest path may end early (battery too empty to go on): then the
    # lowest SOC it reached bounds the reachable final SOC from below
    reach_lo = float(s_min[-1]) if np.isfinite(s_min[-1]) else float(np.nanmin(s_min))
    if target > reach_hi + tol:
        raise UnreachableTargetError(
            f"soc_final = {target:.4f} is not reachable on {cycle.name} from SOC {soc0:.4f}: "
            f"the reachable final SOC is [{max(reach_lo, lo):.4f}, {reach_hi:.4f}]")


def _dataset(prob, res, soc, u, cost, p, i_fc, fc_bus, soc0, target, kappa):
    n = prob.n_steps
    pfc = p[u]
    pb = np.empty(n)
    pt = np.empty(n)
    ib = np.empty(n)
    for k in range(n):
        a, b, c, _ = prob.flows(k, np.array([soc[k]]), fc_bus[u[k]:u[k] + 1])
        pb[k], pt[k], ib[k] = a[0, 0], b[0, 0], c[0, 0]
    p_motor = pb + fc_bus[u]
    h2 = np.concatenate([[0.0], np.cumsum(cost)])
    tmid = prob.t[:-1] + prob.h / 2
    bounds = np.stack([prob.t[:-1], prob.t[1:]], axis=1)

    def per_step(x, units, long):
        return ("step", x, {"units": units, "long_name": long,
                            "cell_methods": "step_time: mean"})

    ds = xr.Dataset(
        {
            "soc": ("time", soc, {"units": "1", "long_name": "battery state of charge"}),
            # kg, as a simulation's h2_mass (issue #29: one unit in both files)
            "h2_mass": ("time", h2 * 1e-3, {"units": "kg", "long_name": "hydrogen consumed "
                                            "(cumulative)"}),
            "speed": ("time", prob.speed, {"units": "m/s", "long_name": "drive schedule "
                                           "speed"}),
            "p_fc": per_step(pfc, "W", "optimal stack electrical power"),
            "i_fc": per_step(i_fc[u], "A", "stack current"),
            "p_batt": per_step(pt, "W", "battery terminal power (> 0 discharging)"),
            "p_batt_bus": per_step(pb, "W", "battery converter power to the bus"),
            "i_batt": per_step(ib, "A", "battery current (> 0 discharging)"),
            "p_motor": per_step(p_motor, "W", "motor electrical power from the bus "
                                "(regeneration as used)"),
            "p_wheels": per_step(prob.p_wheels, "W", "power into the wheels' axles"),
            "step_time_bounds": (("step", "nv"), bounds, {"units": "s"}),
        },
        coords={
            "time": ("time", prob.t, {"units": "s", "long_name": "time", "axis": "T",
                                      "standard_name": "time"}),
            "step_time": ("step", tmid, {"units": "s", "long_name": "middle of the step",
                                         "bounds": "step_time_bounds"}),
        },
    )
    h2_g = float(h2[-1])
    dist_km = prob.distance / 1e3
    now = utc_now()
    ds.attrs.update({
        "Conventions": "CF-1.8",
        "title": f"dynamic-programming optimum of the hydrogen consumption on "
                 f"{prob.cycle.name}",
        "date_created": now,
        "history": f"{now} dynamic programming by fchv-dae {__version__}",
        "h2_consumed_g": h2_g,
        "distance_km": dist_km,
        "h2_g_per_100km": h2_g / dist_km * 100 if dist_km > 1e-6 else float("nan"),
        "soc_initial": float(soc0),
        "soc_final": float(soc[-1]),
        "soc_target": float(target),
        "delta_soc": float(soc[-1] - soc0),
    })
    return ds

__all__ = ["optimal"]

"""The DP optimum of :mod:`.fchv_optimum` checked in the two other models: a
stack-power trajectory replayed through the quasi-static model (:func:`replay`,
the hydrogen the DP would count for it) and the optimum driven through the full
simulator (:func:`simulate_optimum`, the prescribed-power controller)."""

from __future__ import annotations

import json

import numpy as np

from ..errors import GridError, InfeasibleCycleError
from .fchv_optimum import _resolve
from .fchv_quasi_static import Problem, QuasiStaticFCHV


def replay(vehicle, cycle, p_fc, params: dict | None = None, dt: float = 1.0,
           n_quad: int = 2, on=None) -> dict:
    """Run a given stack-power trajectory through the quasi-static model.

    ``p_fc`` is the stack electrical power of every step (one value per step of
    ``dt`` along the cycle). Returns ``{"h2_g", "soc", "h2_g_step"}``; raises
    InfeasibleCycleError where the battery cannot close the bus balance.

    With the fuel-cell system ``p_fc`` is the net system power (the FC converter's
    input, the optimum's ``p_fc``) and ``on`` the system's state of every step (the
    optimum's ``fc_on``; default ``p_fc > 0``: the operating limits stop a system asked
    for less than ``p_stop`` = 0.5 W); a start's purge hydrogen is in the step that
    starts.
    """
    cycle, _, values = _resolve(vehicle, cycle, params)
    qs = QuasiStaticFCHV(vehicle, values)
    prob = Problem(qs, cycle, dt=dt, n_quad=n_quad)
    prob.battery_grid(np.array([0.0, 1.0]), 1.0)
    p_fc = np.asarray(p_fc, dtype=float)
    if p_fc.shape != (prob.n_steps,):
        raise GridError(f"p_fc has {p_fc.size} values; the cycle has {prob.n_steps} steps "
                        f"of {dt:g} s")
    if qs.fc_system is None:
        if on is not None:
            raise GridError("on is the state of a fuel-cell system; "
                            f"{getattr(vehicle, '_name', 'this vehicle')} has none")
        _, mdot = qs.stack_at(p_fc)
        h2 = mdot * 1e3 * prob.h
    else:
        on = p_fc > 0 if on is None else np.asarray(on, dtype=float) > 0.5
        if on.shape != p_fc.shape:
            raise GridError(f"on has {on.size} values; p_fc has {p_fc.size}")
        mdot = np.where(on, qs.fc_system.at_net(np.maximum(p_fc, 0.0))[3], 0.0)
        h2 = mdot * 1e3 * prob.h + qs.fc_system.m_start * 1e3 * (on & ~np.r_[False, on[:-1]])
    bus = qs.fc_to_bus(p_fc)
    soc = np.empty(prob.n_steps + 1)
    soc[0] = float(values[f"{qs.battery.path}.soc0"])
    for k in range(prob.n_steps):
        nxt, c = prob.transition(k, np.array([soc[k]]), bus[k:k + 1], mdot[k:k + 1])
        if not np.isfinite(c[0, 0]):
            raise InfeasibleCycleError(f"replay: at t = {prob.t[k]:.1f} s the battery cannot "
                                       f"close the bus balance with the stack at "
                                       f"{p_fc[k]:.0f} W")
        soc[k + 1] = nxt[0, 0]
    return {"h2_g": float(h2.sum()), "soc": soc, "h2_g_step": h2, "time": prob.t,
            "p_motor_lo": prob.p_motor_lo, "p_motor_hi": prob.p_motor_hi}




def simulate_optimum(dp, params: dict | None = None, cycle=None):
    """Simulate the vehicle of a :func:`~fchv_dae.optimal` result with its optimal stack
    power as the controller's table (:class:`~fchv_dae.hcu.prescribed.PrescribedPower`,
    the step means placed at the step midpoints, held at the ends); returns the
    simulation Dataset. ``params`` adds to the DP's own parameter overrides; ``cycle``
    defaults to the DP's (by name)."""
    import fchv_dae as fd

    from ..hcu.prescribed import PrescribedPower

    t, p = dp["step_time"].values, dp["p_fc"].values
    if "fc_on" in dp:
        # the fuel-cell system: a step on at zero net power (idling through a stop) is a
        # request the operating limits keep running, twice their start threshold p_start
        # (1 W of the preset: nothing against the plant's 296 W); a step off asks 0
        from ..hcu.operating_limits import OperatingLimits

        ops = [c for c in fd.vehicles.get(dp.attrs["vehicle"]).walk()
               if isinstance(c, OperatingLimits)][0]
        vals = json.loads(dp.attrs.get("parameters") or dp.attrs["parameter_values"])
        p_keep = 2.0 * float(vals[f"{ops.path}.p_start"])
        p = np.where(dp["fc_on"].values > 0.5, np.maximum(p, p_keep), 0.0)
    t0, t1 = float(dp.time.values[0]), float(dp.time.values[-1])
    tt = np.concatenate([[t0], t, [t1]])
    pp = np.concatenate([[p[0]], p, [p[-1]]])
    veh = fd.vehicles.get(dp.attrs["vehicle"], controller=PrescribedPower(tt, pp))
    user = json.loads(dp.attrs.get("user_parameters", "{}") or "{}")
    return fd.simulate(veh, cycle or dp.attrs["cycle"], params={**user, **(params or {})})


__all__ = ["replay", "simulate_optimum"]

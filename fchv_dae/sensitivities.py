"""Exact sensitivities of a vehicle's run: d(metric)/d(parameter) through the hybrid
DAE's events, in one run (issue #31).

>>> import fchv_dae as fd
>>> s = fd.sensitivity(fd.vehicles.paper_fchv(), "ECE15", ["body.mass"])
>>> d = float(s.derivative.sel(parameter="body.mass", metric="h2_consumed_g"))
>>> round(d * 100, 2)  # grams of hydrogen per 100 kg on ECE15
0.28

The run is simulated once with its event decisions recorded, then replayed with the
forward tangents of every chosen parameter (:mod:`fchv_dae.core.solver.sensitivity`:
CasADi's forward derivatives of each integrator call, the jump conditions of hybrid
systems at each event: the event time's own derivative from its guard, the actions'
and the re-initialisation's). The metrics' derivatives come from the metrics' own
formulas (:func:`fchv_dae.metrics.compute_metrics`) on the run moved along each
tangent by ``±ε`` (``ε = 1e-7`` of the parameter's value): every metric the run
reports, with no second formula to keep in step.

The result is an :class:`xarray.Dataset` over ``parameter`` and ``metric``:
``derivative`` (the metric's unit per the parameter's), ``elasticity`` (the relative
change of the metric per relative change of the parameter, ``dm/dθ · θ/m``), the
parameters' ``value``, ``unit`` and ``flag`` (why a derivative may not hold for a
finite change: :mod:`fchv_dae.core.solver.sensitivity`, empty when none), the
metrics' ``metric_value``; with ``trajectories=True`` also the states' tangents
``d_<state>`` over time and parameter.

Parameters of integer type (a stack's cell count) are differentiated as continuous.
A controller tuned to the cycle (PMP's costate shooting) is differentiated at its
tuned values, the tuning held (said in the ``tuned_parameters`` attribute): the
derivative of a tuned run would need the costate's own derivative.
"""

from __future__ import annotations

import time as _time

import numpy as np
import xarray as xr

from .core import cached_model
from .core.solver.sensitivity import replay, traced_run
from .errors import ParameterError
from .metrics import compute_metrics

#: the relative move of the parameter along its tangent for the metrics' central
#: difference (choice: the moved runs are linear in it, the metrics smooth; at 1e-7
#: the second-order term is ~1e-14 of a metric and the rounding ~1e-9 of a derivative)
METRIC_STEP = 1e-7
#: parameters per replay (the widest of the replay's compiled widths,
#: :data:`fchv_dae.core.solver.sensitivity_functions.WIDTHS`; every free parameter of the paper
#: vehicle, 100, is 13 replays of one run)
CHUNK = 8


def free_parameters(vehicle) -> list[str]:
    """The parameters a user can set (``fchv params`` without the derived ones and
    the physical constants)."""
    from .simulation import vehicle_options

    model = cached_model(vehicle, vehicle_options(vehicle))
    derived = set(getattr(model, "derived_names", ()))
    return [n for n in model.p_names if n not in derived and not model.info[n].constant]


def sensitivity(vehicle, cycle, wrt=None, params: dict | None = None,
                output_step: float = 1.0, options=None, margin: float = 1e-3,
                trajectories: bool = False) -> xr.Dataset:
    """The derivatives of every metric of ``vehicle`` on ``cycle`` with respect to the
    parameters ``wrt`` (dotted paths; default: every free parameter), at ``params``.

    ``margin``: the relative parameter change the flags ask about (a near-miss guard
    that such a change would make fire, an event it would move across a table kink).
    Raises ParameterError for an unknown or a derived parameter.
    """
    from . import cycles as _cycles
    from .simulation import vehicle_options

    if isinstance(cycle, str):
        cycle = _cycles.get(cycle)
    if not (isinstance(margin, int | float) and np.isfinite(margin) and 0 < margin < 1):
        raise ParameterError(f"margin = {margin!r}: give the relative parameter change the "
                             "flags ask about, a number between 0 and 1 (default 1e-3)")
    if not (np.isfinite(output_step) and output_step > 0):
        raise ParameterError(f"output_step = {output_step} must be a positive number of "
                             "seconds")
    model = cached_model(vehicle, options or vehicle_options(vehicle))
    names = _names(model, vehicle, wrt)
    ds, traced, pv, base, tuned, run_s = _traced(model, vehicle, cycle, params, output_step)
    metrics = [k for k, v in base.items() if isinstance(v, float | int)
               and not isinstance(v, bool) and np.isfinite(v)]
    deriv, flags, d_states, stats = _derivatives(model, vehicle, traced, names, pv, metrics,
                                                 margin, trajectories)
    stats["run_seconds"] = run_s
    deriv = np.array(deriv)
    value = np.array([pv[n] for n in names], dtype=float)
    mval = np.array([float(base[m]) for m in metrics])
    with np.errstate(divide="ignore", invalid="ignore"):
        elast = np.where(mval[None, :] != 0, deriv * value[:, None] / mval[None, :], np.nan)
    units = [model.info[n].unit for n in names]
    out = xr.Dataset(
        {"derivative": (("parameter", "metric"), deriv,
                        {"long_name": "d(metric)/d(parameter)",
                         "units": "metric unit per parameter unit"}),
         "elasticity": (("parameter", "metric"), elast,
                        {"long_name": "relative change of the metric per relative change "
                                      "of the parameter", "units": "1"}),
         "value": ("parameter", value, {"long_name": "parameter value"}),
         "unit": ("parameter", np.array(units, dtype=str)),
         "description": ("parameter", np.array([model.info[n].description for n in names],
                                                dtype=str)),
         "flag": ("parameter", np.array(["; ".join(f) for f in flags], dtype=str),
                  {"long_name": "why the derivative may not hold for a finite change"}),
         "metric_value": ("metric", mval, {"long_name": "the run's metric"})},
        coords={"parameter": names, "metric": metrics})
    out.attrs.update({"vehicle": getattr(vehicle, "_name", type(vehicle).__name__),
                      "cycle": cycle.name, "margin": margin,
                      **stats,
                      "n_events": int(ds.sizes.get("event", 0)),
                      "method": "forward tangents through events (fchv_dae.core.solver."
                                "sensitivity), metrics by their own formulas on the moved "
                                "run"})
    if tuned:
        import json

        out.attrs["tuned_parameters"] = json.dumps(tuned, sort_keys=True)
    if trajectories:
        tangents = np.concatenate(d_states, axis=2)  # (states, time, parameters)
        out = out.assign_coords(time=("time", np.asarray(ds.time.values, float),
                                      {"units": "s", "long_name": "simulation time"}))
        for i, sname in enumerate(model.x_names):
            out[f"d_{sname}"] = xr.Variable(("time", "parameter"), tangents[i],
                                            {"long_name": f"d({sname})/d(parameter)",
                                             "units": f"{model.info[sname].unit} per "
                                                      "parameter unit"})
    return out


def _names(model, vehicle, wrt) -> list[str]:
    """The parameters asked for (``None``: every free one), each checked: a parameter
    of the model, not derived, not a constant, named once."""
    from .core.solver.sensitivity import check_wrt

    names = free_parameters(vehicle) if wrt is None else [
        (getattr(vehicle, "resolve_path", None) or (lambda s: s))(n) for n in wrt]
    derived = set(getattr(model, "derived_names", ()))
    bad = [n for n in names if n in derived]
    if bad:
        raise ParameterError(f"sensitivities: {bad[0]!r} is computed from other parameters "
                             "(derived); differentiate with respect to those instead")
    const = [n for n in names if n in model.info and model.info[n].constant]
    if const:
        raise ParameterError(f"sensitivities: {const[0]!r} is a physical constant; "
                             "differentiate with respect to a parameter (fchv params)")

    check_wrt(model, names)
    check_wrt(model, names)
    return names


def _traced(model, vehicle, cycle, params, output_step):
    """The traced run at ``params`` (a controller tuned to the cycle tunes first, as in
    fd.simulate, its tuned values then held): ``(ds, traced, parameter values,
    metrics, tuned values, seconds of runs)``."""
    from .simulation import _cycle_inputs, arrange_by_role, check_params, resolve_variables
    from .vehicles.presentation import GENERIC

    p, pv = check_params(model, params, vehicle)
    shown = getattr(vehicle, "presentation", None) or GENERIC
    keep = resolve_variables(model, None, shown, vehicle)
    t0, t1 = float(cycle.time[0]), float(cycle.time[-1])
    t = np.arange(t0, t1 + 1e-9, output_step)
    if t[-1] < t1:
        t = np.append(t, t1)
    inputs = _cycle_inputs(model, cycle)
    last: dict = {}

    def run(extra: dict):
        """A traced run with ``extra`` on top of the user's values (simulate's ``run``):
        the last one is kept, and replayed when it is the one the tuning kept."""
        q, qv = check_params(model, {**p, **extra}, vehicle) if extra else (p, pv)
        started = _time.perf_counter()
        ds, traced = traced_run(model, t, q, inputs, variables=keep,
                                arrange=lambda v: arrange_by_role(v, shown.lead))
        got = compute_metrics(ds, qv, vehicle)
        ds.attrs.update(got)
        last.update(extra=dict(extra), ds=ds, traced=traced, qv=qv, metrics=got,
                    seconds=last.get("seconds", 0.0) + _time.perf_counter() - started)
        return ds, qv

    # a controller that needs the whole cycle (PMP's costate) tunes itself on it first,
    # as in fd.simulate; its tuned values are then held
    tune = getattr(vehicle, "tune_to_cycle", None)
    if tune is not None:
        tuned = tune(run)[2]
    else:
        tuned = {}
        run(tuned)
    if last["extra"] != tuned:
        run(tuned)
    return (last["ds"], last["traced"], last["qv"], last["metrics"], tuned,
            last["seconds"])


def _derivatives(model, vehicle, traced, names, pv, metrics, margin, trajectories):
    """Each parameter's row of metric derivatives, its flags, the states' tangents
    (``trajectories``) and the replay's statistics."""
    deriv, flags, d_states = [], [], []
    stats = {"replay_seconds": 0.0}
    for c in range(0, len(names), CHUNK):  # (the replay's compiled width at a time)
        part = names[c:c + CHUNK]
        tan = replay(model, traced, part, margin)
        stats["replay_seconds"] += tan.stats["seconds"]
        stats["replay_intervals"] = tan.stats["intervals"]
        for j, n in enumerate(part):
            eps = METRIC_STEP * max(abs(pv[n]), 1e-12)
            got = [compute_metrics(tan.moved(model, j, sgn * eps),
                                   {**pv, n: pv[n] + sgn * eps}, vehicle) for sgn in (1.0, -1.0)]
            deriv.append([(got[0][m] - got[1][m]) / (2 * eps) for m in metrics])
        flags.extend(tan.flags)
        if trajectories:
            d_states.append(tan.d_rec[:len(model.x_names)])
    return deriv, flags, d_states, stats

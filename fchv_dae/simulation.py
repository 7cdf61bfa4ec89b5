"""The public simulation API: a vehicle on a drive cycle.

>>> import fchv_dae as fd
>>> veh = fd.vehicles.paper_fchv()
>>> ds = fd.simulate(veh, fd.cycles.get("ECE15"))
>>> round(ds.attrs["distance_km"], 2)
1.02
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Mapping

import numpy as np
import xarray as xr

from . import __version__
from .core import SolverOptions, cached_model
from .core.component import check_advisories, check_assertions
from .core.quantities import to_unit
from .core.results import bytes_per_sample, output_names
from .errors import (
    CycleWarning,
    OutputError,
    ParameterError,
    RuleWarning,
    TraceWarning,
    WindowWarning,
)
from .metrics import compute_metrics
from .vehicles.presentation import GENERIC

#: Solver settings for vehicles. Relative tolerance 3e-6 (choice, measured against
#: the same runs at 1e-8 on the 8 packaged cycles and 4 unseen ones, two random 1 Hz
#: traces of 1,500 s, one of 2,500 s, UDDS twice): hydrogen within 1.2e-7 of the
#: reference on the packaged cycles (4.3e-6 on one random trace, an event moved), the
#: SOC trace within 7e-7, the same events, the energy balance closed to 1.7e-7 at
#: worst (UDDS twice; 1.2e-7 UDDS), under issue #13's 1e-6 with a 6x margin. At 1e-6
#: (hydrogen within 2.6e-7, SOC 9e-8, balance 3.9e-8) the runs took 4-13 % longer
#: (3e-6 against 1e-6, alternating, medians of 7: NEDC -4 %, UDDS -13 %, HWFET -9 %,
#: WLTC 3b -10 %); 5e-6 was 3-7 % faster again, balance 3.1e-7 (UDDS twice); 1e-5
#: closed it to only 1.0e-6 on UDDS (an earlier session). IDAS (``method="idas"``) needs
#: 1e-6 for that accuracy: at 3e-6 its balance closes to 1.0e-5 (ECE15) and its
#: hydrogen is 2.2e-5 off (WLTC 3a). The core's default 1e-10 is for analytic test
#: circuits.
#: Event times to 1 us (the HCU's signals change on a 0.1-1 s scale; 1e-9 s costs
#: ~12 % more run time for H2 equal to 1e-6 g on NEDC).
#: A call from a drive cycle's table kink starts with a 3 ms step (on a 1-s segment;
#: choice, measured at reltol 1e-6): the driver's feed-forward jump there excites the
#: tyre slip mode (-1000 1/s, a 1 ms time constant), and the Rosenbrock method's own
#: estimate of the first step was too long (UDDS's 851 calls from a kink: 11,635 steps
#: + 6,412 rejected, 7.5 rejections a call; with 3 ms 12,192 + 1,002). The runs of kink
#: segments alone with it (one process, medians of 7): UDDS -13 %, HWFET -11 %, WLTC 3b
#: -15 %; 2-4.5 ms alike, 1 ms and 10 ms 5-8 % slower (again at 3e-6: 1.5 ms 2-5 %
#: slower, 5 ms alike); the change, two trees alternating (medians of 11): UDDS -11 %,
#: HWFET -6 %, WLTC 3b -13 %, NEDC unchanged, hydrogen within 2e-9. NEDC's kinks start
#: grid calls, which keep the estimate: the same first step for every grid call was
#: 3.5 % slower there, for the grid calls from a kink only 1-2.7 % faster (four more
#: integrators to compile: not done). Again with the model's four implicit unknowns
#: (the causalisation's positive coefficients), step attempts of the calls from a kink
#: replayed at 4 ms: HWFET -3.7 %, UDDS -0.2 %, WLTC 3b +0.1 %; at 5 ms -5.3 %, +0.9 %,
#: +0.2 % (HWFET prefers 7 ms, -7.8 %; UDDS and WLTC 3b 3 ms): 3 ms kept.
VEHICLE_OPTIONS = SolverOptions(reltol=3e-6, abstol=1e-8, event_tol=1e-6, jit=True,
                                kink_step0=3e-3)


def vehicle_options(vehicle) -> SolverOptions:
    """The solver options a vehicle runs with by default: :data:`VEHICLE_OPTIONS` with
    the vehicle's own ``solver_options`` (a dict of fields, e.g. ``{"method": "idas"}``)
    applied."""
    import dataclasses

    return dataclasses.replace(VEHICLE_OPTIONS, **getattr(vehicle, "solver_options", {}) or {})

def check_params(model, params: dict | None, system=None
                 ) -> tuple[dict[str, float], dict[str, float]]:
    """Resolve paths and check values; raises ParameterError naming the field.

    A value may be a quantity with a unit, ``"900 kg"`` or ``"8 kW"``, converted to the
    parameter's unit (:func:`fchv_dae.core.quantities.to_unit`); a number is taken as
    it is, in that unit. Names (with the vehicle's ``path_hint(path)`` for one it
    lacks), numbers and finiteness first, then each parameter's declared bounds and
    integrality, then the components' own assertions (``Component.assertions``)
    of ``system``. Returns the user's overrides by model path and the value of
    every parameter.
    """
    resolve = getattr(system, "resolve_path", None)  # the vehicle's synonyms
    out = {(resolve(k) if resolve is not None else k): v for k, v in (params or {}).items()}
    for k, v in out.items():  # a quantity ("900 kg") in the parameter's unit; a number
        if not isinstance(v, int | float) and k in model.info:  # as it is (bit-identical)
            out[k] = to_unit(v, model.info[k].unit, f"parameter {k!r}")
    hint = getattr(system, "path_hint", None)  # the vehicle may explain a path it lacks
    for k in out:
        text = hint(k) if hint is not None and k not in model.info else None
        if text:
            raise ParameterError(text)
    merged = model.parameter_values(out)  # names, numbers, bounds (derived ones too)
    out = {k: merged[k] for k in out}
    if system is not None:
        check_assertions(system, merged)
    return out, merged


def role_variables(variables: Mapping[str, xr.Variable]) -> dict[str, xr.Variable]:
    """The variables named by their declared roles (``soc``, ``speed``, ``mode`` ...)
    from the model's ``variables`` (by path): one variable per role, or the sum where
    the role is declared ``combine="sum"`` (friction braking power of every wheel)."""
    groups: dict[str, list[str]] = {}
    for name, var in variables.items():
        role = var.attrs.get("role")
        if role and role != name:
            groups.setdefault(role, []).append(name)
    out = {}
    for role, names in groups.items():
        first = variables[names[0]]
        if len(names) > 1 and first.attrs.get("combine") != "sum":
            continue  # ambiguous role: keep the variables under their paths only
        attrs = {k: v for k, v in first.attrs.items() if k not in ("role", "combine")}
        if len(names) > 1:
            attrs["long_name"] = f"{first.attrs.get('long_name', role)} (sum over " \
                                 f"{', '.join(names)})"
            data = sum((variables[n].values for n in names[1:]), first.values.copy())
        else:
            attrs["source"] = names[0]
            data = first.values  # one source: a second name of the same values (no copy)
        out[role] = xr.Variable(first.dims, data, attrs)
    return out


def arrange_by_role(variables: dict[str, xr.Variable], lead=()) -> dict[str, xr.Variable]:
    """The Dataset's variables in their order (ncdump, Panoply and ``print(ds)`` list
    in order): the role variables (:func:`role_variables`; those the vehicle's
    presentation leads with, ``lead``, first), then the model's by path."""
    friendly = role_variables(variables)
    lead = list(lead)
    order = sorted(friendly, key=lambda n: (lead.index(n) if n in lead else len(lead), n))
    data = {n: friendly[n] for n in order}
    data.update((n, v) for n, v in variables.items() if n not in friendly)
    return data


#: roles of the inputs a drive cycle fills: its speed table and its grade table
CYCLE_ROLES = ("speed_ref", "grade")


def _cycle_inputs(model, cycle) -> dict:
    """The cycle's tables for the inputs that declare their role (:data:`CYCLE_ROLES`)."""
    tables = dict(zip(CYCLE_ROLES, ((cycle.time, cycle.speed), (cycle.time, cycle.grade)),
                      strict=True))
    out = {}
    for name in model.u_names:
        role = model.info[name].role
        if role in tables:
            out[name] = tables[role]
    if "speed_ref" not in {model.info[n].role for n in out}:
        raise ParameterError("the vehicle has no input declared with role 'speed_ref' "
                             "(the drive schedule); declare one on the driver")
    return out


#: Default limit of a simulation's Dataset [bytes] (``max_output_bytes``, CLI
#: ``--max-output-mb``). Choice: 1 GB, a 300-hour run at 1 s with every variable
#: (about 1.8 KB per output time); a run's peak memory is about twice its Dataset.
MAX_OUTPUT_BYTES = 1_000_000_000

#: Largest trace error [km/h] a run may end with before a :class:`TraceWarning`.
#: Source: UNECE GTR No. 15 (WLTP) speed-trace tolerance, +-2 km/h (there within
#: +-1 s; the run's error is taken at equal times, so this is stricter).
TRACE_TOLERANCE_KMH = 2.0


def _trace_check(ds, params):
    miss = ds.attrs.get("trace_max_error_kmh")
    if miss is None or not miss > TRACE_TOLERANCE_KMH:
        return None
    t_worst = float(ds.time.values[int(np.argmax(np.abs(
        ds["speed"].values - ds["speed_ref"].values)))])
    return TraceWarning, (f"the vehicle missed the drive schedule by up to {miss:.3g} km/h "
                          f"(at t = {t_worst:.6g} s; tolerance {TRACE_TOLERANCE_KMH:g} km/h): "
                          "it cannot follow this cycle, compare its results with care")


def _window_check(ds, params):
    """An end-of-run metric outside the range the vehicle declares for it
    (``<metric>_expected_min`` and ``_max``: the controller's SOC window)."""
    a = ds.attrs
    for name in sorted(k[:-len("_expected_min")] for k in a if k.endswith("_expected_min")):
        lo, hi, v = a[f"{name}_expected_min"], a.get(f"{name}_expected_max"), a.get(name)
        if v is None or hi is None or lo - 1e-9 <= v <= hi + 1e-9:
            continue
        what = name.replace("_", " ")
        return WindowWarning, (f"the run ended at {what} {v:.4g}, outside the window "
                               f"[{lo:.4g}, {hi:.4g}] its controller keeps it in: compare its "
                               "results at equal charge (the charge-corrected metrics)")
    return None


#: Checks of a finished run: ``check(ds, params) -> (WarningClass, text) or None``.
#: Each hit is one warning line and a line of the Dataset's ``warnings``
#: attribute. Append a check here to have it reported the same way.
RUN_CHECKS = [_trace_check, _window_check]


def _metric_variables(model, presentation, system=None) -> set[str]:
    """Model variables the metrics read: those declared with a role the metrics use,
    an energy role or a metric name, and those a component's ``run_metrics`` reads
    (its ``run_metric_variables``): a ``variables=`` selection keeps them, so the
    headline metrics are the same with or without it."""
    from .metrics import roles_read

    roles = roles_read(presentation)
    out = {n for n, vi in model.info.items() if vi.role in roles or vi.energy or vi.metric}
    for comp in system.walk() if system is not None else ():
        out |= {f"{comp.path}.{n}" for n in getattr(comp, "run_metric_variables", ())}
    return out


def resolve_variables(model, variables, presentation=GENERIC, system=None
                      ) -> list[str] | None:
    """Model variables to keep for a ``variables=`` selection (None: all).

    Accepts dataset role names (``speed``, ``p_fc``, ``p_friction_brake``) and model
    paths; raises ParameterError for an unknown name."""
    if variables is None:
        return None
    if isinstance(variables, str):
        variables = [v for v in variables.replace(",", " ").split() if v]
    names = output_names(model)
    by_role: dict[str, list[str]] = {}
    for n in names:
        role = model.info[n].role
        if role:
            by_role.setdefault(role, []).append(n)
    keep = set()
    for v in variables:
        v = str(v).strip()
        if v in by_role:
            keep.update(by_role[v])
        elif v in names:
            keep.add(v)
        else:
            import difflib

            close = difflib.get_close_matches(v, list(by_role) + names, n=3)
            raise ParameterError(f"unknown variable {v!r} in variables"
                                 + (f"; did you mean {', '.join(close)}?" if close else
                                    "; see `fchv inspect` for the model's variables"))
    keep |= _metric_variables(model, presentation, system) & set(names)
    return [n for n in names if n in keep]


def _initial_speed(model, values: dict) -> float:
    """Start value of the state declared with role 'speed' (0 if there is none)."""
    for k, n in enumerate(model.x_names):
        if model.info[n].role == "speed":
            x0 = model.start_fun([values[q] for q in model.p_names])
            return float(np.asarray(x0).ravel()[k])
    return 0.0


def simulate(vehicle, cycle, params: dict | None = None, output_step: float = 1.0,
             options: SolverOptions | None = None, variables=None,
             max_output_bytes: float | None = MAX_OUTPUT_BYTES,
             progress=None) -> xr.Dataset:
    """Simulate ``vehicle`` over drive ``cycle``; returns an xarray.Dataset.

    Parameters
    ----------
    vehicle : FCHV
        For example ``fchv_dae.vehicles.paper_fchv()`` (compiled once, cached).
    cycle : DriveCycle or str
        A cycle object or a name for :func:`fchv_dae.cycles.get`.
    params : dict, optional
        Parameter values by dotted path (``fchv params`` lists them): numbers in the
        parameter's unit or quantities with a unit (``{"body.mass": "900 kg"}``).
    output_step : float
        Output sampling [s].
    variables : list of str, optional
        Keep only these variables (dataset role names such as ``"speed"``, ``"p_fc"``
        or model paths), plus those the metrics need; the metrics are the same.
        Default: every variable.
    max_output_bytes : float or None
        Refuse (OutputError, before running) a run whose Dataset would be larger,
        estimated from the number of output times and variables; None: no limit.
        Default :data:`MAX_OUTPUT_BYTES`.
    progress : callable, optional
        ``progress(done, total)``: the simulated time and the cycle's duration [s], as
        the run advances (:mod:`fchv_dae.progress`: the CLI's bar); the results are the
        same without it. A controller tuned on the cycle reports each of its runs.

    Warnings
    --------
    CycleWarning
        The cycle does not start at the vehicle's initial speed.
    TraceWarning
        The vehicle missed the schedule by more than :data:`TRACE_TOLERANCE_KMH`.
    WindowWarning
        The final SOC is outside the window the vehicle's controller declares.
    Each warning is also a line of ``ds.attrs["warnings"]``.

    Ctrl-C (SIGINT) and SIGTERM stop the run between two solver calls; the
    exception is ``KeyboardInterrupt`` (or what the signal's handler raises).
    """
    from . import cycles as _cycles

    if isinstance(cycle, str):
        cycle = _cycles.get(cycle)
    if not (np.isfinite(output_step) and output_step > 0):
        raise ParameterError(f"output_step = {output_step} must be a positive number of "
                             "seconds")
    import logging
    import time as _time

    log = logging.getLogger("fchv_dae")
    log.info("simulating %s on %s", getattr(vehicle, "_name", "vehicle"), cycle.name)
    started = _time.perf_counter()
    model = cached_model(vehicle, options or vehicle_options(vehicle))
    p, pv = check_params(model, params, vehicle)
    shown = getattr(vehicle, "presentation", None) or GENERIC
    keep = resolve_variables(model, variables, shown, vehicle)
    t0, t1 = float(cycle.time[0]), float(cycle.time[-1])
    _check_output_size(model, keep, t1 - t0, output_step, max_output_bytes)
    run_warnings = [(RuleWarning, text) for text in check_advisories(vehicle, pv)]
    for _, text in run_warnings:
        warnings.warn(text, RuleWarning, stacklevel=2)
    text = _cycles.start_warning(cycle, _initial_speed(model, pv))
    if text:
        run_warnings.append((CycleWarning, text))
        warnings.warn(text, CycleWarning, stacklevel=2)  # now: the run may fail
    t = np.arange(t0, t1 + 1e-9, output_step)
    if t[-1] < t1:
        t = np.append(t, t1)
    inputs = _cycle_inputs(model, cycle)

    def run(extra: dict):
        """One run with ``extra`` parameter values on top of the user's: its Dataset
        (with the metrics) and every parameter value."""
        q, qv = check_params(model, {**p, **extra}, vehicle) if extra else (p, pv)
        # the role variables are added and ordered before the Dataset is built: one
        # Dataset per run (building a second one in that order, with DataArrays for
        # the roles, took 16 ms of a 0.2 s NEDC run)
        out = model.simulate(t, params=q, inputs=inputs, variables=keep,
                             arrange=lambda v: arrange_by_role(v, shown.lead),
                             progress=progress)
        out.attrs.update(compute_metrics(out, qv, vehicle))
        return out, qv

    # a controller that needs the whole cycle (PMP's costate) tunes itself on it
    tune = getattr(vehicle, "tune_to_cycle", None)
    if tune is None:
        ds, pv = run({})
        tuned = {}
    else:
        ds, pv, tuned = tune(run)
    log.info("%s: %d events, %.2f s", cycle.name, ds.attrs.get("n_events", 0),
             _time.perf_counter() - started)
    for check in RUN_CHECKS:
        hit = check(ds, pv)
        if hit:
            run_warnings.append(hit)
    ds.attrs["warnings"] = "\n".join(f"{cls.__name__}: {msg}" for cls, msg in run_warnings)
    ds.attrs["trace_tolerance_kmh"] = TRACE_TOLERANCE_KMH
    for cls, msg in run_warnings:
        if cls not in (CycleWarning, RuleWarning):  # warned before the run
            warnings.warn(msg, cls, stacklevel=2)
    _add_provenance(ds, vehicle, cycle, p, tuned)
    return ds


def _check_output_size(model, keep, duration, output_step, max_output_bytes) -> None:
    """OutputError, before the run, when its Dataset would exceed ``max_output_bytes``."""
    # in floats (a cycle time of 1e308 s made an integer too large for a float)
    n_out = float(np.floor(duration / output_step + 1e-9)) + 2.0
    size = n_out * bytes_per_sample(model, keep)
    if max_output_bytes is not None and size > max_output_bytes:
        about = f"about {size / 1e6:.4g} MB" if np.isfinite(size) else "more than 1e308 bytes"
        raise OutputError(f"output_step = {output_step:g} s gives {n_out:.10g} output times over "
                          f"the {duration:g} s cycle, {about} of results, "
                          f"above the limit of {max_output_bytes / 1e6:.4g} MB; use a larger "
                          "step, keep fewer variables, or raise the limit (max_output_bytes, "
                          "CLI --max-output-mb)")


def _add_provenance(ds, vehicle, cycle, user: dict, tuned: dict) -> None:
    """The run's cycle, vehicle, version, the user's and the tuned parameter values and
    what the vehicle says of itself, as attributes of ``ds``."""
    ds.attrs.update({
        "cycle": cycle.name,
        "cycle_source": cycle.source,
        "vehicle": getattr(vehicle, "_name", "vehicle"),
        "fchv_dae_version": __version__,
        "user_parameters": json.dumps(user, sort_keys=True),
    })
    if tuned:
        ds.attrs["tuned_parameters"] = json.dumps(tuned, sort_keys=True)
    describe = getattr(vehicle, "provenance", None)
    if describe is not None:
        ds.attrs.update(describe())
    ds.attrs.update(getattr(vehicle, "vehicle_origin", {}))  # a vehicle file's base, path

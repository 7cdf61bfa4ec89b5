"""The dynamic-programming optimum: the yardstick of every energy-management strategy.

:func:`optimal` finds the best operation of a vehicle on a drive cycle by dynamic
programming: the vehicle supplies its optimal-control problem (its backward-facing
quasi-static model, whose relations :mod:`.relations` solves from the simulator's
own component equations; its controls, state grid and cost: the paper vehicle's in
:mod:`fchv_dae.vehicles.fchv_optimum`), :mod:`.dp` is the generic solver.
:func:`replay` runs a given control trajectory through the same quasi-static
model, :func:`simulate_optimum` replays an optimum in the full simulator.
"""

from __future__ import annotations

from .dp import DPResult, dynamic_programming, reachable, rollout


def _problem(vehicle, hook: str):
    from ..errors import ModelError

    f = getattr(vehicle, hook, None)
    if f is None:
        raise ModelError(f"{getattr(vehicle, '_name', 'the vehicle')} declares no "
                         f"dynamic-programming problem ({hook}); build one as "
                         "fchv_dae.vehicles.fchv_optimum does for the paper vehicle")
    return f


def optimal(vehicle, cycle, params: dict | None = None, progress=None, **options):
    """The vehicle's optimum on ``cycle`` by dynamic programming (an xarray.Dataset);
    ``options`` are the vehicle's grid settings (the paper vehicle's:
    :func:`fchv_dae.vehicles.fchv_optimum.optimal`); ``progress(done, total)``, if
    given, follows the stages of the backward pass (:mod:`fchv_dae.progress`)."""
    if progress is not None:  # (passed only when given: a vehicle may not take it)
        options["progress"] = progress
    return _problem(vehicle, "optimum")(cycle, params=params, **options)


def replay(vehicle, cycle, controls, params: dict | None = None, **options) -> dict:
    """A given control trajectory (one value per step) through the vehicle's
    quasi-static model (:func:`fchv_dae.vehicles.fchv_replay.replay`)."""
    return _problem(vehicle, "replay")(cycle, controls, params=params, **options)


def simulate_optimum(dp, params: dict | None = None, cycle=None):
    """An optimum of :func:`optimal` replayed in the full simulator: the Dataset of the
    run (the vehicle recorded in ``dp``; ``params`` add to its parameters, ``cycle``
    defaults to its own)."""
    from .. import vehicles

    vehicle = vehicles.get(str(dp.attrs.get("vehicle", vehicles.DEFAULT)))
    return _problem(vehicle, "simulate_optimum")(dp, params=params, cycle=cycle)


def save(ds, path, cf_names: bool = False) -> None:
    """Write a result of :func:`optimal` to netCDF atomically, with the CF attributes
    and encoding of a simulation's file (:func:`fchv_dae.core.results.save_netcdf`:
    title, history, date_created, no fill value on the coordinates, the time
    coordinates' file form; ``cf_names``: CF-safe names)."""
    from ..core.results import save_netcdf

    save_netcdf(ds, path, cf_names=cf_names)


__all__ = ["DPResult", "dynamic_programming", "optimal", "reachable", "replay", "rollout",
           "save", "simulate_optimum"]

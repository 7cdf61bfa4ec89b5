"""The modelling language: components, connectors, flattening, structure and events,
and the CasADi backend (:mod:`fchv_dae.core.solver`). Knows nothing about vehicles.

The backend and the results layer load on first use (PEP 562): ``import fchv_dae.core``
and the component modules import neither CasADi nor xarray.
"""

from __future__ import annotations

import importlib

from .component import Component, System
from .connectors import Connector, Flange, Pin, Port, RealInput, RealOutput, RealSignal, TFlange
from .dae import FlatEquation, FlatSystem, VarInfo
from .events import Assign, When, hysteresis
from .flatten import flatten
from .structure import Structure, analyse
from .symbols import (
    ENERGY_ROLES,
    POSITIVE,
    Constant,
    Discrete,
    Input,
    Parameter,
    Variable,
    der,
    time,
)

#: names loaded on first access, by module
_LAZY = {
    "CompiledModel": ".solver.model",
    "SolverOptions": ".solver.options",
    "cached_model": ".solver.compile",
    "compile_model": ".solver.compile",
    "simulate": ".solver.compile",
    "save_netcdf": ".results",
    "load_netcdf": ".results",
}

__all__ = [
    "analyse", "Assign", "Constant", "ENERGY_ROLES", "cached_model", "compile_model",
    "CompiledModel", "Component",
    "Connector", "der", "Discrete", "Flange", "FlatEquation", "FlatSystem", "flatten",
    "hysteresis", "Input", "Parameter", "Pin", "Port", "POSITIVE", "RealInput", "RealOutput",
    "RealSignal", "load_netcdf", "save_netcdf",
    "simulate", "SolverOptions", "Structure", "System", "TFlange", "time", "Variable", "VarInfo",
    "When",
]


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name], __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))

"""The modelling language: components, connectors, flattening, structure,
events and the CasADi backend. Knows nothing about vehicles."""

from .casadi_backend import (
    CompiledModel,
    SolverOptions,
    cached_model,
    compile_model,
    simulate,
)
from .component import Component, System
from .connectors import Connector, Flange, Pin, Port, RealInput, RealOutput, RealSignal, TFlange
from .events import Assign, When, hysteresis
from .flatten import FlatEquation, FlatSystem, VarInfo, flatten
from .results import save_netcdf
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

__all__ = [
    "analyse", "Assign", "Constant", "ENERGY_ROLES", "cached_model", "compile_model",
    "CompiledModel", "Component",
    "Connector", "der", "Discrete", "Flange", "FlatEquation", "FlatSystem", "flatten",
    "hysteresis", "Input", "Parameter", "Pin", "Port", "POSITIVE", "RealInput", "RealOutput",
    "RealSignal", "save_netcdf",
    "simulate", "SolverOptions", "Structure", "System", "TFlange", "time", "Variable", "VarInfo",
    "When",
]

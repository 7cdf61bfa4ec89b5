"""The modelling language: components, connectors, flattening, structure,
events and the CasADi/IDAS backend. Knows nothing about vehicles."""

from .casadi_backend import CompiledModel, SolverOptions, compile_model, simulate
from .component import Component, System
from .connectors import Connector, Flange, Pin, Port, RealSignal, TFlange
from .events import Assign, When, hysteresis
from .flatten import FlatEquation, FlatSystem, VarInfo, flatten
from .results import save_netcdf
from .structure import Structure, analyse
from .symbols import POSITIVE, Discrete, Input, Parameter, Variable, der, time

__all__ = [
    "POSITIVE", "Assign", "CompiledModel", "Component", "Connector", "Discrete", "FlatEquation",
    "FlatSystem", "Flange", "Input", "Parameter", "Pin", "Port", "RealSignal", "SolverOptions", "Structure",
    "System", "TFlange", "VarInfo", "Variable", "When", "analyse", "compile_model", "der",
    "flatten", "hysteresis", "save_netcdf", "simulate", "time",
]

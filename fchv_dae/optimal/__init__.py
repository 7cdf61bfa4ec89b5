"""The dynamic-programming optimum: the yardstick of every energy-management strategy.

:func:`optimal` minimises the hydrogen a vehicle needs on a drive cycle over all
stack-power trajectories (battery SOC the state, final SOC at least the
initial), on a backward-facing quasi-static model whose relations are solved
from the simulator's own component equations (:mod:`.relations`,
:mod:`.powertrain`). :func:`replay` runs a given stack-power trajectory
through the same model; :mod:`.dp` is the generic solver.
"""

from .dp import DPResult, dynamic_programming, reachable, rollout
from .in_simulator import simulate_optimum
from .powertrain import QuasiStaticFCHV
from .problem import Problem, optimal, replay, save

__all__ = ["DPResult", "Problem", "QuasiStaticFCHV", "dynamic_programming", "optimal",
           "simulate_optimum",
           "reachable", "replay", "rollout", "save"]

"""Hybrid parts: zero-crossing events, discrete assignments, hysteresis.

Semantics (checked by the CasADi backend):

* A :class:`When` fires when its ``guard`` crosses zero in its ``direction``
  (+1 rising, -1 falling) while its ``condition`` on the discrete variables
  holds. The crossing is located in time (bracketing root search on the
  integrated solution) and the actions are applied with the pre-event values.
* Events with a ``condition`` also have *level* semantics: right after any
  event (and at the start) an enabled event whose guard is already on the
  firing side fires at once. This is how a discrete switch is initialised and
  how chains of events (one mode change enabling another) are resolved.
* An :class:`Assign` recomputes a discrete variable from the others after
  every event (for example a mode number from several boolean switches).
* A ``terminal`` event stops the simulation with
  :class:`~fchv_dae.errors.TerminalEventError` carrying its message.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import sympy as sp


@dataclass
class When:
    """A zero-crossing event.

    Parameters
    ----------
    name : str
        Name shown in the event log (the guard's name).
    guard : sympy expression
        Zero-crossing function of variables, parameters, inputs and time.
    direction : int
        +1: fires when the guard rises through zero (to > 0); -1: falls (to < 0).
    actions : dict
        Discrete symbol -> new value (sympy expression, pre-event values).
    reinit : dict
        State symbol -> new value (state reset).
    condition : sympy boolean, optional
        The event is enabled only while this holds (discrete variables only).
    terminal : str, optional
        If set, firing stops the simulation with this message.
    """

    name: str
    guard: sp.Expr
    direction: int = 1
    actions: dict = field(default_factory=dict)
    reinit: dict = field(default_factory=dict)
    condition: sp.Basic | None = None
    terminal: str | None = None

    def __post_init__(self):
        if self.direction not in (1, -1):
            raise ValueError(f"event {self.name!r}: direction must be +1 or -1")


@dataclass
class Assign:
    """A discrete variable recomputed from other discretes after each event."""

    target: sp.Symbol
    expr: sp.Basic
    name: str = ""


def hysteresis(name: str, switch: sp.Symbol, signal, low, high) -> list[When]:
    """Events of a hysteresis switch.

    ``switch`` (a :class:`~fchv_dae.core.symbols.Discrete` 0/1) turns to 1 when
    ``signal`` rises above ``high`` and back to 0 when it falls below ``low``.
    With ``low == high`` it is a plain comparison ``signal > high``.

    >>> import sympy as sp
    >>> ev = hysteresis("vc", sp.Symbol("on"), sp.Symbol("v"), 4.0, 6.0)
    >>> [e.name for e in ev]
    ['vc:on', 'vc:off']
    """
    return [
        When(f"{name}:on", signal - high, +1, {switch: 1}, condition=sp.Eq(switch, 0)),
        When(f"{name}:off", signal - low, -1, {switch: 0}, condition=sp.Eq(switch, 1)),
    ]

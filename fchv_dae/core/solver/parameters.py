"""Parameter values and input tables of a simulation, checked
(:class:`_ParametersMixin`, a base of :class:`~fchv_dae.core.solver.model.CompiledModel`)."""

from __future__ import annotations

import math

import numpy as np
import sympy as sp

from ...errors import ParameterError


class _ParametersMixin:
    """Parameter values, bounds and input tables of :class:`CompiledModel`."""

    def _computed_message(self, k: str) -> str:
        """Why ``k`` (a variable of the model, not a parameter) cannot be set: it is
        computed, by its defining equation and from the parameters it reads."""
        kind = self.info[k].kind
        eq = next((e for e in self.flat.equations
                   if isinstance(e.lhs, sp.Symbol) and e.lhs.name == k), None)
        what = "a state variable" if kind == "state" else "a computed variable"
        if eq is None:
            return (f"{k!r} is {what} of the model, not a parameter; it cannot be set "
                    "(see `fchv params` for the parameters)")
        reads = sorted(s.name for s in eq.rhs.free_symbols if s.name in self.parameters)
        return (f"{k!r} is {what}, not a parameter: {k} = {sp.sstr(eq.rhs)}"
                + (f"; set {', '.join(reads)} instead" if reads else ""))

    def parameter_values(self, params: dict | None, check_bounds: bool = True) -> dict:
        """Every parameter's value, ``params`` overriding the defaults.

        Raises ParameterError for an unknown name (with close matches), a value
        that is not a finite number, or (``check_bounds``) one outside its bounds.
        """
        vals = dict(self.parameters)
        for k, v in (params or {}).items():
            vals[k] = self._settable_value(k, v, vals)
        if self.derived_names:
            dv = np.array(self.derived_fun([vals[n] for n in self.p_names])).ravel()
            derived = dict(zip(self.derived_names, map(float, dv), strict=True))
            for k, fv in derived.items():
                if not math.isfinite(fv):
                    raise ParameterError(f"derived parameter {k!r} = "
                                         f"{sp.sstr(self.flat.derived[k])} evaluates to {fv}")
            vals.update(derived)
        if check_bounds:
            self.check_bounds({k: vals[k] for k in (params or {})})
            # the values the model was built with too (a component's constructor
            # arguments are not checked there; the causalisation trusts the bounds:
            # a bus bounded above 0 V divides by its voltage)
            self.check_bounds({k: vals[k] for k in self.p_names if k not in (params or {})},
                              " (the value the model was built with; set it on the "
                              "component or pass it in params)")
            self.check_bounds({k: vals[k] for k in self.derived_names})
        return vals

    def _settable_value(self, k: str, v, vals: dict) -> float:
        """``v`` as the value of parameter ``k``, or a ParameterError that says what ``k``
        is when it cannot be set (derived, a constant, computed, unknown) or what is
        wrong with ``v`` (no number, not finite)."""
        if k in self.derived_names:
            expr = self.flat.derived[k]
            src = ", ".join(sorted(s.name for s in
                                   self.flat.derived_resolved[k].free_symbols))
            raise ParameterError(f"parameter {k!r} is derived ({k} = {sp.sstr(expr)}): "
                                 f"set {src} instead")
        if k in self.info and self.info[k].constant:
            raise ParameterError(f"{k!r} is a physical constant "
                                 f"({self.info[k].description}), not a parameter; "
                                 "it cannot be set")
        if k not in vals and k in self.info:
            raise ParameterError(self._computed_message(k))
        if k not in vals:
            import difflib

            close = difflib.get_close_matches(k, vals, n=3)
            raise ParameterError(f"unknown parameter {k!r}"
                                 + (f"; did you mean {', '.join(close)}?" if close else ""))
        try:
            fv = float(v)
        except (TypeError, ValueError):
            raise ParameterError(f"parameter {k!r} = {v!r} is not a number") from None
        if not math.isfinite(fv):
            raise ParameterError(f"parameter {k!r} = {v!r} is not finite")
        return fv

    def check_bounds(self, values: dict, source: str = "") -> None:
        """ParameterError for the first value outside its parameter's bounds (or not an
        integer where the parameter is declared ``integer=True``); ``source`` ends the
        message."""
        for k, fv in values.items():
            info = self.info[k]
            if info.integer and fv != round(fv):
                raise ParameterError(f"parameter {k!r} = {fv} must be a whole number "
                                     f"({info.description}){source}")
            lo, hi = info.bounds
            if (lo is not None and fv < lo) or (hi is not None and fv > hi):
                how = (f" (derived: {k} = {sp.sstr(self.flat.derived[k])})"
                       if k in self.derived_names else "")
                hint = (" (a fraction: 70 % is 0.7)" if (lo, hi) == (0.0, 1.0)
                        and 1 < fv <= 100 else "")
                raise ParameterError(f"parameter {k!r} = {fv} is outside its bounds "
                                     f"[{lo}, {hi}] ({info.unit}){how}{hint}{source}")

    def parameter_vector(self, params: dict | None) -> np.ndarray:
        """Parameter values in the order of ``p_names`` (see :meth:`parameter_values`)."""
        vals = self.parameter_values(params)
        return np.array([vals[n] for n in self.p_names], dtype=float)

    def _tables(self, inputs: dict | None):
        tabs = []
        given = dict(inputs or {})
        for n in self.u_names:
            tab = given.pop(n, None) or self.inputs.get(n)
            if tab is None:
                raise ParameterError(f"input {n!r} has no time table; pass "
                                     f"inputs={{'{n}': (t, y)}}")
            tt, yy = (np.asarray(a, dtype=float) for a in tab)
            if tt.ndim != 1 or tt.shape != yy.shape or len(tt) < 2 or np.any(np.diff(tt) <= 0):
                raise ParameterError(f"input {n!r}: table times must be strictly increasing "
                                     "with matching values (at least two points)")
            if not (np.all(np.isfinite(tt)) and np.all(np.isfinite(yy))):
                raise ParameterError(f"input {n!r}: table holds NaN or infinite values")
            tabs.append((tt, yy))
        if given:
            raise ParameterError(f"unknown input(s) {sorted(given)}; inputs are {self.u_names}")
        return tabs

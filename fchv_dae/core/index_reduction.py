"""Index reduction: Pantelides' algorithm plus dummy derivatives.

A structurally higher-index DAE (two inertias tied by a rigid flange, two
capacitors in parallel, a pendulum in Cartesian coordinates, a wheel rolling
without slip) is turned into an index-1 DAE that IDAS integrates:

1. Pantelides' algorithm (:func:`~fchv_dae.core.structure.pantelides`) gives
   how many times each equation must be differentiated.
2. Each such equation is differentiated symbolically (sympy) with respect to
   time: ``d/dt f = sum_v df/dv der(v) + df/dtime``, where ``v`` runs over the
   unknowns and their derivatives, a time-table input contributes its slope
   ``der(u)`` (inputs are linear on a segment, so ``der(der(u)) = 0``) and
   parameters and discrete variables are constant. The original equations
   and all their derivatives are kept.
3. Dummy derivatives (Mattsson & Soederlind, SIAM J. Sci. Comput. 14(3),
   1993): stage by stage, from the most differentiated equations down, the
   Jacobian of the differentiated equations with respect to the candidate
   highest derivatives is formed and as many columns as it has rows are
   chosen so that the square sub-matrix is nonsingular. The chosen
   derivatives become *dummy derivatives*, ordinary algebraic unknowns; the
   variable whose derivative became a dummy stops being a state. The
   result has as many equations as unknowns and index 1.

Column choice (static, not dynamic state selection): the Jacobian is
evaluated numerically at the start values (parameters at their defaults,
derivatives at 0); among the column sets whose ratio
``|det M| / prod ||J_i||`` (the determinant of the square sub-matrix over the
product of the Jacobian's row norms: independent of how each equation is
scaled, 1 at best, 0 when singular) is at least a tenth of the best, the
set that (a) makes dummies of derivatives of the highest order (so that no
derivative has to become a new state), then
(b) keeps as states the variables whose start value was set on the instance
(``Inertia(w0=1.0)``: Modelica's ``fixed=true``), then those whose start value
is given by a parameter (a body's initial speed ``v0``), then (c) has the
largest ratio, is taken. If the Jacobian is numerically singular at the
start values, random values decide (a structurally nonsingular choice). The
choice holds while its sub-matrix stays nonsingular: a Cartesian pendulum
whose kept state is its horizontal position works for any swing below the
horizontal, but one started above 45 degrees keeps the vertical position,
which is singular at the bottom of the swing (dynamic state selection, which
would switch the choice during the run, is not implemented).

The states whose derivatives became dummies are computed from the kept
states through the constraints: their declared start values are initial
guesses only (as Modelica's ``fixed=false``).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field, replace

import numpy as np
import sympy as sp

from ..errors import HigherIndexError, ModelError
from .dae import FlatEquation, VarInfo
from .symbols import time as TIME

#: at most this many column sets are scored per stage; past it a greedy QR with
#: column pivoting chooses (quality criterion (c) only)
MAX_COMBINATIONS = 20000


def der_name(name: str) -> str:
    """Name of the derivative of the quantity ``name``: ``der(name)``."""
    return f"der({name})"


@dataclass
class IndexReduction:
    """What the index reduction did (shown by :class:`~fchv_dae.core.structure.Structure`
    and ``fchv inspect``).

    Attributes
    ----------
    original_index : int
        Structural index before the reduction.
    differentiated : list[tuple[str, int]]
        Each differentiated equation (text with its component) and how often.
    dummy_derivatives : list[str]
        Derivatives turned into algebraic unknowns, in stage order.
    states_removed : list[str]
        Former states now computed from the constraints.
    states_added : list[str]
        Derivatives that became states (only when no other choice exists).
    """

    original_index: int
    differentiated: list[tuple[str, int]] = field(default_factory=list)
    dummy_derivatives: list[str] = field(default_factory=list)
    states_removed: list[str] = field(default_factory=list)
    states_added: list[str] = field(default_factory=list)

    def text(self) -> list[str]:
        lines = [f"index reduction: index {self.original_index} -> 1 "
                 "(Pantelides + dummy derivatives)"]
        lines.append("differentiated equations:")
        lines += [f"  d^{k}/dt^{k}: {e}" if k > 1 else f"  d/dt: {e}"
                  for e, k in self.differentiated]
        lines.append("dummy derivatives (algebraic unknowns): "
                     + ", ".join(self.dummy_derivatives))
        lines.append("states computed from constraints: " + ", ".join(self.states_removed))
        if self.states_added:
            lines.append("derivatives that became states: " + ", ".join(self.states_added))
        return lines


class _Vars:
    """Unknowns and their derivatives: name -> (base variable, derivative order)."""

    def __init__(self, bases):
        self.of = {n: (n, 0) for n in bases}

    def derivative(self, name: str) -> str:
        base, k = self.of[name]
        d = der_name(name)
        self.of.setdefault(d, (base, k + 1))
        return d

    def name(self, base: str, k: int) -> str:
        n = base
        for _ in range(k):
            n = der_name(n)
        return n


def time_derivative(expr: sp.Basic, variables: _Vars, inputs: set[str]) -> sp.Basic:
    """Total time derivative of ``expr`` (see the module docstring)."""
    out = sp.Integer(0)
    for s in expr.free_symbols:
        if s == TIME:
            out += sp.diff(expr, s)
        elif s.name in variables.of:
            out += sp.diff(expr, s) * sp.Symbol(variables.derivative(s.name))
        elif s.name in inputs:
            out += sp.diff(expr, s) * sp.Symbol(der_name(s.name))
        # parameters, discretes and input slopes der(u) are constant on a segment
    return out


def _values(flat, rng=None) -> dict:
    """Numbers for every symbol at the start (or random ones with ``rng``)."""
    vals = {}
    if rng is not None:
        def num(_):
            return float(rng.uniform(0.5, 1.5))
    else:
        def num(v):
            return float(v)
    for k, v in flat.parameters.items():
        vals[sp.Symbol(k)] = num(v)
    for k in flat.derived:
        vals[sp.Symbol(k)] = num(flat.info[k].default)
    for k, v in flat.discretes.items():
        vals[sp.Symbol(k)] = num(v)
    for k, tab in flat.inputs.items():
        y0 = slope = 0.0
        if tab is not None:
            t, y = (np.asarray(a, dtype=float) for a in tab)
            y0, slope = float(y[0]), float((y[1] - y[0]) / (t[1] - t[0]))
        vals[sp.Symbol(k)] = num(y0)
        vals[sp.Symbol(der_name(k))] = num(slope)
    vals[TIME] = num(0.0)
    for k, v in flat.guess.items():
        vals[sp.Symbol(k)] = num(v)
    return vals


def _jacobian(rows: list[sp.Basic], cols: list[str], vals: dict, default: float) -> np.ndarray:
    J = np.zeros((len(rows), len(cols)))
    for i, r in enumerate(rows):
        for j, c in enumerate(cols):
            d = sp.diff(r, sp.Symbol(c))
            if d == 0:
                continue
            try:
                x = float(d.xreplace({s: vals.get(s, default) for s in d.free_symbols}))
            except (TypeError, ValueError):
                x = float("nan")
            J[i, j] = x
    return J


def _ratio(M: np.ndarray, row_norms: np.ndarray) -> float:
    if not np.all(np.isfinite(M)) or np.any(row_norms == 0):
        return 0.0
    return float(abs(np.linalg.det(M)) / np.prod(row_norms))


def _choose(J: np.ndarray, prefs: list[tuple], n: int) -> list[int] | None:
    """Indices of ``n`` columns of ``J`` (see the module docstring for the rule)."""
    m = J.shape[1]
    rn = np.linalg.norm(np.nan_to_num(J), axis=1)
    if n == 0:
        return []
    if m < n:
        return None
    if _n_comb(m, n) > MAX_COMBINATIONS:
        import scipy.linalg

        _, _, piv = scipy.linalg.qr(np.nan_to_num(J), pivoting=True)
        sel = sorted(int(k) for k in piv[:n])
        return sel if _ratio(J[:, sel], rn) > 1e-10 else None
    scored = []
    for combo in itertools.combinations(range(m), n):
        r = _ratio(J[:, combo], rn)
        if r > 1e-10:
            scored.append((r, combo))
    if not scored:
        return None
    best = max(r for r, _ in scored)
    ok = [(tuple(sum(prefs[j][q] for j in combo) for q in range(len(prefs[0]))), -r, combo)
          for r, combo in scored if r >= 0.1 * best]
    ok.sort()
    return list(ok[0][2])


def _n_comb(m, n):
    from math import comb

    return comb(m, n)


def differentiate(flat, diff: dict[int, int], variables: _Vars):
    """Step 2: each equation ``i`` with its ``diff[i]`` time derivatives.
    Returns ``{i: [e, e', ...]}`` and all equations (the original ones first)."""
    inputs = set(flat.inputs)
    chains: dict[int, list] = {}
    equations = list(flat.equations)
    for i, k in sorted(diff.items()):
        e = flat.equations[i]
        chain = [e]
        for j in range(k):
            prev = chain[-1]
            chain.append(FlatEquation(time_derivative(prev.lhs, variables, inputs),
                                      time_derivative(prev.rhs, variables, inputs),
                                      e.origin, differentiated=j + 1))
        chains[i] = chain
        equations += chain[1:]
    return chains, equations


def _stage_candidates(top, selected, variables: _Vars, rows) -> list[str]:
    """A stage's candidate dummy derivatives that its equations hold: at the first
    stage every derivative present, after it the antiderivatives of the derivatives
    of order >= 2 the previous stage chose."""
    if selected is None:
        cols = sorted({variables.name(b, m) for b, m in top.items() if m >= 1})
    else:
        cols = sorted({variables.name(variables.of[c][0], variables.of[c][1] - 1)
                       for c in selected if variables.of[c][1] >= 2})
    return [c for c in cols if any(r.has(sp.Symbol(c)) for r in rows)]


def select_dummies(flat, diff, chains, variables: _Vars, present: set[str]) -> list[str]:
    """Step 3: the dummy derivatives, stage by stage (see the module docstring)."""
    top: dict[str, int] = {}
    for n in present:
        base, k = variables.of[n]
        top[base] = max(top.get(base, 0), k)

    def antideriv_start(name):
        base, k = variables.of[name]
        prev = variables.name(base, k - 1)
        st = flat.start.get(prev)
        vi = flat.info.get(prev)
        return (1 if vi is not None and vi.start_set else 0,
                1 if st is not None and not st.is_number else 0)

    vals = _values(flat)
    rng = np.random.default_rng(1993)
    dummies: list[str] = []
    selected: list[str] | None = None
    for stage in range(1, max(diff.values()) + 1):
        rows_eq = [chains[i][k - stage + 1] for i, k in sorted(diff.items()) if k >= stage]
        rows = [e.residual for e in rows_eq]
        cols = _stage_candidates(top, selected, variables, rows)
        prefs = [(0 if variables.of[c][1] >= 2 else 1, *antideriv_start(c)) for c in cols]
        sel = None
        for v in (vals, _values(flat, rng)):  # start values, then random ones
            if sel is None and cols:
                sel = _choose(_jacobian(rows, cols, v, 0.0 if v is vals else 1.0), prefs, len(rows))
        if sel is None:
            eqs = [str(e) for e in rows_eq]
            raise HigherIndexError(
                f"index reduction failed at stage {stage}: the differentiated equations\n  "
                + "\n  ".join(eqs) + "\nhave no nonsingular choice of dummy derivatives among "
                + (", ".join(cols) or "(no candidate derivatives)")
                + "; the constraints are degenerate (check them, or add a compliance)",
                eqs, cols)
        selected = [cols[j] for j in sel]
        dummies += selected
    return dummies


def reduce_index(flat, structure):
    """Return an index-1 :class:`~fchv_dae.core.flatten.FlatSystem` equivalent to
    the higher-index ``flat`` (whose :class:`Structure` has ``differentiate``).

    Raises :class:`~fchv_dae.errors.HigherIndexError` when no nonsingular
    dummy-derivative choice exists (the constraints are degenerate at the start
    values and for random values too).
    """
    diff = dict(structure.differentiate)
    variables = _Vars(list(flat.states) + list(flat.algebraics))
    for s in flat.states:
        variables.derivative(s)
    chains, equations = differentiate(flat, diff, variables)
    present = set()
    for e in equations:
        present |= {s.name for s in e.residual.free_symbols if s.name in variables.of}
    dummies = select_dummies(flat, diff, chains, variables, present)
    red = IndexReduction(
        original_index=structure.index,
        differentiated=[(str(flat.equations[i]), k) for i, k in sorted(diff.items())],
        dummy_derivatives=dummies)
    return _assemble(flat, equations, variables, present, dummies, red)


def _derivative_infos(flat, unknowns, variables: _Vars, dummy_set):
    """``info``, ``start`` and ``guess`` with the new derivatives (and dummies): unit
    from their antiderivative's, start and guess 0."""
    from .units import derivative_unit

    info, start, guess = dict(flat.info), dict(flat.start), dict(flat.guess)
    for n in unknowns:
        if n in info:
            continue
        base, k = variables.of[n]
        prev = info[variables.name(base, k - 1)]
        what = "dummy derivative" if n in dummy_set else "derivative"
        info[n] = VarInfo(n, "dummy" if n in dummy_set else "algebraic",
                          derivative_unit(prev.unit) if prev.unit.strip() else "",
                          f"{what} of {prev.name} (index reduction)", 0.0, (None, None),
                          prev.component)
        start[n] = sp.Float(0.0)
        guess[n] = 0.0
    return info, start, guess


def _check_reinits(flat, states) -> None:
    """ModelError for an event that re-initialises a variable no longer a state."""
    state_set = set(states)
    for ev in flat.events:
        bad = sorted(s.name for s in ev.reinit if s.name not in state_set)
        if bad:
            raise ModelError(f"event {ev.name!r} re-initialises {', '.join(bad)}, which the "
                             "index reduction computes from the constraints (not a state); "
                             "re-initialise a state that is kept: " + ", ".join(states))


def _assemble(flat, equations, variables: _Vars, present: set[str], dummies: list[str], red):
    """Step 4: states, algebraics and metadata of the reduced system."""

    dummy_set = set(dummies)
    base_names = set(flat.states) | set(flat.algebraics)
    unknowns = sorted(present | base_names, key=lambda n: (variables.of[n][1], n))
    states = [n for n in unknowns if der_name(n) in present and der_name(n) not in dummy_set]
    state_set = set(states)
    der_of_states = {der_name(n) for n in states}
    order = {n: k for k, n in enumerate(list(flat.states) + list(flat.algebraics))}
    states.sort(key=lambda n: (order.get(n, len(order)), n))
    algebraics = [n for n in unknowns if n not in state_set and n not in der_of_states]
    algebraics.sort(key=lambda n: (order.get(n, len(order)), n))

    info, start, guess = _derivative_infos(flat, unknowns, variables, dummy_set)
    red.states_removed = [s for s in flat.states if s not in state_set]
    red.states_added = [s for s in states if s not in set(flat.states)]
    for n in red.states_removed:
        info[n] = replace(info[n], kind="algebraic")
    for n in red.states_added:
        info[n] = replace(info[n], kind="state")
    _check_reinits(flat, states)
    return replace(flat, equations=equations, states=states, algebraics=algebraics,
                   info=info, start=start, guess=guess, index_reduction=red)

"""Structural analysis of a flat DAE: square check, maximum matching of
equations to unknowns, block-lower-triangular (BLT) ordering, and detection
of structurally singular or higher-index systems (Pantelides' algorithm gives
the equations that would have to be differentiated).

The unknowns of the residual system ``0 = F(der(x), x, z)`` are ``der(x)``
and ``z``: the system is index <= 1 exactly when they can be matched one to
one with the equations. If that fails but a matching exists once each state
and its derivative count as one unknown, the DAE is of higher index (a state
is constrained algebraically: two capacitors in parallel, two inertias
rigidly tied); if even that fails, the system is structurally singular (over-
or under-determined somewhere).
"""

from __future__ import annotations

import graphlib
from dataclasses import dataclass, field

import numpy as np
import sympy as sp

from ..errors import (
    HigherIndexError,
    OverdeterminedError,
    SingularError,
    StructureError,
    UnderdeterminedError,
)


@dataclass
class Structure:
    """Result of :func:`analyse`.

    Attributes
    ----------
    unknowns : list[str]
        ``der(x)`` for each state, then the algebraic variables.
    incidence : list[list[int]]
        For each equation, the indices of the unknowns it contains.
    matching : dict[int, int]
        Equation index -> unknown index (maximum matching).
    blocks : list[list[int]]
        Equation indices in BLT order; a block of more than one equation is an
        algebraic loop solved simultaneously.
    index : int | None
        Structural differential index (0: ODE, 1: index-1 DAE, >1 higher).
    differentiate : dict[int, int]
        For a higher-index system, how many times each equation must be
        differentiated (Pantelides).
    problem, problem_equations, problem_variables : str, list[str], list[str]
        When the system is not a square index-0/1 DAE: the diagnosis, the
        offending equations (text with their component) and unknowns.
    reduction : IndexReduction | None
        For a reduced higher-index DAE: the differentiated equations and the
        dummy derivatives (``reduction.text()``).
    """

    unknowns: list[str]
    incidence: list[list[int]]
    matching: dict[int, int] = field(default_factory=dict)
    blocks: list[list[int]] = field(default_factory=list)
    index: int | None = None
    differentiate: dict[int, int] = field(default_factory=dict)
    problem: str = ""
    problem_equations: list[str] = field(default_factory=list)
    problem_variables: list[str] = field(default_factory=list)
    #: :class:`~fchv_dae.core.index_reduction.IndexReduction` when the declared
    #: DAE was of higher index and was reduced (this structure is the reduced one)
    reduction: object = None

    @property
    def loop_sizes(self) -> list[int]:
        """Sizes of the algebraic loops (blocks with more than one equation)."""
        return sorted((len(b) for b in self.blocks if len(b) > 1), reverse=True)

    def incidence_matrix(self) -> np.ndarray:
        m = np.zeros((len(self.incidence), len(self.unknowns)), dtype=bool)
        for i, cols in enumerate(self.incidence):
            m[i, cols] = True
        return m


def _matching(incidence: list[list[int]], n_unknowns: int) -> np.ndarray:
    """Maximum bipartite matching; returns, per equation, the unknown or -1."""
    n_eq = len(incidence)
    if n_eq == 0 or n_unknowns == 0:
        return -np.ones(n_eq, dtype=int)
    from scipy.sparse import csr_matrix  # (imported here: a cached model needs no
    from scipy.sparse.csgraph import maximum_bipartite_matching  # analysis, 0.2-0.4 s)

    rows = [i for i, cols in enumerate(incidence) for _ in cols]
    cols = [c for cs in incidence for c in cs]
    g = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n_eq, n_unknowns))
    return np.asarray(maximum_bipartite_matching(g, perm_type="column"), dtype=int)


def _alternating_reach(incidence, match_eq, start_eqs=(), start_vars=()):
    """Dulmage-Mendelsohn style reach: from unmatched equations (over part) or
    unmatched variables (under part) along alternating paths."""
    match_var = {int(v): i for i, v in enumerate(match_eq) if v >= 0}
    var_eqs: dict[int, list[int]] = {}
    for i, cs in enumerate(incidence):
        for c in cs:
            var_eqs.setdefault(c, []).append(i)
    eqs, vars_ = set(start_eqs), set(start_vars)
    stack = [("e", e) for e in start_eqs] + [("v", v) for v in start_vars]
    while stack:
        kind, k = stack.pop()
        if kind == "e" and start_eqs:
            for v in incidence[k]:
                if v not in vars_:
                    vars_.add(v)
                    e2 = match_var.get(v)
                    if e2 is not None and e2 not in eqs:
                        eqs.add(e2)
                        stack.append(("e", e2))
        elif kind == "v":
            for e in var_eqs.get(k, []):
                if e not in eqs:
                    eqs.add(e)
                    v2 = match_eq[e]
                    if v2 >= 0 and v2 not in vars_:
                        vars_.add(int(v2))
                        stack.append(("v", int(v2)))
    return sorted(eqs), sorted(vars_)


def _blt(incidence, match_eq) -> list[list[int]]:
    n = len(incidence)
    var_to_eq = {int(v): i for i, v in enumerate(match_eq)}
    rows, cols = [], []
    for i, cs in enumerate(incidence):
        for c in cs:
            j = var_to_eq[c]
            if j != i:
                rows.append(i)
                cols.append(j)  # equation i needs the variable solved by j
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    g = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    ncomp, labels = connected_components(g, directed=True, connection="strong")
    comps: dict[int, list[int]] = {}
    for i, lab in enumerate(labels):
        comps.setdefault(int(lab), []).append(i)
    deps: dict[int, set[int]] = {c: set() for c in comps}
    for r, c in zip(rows, cols, strict=True):
        if labels[r] != labels[c]:
            deps[int(labels[r])].add(int(labels[c]))
    order = list(graphlib.TopologicalSorter(deps).static_order())
    return [sorted(comps[c]) for c in order]


def pantelides(incidence: list[list[int]], n_var: int, derivative_of: dict[int, int],
               max_rounds: int = 50) -> dict[int, int]:
    """Pantelides' algorithm on an incidence structure.

    ``derivative_of`` maps a variable index to the index of its derivative
    (for the states). Returns, per original equation, how many times it has to
    be differentiated for the highest derivatives to be matchable.
    """
    inc = [list(c) for c in incidence]
    A = dict(derivative_of)  # var -> its derivative var
    B: dict[int, int] = {}  # eq -> differentiated eq
    origin = list(range(len(inc)))  # eq -> original equation
    order = [0] * len(inc)
    nv = n_var
    assign: dict[int, int] = {}  # var -> eq

    def augment(i, ceq, cvar):
        ceq.add(i)
        for j in inc[i]:
            if j not in A and j not in cvar and assign.get(j) is None:
                assign[j] = i
                return True
        for j in inc[i]:
            if j not in A and j not in cvar:
                cvar.add(j)
                if augment(assign[j], ceq, cvar):
                    assign[j] = i
                    return True
        return False

    n0 = len(inc)
    for k0 in range(n0):
        k = k0
        for _ in range(max_rounds):
            ceq, cvar = set(), set()
            if augment(k, ceq, cvar):
                break
            for j in sorted(cvar):
                A[j] = nv
                nv += 1
            for i in sorted(ceq):
                newi = len(inc)
                cols = set(inc[i])
                cols |= {A[j] for j in inc[i] if j in A}
                inc.append(sorted(cols))
                origin.append(origin[i])
                order.append(order[i] + 1)
                B[i] = newi
            for j in sorted(cvar):
                assign[A[j]] = B[assign[j]]
            k = B[k]
        else:
            raise StructureError("Pantelides' algorithm did not terminate: the system is "
                                 "structurally singular")
    diff: dict[int, int] = {}
    for i in range(len(inc)):
        if i not in B:  # highest derivative of its equation
            diff[origin[i]] = max(diff.get(origin[i], 0), order[i])
    return {k: v for k, v in diff.items() if v > 0}


def _fmt_eqs(flat, idx) -> list[str]:
    return [str(flat.equations[i]) for i in idx]


def analyse(flat, raise_errors: bool = True) -> Structure:
    """Analyse the structure of a :class:`~fchv_dae.core.flatten.FlatSystem`."""
    unknowns = flat.unknowns
    uidx = {u: k for k, u in enumerate(unknowns)}
    incidence = []
    for eq in flat.equations:
        names = {s.name for s in eq.residual.free_symbols}
        incidence.append(sorted(uidx[n] for n in names if n in uidx))
    st = Structure(unknowns, incidence)

    def fail(err):
        st.problem = str(err)
        st.problem_equations = list(getattr(err, "equations", []) or [])
        st.problem_variables = list(getattr(err, "variables", []) or [])
        if raise_errors:
            raise err
        return st

    err = _trivial_equations(flat, incidence)
    if err is not None:
        return fail(err)
    n_eq, n_unk = len(incidence), len(unknowns)
    match = _matching(incidence, n_unk)
    st.matching = {i: int(v) for i, v in enumerate(match) if v >= 0}
    if n_eq == n_unk and (match >= 0).all():
        st.blocks = _blt(incidence, match)
        st.index = 0 if not flat.algebraics else 1
        if flat.redundant:
            eqs = [str(e) for e in flat.redundant]
            return fail(OverdeterminedError(
                "redundant equation(s) after alias elimination (likely cause: two sources or "
                "grounds fixing one potential, or a variable set twice):\n  " + "\n  ".join(eqs),
                eqs, []))
        return st
    # --- diagnosis ---------------------------------------------------
    err = _higher_index(flat, st, incidence, n_unk)
    return fail(err if err is not None else _mismatch(flat, unknowns, incidence, match))


def _trivial_equations(flat, incidence):
    """OverdeterminedError for equations with no unknown left, or None; an equation in
    states only is a constraint on states, left to the higher-index test."""
    trivial = [i for i, cs in enumerate(incidence) if not cs]
    state_set = set(flat.states)
    if trivial and not any(s.name in state_set for i in trivial
                           for s in flat.equations[i].residual.free_symbols):
        eqs = _fmt_eqs(flat, trivial)
        return OverdeterminedError(
            "equation(s) with no unknown left (over-determined; likely cause: two "
            "sources fixing one potential or a parameter-only relation):\n  "
            + "\n  ".join(eqs), eqs, [])
    return None


def _higher_index(flat, st, incidence, n_unk):
    """HigherIndexError (``st.differentiate`` and ``st.index`` set) when the system
    matches with each state and its derivative as one unknown, else None."""
    n_eq = len(incidence)
    nstate = len(flat.states)
    sidx = {s: k for k, s in enumerate(flat.states)}
    merged = []
    for eq, cs in zip(flat.equations, incidence, strict=True):
        extra = {sidx[s.name] for s in eq.residual.free_symbols if s.name in sidx}
        merged.append(sorted(set(cs) | extra))
    mm = _matching(merged, n_unk)
    if not (n_eq == n_unk and (mm >= 0).all()):
        return None
    # higher index: find the equations to differentiate
    state_vars = {n_unk + k: k for k in range(nstate)}
    inc2 = []
    for eq, cs in zip(flat.equations, incidence, strict=True):
        extra = {n_unk + sidx[s.name] for s in eq.residual.free_symbols
                 if s.name in sidx}
        inc2.append(sorted(set(cs) | extra))
    deriv = {v: k for v, k in state_vars.items()}  # x var -> der(x) unknown index k
    diff = pantelides(inc2, n_unk + nstate, deriv)
    st.differentiate = diff
    st.index = 1 + max(diff.values(), default=0)
    involved = sorted(diff)
    eqs = _fmt_eqs(flat, involved)
    states = sorted({s.name for i in involved for s in flat.equations[i].residual.free_symbols
                     if s.name in sidx})
    return HigherIndexError(
        f"the DAE has index {st.index}: the equation(s)\n  " + "\n  ".join(eqs)
        + f"\nconstrain the state(s) {', '.join(states)} algebraically, so their "
        "derivatives are not independent (likely cause: two inertias rigidly tied, two "
        "capacitors in parallel or an inductor in series with a current source). "
        "Fix: merge the storages into one (lumped inertia / capacitance) or add a "
        "compliance (spring, tyre slip, resistor) between them; or flatten with "
        "index_reduction=True (the default) to reduce it.", eqs, states)


def _lines(head: str, items: list[str]) -> str:
    """``head`` and ``items`` one per line, indented, after a line break; "" for none."""
    return ("\n" + head + "\n  " + "\n  ".join(items)) if items else ""


def _likely_cause(flat, unmatched, under_names, over_e) -> str:
    """A hint for a system that does not match: a missing Ground (only potentials
    undetermined), two sources fixing one quantity (equations competing)."""
    hints = []
    if under_names and all(n.endswith(".v") for n in unmatched):
        hints.append("potentials are fixed only up to a constant: a Ground is missing")
    if over_e:
        srcs = {flat.equations[i].origin for i in over_e}
        hints.append("two sources may fix one potential or one flow (components: "
                     + ", ".join(sorted(srcs)) + ")")
    return ("likely cause: " + "; ".join(hints)) if hints else ""


def _mismatch(flat, unknowns, incidence, match):
    """The over-determined, under-determined or singular part of a system that does
    not match: the equations and unknowns reached from the unmatched ones, and a
    likely cause."""
    n_eq, n_unk = len(incidence), len(unknowns)
    unmatched_eq = [i for i in range(n_eq) if match[i] < 0]
    matched_vars = set(int(v) for v in match if v >= 0)
    unmatched_var = [k for k in range(n_unk) if k not in matched_vars]
    over_e, over_v = _alternating_reach(incidence, match, start_eqs=unmatched_eq)
    under_e, under_v = _alternating_reach(incidence, match, start_vars=unmatched_var)
    over_txt = _fmt_eqs(flat, over_e)
    under_names = [unknowns[k] for k in under_v]
    hint = _likely_cause(flat, [unknowns[k] for k in unmatched_var], under_names, over_e)
    hint = f"\n{hint}" if hint else ""
    if n_eq > n_unk or (over_e and not under_v):
        return OverdeterminedError(
            f"over-determined: {n_eq} equations for {n_unk} unknowns; these equations "
            "compete for the same unknowns:\n  " + "\n  ".join(over_txt)
            + hint, over_txt, [unknowns[k] for k in over_v])
    if n_eq < n_unk or (under_v and not over_e):
        related = _fmt_eqs(flat, under_e)
        return UnderdeterminedError(
            f"under-determined: {n_eq} equations for {n_unk} unknowns; no equation "
            "determines: " + ", ".join(unknowns[k] for k in unmatched_var)
            + _lines("related equations:", related) + hint,
            related, under_names)
    return SingularError(
        "structurally singular: equations\n  " + "\n  ".join(over_txt)
        + "\nover-determine their unknowns while "
        + ", ".join(unknowns[k] for k in unmatched_var) + " are left undetermined"
        + hint, over_txt, under_names)


def _sign(a: sp.Basic, positive: set[sp.Symbol]) -> int:
    """+1 or -1 when ``a`` is provably a positive or negative number times powers of
    symbols in ``positive`` (strictly positive: see :func:`causalize`), else 0 (zero,
    or nothing provable)."""
    sign = 1
    for f in sp.Mul.make_args(a):
        if f.is_Number:
            if f == 0:
                return 0
            sign *= 1 if f > 0 else -1
            continue
        base = f.base if isinstance(f, sp.Pow) and f.exp.is_Number else f
        if base not in positive:
            return 0
    return sign


def causalize(flat, structure: Structure | None = None) -> list[tuple]:
    """Order the equations for evaluation (tearing-free causalisation).

    Walks the BLT blocks in order. A one-equation block whose unknown appears
    linearly with a provably non-zero coefficient becomes an explicit
    assignment ``("explicit", name, expr)``; every other block (algebraic
    loops, nonlinear or possibly singular equations) stays implicit:
    ``("implicit", [names], [equation indices])`` and is solved by IDAS.
    """
    st = structure or flat.structure
    # strictly positive: parameters whose lower bound is, and physical constants (which
    # cannot be set) whose value is; ``3600 der(it) = i`` is then der(it) = i/3600,
    # not a one-unknown implicit block (the paper vehicle's battery; with the unknowns
    # that join the set below, its seven implicit unknowns became four, and the
    # Rosenbrock method's error test and matrix smaller)
    positive = {sp.Symbol(n) for n, v in flat.info.items()
                if v.kind == "parameter" and ((v.bounds[0] is not None and v.bounds[0] > 0)
                                              or (v.constant and flat.parameters[n] > 0))}
    steps = []
    for block in st.blocks:
        if len(block) == 1:
            i = block[0]
            name = st.unknowns[st.matching[i]]
            v = sp.Symbol(name)
            r = flat.equations[i].residual
            if not any(pw.has(v) for pw in r.atoms(sp.Piecewise)):
                a = sp.diff(r, v)
                if not a.has(v) and _sign(sp.factor_terms(a), positive):
                    b = r.xreplace({v: sp.Integer(0)})
                    steps.append(("explicit", name, -b / a))
                    # an unknown set to a positive expression is positive where it is a
                    # coefficient later (a bus voltage held at a positively bounded
                    # parameter: the currents from powers P = v i then explicit too)
                    if _sign(sp.factor_terms(-b / a), positive) > 0:
                        positive.add(v)
                    continue
        steps.append(("implicit", [st.unknowns[st.matching[i]] for i in block], list(block)))
    return steps

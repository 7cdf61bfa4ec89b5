"""Flattening: a component tree -> one flat hybrid DAE (:class:`FlatSystem`).

Passes (one function each, run in this order by :func:`flatten`):
:func:`collect` (hierarchical names, declarations, equations, events),
:func:`derived_parameters` (``bind()``), :func:`connection_sets` (with the
unconnected-connector check), :func:`connection_equations` (potentials
equal, flows sum to zero), :func:`detect_states` (``der(x)``), the unit check
(:mod:`fchv_dae.core.units`), :func:`eliminate_aliases` (``a = b``,
``a = -b``, ``a = constant``), :func:`start_values` and :func:`structure`
(the checks of :mod:`fchv_dae.core.structure` and the index reduction of
:mod:`fchv_dae.core.index_reduction`).

>>> from fchv_dae.core import System, flatten
>>> from fchv_dae.components.electrical import ConstantVoltage, Resistor, Capacitor, Ground
>>> rc = System("rc", src=ConstantVoltage(V=10.0), r=Resistor(R=100.0),
...             c=Capacitor(C=1e-3, v0=0.0), gnd=Ground())
>>> rc.connect(rc.src.p, rc.r.p); rc.connect(rc.r.n, rc.c.p)
>>> rc.connect(rc.c.n, rc.src.n, rc.gnd.p)
>>> flat = flatten(rc)
>>> flat.states
['c.v']
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import sympy as sp

from ..errors import ConnectorError, ModelError, ParameterError
from . import interrupts
from .component import Component
from .connectors import Connector
from .events import Assign, When
from .symbols import Constant, Declaration, Discrete, Input, Parameter, Variable, der


def _bindings(comps, params: dict, info: dict):
    """Collect ``bind()`` definitions; turn their targets into derived quantities.

    Returns ``({name: expression as declared}, {symbol: expression in free
    parameters only})`` and removes the targets from ``params``.
    """
    derived: dict[str, sp.Basic] = {}
    for comp in comps:
        for tname, expr in comp._bindings:
            where = f"bind({tname} = {expr})"
            if tname in derived:
                raise ModelError(f"{where}: {tname} is already bound to {derived[tname]}")
            if tname not in params:
                raise ModelError(f"{where}: {tname} is not a parameter of the model")
            bad = sorted(s.name for s in expr.free_symbols if s.name not in params)
            if bad:
                raise ModelError(f"{where}: {', '.join(bad)} are not parameters; a parameter "
                                 "can only be defined from other parameters")
            derived[tname] = expr
    sub = {sp.Symbol(k): v for k, v in derived.items()}
    for _ in range(len(sub) + 1):
        new = {k: v.xreplace(sub) for k, v in sub.items()}
        if new == sub:
            break
        sub = new
    cyc = sorted(k.name for k, v in sub.items() if v.free_symbols & set(sub))
    if cyc:
        raise ModelError(f"cyclic parameter bindings among {', '.join(cyc)}")
    for k in derived:
        del params[k]
    values = {sp.Symbol(k): v for k, v in params.items()}
    for k, v in derived.items():
        val = float(sub[sp.Symbol(k)].xreplace(values))
        if not math.isfinite(val):
            raise ParameterError(f"derived parameter {k} = {v} evaluates to {val}")
        info[k].kind = "derived"
        info[k].default = val
        info[k].description += f" [derived: = {sp.sstr(v)}]"
    return derived, sub


def der_symbol(name: str) -> sp.Symbol:
    """Symbol standing for the time derivative of the variable ``name``."""
    return sp.Symbol(f"der({name})")


@dataclass
class VarInfo:
    """Metadata of one flattened quantity."""

    name: str
    kind: str  # state | algebraic | alias | parameter | derived | discrete | input
    unit: str = "1"
    description: str = ""
    default: object = None
    bounds: tuple = (None, None)
    component: str = ""
    labels: dict = field(default_factory=dict)
    #: the start value was set on the instance (the variable's own value or the
    #: parameter it names): the index reduction prefers to keep such a state
    start_set: bool = False
    #: declared meaning (see :class:`~fchv_dae.core.symbols.Declaration`)
    role: str = ""
    combine: str = ""
    energy: str = ""
    metric: str = ""
    integer: bool = False
    constant: bool = False
    nominal: float | None = None  # typical magnitude (Variable(nominal=...))


@dataclass
class FlatEquation:
    """One scalar equation ``lhs = rhs`` with the place it comes from."""

    lhs: sp.Basic
    rhs: sp.Basic
    origin: str
    #: how many times the declared equation was differentiated (index reduction)
    differentiated: int = 0

    @property
    def residual(self) -> sp.Basic:
        return self.lhs - self.rhs

    def text(self) -> str:
        return f"{sp.sstr(self.lhs)} = {sp.sstr(self.rhs)}"

    def latex(self) -> str:
        return f"{sp.latex(self.lhs)} = {sp.latex(self.rhs)}"

    def __str__(self):
        k = self.differentiated
        how = "" if not k else (", d/dt" if k == 1 else f", d^{k}/dt^{k}")
        return f"{self.text()}   [{self.origin}{how}]"


@dataclass
class FlatSystem:
    """A flat hybrid DAE ``0 = F(der(x), x, z, p, d, u, t)`` with events."""

    name: str
    equations: list[FlatEquation]
    original_equations: list[FlatEquation]
    states: list[str]
    algebraics: list[str]
    parameters: dict[str, float]
    discretes: dict[str, float]
    inputs: dict[str, tuple]
    aliases: dict[str, sp.Basic]
    info: dict[str, VarInfo]
    events: list[When]
    assigns: list[Assign]
    start: dict[str, sp.Basic]
    guess: dict[str, float]
    connection_sets: list[list[str]]
    component_paths: list[str]
    redundant: list[FlatEquation] = field(default_factory=list)
    #: parameters defined from others by ``bind()``: name -> expression as declared
    derived: dict[str, sp.Basic] = field(default_factory=dict)
    #: the same in free parameters only (chains of bindings resolved)
    derived_resolved: dict[str, sp.Basic] = field(default_factory=dict)
    structure: object = None
    #: what the index reduction did (None when the DAE was index <= 1 as declared)
    index_reduction: object = None

    # convenience -------------------------------------------------------
    @property
    def unknowns(self) -> list[str]:
        """Unknowns of the residual system: ``der(x)`` for each state, then ``z``."""
        return [f"der({s})" for s in self.states] + list(self.algebraics)

    def counts(self) -> dict[str, int]:
        """Numbers of states, algebraics, aliases, equations, free and derived
        parameters, discretes, inputs, guards."""
        return {
            "states": len(self.states),
            "algebraics": len(self.algebraics),
            "aliases": len(self.aliases),
            "equations": len(self.equations),
            "parameters": len(self.parameters),
            "derived": len(self.derived),
            "discretes": len(self.discretes),
            "inputs": len(self.inputs),
            "guards": len(self.events),
        }

    def variables(self) -> list[VarInfo]:
        return list(self.info.values())

    def equations_text(self) -> list[str]:
        return [str(e) for e in self.equations]

    def equations_latex(self) -> list[str]:
        return [e.latex() for e in self.equations]


# ---------------------------------------------------------------------------
class _UnionFind:
    """Union-find over variable names with a sign: a = sign * root."""

    def __init__(self):
        self.parent: dict[str, tuple[str, int]] = {}

    def find(self, a):
        if a not in self.parent:
            self.parent[a] = (a, 1)
            return a, 1
        p, s = self.parent[a]
        if p == a:
            return a, 1
        r, s2 = self.find(p)
        self.parent[a] = (r, s * s2)
        return r, s * s2


def _alias_form(res: sp.Basic, unknown: set[sp.Symbol]):
    """If ``res = 0`` is ``a - s*b = 0`` or ``a - c = 0``, return its parts."""
    if not isinstance(res, sp.Add | sp.Symbol | sp.Mul):
        return None
    terms = sp.Add.make_args(res)
    syms, const = [], sp.Integer(0)
    for t in terms:
        coeff, rest = t.as_coeff_Mul()
        if rest == 1:
            const += coeff
        elif isinstance(rest, sp.Symbol) and rest in unknown and coeff in (1, -1):
            syms.append((rest, int(coeff)))
        else:
            return None
    if len(syms) == 2 and const == 0:
        (a, ca), (b, cb) = syms
        return ("pair", a.name, b.name, -ca * cb)  # a = s * b
    if len(syms) == 1:
        (a, ca) = syms[0]
        return ("const", a.name, float(-const / ca))
    return None


def _alias_map(uf: _UnionFind, const_of: dict) -> dict:
    """Symbol -> replacement (its class representative with sign, or a constant)."""
    out = {}
    for n in list(uf.parent):
        r, s = uf.find(n)
        if r in const_of:
            c = s * const_of[r]
            out[sp.Symbol(n)] = sp.Float(c) if c != 0 else sp.Integer(0)
        elif r != n:
            out[sp.Symbol(n)] = s * sp.Symbol(r)
    for r, c in const_of.items():
        out[sp.Symbol(r)] = sp.Float(c) if c != 0 else sp.Integer(0)
    return out


def _numeric(value, where: str):
    if isinstance(value, bool | int | float | np.integer | np.floating):
        v = float(value)
        if not np.isfinite(v):
            raise ParameterError(f"parameter {where} = {value!r} is not finite")
        return v
    raise ParameterError(f"parameter {where} = {value!r} is not a number")


def _declared_meaning(comps, info: dict[str, VarInfo]) -> None:
    """Copy each declaration's role, energy role, metric, integer and constant marks
    into its :class:`VarInfo` (the layers above the core read only these)."""
    for comp in comps:
        for lname, d in comp.declarations().items():
            full = f"{comp.path}.{lname}" if comp.path else lname
            if full not in info or not isinstance(d, Declaration):
                continue
            vi = info[full]
            vi.role, vi.combine, vi.energy = d.role, d.combine, d.energy
            vi.metric, vi.integer = d.metric, d.integer
            vi.constant = isinstance(d, Constant)
            vi.nominal = getattr(d, "nominal", None)



# ---------------------------------------------------------------------------
# passes: each takes what the previous ones produced and returns plain data
@dataclass
class Collected:
    """What :func:`collect` gathers from a component tree (pass 1)."""

    name: str
    comps: list[Component]
    info: dict[str, VarInfo] = field(default_factory=dict)
    params: dict[str, float] = field(default_factory=dict)
    discretes: dict[str, float] = field(default_factory=dict)
    inputs: dict[str, tuple | None] = field(default_factory=dict)
    equations: list[FlatEquation] = field(default_factory=list)
    events: list[When] = field(default_factory=list)
    assigns: list[Assign] = field(default_factory=list)
    start_raw: dict[str, tuple] = field(default_factory=dict)
    connectors: dict[str, Connector] = field(default_factory=dict)


def _equation(comp: Component, eq, system_name: str) -> FlatEquation:
    cpath = comp.path
    if isinstance(eq, sp.Eq):
        lhs, rhs = eq.lhs, eq.rhs
    elif isinstance(eq, tuple) and len(eq) == 2:
        lhs, rhs = eq
    else:
        raise ModelError(f"{type(comp).__name__} ({cpath or 'root'}): equation {eq!r} "
                         "is not a sympy Eq")
    if lhs is sp.true or lhs is sp.false:
        raise ModelError(f"{cpath}: equation {eq!r} simplified to a boolean; "
                         "check it is not a tautology")
    return FlatEquation(sp.sympify(lhs), sp.sympify(rhs), cpath or system_name)


def _declare(out: Collected, comp: Component, lname: str, d) -> None:
    cpath = comp.path
    full = f"{cpath}.{lname}" if cpath else lname
    if isinstance(d, Parameter):
        out.params[full] = _numeric(comp.value(lname), full)
        out.info[full] = VarInfo(full, "parameter", d.unit, d.description, out.params[full],
                                 d.bounds, cpath)
    elif isinstance(d, Discrete):
        out.discretes[full] = float(comp.value(lname))
        out.info[full] = VarInfo(full, "discrete", d.unit, d.description, out.discretes[full],
                                 d.bounds, cpath, getattr(d, "labels", {}))
    elif isinstance(d, Input):
        out.inputs[full] = comp._tables.get(lname)
        out.info[full] = VarInfo(full, "input", d.unit, d.description, None, d.bounds, cpath)
    elif isinstance(d, Variable):
        val = comp.value(lname)
        if callable(val):  # start value as an expression of the component's symbols
            val = sp.sympify(val(comp))
        out.info[full] = VarInfo(full, "algebraic", d.unit, d.description, val, d.bounds, cpath,
                                 start_set=lname in comp._values
                                 or (isinstance(val, str) and val in comp._values))
        out.start_raw[full] = (val, cpath)


def _declare_connector(out: Collected, comp: Component, con: Connector) -> None:
    """The variables of a connector (none for a RealOutput on a declared variable)."""
    if getattr(con, "of", None) is not None:
        d = comp.declarations().get(con.of)
        if not isinstance(d, Variable):
            raise ModelError(f"{type(comp).__name__}: RealOutput {con._name!r} outputs "
                             f"{con.of!r}, which is not a Variable of the component")
        return
    if getattr(con, "direction", None) is not None:  # the connector is the variable
        full = con.pot.name
        out.info[full] = VarInfo(full, "algebraic", con.potential[1],
                                 f"{con.description} ({con.direction})", 0.0, (None, None),
                                 comp.path)
        return
    for (vn, unit, desc) in [q for q in (con.potential, con.flow) if q is not None]:
        full = f"{con.path}.{vn}"
        out.info[full] = VarInfo(full, "algebraic", unit, f"{desc} ({con.path})", 0.0,
                                 (None, None), comp.path)


def collect(system: Component) -> Collected:
    """Pass 1: hierarchical names; every declaration, connector variable,
    equation and event of every component."""
    out = Collected(getattr(system, "_name", "system"), list(system.walk()))
    for comp in out.comps:
        for lname, d in comp.declarations().items():
            _declare(out, comp, lname, d)
        for con in comp.connectors().values():
            out.connectors[con.path] = con
            _declare_connector(out, comp, con)
        interrupts.check()  # a signal deferred by compile_model stops the build here
        eqs = comp.equations()
        comp.check_equations(eqs)
        out.equations += [_equation(comp, eq, system.name) for eq in eqs]
        for ev in comp.events():
            (out.events if isinstance(ev, When) else out.assigns).append(ev)
    return out


def derived_parameters(comps, params: dict, info: dict):
    """Pass: parameters defined by ``bind()`` (see :func:`_bindings`)."""
    return _bindings(comps, params, info)


def _union_connections(comps, connectors: dict[str, Connector], system_name: str
                       ) -> dict[str, list[str]]:
    """Union-find over the ``connect()`` groups: root -> member paths."""
    parent: dict[str, str] = {p: p for p in connectors}

    def root(a):
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for comp in comps:
        for group in comp._connections:
            for c in group:
                if c.path not in connectors or connectors[c.path] is not c:
                    raise ConnectorError(
                        f"connector {c.path} used in connect() inside "
                        f"{comp.path or system_name!r} is not part of the model; "
                        "add its component to the system first")
            r0 = root(group[0].path)
            for c in group[1:]:
                parent[root(c.path)] = r0
    sets: dict[str, list[str]] = {}
    for p in connectors:
        sets.setdefault(root(p), []).append(p)
    return sets


def connection_sets(comps, connectors: dict[str, Connector], system_name: str = "system"
                    ) -> list[list[str]]:
    """Pass: the sets of connected connectors (union-find over ``connect()``
    groups), each sorted outermost first; a :class:`~fchv_dae.errors.ConnectorError`
    for a connector outside the model, a set mixing kinds, or an unconnected
    physical connector (an unconnected signal is allowed)."""
    sets = _union_connections(comps, connectors, system_name)
    conn_sets = [sorted(m, key=lambda s: (s.count("."), s)) for m in sets.values()
                 if len(m) > 1]
    for members in conn_sets:
        kinds = {type(connectors[m]) for m in members}
        if len(kinds) > 1:
            raise ConnectorError(f"connection set {members} mixes connector kinds {kinds}")
        outs = [m for m in members if getattr(connectors[m], "direction", None) == "output"]
        if len(outs) > 1:
            raise ConnectorError(f"connection set {members}: outputs {', '.join(outs)} all "
                                 "drive one signal; connect one output to the inputs")
    # an unconnected signal is fine
    unconnected = [m[0] for m in sets.values() if len(m) == 1
                   and connectors[m[0]].flow is not None]
    if unconnected:
        lst = ", ".join(sorted(unconnected))
        raise ConnectorError(
            f"unconnected connector(s): {lst}. Every connector must be connected: "
            "connect it to the circuit (system.connect(a, b)) or remove its component; "
            "a return path usually needs a Ground.")
    return conn_sets


def connection_equations(conn_sets: list[list[str]], connectors: dict[str, Connector]
                         ) -> list[FlatEquation]:
    """Pass: per connection set, potentials equal to the first member's and
    (for physical connectors) flows summing to zero."""
    out = []
    for members in conn_sets:
        c0 = connectors[members[0]]
        origin = "connect(" + ", ".join(members) + ")"
        for m in members[1:]:
            out.append(FlatEquation(connectors[m].pot, c0.pot, origin))
        if c0.flow is not None:
            out.append(FlatEquation(sp.Add(*[connectors[m].flw for m in members]),
                                    sp.Integer(0), origin))
    return out


def detect_states(equations: list[FlatEquation], info: dict[str, VarInfo], inputs: dict
                  ) -> tuple[list[str], list[FlatEquation]]:
    """Pass: a variable under ``der()`` is a state (``info`` kind set to
    ``"state"``); returns the states in order of appearance and the equations
    with ``der(x)`` replaced by the symbol ``der(x)`` (an input's ``der(u)`` is
    its slope)."""
    state_names: list[str] = []
    der_map = {}
    for eq in equations:
        for f in (eq.lhs.atoms(der) | eq.rhs.atoms(der)):
            (arg,) = f.args
            if not isinstance(arg, sp.Symbol):
                raise ModelError(f"der() of an expression ({f}) in {eq.origin}: "
                                 "apply der() to a variable")
            name = arg.name
            if name in inputs:
                der_map[f] = sp.Symbol(f"der({name})")
                continue
            if name not in info or info[name].kind != "algebraic" and info[name].kind != "state":
                raise ModelError(f"der({name}) in {eq.origin}: {name} is not a variable")
            if name not in state_names:
                state_names.append(name)
            der_map[f] = der_symbol(name)
    for n in state_names:
        info[n].kind = "state"
    if der_map:
        equations = [FlatEquation(e.lhs.xreplace(der_map), e.rhs.xreplace(der_map), e.origin)
                     for e in equations]
    return state_names, list(equations)


def _alias_rank(info):
    def rank(n):
        v = info[n]
        return (0 if v.kind == "state" else 1, n.count("."),
                1 if ".p." in n or ".n." in n or n.rsplit(".", 2)[-2:-1] == ["flange"] else 0,
                len(n), n)
    return rank


def _alias_pair(uf, const_of, has_state, info, rank, eq, a, b, s):
    """One ``a = s*b`` equation: "alias", "redundant" or "keep"."""
    ra, sa = uf.find(a)
    rb, sb = uf.find(b)
    if ra == rb:
        return "redundant" if sa == s * sb else "keep"
    st_a = has_state.get(ra, info[ra].kind == "state")
    st_b = has_state.get(rb, info[rb].kind == "state")
    # states are never aliased away (two states tied is a constraint: higher index)
    if (st_a and st_b) or (st_a and rb in const_of) or (st_b and ra in const_of):
        return "keep"
    sign = sa * s * sb  # a = s b -> sa ra = s sb rb -> ra = sa*s*sb rb
    if ra in const_of and rb in const_of:
        # consistent: redundant; inconsistent: reported through the structure
        return "keep" if abs(const_of[ra] - sign * const_of[rb]) > 0 else "redundant"
    if rank(ra) <= rank(rb):  # the better-ranked root stays
        uf.parent[rb] = (ra, sign)
        new, old = ra, rb
    else:
        uf.parent[ra] = (rb, sign)
        new, old = rb, ra
    has_state[new] = st_a or st_b
    if old in const_of:
        const_of[new] = sign * const_of.pop(old)
    return "alias"


def _alias_const(uf, const_of, has_state, info, a, c):
    """One ``a = c`` equation: "alias", "redundant" or "keep"."""
    ra, sa = uf.find(a)
    if has_state.get(ra, info[ra].kind == "state"):
        return "keep"
    val = sa * c
    if ra in const_of:
        return "redundant" if const_of[ra] == val else "keep"
    const_of[ra] = val
    return "alias"


def eliminate_aliases(equations: list[FlatEquation], info: dict[str, VarInfo]):
    """Pass: remove ``a = b``, ``a = -b`` and ``a = constant`` equations
    (iterated to a fixpoint, since a substitution can reveal new ones).

    Returns ``(aliases, kept, redundant)``: name -> replacement (its class
    representative with sign, or a number), the remaining equations with the
    aliases substituted, and the equations that repeated a known relation.
    """
    unknown_syms = {sp.Symbol(n) for n, v in info.items() if v.kind in ("algebraic", "state")}
    uf = _UnionFind()
    const_of: dict[str, float] = {}
    has_state: dict[str, bool] = {}
    redundant: list[FlatEquation] = []
    rank = _alias_rank(info)
    pending = equations
    while True:
        kept = []
        n_alias = len(uf.parent) + len(const_of)
        for eq in pending:
            form = _alias_form(sp.expand(eq.residual), unknown_syms)
            if form is None:
                kept.append(eq)
                continue
            if form[0] == "pair":
                how = _alias_pair(uf, const_of, has_state, info, rank, eq, *form[1:])
            else:
                how = _alias_const(uf, const_of, has_state, info, *form[1:])
            if how == "keep":
                kept.append(eq)
            elif how == "redundant":
                redundant.append(eq)
        if len(uf.parent) + len(const_of) == n_alias and len(kept) == len(pending):
            break
        rep0 = _alias_map(uf, const_of)
        pending = [FlatEquation(e.lhs.xreplace(rep0), e.rhs.xreplace(rep0), e.origin)
                   for e in kept]
    aliases = {str(k): v for k, v in _alias_map(uf, const_of).items()}
    return aliases, kept, redundant


def start_values(names: list[str], start_raw: dict, params: dict, derived: dict,
                 derived_sub: dict) -> tuple[dict[str, sp.Basic], dict[str, float]]:
    """Pass: each unknown's start value (a number, a parameter named by string,
    or an expression of parameters) and its numeric initial guess."""
    start: dict[str, sp.Basic] = {}
    guess: dict[str, float] = {}
    psyms = {sp.Symbol(k) for k in params}
    pvals = {sp.Symbol(k): v for k, v in params.items()}
    for n in names:
        raw = start_raw.get(n, (0.0, ""))
        val, cpath = raw if isinstance(raw, tuple) else (raw, "")
        if isinstance(val, str):
            pname = f"{cpath}.{val}" if cpath else val
            if pname not in params and pname not in derived:
                raise ModelError(f"start value of {n} refers to unknown parameter {pname}")
            start[n] = sp.Symbol(pname)
        elif isinstance(val, sp.Basic):
            start[n] = val
        else:
            start[n] = sp.Float(float(val if val is not None else 0.0))
        if derived_sub:
            start[n] = start[n].xreplace(derived_sub)
        if start[n].is_number:
            guess[n] = float(start[n])
        elif start[n].free_symbols <= psyms:
            guess[n] = float(start[n].subs(pvals))
        else:
            guess[n] = 0.0
    return start, guess


def structure(flat: FlatSystem, check: bool = True, index_reduction: bool = True
              ) -> FlatSystem:
    """Passes: structural analysis and, for a higher-index DAE, index
    reduction (:mod:`fchv_dae.core.index_reduction`); returns the (possibly
    reduced) system with its :class:`~fchv_dae.core.structure.Structure`."""
    from .structure import analyse

    st = analyse(flat, raise_errors=check and not index_reduction)
    if index_reduction and st.index is not None and st.index > 1:
        from .index_reduction import reduce_index

        flat = reduce_index(flat, st)
        st = analyse(flat, raise_errors=check)
        st.reduction = flat.index_reduction
    elif check and st.problem:
        analyse(flat, raise_errors=True)
    flat.structure = st
    return flat


def flatten(system: Component, check: bool = True, index_reduction: bool = True,
            check_units: bool = True) -> FlatSystem:
    """Flatten a component tree into a :class:`FlatSystem`.

    The passes, in order: :func:`collect` (names, declarations, equations,
    events), :func:`derived_parameters` (``bind()``), :func:`connection_sets`
    and :func:`connection_equations`, :func:`detect_states`, the unit check
    (:func:`fchv_dae.core.units.check_units`), :func:`eliminate_aliases`,
    :func:`start_values` and :func:`structure` (analysis and index reduction).

    A structurally higher-index DAE is reduced to index 1 (Pantelides plus
    dummy derivatives) unless ``index_reduction`` is false. Raises
    :class:`~fchv_dae.errors.ConnectorError` for an unconnected or mismatched
    connector, the :class:`~fchv_dae.errors.StructureError` family for a DAE
    that is not square, is structurally singular or (without reduction) has
    index > 1 (when ``check`` is true), and :class:`~fchv_dae.errors.UnitError`
    for a dimensionally inconsistent equation (``check_units``, see
    :mod:`fchv_dae.core.units`).
    """
    c = collect(system)
    info, params = c.info, c.params
    _declared_meaning(c.comps, info)
    derived, derived_sub = derived_parameters(c.comps, params, info)
    conn_sets = connection_sets(c.comps, c.connectors, system.name)
    equations = c.equations + connection_equations(conn_sets, c.connectors)
    # as declared (der() kept, for inspection and LaTeX); the solver gets der symbols
    original = list(equations)
    state_names, equations = detect_states(equations, info, c.inputs)
    if check_units:
        from .units import check_units as _check_units

        starts = {n: sp.Symbol(f"{cp}.{v}" if cp else v) if isinstance(v, str) else v
                  for n, (v, cp) in c.start_raw.items() if isinstance(v, str | sp.Basic)}
        _check_units(equations, info, derived, c.events, starts)
    aliases, kept, redundant = eliminate_aliases(equations, info)

    # substitution of the aliases (and of derived parameters, which the solver
    # sees as their expressions); states win every alias class they are in
    rep = {sp.Symbol(k): v for k, v in aliases.items()}
    rep.update(derived_sub)

    def sub(e):
        e = sp.sympify(e)
        return e.xreplace(rep) if rep else e

    equations = [FlatEquation(sub(e.lhs), sub(e.rhs), e.origin) for e in kept]
    for n in aliases:
        info[n].kind = "alias"
    events = [When(e.name, sub(e.guard), e.direction,
                   {k: sub(v) for k, v in e.actions.items()},
                   {k: sub(v) for k, v in e.reinit.items()},
                   e.condition if e.condition is None else sub(e.condition), e.terminal)
              for e in c.events]
    assigns = [Assign(a.target, sub(a.expr), a.name) for a in c.assigns]
    states = [n for n in state_names if n not in aliases]
    algebraics = [n for n, v in info.items() if v.kind == "algebraic"]
    start, guess = start_values(states + algebraics, c.start_raw, params, derived, derived_sub)

    flat = FlatSystem(
        name=c.name, equations=equations, original_equations=original, states=states,
        algebraics=algebraics, parameters=params, discretes=c.discretes, inputs=c.inputs,
        aliases=aliases, info=info, events=events, assigns=assigns, start=start, guess=guess,
        connection_sets=conn_sets, component_paths=[k.path for k in c.comps],
        redundant=redundant, derived=derived,
        derived_resolved={k.name: v for k, v in derived_sub.items()},
    )
    return structure(flat, check, index_reduction)

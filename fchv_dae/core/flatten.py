"""Flattening: a component tree -> one flat hybrid DAE (:class:`FlatSystem`).

Steps: hierarchical names, connection sets (potentials equal, flows sum to
zero), unconnected-connector check, state detection (``der(x)``), alias
elimination (``a = b``, ``a = -b``, ``a = constant``) and the structural
checks of :mod:`fchv_dae.core.structure`.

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
from .component import Component
from .connectors import Connector
from .events import Assign, When
from .symbols import Discrete, Input, Parameter, Variable, der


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
    nominal: float | None = None  # typical magnitude (Variable(nominal=...))


@dataclass
class FlatEquation:
    """One scalar equation ``lhs = rhs`` with the place it comes from."""

    lhs: sp.Basic
    rhs: sp.Basic
    origin: str

    @property
    def residual(self) -> sp.Basic:
        return self.lhs - self.rhs

    def text(self) -> str:
        return f"{sp.sstr(self.lhs)} = {sp.sstr(self.rhs)}"

    def latex(self) -> str:
        return f"{sp.latex(self.lhs)} = {sp.latex(self.rhs)}"

    def __str__(self):
        return f"{self.text()}   [{self.origin}]"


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


def flatten(system: Component, check: bool = True) -> FlatSystem:
    """Flatten a component tree into a :class:`FlatSystem`.

    Raises :class:`~fchv_dae.errors.ConnectorError` for an unconnected or
    mismatched connector and the :class:`~fchv_dae.errors.StructureError`
    family for a DAE that is not square, is structurally singular or has
    index > 1 (when ``check`` is true).
    """
    info: dict[str, VarInfo] = {}
    params: dict[str, float] = {}
    discretes: dict[str, float] = {}
    inputs: dict[str, tuple] = {}
    equations: list[FlatEquation] = []
    events: list[When] = []
    assigns: list[Assign] = []
    start_raw: dict[str, object] = {}
    connectors: dict[str, Connector] = {}
    comps = list(system.walk())

    for comp in comps:
        cpath = comp.path
        for lname, d in comp.declarations().items():
            full = f"{cpath}.{lname}" if cpath else lname
            if isinstance(d, Parameter):
                val = comp.value(lname)
                params[full] = _numeric(val, full)
                info[full] = VarInfo(full, "parameter", d.unit, d.description, params[full],
                                     d.bounds, cpath)
            elif isinstance(d, Discrete):
                discretes[full] = float(comp.value(lname))
                info[full] = VarInfo(full, "discrete", d.unit, d.description, discretes[full],
                                     d.bounds, cpath, getattr(d, "labels", {}))
            elif isinstance(d, Input):
                if lname not in comp._tables:
                    table = None
                else:
                    table = comp._tables[lname]
                inputs[full] = table
                info[full] = VarInfo(full, "input", d.unit, d.description, None, d.bounds, cpath)
            elif isinstance(d, Variable):
                val = comp.value(lname)
                if callable(val):  # start value as an expression of the component's symbols
                    val = sp.sympify(val(comp))
                info[full] = VarInfo(full, "algebraic", d.unit, d.description,
                                     val, d.bounds, cpath, nominal=d.nominal)
                start_raw[full] = (val, cpath)
        for con in comp.connectors().values():
            connectors[con.path] = con
            for (vn, unit, desc) in [q for q in (con.potential, con.flow) if q is not None]:
                full = f"{con.path}.{vn}"
                info[full] = VarInfo(full, "algebraic", unit, f"{desc} ({con.path})", 0.0,
                                     (None, None), cpath)
        for eq in comp.equations():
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
            equations.append(FlatEquation(sp.sympify(lhs), sp.sympify(rhs),
                                          cpath or system.name))
        for ev in comp.events():
            (events if isinstance(ev, When) else assigns).append(ev)

    derived, derived_sub = _bindings(comps, params, info)

    # connection sets -------------------------------------------------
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
                        f"{comp.path or system.name!r} is not part of the model; "
                        "add its component to the system first")
            r0 = root(group[0].path)
            for c in group[1:]:
                parent[root(c.path)] = r0
    sets: dict[str, list[str]] = {}
    for p in connectors:
        sets.setdefault(root(p), []).append(p)
    conn_sets = []
    unconnected = []
    for members in sets.values():
        if len(members) == 1:
            if connectors[members[0]].flow is not None:  # an unconnected signal is fine
                unconnected.append(members[0])
            continue
        members = sorted(members, key=lambda s: (s.count("."), s))
        conn_sets.append(members)
        c0 = connectors[members[0]]
        kinds = {type(connectors[m]) for m in members}
        if len(kinds) > 1:
            raise ConnectorError(f"connection set {members} mixes connector kinds {kinds}")
        origin = "connect(" + ", ".join(members) + ")"
        for m in members[1:]:
            equations.append(FlatEquation(connectors[m].pot, c0.pot, origin))
        if c0.flow is not None:
            equations.append(FlatEquation(sp.Add(*[connectors[m].flw for m in members]),
                                          sp.Integer(0), origin))
    if unconnected:
        lst = ", ".join(sorted(unconnected))
        raise ConnectorError(
            f"unconnected connector(s): {lst}. Every connector must be connected: "
            "connect it to the circuit (system.connect(a, b)) or remove its component; "
            "a return path usually needs a Ground.")

    # states ------------------------------------------------------------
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
            if name not in info or info[name].kind != "algebraic":
                raise ModelError(f"der({name}) in {eq.origin}: {name} is not a variable")
            if name not in state_names:
                state_names.append(name)
            der_map[f] = der_symbol(name)
    for n in state_names:
        info[n].kind = "state"
    # as declared (der() kept, for inspection and LaTeX); the solver gets der symbols
    original = list(equations)
    if der_map:
        equations = [FlatEquation(e.lhs.xreplace(der_map), e.rhs.xreplace(der_map), e.origin)
                     for e in equations]

    # alias elimination -------------------------------------------------
    unknown_syms = {sp.Symbol(n) for n, v in info.items() if v.kind in ("algebraic", "state")}
    uf = _UnionFind()
    const_of: dict[str, float] = {}
    has_state: dict[str, bool] = {}
    redundant: list[FlatEquation] = []

    def rank(n):
        v = info[n]
        return (0 if v.kind == "state" else 1, n.count("."),
                1 if ".p." in n or ".n." in n or n.rsplit(".", 2)[-2:-1] == ["flange"] else 0,
                len(n), n)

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
                _, a, b, s = form
                ra, sa = uf.find(a)
                rb, sb = uf.find(b)
                if ra == rb:
                    if sa == s * sb:
                        redundant.append(eq)
                    else:
                        kept.append(eq)
                    continue
                st_a = has_state.get(ra, info[ra].kind == "state")
                st_b = has_state.get(rb, info[rb].kind == "state")
                if (st_a and st_b) or (st_a and rb in const_of) or (st_b and ra in const_of):
                    kept.append(eq)
                    continue
                # a = s b -> sa ra = s sb rb -> ra = sa*s*sb rb
                sign = sa * s * sb
                if ra in const_of and rb in const_of:
                    if abs(const_of[ra] - sign * const_of[rb]) > 0:
                        kept.append(eq)  # inconsistent: report through structure
                    else:
                        redundant.append(eq)
                    continue
                # choose the new root: better rank wins
                if rank(ra) <= rank(rb):
                    uf.parent[rb] = (ra, sign)
                    new, old, osign = ra, rb, sign
                else:
                    uf.parent[ra] = (rb, sign)
                    new, old, osign = rb, ra, sign
                has_state[new] = st_a or st_b
                if old in const_of:
                    const_of[new] = osign * const_of.pop(old)
            else:
                _, a, c = form
                ra, sa = uf.find(a)
                if has_state.get(ra, info[ra].kind == "state"):
                    kept.append(eq)
                    continue
                val = sa * c
                if ra in const_of:
                    if const_of[ra] == val:
                        redundant.append(eq)
                    else:
                        kept.append(eq)
                    continue
                const_of[ra] = val

        if len(uf.parent) + len(const_of) == n_alias and len(kept) == len(pending):
            break
        rep0 = _alias_map(uf, const_of)
        pending = [FlatEquation(e.lhs.xreplace(rep0), e.rhs.xreplace(rep0), e.origin)
                   for e in kept]

    aliases = {str(k): v for k, v in _alias_map(uf, const_of).items()}
    rep = {sp.Symbol(k): v for k, v in aliases.items()}
    rep.update(derived_sub)  # the solver sees derived parameters as their expressions
    # states are never aliased away: they win every alias class they are in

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
              for e in events]
    assigns = [Assign(a.target, sub(a.expr), a.name) for a in assigns]

    states = [n for n in state_names if n not in aliases]
    algebraics = [n for n, v in info.items() if v.kind == "algebraic"]

    # start values and guesses ----------------------------------------
    start: dict[str, sp.Basic] = {}
    guess: dict[str, float] = {}
    for n in states + algebraics:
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
        elif start[n].free_symbols <= {sp.Symbol(k) for k in params}:
            guess[n] = float(start[n].subs({sp.Symbol(k): v for k, v in params.items()}))
        else:
            guess[n] = 0.0

    flat = FlatSystem(
        name=getattr(system, "_name", "system"), equations=equations,
        original_equations=original, states=states, algebraics=algebraics,
        parameters=params, discretes=discretes, inputs=inputs, aliases=aliases, info=info,
        events=events, assigns=assigns, start=start, guess=guess,
        connection_sets=conn_sets, component_paths=[c.path for c in comps],
        redundant=redundant, derived=derived,
        derived_resolved={k.name: v for k, v in derived_sub.items()},
    )
    from .structure import analyse

    flat.structure = analyse(flat, raise_errors=check)
    return flat

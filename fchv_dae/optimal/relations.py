"""Quasi-static relations solved from a component's own sympy equations.

:func:`solve_component` takes one component of a vehicle, the vehicle's
parameter values, a list of *known* quantities and a list of *unknowns* to
solve for, and returns numpy functions of the knowns. Nothing is re-typed:
the equations are those the simulator flattens (``component.equations()``),
the numbers are those the simulator uses (every parameter by its path), so a
parameter change reaches both.

How the equations become functions:

* ``der(x)`` of a state listed in ``steady`` is set to 0 (quasi-static: the
  fuel cell's activation voltage at its steady state); any other ``der(x)`` is
  the quantity ``"der(x)"`` (known or unknown like any other).
* Parameters are replaced by their values; equations that mention anything
  that is neither known nor an unknown are left out (connector equations,
  controller ports, integrated energies).
* The rest is causalised: an equation linear in its only unknown is solved for
  it; when none is left, a pair of polynomial equations in two unknowns is
  solved together (sympy ``solve``) and ``branch`` picks the root
  (for example the battery's ``V = E - R i``, ``P = V i``: the root with
  ``i = 0`` at ``P = 0``, not the one beyond the matched-load fold).

>>> import fchv_dae as fd
>>> veh = fd.vehicles.paper_fchv()
>>> vals = {r["path"]: r["default"] for r in veh.parameter_table()}
>>> f = solve_component(veh.motor, vals, ["w", "tau", "enable"], ["p_mech", "p_loss", "p_elec"])
>>> round(float(f["p_elec"](100.0, 50.0, 1.0)), 3)
5705.015
"""

from __future__ import annotations

import itertools

import numpy as np
import sympy as sp

from ..core.symbols import der
from ..errors import ModelError


class Relations(dict):
    """``{unknown: numpy function of the knowns}`` plus the solved expressions.

    ``rel["i"](e, p)`` evaluates unknown ``i`` at the knowns in the order given
    to :func:`solve_component`; ``rel.expr["i"]`` is its sympy expression.
    """

    def __init__(self, knowns, exprs, funcs, params, values):
        super().__init__()
        self.knowns = list(knowns)
        pv = [float(values[p]) for p in params]
        self.expr = {k: e.xreplace({sp.Symbol(f"_p{j}"): v for j, v in enumerate(pv)})
                     for k, e in exprs.items()}
        for name, f in funcs.items():
            self[name] = _vectorised(f, pv)


def _vectorised(f, params):
    def g(*args):
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            out = np.asarray(f(*args, *params), dtype=float)
        shape = np.broadcast_shapes(*(np.shape(a) for a in args))
        return out if out.shape == shape else np.broadcast_to(out, shape).copy()
    g.__wrapped__ = f
    return g


def _sym(comp, local: str) -> sp.Symbol:
    if local.startswith("der(") and local.endswith(")"):
        return sp.Symbol(f"der({comp.path}.{local[4:-1]})")
    return sp.Symbol(f"{comp.path}.{local}")


def parameter_values(comp, values: dict) -> dict:
    """``{path: value}`` for every parameter (or constant) of ``comp``."""
    out = {}
    for name, d in comp.declarations().items():
        if getattr(d, "kind", "") in ("parameter", "constant"):
            path = f"{comp.path}.{name}"
            out[path] = float(values[path] if path in values else comp.value(name))
    return out


def solve_component(comp, values: dict, known: list[str], unknown: list[str],
                    steady: tuple[str, ...] = (), branch: dict | None = None) -> Relations:
    """Solve ``comp``'s equations for ``unknown`` given ``known`` (local names).

    Parameters
    ----------
    comp : Component
        A component inside a vehicle (its symbols carry their paths).
    values : dict
        Parameter values by path (the vehicle's, user overrides and derived
        parameters included); a parameter missing there takes its declared value.
        The symbolic solution keeps the parameters as symbols and is cached on
        the component, so other values cost no new solve.
    known, unknown : list of str
        Local names (``"i"``, ``"der(it)"``, ``"fz"``).
    steady : tuple of str
        States whose derivative is zero in the quasi-static model.
    branch : dict, optional
        ``{unknown: (knowns at a reference point, value there)}`` picks the root
        of a two-equation block (the solution closest to that value).
    """
    vals = parameter_values(comp, values)
    key = (tuple(known), tuple(unknown), tuple(steady), repr(branch))
    cache = comp.__dict__.setdefault("_quasi_static_relations", {})
    if key not in cache:
        cache[key] = _solve(comp, vals, known, unknown, steady, branch)
    exprs, funcs, params = cache[key]
    return Relations(known, exprs, funcs, params, vals)


def _solve(comp, vals, known, unknown, steady, branch):
    """Symbolic solution (parameters kept as symbols) and its lambdified functions."""
    subs = {sp.Symbol(k): sp.Float(v) for k, v in vals.items()}
    ksyms = [_sym(comp, k) for k in known]
    usyms = {_sym(comp, u): u for u in unknown}
    eqs, solvable = _equations_for(comp, subs, ksyms, known, unknown, usyms, steady)
    sol: dict[sp.Symbol, sp.Basic] = {}

    def pending(r):
        return r.free_symbols & (solvable - set(sol))

    while set(usyms) - set(sol):
        eqs = [r.xreplace(sol) for r in eqs]
        eqs = [r for r in eqs if pending(r)]
        new = _solve_linear(eqs, pending) or _solve_pair(comp, eqs, pending, branch, subs)
        if not new:
            missing = sorted(usyms[s] for s in set(usyms) - set(sol))
            raise ModelError(f"{comp.path}: cannot solve the component's equations for "
                             f"{', '.join(missing)} given {', '.join(known) or 'nothing'}")
        sol.update(new)
    for x in list(sol):
        for _ in range(len(sol)):
            sol[x] = sol[x].xreplace(sol)
    return _lambdified(sol, usyms, ksyms, vals)


def _equations_for(comp, subs, ksyms, known, unknown, usyms, steady):
    """The component's equations (``steady``: those derivatives zero) that hold an
    unknown or an intermediate (its own variables may serve) and nothing else but the
    known values and the parameters; and the symbols that may be solved for."""
    inter = {_sym(comp, n) for n, d in comp.declarations().items()
             if getattr(d, "kind", "") == "variable" and n not in known and n not in unknown}
    zero = {sp.Symbol(f"der({comp.path}.{s})"): 0 for s in steady}
    solvable = set(usyms) | inter
    allowed = set(ksyms) | solvable | set(subs)
    eqs = []
    for eq in comp.equations():
        r = (eq.lhs - eq.rhs).replace(der, lambda x: sp.Symbol(f"der({x.name})"))
        r = r.xreplace(zero)
        fs = r.free_symbols
        if fs & solvable and fs <= allowed:
            eqs.append(r)
    return eqs, solvable


def _lambdified(sol, usyms, ksyms, vals):
    """The solutions with plain argument symbols (known values ``_k``, parameters
    ``_p``), their numpy functions and the parameters they read."""
    plain = {k: sp.Symbol(f"_k{j}") for j, k in enumerate(ksyms)}
    params = sorted({p.name for s in usyms for p in sol[s].free_symbols} & set(vals))
    plain.update({sp.Symbol(p): sp.Symbol(f"_p{j}") for j, p in enumerate(params)})
    exprs = {usyms[s]: sol[s].xreplace(plain) for s in usyms}
    args = [sp.Symbol(f"_k{j}") for j in range(len(ksyms))] + \
        [sp.Symbol(f"_p{j}") for j in range(len(params))]
    funcs = {k: sp.lambdify(args, e, "numpy") for k, e in exprs.items()}
    return exprs, funcs, params


def _solve_linear(eqs, pending):
    """Solve the first equation that is linear in its only unknown."""
    for r in eqs:
        unk = pending(r)
        if len(unk) == 1:
            (x,) = unk
            d = sp.diff(r, x)
            if d != 0 and x not in d.free_symbols:
                return {x: -r.xreplace({x: 0}) / d}
    return None


def _solve_pair(comp, eqs, pending, branch, subs):
    """Solve two polynomial equations in two unknowns together (one root kept)."""
    for r1, r2 in itertools.combinations(eqs, 2):
        unk = sorted(pending(r1) | pending(r2), key=str)
        if len(unk) != 2 or r1.as_poly(*unk) is None or r2.as_poly(*unk) is None:
            continue
        roots = sp.solve([r1, r2], unk, dict=True)
        if len(roots) > 1:
            roots = [_pick(comp, roots, branch, subs)]
        if len(roots) == 1:
            return roots[0]
    return None


def _pick(comp, roots, branch, subs):
    if not branch:
        raise ModelError(f"{comp.path}: the equations have {len(roots)} roots; "
                         "give a branch to choose one")
    ((name, (ref, target)),) = branch.items()
    x = _sym(comp, name)
    at = {_sym(comp, k): v for k, v in ref.items()}
    err = [abs(complex(r[x].xreplace(at).xreplace(subs).evalf()) - target) if x in r
           else np.inf for r in roots]
    return roots[int(np.argmin(err))]

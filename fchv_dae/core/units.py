"""Units: parsing of declared unit strings (pint) and dimensional checking of
flattened equations.

Every declared unit is parsed by pint when it is declared
(:func:`parse_unit`); an unparsable unit is a :class:`~fchv_dae.errors.UnitError`
at that point. At flatten time :func:`check_equation` walks each equation's
sympy tree:

* a symbol has its declared unit (``der(x)``: unit of ``x`` per second,
  ``time``: second); a symbol of unknown unit (``""``, e.g. a signal port
  declared without one) fits any dimension;
* a numeric factor is dimensionless; a number standing alone in a sum, a
  branch or a comparison fits any dimension, as in Modelica (``p.v = 0``,
  ``max(x, 0)``, ``1.229 + ...``): write a physical constant as a named
  parameter with a unit to have it checked;
* the terms of a sum, the branches of ``Piecewise``/``Max``/``Min``, the two
  sides of a comparison and of the equation itself have the same dimension;
* products and powers combine dimensions (a symbolic exponent needs a
  dimensionless base and exponent);
* ``exp``, ``log``, trigonometric and hyperbolic functions take and return
  dimensionless values (``rad`` is dimensionless, as in SI); ``Abs`` keeps
  its argument's dimension; ``atan2`` takes two of one dimension.

Only dimensions are compared, not scales: ``km/h`` and ``m/s`` agree (a
conversion factor is then a parameter of unit ``(km/h)/(m/s)``).

>>> import sympy as sp
>>> check_equation(sp.Symbol("v"), sp.Symbol("R") * sp.Symbol("i"),
...                {"v": "V", "R": "ohm", "i": "A"}, "demo")
>>> check_equation(sp.Symbol("v"), sp.Symbol("i"), {"v": "V", "i": "A"}, "demo")
Traceback (most recent call last):
...
fchv_dae.errors.UnitError: equation v = i [demo]: left side v is [V] but right side i is [A]
"""

from __future__ import annotations

from functools import cache

import pint
import sympy as sp

from ..errors import UnitError

#: the unit registry of the whole package
ureg = pint.UnitRegistry(autoconvert_offset_to_baseunit=True)
_DIMLESS = ureg.Unit("dimensionless")

_DIMENSIONLESS_FUNCS = (sp.exp, sp.log, sp.sin, sp.cos, sp.tan, sp.tanh, sp.sinh, sp.cosh,
                        sp.asinh, sp.atan, sp.asin, sp.acos, sp.erf)


@cache
def _parse(text: str) -> pint.Unit | None:
    """pint unit of ``text``; None for the unknown unit ``""``."""
    if text.strip() == "":
        return None
    if text.strip() in ("1", "-"):
        return _DIMLESS
    return ureg.parse_units(text)


def parse_unit(text: str, where: str = "") -> pint.Unit | None:
    """The pint unit of ``text`` (None for ``""``, the unknown unit);
    :class:`~fchv_dae.errors.UnitError` naming ``where`` if pint cannot read it.

    >>> str(parse_unit("N*m"))
    'meter * newton'
    >>> parse_unit("power asked", "Input 'p_req'")
    Traceback (most recent call last):
    ...
    fchv_dae.errors.UnitError: Input 'p_req': unit 'power asked' is not a unit pint can read \
(write it as pint does: 'W', 'N*m', 'kg/m^3', '1' for dimensionless)
    """
    if not isinstance(text, str):
        raise UnitError(f"{where}: unit {text!r} must be a string such as 'W' or '1'")
    try:
        return _parse(text)
    except (pint.errors.PintError, AttributeError, TypeError, ValueError, AssertionError,
            KeyError, SyntaxError) as exc:
        raise UnitError(f"{where}: unit {text!r} is not a unit pint can read (write it as "
                        "pint does: 'W', 'N*m', 'kg/m^3', '1' for dimensionless)") from exc


def _fmt(u) -> str:
    if u is None:
        return "any"
    s = f"{u:~}"
    return s if s else "1"


class _Walker:
    """Dimension of a sympy expression: a pint Unit, or None for 0 (fits any)."""

    def __init__(self, units: dict[str, str], where: str, eq_text: str):
        self.units = units
        self.where = where
        self.eq_text = eq_text

    def fail(self, what: str):
        raise UnitError(f"equation {self.eq_text} [{self.where}]: {what}")

    @staticmethod
    def s(e) -> str:
        return _short(sp.sstr(e), 80)

    def same(self, parts, what):
        """Common unit of ``parts`` (expressions), or a UnitError naming the two that differ."""
        ref = ref_e = None
        for e in parts:
            u = self(e)
            if u is None:
                continue
            if ref is None:
                ref, ref_e = u, e
            elif u.dimensionality != ref.dimensionality:
                self.fail(f"{what}: {self.s(ref_e)} is [{_fmt(ref)}] but {self.s(e)} is "
                          f"[{_fmt(u)}]")
        return ref

    def dimless(self, e, what):
        u = self(e)
        if u is not None and u.dimensionality != _DIMLESS.dimensionality:
            self.fail(f"{what} needs a dimensionless argument, {self.s(e)} is [{_fmt(u)}]")

    def __call__(self, e):  # noqa: C901 - a dispatch on the node type
        if isinstance(e, sp.Symbol):
            try:
                return _parse(self.units[e.name])
            except KeyError:
                self.fail(f"{e.name} has no declared unit")
        if e.is_Number:
            return None
        if isinstance(e, sp.NumberSymbol) or e in (sp.true, sp.false):
            return _DIMLESS
        if isinstance(e, sp.Add):
            return self.same(e.args, "terms of a sum differ")
        if isinstance(e, sp.Mul):
            out = _DIMLESS
            for a in e.args:
                if a.is_Number:
                    continue
                u = self(a)
                if u is None:
                    return None
                out = out * u
            return out
        if isinstance(e, sp.Pow):
            b, x = e.args
            if x.is_Number:
                u = self(b)
                return None if u is None else u ** float(x)
            self.dimless(b, "a power with a symbolic exponent")
            self.dimless(x, "an exponent")
            return _DIMLESS
        if isinstance(e, _DIMENSIONLESS_FUNCS):
            self.dimless(e.args[0], type(e).__name__)
            return _DIMLESS
        if isinstance(e, sp.Abs):
            return self(e.args[0])
        if isinstance(e, sp.sign | sp.Heaviside):
            self(e.args[0])
            return _DIMLESS
        if isinstance(e, sp.floor | sp.ceiling):
            return self(e.args[0])
        if isinstance(e, sp.atan2):
            self.same(e.args, "atan2 arguments differ")
            return _DIMLESS
        if isinstance(e, sp.Max | sp.Min):
            return self.same(e.args, f"{type(e).__name__} arguments differ")
        if isinstance(e, sp.Piecewise):
            for _, c in e.args:
                self(c)
            return self.same([x for x, _ in e.args], "Piecewise branches differ")
        if isinstance(e, sp.core.relational.Relational):
            self.same([e.lhs, e.rhs], f"the sides of {sp.sstr(e)} differ")
            return _DIMLESS
        if isinstance(e, sp.And | sp.Or | sp.Not):
            for a in e.args:
                self(a)
            return _DIMLESS
        self.fail(f"no unit rule for {type(e).__name__} ({self.s(e)})")


def expression_unit(expr, units: dict[str, str], where: str = "", text: str = ""):
    """Unit of ``expr`` (pint Unit; None for an expression that is 0)."""
    return _Walker(units, where, text or sp.sstr(expr))(sp.sympify(expr))


def check_equation(lhs, rhs, units: dict[str, str], where: str, text: str = "") -> None:
    """:class:`~fchv_dae.errors.UnitError` unless ``lhs = rhs`` is dimensionally
    consistent (``units``: symbol name -> declared unit string)."""
    text = text or f"{sp.sstr(lhs)} = {sp.sstr(rhs)}"
    w = _Walker(units, where, text)
    ul, ur = w(sp.sympify(lhs)), w(sp.sympify(rhs))
    if ul is not None and ur is not None and ul.dimensionality != ur.dimensionality:
        w.fail(f"left side {w.s(lhs)} is [{_fmt(ul)}] but right side {w.s(rhs)} is "
               f"[{_fmt(ur)}]")


def derivative_unit(unit: str) -> str:
    """Unit string of the time derivative of a quantity of unit ``unit``."""
    return "1/s" if unit.strip() in ("", "1", "-") else f"({unit})/s"


def unit_table(info: dict) -> dict[str, str]:
    """Symbol name -> unit string for every quantity of ``info`` (VarInfo by
    name), their derivatives ``der(x)`` and ``time``."""
    units = {n: v.unit for n, v in info.items()}
    for n, v in info.items():
        units[f"der({n})"] = derivative_unit(v.unit) if v.unit.strip() else ""
    units["time"] = "s"
    return units


def check_units(equations, info: dict, bindings: dict | None = None, events=(),
                starts: dict | None = None) -> None:
    """Dimensional check of flattened ``equations`` (``lhs``, ``rhs``, ``origin``,
    ``text()``), parameter ``bindings`` (name -> expression), event guards and
    re-initialisations, and start values given as expressions (``starts``:
    variable name -> expression); the first inconsistency raises
    :class:`~fchv_dae.errors.UnitError`."""
    units = unit_table(info)
    for name, expr in (starts or {}).items():
        check_equation(sp.Symbol(name), expr, units, f"start value of {name}")
    for e in equations:
        check_equation(e.lhs, e.rhs, units, e.origin, _short(e.text()))
    for name, expr in (bindings or {}).items():
        check_equation(sp.Symbol(name), expr, units, f"bind({name})")
    for ev in events:
        where = f"event {ev.name!r}"
        expression_unit(ev.guard, units, where, _short(sp.sstr(ev.guard)))
        for s, val in ev.reinit.items():
            check_equation(s, val, units, where + " reinit")


def _short(text: str, n: int = 160) -> str:
    return text if len(text) <= n else text[:n - 5] + " ..."

"""Study declaration: a TOML file or the equivalent :class:`Study` object.

A study names a vehicle, one or more drive cycles (with weights), the design variables
with their ranges, fixed parameters, an objective, constraints, the design of
experiments and the optimiser. Example::

    [study]
    name = "paper-nedc"
    vehicle = "paper_fchv"
    cycles = ["NEDC"]            # or [{ name = "NEDC", weight = 0.4 }, ...]

    [variables]
    "hcu.ap_threshold" = { min = 0.1, max = 0.6 }
    "stack.n_cells"    = { min = 80, max = 160, integer = true }

    [fixed]
    "battery.soc0" = 0.7

    [objective]
    minimize = "h2_consumed_g"   # or maximize = "..."

    [[constraints]]
    expr = "soc_final - soc_initial >= 0"

    [design]
    method = "d-optimal"         # full-factorial, latin-hypercube
    model = "quadratic"          # linear, interaction
    points = 30
    seed = 1
    levels = 5

    [optimizer]
    method = "sqp"

    [archive]                    # optional
    timeseries = ["speed", "soc", "h2_mass", "p_fc"]   # variables of simulate()'s dataset
    timeseries_step = 1.0        # s; default: the simulation's output step

With several cycles the objective is the weight-averaged objective expression over the
cycles, and every constraint must hold on every cycle.

Objective and constraint expressions are *linear combinations of metric names*
(``+ - * /`` with numbers), parsed with :mod:`ast` -- nothing is evaluated. A
constraint is ``<expression> >= <expression>`` or ``<=``.

Everything that can be checked without running anything is checked by
:meth:`Study.from_dict`; parameter paths and cycle names, which need the vehicle and
cycle registries, are checked by :meth:`Study.check` (called by
:func:`~fchv_dae.study.runner.run_study` before any run). Every problem is a
:class:`~fchv_dae.errors.StudyError` naming the field and the fix.
"""

from __future__ import annotations

import ast
import difflib
import json
import math
import re
import tomllib
from collections.abc import Callable, Collection, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fchv_dae.errors import StudyError
from fchv_dae.study.doe import (
    DESIGN_METHODS,
    MAX_CANDIDATES,
    MODEL_KINDS,
    n_terms,
    variable_levels,
)

__all__ = [
    "KNOWN_METRICS",
    "KNOWN_CYCLES",
    "OPTIMIZER_METHODS",
    "LinearExpr",
    "parse_linear",
    "parse_constraint",
    "Variable",
    "CycleSpec",
    "Objective",
    "Constraint",
    "DesignSpec",
    "OptimizerSpec",
    "ArchiveSpec",
    "Study",
    "resolve_known_paths",
]

#: Scalar metrics that a simulation reports (``simulate(...).attrs``).
KNOWN_METRICS = (
    "h2_consumed_g",
    "h2_g_per_100km",
    "distance_km",
    "soc_initial",
    "soc_final",
    "trace_rmse_kmh",
    "trace_max_error_kmh",
    "energy_balance_error",
    "n_events",
    "delta_soc",
    "fc_nominal_power_w",
    "fc_max_power_w",
    "hcu_p_threshold_w",
    "time_in_Start_s",
    "time_in_Accel_FCBat_s",
    "time_in_Cruise_s",
    "time_in_RE_Brake_s",
    "time_in_Power_FC_s",
    "time_in_Pause_s",
)
#: Cycle names of the cycle registry (used for suggestions).
KNOWN_CYCLES = ("NEDC", "ECE15", "EUDC", "UDDS", "HWFET", "US06", "WLTC3a", "WLTC3b")
#: Optimiser methods; ``"sqp"`` and ``"slsqp"`` both mean scipy's SLSQP.
OPTIMIZER_METHODS = ("sqp", "slsqp")

_TOP_KEYS = ("study", "variables", "fixed", "objective", "constraints", "design", "optimizer",
             "archive")
_STUDY_KEYS = ("name", "vehicle", "cycles", "cycle", "description", "baseline")
_CYCLE_KEYS = ("name", "weight")
_VARIABLE_KEYS = ("min", "max", "integer", "levels")
_OBJECTIVE_KEYS = ("minimize", "maximize")
_CONSTRAINT_KEYS = ("expr", "name")
_DESIGN_KEYS = ("method", "model", "points", "seed", "levels", "starts", "replicates")
_OPTIMIZER_KEYS = ("method", "starts", "maxiter", "ftol", "rounds", "shrink")
_ARCHIVE_KEYS = ("timeseries", "timeseries_step")
#: Characters a time-series name cannot contain (netCDF names; ``@`` separates the cycle).
_SERIES_FORBIDDEN = ("/", "@")


# --------------------------------------------------------------------------- expressions


@dataclass(frozen=True)
class LinearExpr:
    """``const + sum(coef * metric)``.

    Attributes
    ----------
    coefs : tuple of (str, float)
        Metric names and their coefficients (sorted by name, zero terms dropped).
    const : float
        Constant term.

    Examples
    --------
    >>> e = parse_linear("2*soc_final - soc_initial + 1")
    >>> e.evaluate({"soc_final": 0.7, "soc_initial": 0.6})
    1.7999999999999998
    >>> e.metrics
    ('soc_final', 'soc_initial')
    """

    coefs: tuple[tuple[str, float], ...] = ()
    const: float = 0.0

    @property
    def metrics(self) -> tuple[str, ...]:
        """Metric names used."""
        return tuple(name for name, _ in self.coefs)

    def evaluate(self, metrics: Mapping[str, float]) -> float:
        """Value of the expression for the given metric values."""
        return self.const + sum(c * float(metrics[name]) for name, c in self.coefs)

    def __add__(self, other: LinearExpr) -> LinearExpr:
        merged = dict(self.coefs)
        for name, c in other.coefs:
            merged[name] = merged.get(name, 0.0) + c
        return LinearExpr(_clean(merged), self.const + other.const)

    def scaled(self, factor: float) -> LinearExpr:
        """The expression multiplied by ``factor``."""
        return LinearExpr(_clean({n: c * factor for n, c in self.coefs}), self.const * factor)


def _clean(coefs: Mapping[str, float]) -> tuple[tuple[str, float], ...]:
    return tuple(sorted((n, float(c)) for n, c in coefs.items() if c != 0.0))


def _linear_node(node: ast.AST, text: str, where: str) -> LinearExpr:
    if isinstance(node, ast.Constant):
        if isinstance(node.value, bool) or not isinstance(node.value, int | float):
            raise StudyError(f"{where}: {node.value!r} in {text!r} is not a number")
        return LinearExpr((), float(node.value))
    if isinstance(node, ast.Name):
        return LinearExpr(((node.id, 1.0),), 0.0)
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub | ast.UAdd):
        inner = _linear_node(node.operand, text, where)
        return inner.scaled(-1.0 if isinstance(node.op, ast.USub) else 1.0)
    if isinstance(node, ast.BinOp):
        left = _linear_node(node.left, text, where)
        right = _linear_node(node.right, text, where)
        if isinstance(node.op, ast.Add):
            return left + right
        if isinstance(node.op, ast.Sub):
            return left + right.scaled(-1.0)
        if isinstance(node.op, ast.Mult):
            if not left.coefs:
                return right.scaled(left.const)
            if not right.coefs:
                return left.scaled(right.const)
            raise StudyError(
                f"{where}: {text!r} multiplies two metrics; the expression must be linear "
                f"(number * metric)"
            )
        if isinstance(node.op, ast.Div):
            if right.coefs or right.const == 0.0:
                raise StudyError(
                    f"{where}: {text!r} divides by a metric or by zero; divide only by a "
                    f"non-zero number"
                )
            return left.scaled(1.0 / right.const)
    segment = ast.get_source_segment(text, node) or type(node).__name__
    raise StudyError(
        f"{where}: {segment!r} is not allowed in {text!r}; write a linear combination of "
        f"metric names and numbers with + - * / (for example 'soc_final - soc_initial')"
    )


def _parse_ast(text: str, where: str) -> ast.AST:
    if not isinstance(text, str) or not text.strip():
        raise StudyError(f"{where}: must be a non-empty string expression, got {text!r}")
    try:
        return ast.parse(text.strip(), mode="eval").body
    except SyntaxError as exc:
        raise StudyError(f"{where}: cannot parse {text!r} ({exc.msg}); fix the syntax") from None


def _check_metrics(expr: LinearExpr, text: str, where: str, known: Collection[str]) -> None:
    for name in expr.metrics:
        if name not in known:
            close = difflib.get_close_matches(name, list(known), n=3)
            hint = f"did you mean {' or '.join(map(repr, close))}? " if close else ""
            raise StudyError(
                f"{where}: {text!r} names {name!r}, which is not a known metric; {hint}"
                f"known metrics: {', '.join(known)}"
            )


def parse_linear(
    text: str, where: str = "expression", known_metrics: Collection[str] | None = None
) -> LinearExpr:
    """Parse a linear combination of metric names (safely, with :mod:`ast`).

    Parameters
    ----------
    text : str
        For example ``"h2_consumed_g"`` or ``"0.5*soc_final - soc_initial"``.
    where : str
        Field name used in error messages.
    known_metrics : collection of str, optional
        When given, every name must be one of these.

    Returns
    -------
    LinearExpr

    Raises
    ------
    StudyError
        Syntax error, a non-linear term, or an unknown metric.

    Examples
    --------
    >>> parse_linear("(h2_consumed_g - 10) / 2")
    LinearExpr(coefs=(('h2_consumed_g', 0.5),), const=-5.0)
    >>> parse_linear("__import__('os')")
    Traceback (most recent call last):
    ...
    fchv_dae.errors.StudyError: expression: "__import__('os')" is not allowed in ...
    """
    expr = _linear_node(_parse_ast(text, where), text.strip(), where)
    if known_metrics is not None:
        _check_metrics(expr, text, where, known_metrics)
    return expr


def parse_constraint(
    text: str, where: str = "constraint", known_metrics: Collection[str] | None = None
) -> tuple[LinearExpr, str, float]:
    """Parse ``<expr> >= <expr>`` or ``<expr> <= <expr>``.

    Returns
    -------
    margin : LinearExpr
        An expression that is ``>= 0`` exactly when the constraint holds.
    sense : {">=", "<="}
        Comparison as written.
    bound : float
        The constant right-hand side after moving all metrics to the left.

    Examples
    --------
    >>> margin, sense, bound = parse_constraint("soc_final - soc_initial >= -0.01")
    >>> sense, bound
    ('>=', -0.01)
    >>> round(margin.evaluate({"soc_final": 0.695, "soc_initial": 0.7}), 6)  # 0.695-0.7+0.01
    0.005
    """
    node = _parse_ast(text, where)
    if not (isinstance(node, ast.Compare) and len(node.ops) == 1):
        raise StudyError(
            f"{where}: {text!r} is not a single comparison; write '<expression> >= <number>' "
            f"or '<expression> <= <number>'"
        )
    op = node.ops[0]
    if not isinstance(op, ast.GtE | ast.LtE):
        raise StudyError(
            f"{where}: {text!r} uses an unsupported comparison; use '>=' or '<='"
        )
    src = text.strip()
    left = _linear_node(node.left, src, where)
    right = _linear_node(node.comparators[0], src, where)
    diff = left + right.scaled(-1.0)  # left - right
    if not diff.coefs:
        raise StudyError(f"{where}: {text!r} names no metric; constrain a metric expression")
    if known_metrics is not None:
        _check_metrics(diff, text, where, known_metrics)
    if isinstance(op, ast.GtE):
        return diff, ">=", -diff.const
    return diff.scaled(-1.0), "<=", -diff.const


# --------------------------------------------------------------------------- declarations


@dataclass(frozen=True)
class Variable:
    """A design variable.

    Attributes
    ----------
    path : str
        Parameter path, e.g. ``"hcu.p_threshold"``.
    min, max : float
        Range in natural units (``min < max``).
    integer : bool
        Whether the variable takes integer values only (bounds must be integers).
    levels : int, optional
        Candidate-grid levels for this variable (overrides ``design.levels``).

    Examples
    --------
    >>> Variable("stack.n_cells", 80, 160, integer=True).span
    80.0
    """

    path: str
    min: float
    max: float
    integer: bool = False
    levels: int | None = None

    @property
    def span(self) -> float:
        """``max - min``."""
        return float(self.max) - float(self.min)


@dataclass(frozen=True)
class CycleSpec:
    """A drive cycle with its weight in the objective (weights are normalised)."""

    name: str
    weight: float = 1.0


@dataclass(frozen=True)
class Objective:
    """The objective: a metric expression to minimise or maximise.

    Examples
    --------
    >>> Objective("h2_consumed_g").linear
    LinearExpr(coefs=(('h2_consumed_g', 1.0),), const=0.0)
    """

    expr: str
    sense: str = "minimize"

    @property
    def linear(self) -> LinearExpr:
        """The parsed expression."""
        return parse_linear(self.expr, f"objective.{self.sense}")


@dataclass(frozen=True)
class Constraint:
    """A constraint ``<expr> >= <number>`` or ``<= <number>``, to hold on every cycle."""

    expr: str
    name: str | None = None

    @property
    def parsed(self) -> tuple[LinearExpr, str, float]:
        """``(margin, sense, bound)``, see :func:`parse_constraint`."""
        return parse_constraint(self.expr, "constraints.expr")

    @property
    def margin(self) -> LinearExpr:
        """Expression that is ``>= 0`` when the constraint holds."""
        return self.parsed[0]


@dataclass(frozen=True)
class DesignSpec:
    """How the design points are chosen.

    Attributes
    ----------
    method : {"d-optimal", "full-factorial", "latin-hypercube"}
    model : {"linear", "interaction", "quadratic"}
        Response-surface model (also what the D-optimal design is built for).
    points : int, optional
        Design size; default twice the number of model terms (``full-factorial``: the
        grid size).
    seed : int
        Random seed of the exchange starts / the Latin hypercube.
    levels : int
        Candidate levels per variable (default 5).
    starts : int
        Random starts of the exchange algorithm (default 10).
    replicates : bool
        Allow a D-optimal design to repeat a point (default false: a deterministic
        simulation gains nothing from a replicate).
    """

    method: str = "d-optimal"
    model: str = "quadratic"
    points: int | None = None
    seed: int = 0
    levels: int = 5
    starts: int = 10
    replicates: bool = False


@dataclass(frozen=True)
class OptimizerSpec:
    """The optimiser: SQP (scipy SLSQP) on the fitted surfaces.

    Attributes
    ----------
    method : {"sqp", "slsqp"}
    starts : int
        Number of starts: the best design points (feasible first, then lowest objective).
    maxiter : int
        Iteration limit of each SQP run.
    ftol : float
        SLSQP convergence tolerance on the (scaled) objective.
    rounds : int
        Rounds of sequential response-surface optimisation (default 1: one design over
        the whole box). Round ``r > 0`` is a new design of the same size in a trust
        region centred on the best feasible point simulated so far (design or
        confirmation run), ``shrink**r`` times the box in every variable (moved inside
        the box where it would stick out); its surfaces are fitted to every run inside
        that region, followed by SQP within it and a confirmation run.
    shrink : float
        Trust-region size factor per round, ``0 < shrink < 1`` (default 0.5).
    """

    method: str = "sqp"
    starts: int = 5
    maxiter: int = 200
    ftol: float = 1e-10
    rounds: int = 1
    shrink: float = 0.5


@dataclass(frozen=True)
class ArchiveSpec:
    """What the archive holds beyond the metrics: optionally each run's time series.

    Attributes
    ----------
    timeseries : tuple of str
        Variables of the dataset :func:`fchv_dae.simulate` returns (``"speed"``,
        ``"soc"``, ``"h2_mass"``, ``"p_fc"``, ... or a model path like ``"battery.v"``)
        stored per run as ``ts_<name>@<cycle>[run, time_<cycle>]``. Default: none.
    timeseries_step : float, optional
        Resampling step [s] (linear interpolation; integer variables such as ``mode``
        hold the previous value). Default: the simulation's output step, unresampled.
        The metrics are always those of the simulation itself.

    Examples
    --------
    >>> ArchiveSpec(("soc",), 2.0).timeseries
    ('soc',)
    """

    timeseries: tuple[str, ...] = ()
    timeseries_step: float | None = None


@dataclass(frozen=True)
class Study:
    """A complete study declaration.

    Build one with :meth:`from_toml` or :meth:`from_dict` (which validate), or directly
    and then call :meth:`validate`.

    Examples
    --------
    >>> s = Study.from_toml('''
    ... [study]
    ... name = "demo"
    ... vehicle = "paper_fchv"
    ... cycles = [{ name = "NEDC", weight = 0.5 }, { name = "UDDS", weight = 1.5 }]
    ... [variables]
    ... "hcu.p_threshold" = { min = 2000.0, max = 10800.0 }
    ... [objective]
    ... minimize = "h2_g_per_100km"
    ... [design]
    ... model = "quadratic"
    ... points = 5
    ... ''')
    >>> s.weights
    {'NEDC': 0.25, 'UDDS': 0.75}
    >>> Study.from_toml(s.to_toml_text()) == s
    True
    """

    name: str
    vehicle: str
    cycles: tuple[CycleSpec, ...]
    variables: tuple[Variable, ...]
    objective: Objective
    constraints: tuple[Constraint, ...] = ()
    fixed: dict[str, float] = field(default_factory=dict)
    design: DesignSpec = field(default_factory=DesignSpec)
    optimizer: OptimizerSpec = field(default_factory=OptimizerSpec)
    description: str = ""
    baseline: bool = True
    archive: ArchiveSpec = field(default_factory=ArchiveSpec)
    source_text: str | None = field(default=None, compare=False, repr=False)

    # ----------------------------------------------------------------- derived values

    @property
    def variable_names(self) -> list[str]:
        """Variable paths in design-column order."""
        return [v.path for v in self.variables]

    @property
    def cycle_names(self) -> list[str]:
        """Cycle names in declaration order."""
        return [c.name for c in self.cycles]

    @property
    def weights(self) -> dict[str, float]:
        """Normalised cycle weights (sum 1)."""
        total = sum(c.weight for c in self.cycles)
        return {c.name: c.weight / total for c in self.cycles}

    @property
    def n_terms(self) -> int:
        """Number of terms of the response-surface model."""
        return n_terms(self.design.model, len(self.variables))

    @property
    def n_points(self) -> int:
        """Number of design points the design will have."""
        d = self.design
        if d.method == "full-factorial":
            total = 1
            for v in self.variables:
                total *= variable_levels(v, d.levels).size
            return total
        return int(d.points) if d.points is not None else 2 * self.n_terms

    @property
    def response_metrics(self) -> list[str]:
        """Metrics that enter the objective or a constraint (the fitted responses)."""
        names = list(self.objective.linear.metrics)
        for c in self.constraints:
            for m in c.margin.metrics:
                if m not in names:
                    names.append(m)
        return names

    def objective_value(self, metrics: Mapping[str, Mapping[str, float]]) -> float:
        """Weight-averaged objective expression from measured metrics per cycle.

        Parameters
        ----------
        metrics : mapping
            ``{cycle: {metric: value}}`` for every cycle of the study.

        Examples
        --------
        >>> s = Study("x", "v", (CycleSpec("A", 1.0), CycleSpec("B", 3.0)),
        ...           (Variable("p", 0.0, 1.0),), Objective("h2_consumed_g"))
        >>> s.objective_value({"A": {"h2_consumed_g": 10.0}, "B": {"h2_consumed_g": 20.0}})
        17.5
        """
        expr = self.objective.linear
        return float(sum(w * expr.evaluate(metrics[c]) for c, w in self.weights.items()))

    def constraint_margins(self, metrics: Mapping[str, Mapping[str, float]]) -> np.ndarray:
        """Constraint margins (``>= 0`` holds), array ``(n_constraints, n_cycles)``."""
        out = np.zeros((len(self.constraints), len(self.cycles)))
        for j, con in enumerate(self.constraints):
            margin = con.margin
            for i, cycle in enumerate(self.cycle_names):
                out[j, i] = margin.evaluate(metrics[cycle])
        return out

    # ----------------------------------------------------------------- validation

    def validate(self) -> Study:
        """Check everything that needs no registry; return ``self``.

        Raises
        ------
        StudyError
            Naming the field and the fix.
        """
        if not isinstance(self.name, str) or not self.name.strip():
            raise StudyError("study.name: must be a non-empty string; set name = \"...\"")
        if not isinstance(self.vehicle, str) or not self.vehicle.strip():
            raise StudyError(
                "study.vehicle: must be a non-empty string; set vehicle = \"paper_fchv\""
            )
        if not self.cycles:
            raise StudyError("study.cycles: no drive cycle given; set cycles = [\"NEDC\"]")
        seen: set[str] = set()
        for c in self.cycles:
            if not isinstance(c.name, str) or not c.name:
                raise StudyError(f"study.cycles: cycle name {c.name!r} must be a string")
            if c.name in seen:
                raise StudyError(
                    f"study.cycles: cycle {c.name!r} is listed twice; list each cycle once "
                    f"and use its weight"
                )
            seen.add(c.name)
            w = c.weight
            if isinstance(w, bool) or not isinstance(w, int | float) or not math.isfinite(w):
                raise StudyError(
                    f"study.cycles: weight of {c.name!r} must be a finite number, got {w!r}"
                )
            if w <= 0:
                raise StudyError(
                    f"study.cycles: weight of {c.name!r} is {w}; weights must be > 0 "
                    f"(remove the cycle instead of giving it weight 0)"
                )
        if not self.variables:
            raise StudyError(
                "variables: no design variable given; add for example "
                "\"hcu.p_threshold\" = { min = 2000.0, max = 10800.0 } to [variables]"
            )
        paths: set[str] = set()
        for v in self.variables:
            self._validate_variable(v)
            if v.path in paths:
                raise StudyError(f"variables.{v.path}: declared twice; declare it once")
            paths.add(v.path)
        for path, value in self.fixed.items():
            if path in paths:
                raise StudyError(
                    f"fixed.{path}: is also a design variable; remove it from [fixed] or "
                    f"from [variables]"
                )
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise StudyError(f"fixed.{path}: must be a number, got {value!r}")
        self._validate_objective()
        self._validate_design()
        self._validate_optimizer()
        if not isinstance(self.baseline, bool):
            raise StudyError(f"study.baseline: must be true or false, got {self.baseline!r}")
        self._validate_archive()
        return self

    def _validate_archive(self) -> None:
        a = self.archive
        example = 'timeseries = ["speed", "soc", "h2_mass", "p_fc"]'
        if not isinstance(a.timeseries, list | tuple):
            raise StudyError(
                f"archive.timeseries: expected a list of variable names, got "
                f"{a.timeseries!r}; write for example {example}"
            )
        seen: set[str] = set()
        for i, name in enumerate(a.timeseries):
            if not isinstance(name, str):
                raise StudyError(
                    f"archive.timeseries[{i}]: {name!r} is not a string; give variable names "
                    f"in quotes, for example {example}"
                )
            if not name.strip():
                raise StudyError(
                    f"archive.timeseries[{i}]: empty name; remove it or name a variable of "
                    f"the simulation result (speed, soc, h2_mass, p_fc, battery.v, ...)"
                )
            if name != name.strip() or any(ch in name for ch in _SERIES_FORBIDDEN):
                raise StudyError(
                    f"archive.timeseries[{i}]: {name!r} cannot be a variable name (no "
                    f"surrounding spaces, '/' or '@'); use a name such as \"soc\" or "
                    f"\"battery.v\""
                )
            if name in seen:
                raise StudyError(
                    f"archive.timeseries: {name!r} is listed twice; list each variable once"
                )
            seen.add(name)
        step = a.timeseries_step
        if step is not None:
            if isinstance(step, bool) or not isinstance(step, int | float) or not (
                math.isfinite(step) and step > 0
            ):
                raise StudyError(
                    f"archive.timeseries_step: must be a number of seconds > 0, got {step!r}; "
                    f"for example timeseries_step = 1.0, or remove it for the simulation's "
                    f"output step"
                )
            if not a.timeseries:
                raise StudyError(
                    f"archive.timeseries_step: given ({step}) but archive.timeseries lists no "
                    f"variable; add {example} or remove timeseries_step"
                )

    @staticmethod
    def _validate_variable(v: Variable) -> None:
        where = f"variables.{v.path}"
        for key in ("min", "max"):
            value = getattr(v, key)
            if isinstance(value, bool) or not isinstance(value, int | float) or not (
                math.isfinite(value)
            ):
                raise StudyError(f"{where}.{key}: must be a finite number, got {value!r}")
        if not v.min < v.max:
            raise StudyError(
                f"{where}: min = {v.min} is not below max = {v.max}; set min < max "
                f"(a fixed value belongs in [fixed])"
            )
        if not isinstance(v.integer, bool):
            raise StudyError(f"{where}.integer: must be true or false, got {v.integer!r}")
        if v.integer and (float(v.min) != int(v.min) or float(v.max) != int(v.max)):
            raise StudyError(
                f"{where}: integer variable with non-integer bounds min = {v.min}, "
                f"max = {v.max}; give integer bounds (e.g. min = {math.ceil(v.min)}, "
                f"max = {math.floor(v.max)})"
            )
        if v.levels is not None and (
            isinstance(v.levels, bool) or not isinstance(v.levels, int) or v.levels < 2
        ):
            raise StudyError(f"{where}.levels: must be an integer >= 2, got {v.levels!r}")

    def _validate_objective(self) -> None:
        obj = self.objective
        if obj.sense not in ("minimize", "maximize"):
            raise StudyError(
                f"objective: sense {obj.sense!r} is not 'minimize' or 'maximize'; use one"
            )
        expr = parse_linear(obj.expr, f"objective.{obj.sense}", KNOWN_METRICS)
        if not expr.metrics:
            raise StudyError(
                f"objective.{obj.sense}: {obj.expr!r} names no metric; known metrics: "
                f"{', '.join(KNOWN_METRICS)}"
            )
        for i, c in enumerate(self.constraints):
            parse_constraint(c.expr, f"constraints[{i}].expr", KNOWN_METRICS)
            if c.name is not None and not isinstance(c.name, str):
                raise StudyError(f"constraints[{i}].name: must be a string, got {c.name!r}")

    def _validate_design(self) -> None:
        d = self.design
        if d.method not in DESIGN_METHODS:
            raise StudyError(_unknown_choice("design.method", d.method, DESIGN_METHODS))
        if d.model not in MODEL_KINDS:
            raise StudyError(_unknown_choice("design.model", d.model, MODEL_KINDS))
        for key in ("seed", "levels", "starts"):
            value = getattr(d, key)
            if isinstance(value, bool) or not isinstance(value, int):
                raise StudyError(f"design.{key}: must be an integer, got {value!r}")
        if d.seed < 0:
            raise StudyError(f"design.seed: {d.seed} is negative; use an integer >= 0")
        if d.levels < 2:
            raise StudyError(f"design.levels: {d.levels} is below 2; use at least 2 (3 for "
                             f"a quadratic model)")
        if d.starts < 1:
            raise StudyError(f"design.starts: {d.starts} is below 1; use at least 1")
        if not isinstance(d.replicates, bool):
            raise StudyError(f"design.replicates: must be true or false, got {d.replicates!r}")
        if d.model == "quadratic" and d.method != "latin-hypercube":
            for v in self.variables:
                if variable_levels(v, d.levels).size < 3:
                    raise StudyError(
                        f"variables.{v.path}: a quadratic model needs at least 3 levels of "
                        f"each variable; raise design.levels (or the variable's levels) to 3 "
                        f"or more, or use model = \"interaction\""
                    )
        p = self.n_terms
        if d.points is not None:
            if isinstance(d.points, bool) or not isinstance(d.points, int):
                raise StudyError(f"design.points: must be an integer, got {d.points!r}")
            if d.method == "full-factorial" and d.points != self.n_points:
                raise StudyError(
                    f"design.points: a full-factorial design on this grid has "
                    f"{self.n_points} points, not {d.points}; remove design.points or set it "
                    f"to {self.n_points}"
                )
        if d.method in ("d-optimal", "full-factorial"):
            grid = 1
            for v in self.variables:
                grid *= variable_levels(v, d.levels).size
            if grid > MAX_CANDIDATES:
                raise StudyError(
                    f"design.levels: the candidate grid has {grid} points (more than "
                    f"{MAX_CANDIDATES}); lower design.levels or a variable's levels, or use "
                    f'method = "latin-hypercube"'
                )
            if d.method == "d-optimal" and not d.replicates and self.n_points > grid:
                raise StudyError(
                    f"design.points: {self.n_points} points but the candidate grid has only "
                    f"{grid} distinct points; raise design.levels, lower design.points or set "
                    f"design.replicates = true"
                )
        if self.n_points < p:
            raise StudyError(
                f"design.points: {self.n_points} design points are too few for the "
                f"{p} terms of the {d.model} model in {len(self.variables)} variables; "
                f"set design.points >= {p} (about {2 * p} is a good choice) or use a "
                f"smaller model"
            )

    def _validate_optimizer(self) -> None:
        o = self.optimizer
        if o.method not in OPTIMIZER_METHODS:
            raise StudyError(_unknown_choice("optimizer.method", o.method, OPTIMIZER_METHODS))
        for key in ("starts", "maxiter"):
            value = getattr(o, key)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise StudyError(f"optimizer.{key}: must be an integer >= 1, got {value!r}")
        if isinstance(o.ftol, bool) or not isinstance(o.ftol, int | float) or not o.ftol > 0:
            raise StudyError(f"optimizer.ftol: must be a number > 0, got {o.ftol!r}")
        if isinstance(o.rounds, bool) or not isinstance(o.rounds, int) or o.rounds < 1:
            raise StudyError(f"optimizer.rounds: must be an integer >= 1, got {o.rounds!r}")
        if (
            isinstance(o.shrink, bool)
            or not isinstance(o.shrink, int | float)
            or not 0.0 < o.shrink < 1.0
        ):
            raise StudyError(
                f"optimizer.shrink: must be a number between 0 and 1 (the trust region's "
                f"size per round, e.g. 0.5), got {o.shrink!r}"
            )

    def check(
        self,
        known_paths: Iterable[str] | Mapping[str, Any] | Callable[[str], Iterable[str]]
        | None = None,
        known_cycles: Iterable[str] | Callable[[str], Any] | None = None,
    ) -> None:
        """Check parameter paths and cycle names against the registries.

        Parameters
        ----------
        known_paths : iterable of str, mapping, callable or None
            The vehicle's parameter paths (a mapping's keys; a callable is called with
            the vehicle name). ``None``: ``fchv_dae.vehicles.get(vehicle).parameter_table()``.
        known_cycles : iterable of str, callable or None
            Known cycle names, or a callable that raises for an unknown name.
            ``None``: each cycle is loaded with ``fchv_dae.cycles.get``.

        Raises
        ------
        StudyError
            An unknown path (with close matches) or cycle.

        Examples
        --------
        >>> s = Study.from_dict({"study": {"name": "x", "vehicle": "v", "cycles": ["NEDC"]},
        ...     "variables": {"hcu.p_treshold": {"min": 1.0, "max": 2.0}},
        ...     "objective": {"minimize": "h2_consumed_g"}, "design": {"model": "linear"}})
        >>> s.check(known_paths=["hcu.p_threshold"], known_cycles=["NEDC"])
        Traceback (most recent call last):
        ...
        fchv_dae.errors.StudyError: variables: unknown parameter path 'hcu.p_treshold' ...
        """
        known = list(resolve_known_paths(known_paths, self.vehicle))
        for table, paths in (("variables", self.variable_names), ("fixed", list(self.fixed))):
            for path in paths:
                if path not in known:
                    close = difflib.get_close_matches(path, known, n=3, cutoff=0.6)
                    hint = f"did you mean {' or '.join(map(repr, close))}? " if close else ""
                    raise StudyError(
                        f"{table}: unknown parameter path {path!r} for vehicle "
                        f"{self.vehicle!r}; {hint}see the vehicle's parameter table "
                        f"({len(known)} paths)"
                    )
        self._check_cycles(known_cycles)

    def _check_cycles(self, known_cycles: Iterable[str] | Callable[[str], Any] | None) -> None:
        if known_cycles is None:
            from fchv_dae import cycles as cycle_registry

            known_cycles = cycle_registry.get
        if callable(known_cycles):
            for name in self.cycle_names:
                try:
                    known_cycles(name)
                except Exception as exc:  # the registry's own error type
                    raise StudyError(_unknown_cycle(name, KNOWN_CYCLES, str(exc))) from None
            return
        names = list(known_cycles)
        for name in self.cycle_names:
            if name not in names:
                raise StudyError(_unknown_cycle(name, names))

    # ----------------------------------------------------------------- (de)serialisation

    @classmethod
    def from_toml(cls, source: str | Path) -> Study:
        """Read and validate a study from a TOML file or TOML text.

        Parameters
        ----------
        source : str or pathlib.Path
            A :class:`~pathlib.Path`, a one-line string ending in ``.toml`` (a file
            path), or TOML text.

        Raises
        ------
        StudyError
            Unreadable file, TOML syntax error, or any validation error.
        """
        if isinstance(source, Path) or (
            isinstance(source, str) and "\n" not in source and source.strip().endswith(".toml")
        ):
            path = Path(source)
            try:
                text = path.read_text(encoding="utf-8")
            except OSError as exc:
                raise StudyError(f"study file {str(path)!r}: cannot be read ({exc})") from None
            origin = str(path)
        else:
            text = str(source)
            origin = "study text"
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise StudyError(f"{origin}: TOML syntax error: {exc}; fix the file") from None
        return cls.from_dict(data, source_text=text)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source_text: str | None = None) -> Study:
        """Build and validate a study from the TOML structure (a nested dict).

        Raises
        ------
        StudyError
            Unknown keys (naming the table), missing fields or any validation error.
        """
        if not isinstance(data, Mapping):
            raise StudyError(f"study: expected a table (dict), got {type(data).__name__}")
        _check_keys(data, _TOP_KEYS, "the top level")
        st = _table(data, "study", required=True)
        _check_keys(st, _STUDY_KEYS, "[study]")
        for key in ("name", "vehicle"):
            if key not in st:
                raise StudyError(f"study.{key}: missing; add {key} = \"...\" to [study]")
        cycles = _parse_cycles(st)

        var_table = _table(data, "variables", required=True)
        variables = []
        for path, spec in var_table.items():
            if not isinstance(spec, Mapping):
                raise StudyError(
                    f"variables.{path}: expected a table such as {{ min = 0.0, max = 1.0 }}, "
                    f"got {spec!r}"
                )
            _check_keys(spec, _VARIABLE_KEYS, f"[variables] entry {path!r}")
            for key in ("min", "max"):
                if key not in spec:
                    raise StudyError(f"variables.{path}.{key}: missing; give min and max")
            integer = spec.get("integer", False)
            lo, hi = spec["min"], spec["max"]
            if integer is True and _is_integral(lo) and _is_integral(hi):
                lo, hi = int(lo), int(hi)
            elif not integer:
                lo, hi = _as_float(lo), _as_float(hi)
            variables.append(Variable(str(path), lo, hi, integer, spec.get("levels")))

        fixed = dict(_table(data, "fixed", required=False))

        obj = _table(data, "objective", required=True)
        _check_keys(obj, _OBJECTIVE_KEYS, "[objective]")
        senses = [k for k in _OBJECTIVE_KEYS if k in obj]
        if len(senses) != 1:
            raise StudyError(
                "objective: give exactly one of minimize = \"<metric>\" or "
                "maximize = \"<metric>\""
            )
        objective = Objective(obj[senses[0]], senses[0])

        raw_constraints = data.get("constraints", [])
        if isinstance(raw_constraints, Mapping):
            raw_constraints = [raw_constraints]
        if not isinstance(raw_constraints, list):
            raise StudyError(
                "constraints: expected [[constraints]] tables with expr = \"...\""
            )
        constraints = []
        for i, c in enumerate(raw_constraints):
            if isinstance(c, str):
                c = {"expr": c}
            if not isinstance(c, Mapping):
                raise StudyError(f"constraints[{i}]: expected a table with expr = \"...\"")
            _check_keys(c, _CONSTRAINT_KEYS, f"[[constraints]] entry {i}")
            if "expr" not in c:
                raise StudyError(f"constraints[{i}].expr: missing; add expr = \"... >= 0\"")
            constraints.append(Constraint(c["expr"], c.get("name")))

        des = _table(data, "design", required=False)
        _check_keys(des, _DESIGN_KEYS, "[design]")
        design = DesignSpec(**dict(des))
        opt = _table(data, "optimizer", required=False)
        _check_keys(opt, _OPTIMIZER_KEYS, "[optimizer]")
        optimizer = OptimizerSpec(**dict(opt))
        arc = _table(data, "archive", required=False)
        _check_keys(arc, _ARCHIVE_KEYS, "[archive]")
        series = arc.get("timeseries", [])
        if not isinstance(series, list | tuple):
            raise StudyError(
                f"archive.timeseries: expected a list of variable names, got {series!r}; "
                f'write for example timeseries = ["speed", "soc", "h2_mass", "p_fc"]'
            )
        step = arc.get("timeseries_step")
        if isinstance(step, int) and not isinstance(step, bool):
            step = float(step)
        archive = ArchiveSpec(tuple(series), step)

        study = cls(
            name=st["name"],
            vehicle=st["vehicle"],
            cycles=tuple(cycles),
            variables=tuple(variables),
            objective=objective,
            constraints=tuple(constraints),
            fixed=fixed,
            design=design,
            optimizer=optimizer,
            description=st.get("description", ""),
            baseline=st.get("baseline", True),
            archive=archive,
            source_text=source_text,
        )
        return study.validate()

    def to_dict(self) -> dict[str, Any]:
        """The TOML structure of the study (``from_dict(s.to_dict()) == s``)."""
        st: dict[str, Any] = {"name": self.name, "vehicle": self.vehicle}
        if self.description:
            st["description"] = self.description
        if all(c.weight == 1.0 for c in self.cycles):
            st["cycles"] = [c.name for c in self.cycles]
        else:
            st["cycles"] = [{"name": c.name, "weight": float(c.weight)} for c in self.cycles]
        if not self.baseline:
            st["baseline"] = False
        variables: dict[str, Any] = {}
        for v in self.variables:
            entry: dict[str, Any] = {"min": v.min, "max": v.max}
            if v.integer:
                entry["integer"] = True
            if v.levels is not None:
                entry["levels"] = v.levels
            variables[v.path] = entry
        out: dict[str, Any] = {"study": st, "variables": variables}
        if self.fixed:
            out["fixed"] = dict(self.fixed)
        out["objective"] = {self.objective.sense: self.objective.expr}
        if self.constraints:
            out["constraints"] = [
                {"expr": c.expr} | ({"name": c.name} if c.name is not None else {})
                for c in self.constraints
            ]
        d = self.design
        design: dict[str, Any] = {"method": d.method, "model": d.model}
        if d.points is not None:
            design["points"] = d.points
        design.update(seed=d.seed, levels=d.levels, starts=d.starts, replicates=d.replicates)
        out["design"] = design
        o = self.optimizer
        out["optimizer"] = {"method": o.method, "starts": o.starts, "maxiter": o.maxiter,
                            "ftol": o.ftol}
        if o.rounds != 1 or o.shrink != 0.5:  # (absent: archives of one-round studies resume)
            out["optimizer"].update(rounds=o.rounds, shrink=float(o.shrink))
        a = self.archive
        if a.timeseries or a.timeseries_step is not None:  # (absent: older archives resume)
            out["archive"] = {"timeseries": list(a.timeseries)}
            if a.timeseries_step is not None:
                out["archive"]["timeseries_step"] = float(a.timeseries_step)
        return out

    def to_json(self) -> str:
        """Canonical JSON of :meth:`to_dict` (used to detect a changed study)."""
        return json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))

    def to_toml_text(self) -> str:
        """TOML text of the study (``Study.from_toml(s.to_toml_text()) == s``)."""
        d = self.to_dict()
        lines: list[str] = []
        for table in ("study", "variables", "fixed", "objective"):
            if table not in d:
                continue
            lines.append(f"[{table}]")
            for key, value in d[table].items():
                lines.append(f"{_toml_key(key)} = {_toml_value(value)}")
            lines.append("")
        for c in d.get("constraints", []):
            lines.append("[[constraints]]")
            for key, value in c.items():
                lines.append(f"{_toml_key(key)} = {_toml_value(value)}")
            lines.append("")
        for table in ("design", "optimizer", "archive"):
            if table not in d:
                continue
            lines.append(f"[{table}]")
            for key, value in d[table].items():
                lines.append(f"{_toml_key(key)} = {_toml_value(value)}")
            lines.append("")
        return "\n".join(lines)

    @property
    def text(self) -> str:
        """The study's source text (as read) or its generated TOML."""
        return self.source_text if self.source_text is not None else self.to_toml_text()


# --------------------------------------------------------------------------- helpers


def resolve_known_paths(
    known_paths: Iterable[str] | Mapping[str, Any] | Callable[[str], Iterable[str]] | None,
    vehicle: str,
) -> dict[str, Any]:
    """Known parameter paths of ``vehicle`` with their defaults (``None`` when unknown).

    ``None`` asks the vehicle registry (imported only now):
    ``fchv_dae.vehicles.get(vehicle).parameter_table()``.

    Examples
    --------
    >>> resolve_known_paths(["a.b", "c.d"], "any")
    {'a.b': None, 'c.d': None}
    >>> resolve_known_paths({"a.b": 1.5}, "any")
    {'a.b': 1.5}
    """
    if known_paths is None:
        from fchv_dae import vehicles

        try:
            model = vehicles.get(vehicle)
        except Exception as exc:  # the registry's own error type
            raise StudyError(
                f"study.vehicle: {vehicle!r} is not a known vehicle ({exc}); use for example "
                f"vehicle = \"paper_fchv\""
            ) from None
        # derived parameters (bind()) follow their sources and cannot be set
        return {row["path"]: row.get("default") for row in model.parameter_table()
                if not row.get("derived")}
    if isinstance(known_paths, Mapping):
        return dict(known_paths)
    if callable(known_paths):
        return resolve_known_paths(known_paths(vehicle), vehicle)
    return {str(p): None for p in known_paths}


def _unknown_cycle(name: str, known: Iterable[str], detail: str = "") -> str:
    known = list(known)
    close = difflib.get_close_matches(name, known, n=3, cutoff=0.5)
    close += [k for k in known if k.lower() == name.lower() and k not in close]
    hint = f"did you mean {' or '.join(map(repr, close))}? " if close else ""
    extra = f" ({detail})" if detail else ""
    return (
        f"study.cycles: unknown drive cycle {name!r}{extra}; {hint}known cycles: "
        f"{', '.join(known)}"
    )


def _unknown_choice(where: str, value: Any, choices: Iterable[str]) -> str:
    choices = list(choices)
    close = difflib.get_close_matches(str(value), choices, n=1)
    hint = f"did you mean {close[0]!r}? " if close else ""
    return f"{where}: unknown value {value!r}; {hint}use one of {', '.join(choices)}"


def _check_keys(table: Mapping[str, Any], allowed: Iterable[str], where: str) -> None:
    allowed = list(allowed)
    for key in table:
        if key not in allowed:
            close = difflib.get_close_matches(str(key), allowed, n=1)
            hint = f"did you mean {close[0]!r}? " if close else ""
            raise StudyError(
                f"unknown key {key!r} in {where}; {hint}allowed keys: {', '.join(allowed)}"
            )


def _table(data: Mapping[str, Any], key: str, required: bool) -> Mapping[str, Any]:
    if key not in data:
        if required:
            raise StudyError(f"[{key}]: missing table; add a [{key}] table")
        return {}
    value = data[key]
    if not isinstance(value, Mapping):
        raise StudyError(f"[{key}]: expected a table, got {type(value).__name__}")
    return value


def _parse_cycles(st: Mapping[str, Any]) -> list[CycleSpec]:
    if "cycles" in st and "cycle" in st:
        raise StudyError(
            "study.cycles: both cycles = [...] and [[study.cycle]] given; use one of them"
        )
    raw = st.get("cycles", st.get("cycle"))
    if raw is None:
        raise StudyError("study.cycles: missing; add cycles = [\"NEDC\"] to [study]")
    if isinstance(raw, str | Mapping):
        raw = [raw]
    if not isinstance(raw, list):
        raise StudyError(f"study.cycles: expected a list of cycle names, got {raw!r}")
    out = []
    for i, entry in enumerate(raw):
        if isinstance(entry, str):
            out.append(CycleSpec(entry, 1.0))
            continue
        if not isinstance(entry, Mapping):
            raise StudyError(
                f"study.cycles[{i}]: expected a name or {{ name = ..., weight = ... }}, "
                f"got {entry!r}"
            )
        _check_keys(entry, _CYCLE_KEYS, f"study cycle entry {i}")
        if "name" not in entry:
            raise StudyError(f"study.cycles[{i}].name: missing; give the cycle name")
        weight = entry.get("weight", 1.0)
        if isinstance(weight, int) and not isinstance(weight, bool):
            weight = float(weight)
        out.append(CycleSpec(entry["name"], weight))
    return out


def _is_integral(value: Any) -> bool:
    return (
        isinstance(value, int | float)
        and not isinstance(value, bool)
        and math.isfinite(value)
        and float(value) == int(value)
    )


def _as_float(value: Any) -> Any:
    if isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def _toml_key(key: str) -> str:
    return key if _BARE_KEY.match(key) else json.dumps(key, ensure_ascii=False)


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, Mapping):
        inner = ", ".join(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in value.items())
        return "{ " + inner + " }"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise StudyError(f"cannot write {value!r} ({type(value).__name__}) to TOML")

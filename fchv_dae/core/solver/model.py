"""CasADi backend: compile a flat hybrid DAE once and integrate it.

The residual system ``0 = F(der(x), x, z, p, d, u, t)`` is handed to the
integrator in semi-explicit form: ``dx/dt = w`` with ``w = der(x)`` treated as an
extra algebraic unknown, ``0 = F(w, x, z, ...)`` (index 1 when the structural
check passes). The integrator (``SolverOptions.method``) is CasADi's
Rosenbrock-Wanner method (default; compiled to C where a compiler is found,
:mod:`fchv_dae.core.solver.codegen`) or SUNDIALS' IDAS. Time inside one integrator call
is scaled to ``tau`` in [0, 1] (``t = t0 + tau*h``) so a single integrator object
serves every segment length; time-table inputs are linear on each segment
(``u = u_a + du*(t-a)``) because every table kink (a breakpoint where the slope
changes, and the table's ends) is a segment boundary (a time event). Where the
output times are uniform, one call returns up to ``SolverOptions.chunk`` of them
(an integrator with an output grid of 16, 8, 4 or 2 points), and the guards are
evaluated at every returned point in one mapped call (in the integrator's own call
where it is compiled: :meth:`CompiledModel._integrate_grid`); elsewhere one call
reaches the next output time or segment end. Where a 1 Hz table changes slope every
second (UDDS: 963 segments), runs of up to :data:`KINK_RUN` such segments are one call
(:meth:`CompiledModel._kink_run`; the Rosenbrock method): each kink's
re-initialisation and its events, the segment's integration and its guards, with the
loop's own numbers, stopped where the loop has more to do, so that the Python of ~100
us per segment is paid once per run. A failed call is retried at half
length before the run fails; a failure that an interrupt (Ctrl-C, SIGTERM)
caused is not retried, and interrupts are delivered between solver calls only
(:mod:`fchv_dae.core.interrupts`). The hot CasADi functions are called through
their buffers (:class:`_Buffered`).

Measured and not kept (UDDS, paper vehicle): one call across several input
segments, the inputs given as the integrator's per-interval controls so that the
kinks on output times restart it inside the call, was 0.76 -> 1.47 s (many
rejected steps after each kink) and lost 4 of 396 events.

Events: after each step every enabled guard is checked for a sign change
in its direction. CasADi's integrators have no robust event location (their
experimental zero-crossing support covers neither discrete conditions nor
level-triggered cascades, and reports no event times), so the crossing is
bracketed and located by the Illinois variant of regula falsi (each trial
integrates from the bracket's left end; bisection every 8th trial and on a guard
flat at zero), down to
``event_tol`` seconds. The bracket end on the firing side is
kept, the actions are applied with pre-event values, the algebraic variables
are re-initialised consistently by a Newton solve (CasADi rootfinder), and
integration restarts there. scipy's ``brentq`` is not used because the state
at the firing-side bracket end is needed, not only the root estimate.

:class:`CompiledModel` is here (its ``__init__`` builds the model's CasADi functions,
:meth:`~CompiledModel.simulate` runs it); its other methods are in mixin bases, by
responsibility: :mod:`.parameters` (parameter values, bounds, input tables),
:mod:`.functions` (the integrators, steppers, one-call solves and rounds of events,
the C library), :mod:`.steps` (the solver calls), :mod:`.events` (guards, location,
actions, cascade, log), :mod:`.loop` (the event loop and the Dataset),
:mod:`.diagnostics` (the errors' messages); :mod:`.buffered` the buffered calls.
"""

from __future__ import annotations

import pickle
import threading
from types import SimpleNamespace

import casadi as ca
import numpy as np
import sympy as sp

from ...errors import ParameterError
from .. import interrupts
from ..dae import FlatSystem, der_symbol
from ..results import alias_units, output_names
from ..structure import causalize
from ..symbols import time as TIME
from .buffered import _Buffered
from .diagnostics import _DiagnosticsMixin
from .events import _EventsMixin
from .functions import _FunctionsMixin
from .loop import _LoopMixin
from .options import (
    NEWTON_ABSTOL,
    SETTLE_MAX_UNKNOWNS,
    SolverOptions,
)
from .parameters import _ParametersMixin
from .steps import _StepsMixin
from .sym2casadi import SympyToCasadi


class CompiledModel(_ParametersMixin, _DiagnosticsMixin, _FunctionsMixin, _StepsMixin,
                    _EventsMixin, _LoopMixin):
    """A flat DAE compiled into CasADi functions and integrators (``options.method``).

    Parameters are inputs of the compiled functions: changing them (the
    ``params`` argument of :meth:`simulate`) needs no recompilation.
    """

    def __init__(self, flat: FlatSystem, options: SolverOptions | None = None):
        self._flat = flat
        self.options = options or SolverOptions()
        fs = flat
        self._declare_names(fs)
        steps = causalize(fs)
        # unknowns left for IDAS: those of implicit blocks (possibly some der(x))
        self.z_names = [n for st_ in steps if st_[0] == "implicit" for n in st_[1]]
        self.n_explicit = sum(1 for st_ in steps if st_[0] == "explicit")
        S = self._symbols()
        F, env, tr = self._equation_functions(fs, steps, S)
        if len(self.x_names) == 0:
            raise ParameterError("the model has no differential state; nothing to integrate")
        self._tolerances(fs)
        self._integrator_dae(S)
        # the disk-cache key (set by compile_model): C libraries of the integrators
        # are kept beside the cache entry under it
        self._cache_key: str | None = None
        # consistent initialisation: solve alg(z; x, ...) = 0
        par = ca.vertcat(S.x, S.p, S.d, S.u, S.du, S.t)
        self._g_fun = ca.Function("g", [S.z, par], [F]) if S.z.numel() else None
        self._event_functions(fs, S, tr)
        self._output_functions(fs, S, env, tr)
        self._make_solvers()

    def _declare_names(self, fs) -> None:
        """What a simulation reads of the flat model, held apart from its sympy
        equations (see :attr:`flat`)."""
        self.name = fs.name
        self.info = fs.info
        self.parameters = fs.parameters
        self.discretes = fs.discretes
        self.inputs = fs.inputs
        self.n_algebraics = len(fs.algebraics)
        self.alias_units = alias_units(fs)
        self.x_names = list(fs.states)
        self.p_names = list(fs.parameters)
        self.d_names = list(fs.discretes)
        self.u_names = list(fs.inputs)

    def _symbols(self) -> SimpleNamespace:
        """The CasADi symbols of the run state (states, implicit unknowns, parameters,
        discretes, inputs and their slopes, time) and the sympy-to-CasADi map of all
        but the implicit unknowns."""
        S = SimpleNamespace(x=ca.SX.sym("x", len(self.x_names)),
                            z=ca.SX.sym("z", len(self.z_names)),
                            p=ca.SX.sym("p", len(self.p_names)),
                            d=ca.SX.sym("d", len(self.d_names)),
                            u=ca.SX.sym("u", len(self.u_names)),
                            du=ca.SX.sym("du", len(self.u_names)), t=ca.SX.sym("t"))
        S.args = [S.x, S.z, S.p, S.d, S.u, S.du, S.t]
        base = {TIME: S.t}
        for k, n in enumerate(self.x_names):
            base[sp.Symbol(n)] = S.x[k]
        for k, n in enumerate(self.p_names):
            base[sp.Symbol(n)] = S.p[k]
        for k, n in enumerate(self.d_names):
            base[sp.Symbol(n)] = S.d[k]
        for k, n in enumerate(self.u_names):
            base[sp.Symbol(n)] = S.u[k]
            base[sp.Symbol(f"der({n})")] = S.du[k]
        S.base = base
        return S

    def _equation_functions(self, fs, steps, S):
        """The algebraic residual and the ODE right-hand side of the causalised model,
        and the full residual (verification and diagnostics); the residual, the
        variables' expressions and the translator for the rest of the build."""
        env = dict(S.base)
        for k, n in enumerate(self.z_names):
            env[sp.Symbol(n)] = S.z[k]
        tr = SympyToCasadi(env)
        alg = []
        for st_ in steps:
            if st_[0] == "explicit":
                env[sp.Symbol(st_[1])] = tr(st_[2])
            else:
                alg.extend(tr(fs.equations[i].residual) for i in st_[2])
        F = ca.vertcat(*alg) if alg else ca.SX(0, 1)
        wexpr = ca.vertcat(*[env[der_symbol(n)] for n in self.x_names])
        self.alg_fun = ca.Function("alg", S.args, [F])
        self.ode_fun = ca.Function("ode", S.args, [wexpr])
        # full residual over [der(x); all algebraics] (verification and diagnostics)
        full_names = [f"der({n})" for n in self.x_names] + list(fs.algebraics)
        wz = ca.SX.sym("wz", len(full_names))
        env_full = dict(S.base)
        for k, n in enumerate(full_names):
            env_full[sp.Symbol(n)] = wz[k]
        trf = SympyToCasadi(env_full)
        self.full_names = full_names
        self.res_fun = ca.Function("residual", [S.x, wz, S.p, S.d, S.u, S.du, S.t],
                                   [ca.vertcat(*[trf(e.residual) for e in fs.equations])])
        return F, env, tr

    def _tolerances(self, fs) -> None:
        """Per-variable absolute tolerances from declared nominal values (reltol *
        nominal, never tighter than abstol) and the Rosenbrock method's scaling."""
        o = self.options

        def abstols(names):
            return np.array([max(o.abstol, o.reltol * abs(nom))
                             if (nom := self._nominal(fs, n)) else o.abstol for n in names])

        self.abstol_states = abstols(self.x_names)
        # the Rosenbrock method has one absolute tolerance: a state with a larger one
        # is integrated scaled, x = s * xs with s = abstol_i / abstol, which gives
        # xs the tolerance abstol and x the tolerance abstol_i
        self._x_scale = (self.abstol_states / o.abstol if o.method == "rosenbrock"
                         else np.ones(len(self.x_names)))
        # the implicit unknowns the same way for the Rosenbrock method, whose error test
        # includes them (bus currents crossing zero held to 1e-8 A: the paper vehicle
        # took 7-8 % more step attempts per cycle than with reltol*nominal); IDAS leaves
        # them out of its error test (suppress_algebraic)
        self.abstol_implicit = abstols(self.z_names)
        self._z_scale = (self.abstol_implicit / o.abstol if o.method == "rosenbrock"
                         else np.ones(len(self.z_names)))

    def _integrator_dae(self, S) -> None:
        """The DAE the integrators take (scaled states and unknowns, time scaled to the
        step, inputs linear over it) and the integrators' options."""
        o = self.options
        nu, nz = len(self.u_names), len(self.z_names)
        scaled = bool(np.any(self._x_scale != 1.0))
        xs = ca.SX.sym("xs", len(self.x_names)) if scaled else S.x
        z_scaled = bool(np.any(self._z_scale != 1.0))
        zs = ca.SX.sym("zs", nz) if z_scaled else S.z
        # integrator in scaled time
        u0, t0, h, tau = ca.SX.sym("u0", nu), ca.SX.sym("t0"), ca.SX.sym("h"), ca.SX.sym("tau")
        P = ca.vertcat(S.p, S.d, u0, S.du, t0, h)
        sargs = (xs * ca.DM(self._x_scale) if scaled else S.x,
                 zs * ca.DM(self._z_scale) if z_scaled else S.z, S.p, S.d,
                 u0 + S.du * tau * h, S.du, t0 + tau * h)
        ode = h * self.ode_fun(*sargs)
        ode = ode / ca.DM(self._x_scale) if scaled else ode
        alg = self.alg_fun(*sargs) if nz else ca.SX(0, 1)
        # common subexpressions merged (the same tanh(v/v0) built by two equations):
        # paper vehicle 649 -> 570 operations, its Jacobian 1822 -> 1411 (runs 1-5 %
        # faster, same numbers to 1e-9 relative)
        ode, alg = ca.cse([ode, alg])
        dae = {"x": xs, "p": P, "t": tau, "ode": ode}
        if nz:
            dae.update({"z": zs, "alg": alg})
        if o.method == "idas":
            iopts = {"abstol": o.abstol, "reltol": o.reltol, "max_num_steps": o.max_num_steps,
                     "calc_ic": True, "suppress_algebraic": True,
                     "print_stats": False,
                     # SUNDIALS warnings off; IDACalcIC's line-search failures are
                     # handled by the fallback in _integrate, and the message CasADi
                     # prints anyway goes to the fchv_dae.solver log
                     "disable_internal_warnings": True}
            # the implicit unknowns keep abstol: they are out of IDAS's error test, and
            # a looser weight only loosens its Newton iterations (a power load's voltage
            # 7e-4 V off with reltol * nominal = 1e-6 V, tests/core/test_nominal.py)
            if np.any(self.abstol_states != o.abstol):
                iopts["abstolv"] = [*map(float, self.abstol_states), *[o.abstol] * nz]
        else:
            iopts = {"abstol": o.abstol, "reltol": o.reltol, "max_num_steps": o.max_num_steps}
        self._dae, self._iopts = dae, iopts

    def _event_functions(self, fs, S, tr) -> None:
        """Guards, their enabling conditions, the settle step, the events' actions and
        re-initialisations, the assignments of the discretes."""
        p, d, args = S.p, S.d, S.args
        ns, nz = len(self.x_names), len(self.z_names)
        ev = fs.events
        self.event_names = [e.name for e in ev]
        self.event_dir = np.array([e.direction for e in ev], dtype=float)
        self.event_has_cond = np.array([e.condition is not None for e in ev], dtype=bool)
        self.guard_fun = ca.Function("guards", args, [ca.densify(ca.vertcat(
            *[tr(e.guard) for e in ev])) if ev else ca.SX(0, 1)])
        # guards and their enabling conditions in one call on one packed vector (one
        # buffer argument to fill instead of seven; through CasADi's usual call the
        # per-argument conversion was 80 us for seven arguments, 25 us for one)
        w = ca.vertcat(*args)
        self._n_guards = len(ev)
        self.cond_fun = ca.Function("conditions", [d, p], [ca.vertcat(
            *[tr(e.condition) if e.condition is not None else ca.SX(1) for e in ev])
            if ev else ca.SX(0, 1)])
        self._gc_fun = ca.Function("guards_conds", [w], [ca.densify(ca.vertcat(
            self.guard_fun(*args), self.cond_fun(d, p)))])
        # (the Rosenbrock method's only: IDAS, started from its more converged values,
        # failed on WLTC 3a/3b with IDA_REP_RES_ERR, a battery current of 1e-157 A
        # where the rootfinders leave ~1e-12; it keeps the rootfinders, as before)
        self._settle_fun = (self._build_settle(ns) if self.options.method == "rosenbrock"
                            and 0 < nz <= SETTLE_MAX_UNKNOWNS else None)
        self._action_functions(fs, S, tr)
        self.terminal = [e.terminal for e in ev]

    def _action_functions(self, fs, S, tr) -> None:
        """Each event's new discretes and re-initialised states, and the assignments
        of the discretes (in their order, each seeing the ones before)."""
        x, p, d, args = S.x, S.p, S.d, S.args
        ns, nd = len(self.x_names), len(self.d_names)
        dsym = {sp.Symbol(n): k for k, n in enumerate(self.d_names)}
        xsym = {sp.Symbol(n): k for k, n in enumerate(self.x_names)}
        self.action_funs = []
        for e in fs.events:
            dnew = [d[k] for k in range(nd)]
            for s, val in e.actions.items():
                dnew[dsym[s]] = tr(val)
            xnew = [x[k] for k in range(ns)]
            for s, val in e.reinit.items():
                xnew[xsym[s]] = tr(val)
            self.action_funs.append(ca.Function(f"act_{len(self.action_funs)}", args,
                                                [ca.densify(ca.vertcat(*dnew)) if nd
                                                 else ca.SX(0, 1),
                                                 ca.densify(ca.vertcat(*xnew))]))
        if fs.assigns:
            cur = d
            for a in fs.assigns:
                k = dsym[a.target]
                val = ca.Function("tmp", [d, p], [tr(a.expr)])(cur, p)
                cur = ca.vertcat(cur[:k], val, cur[k + 1:])
            self.assign_fun = ca.Function("assigns", [d, p], [ca.densify(cur)])
        else:
            self.assign_fun = None

    def _output_functions(self, fs, S, env, tr) -> None:
        """The outputs (states, algebraics, aliases), the derived parameters, the
        states' start values and the implicit unknowns' first guesses."""
        alias_names = list(fs.aliases)
        self.out_names = self.x_names + list(fs.algebraics) + alias_names
        outs = [S.x] + [env[sp.Symbol(n)] for n in fs.algebraics] + [tr(fs.aliases[n])
                                                                     for n in alias_names]
        self.out_fun = ca.Function("outputs", S.args, [ca.densify(ca.vertcat(
            *[ca.vec(o) for o in outs]))])
        # derived parameters (bind()): values from the free parameters
        self.derived_names = list(fs.derived)
        resolved = [fs.derived_resolved[n] for n in self.derived_names]
        self.derived_fun = ca.Function("derived", [S.p], [ca.vertcat(*map(tr, resolved))
                                                          if resolved else ca.SX(0, 1)])
        # start values of states (expressions of parameters)
        self.start_fun = ca.Function("start", [S.p], [ca.vertcat(
            *[tr(fs.start[n]) for n in self.x_names])])
        self.guess = np.array([fs.guess.get(n, 0.0) for n in self.z_names])

    def _make_solvers(self) -> None:
        """The integrators and the Newton solvers (CasADi plugins: rebuilt, not
        stored, by the disk cache; KINSOL cannot be deserialised)."""
        # by number of output points, and KINK: the one-point integrator of a call that
        # starts at a table kink (:meth:`_build_integrator`)
        self._integrators: dict[int | str, _Buffered] = {}
        # the same integrators with the guards at their output points in one compiled
        # call (:meth:`_integrate_grid`); absent on the virtual machine
        self._steppers: dict[int | str, _Buffered] = {}
        # IDACalcIC can fail its line search on an already consistent point; the
        # initial values handed to IDAS are always consistent (Newton solve after
        # each event, IDAS's own end values otherwise), so a second integrator that
        # skips IDACalcIC is the fallback.
        self._integrator_noic = None
        self._grid_guards: dict[int, _Buffered] = {}
        self._out_maps: dict[int, _Buffered] = {}
        self._gc = _Buffered(self._gc_fun)
        self._settle = _Buffered(self._settle_fun) if self._settle_fun is not None else None
        # runs of table-kink segments in one call (:meth:`_kink_run`; compiled, or on the
        # virtual machine: :meth:`_compile_library`)
        self._kinks: _Buffered | None = None
        # a kink the loop takes itself, in one call (:meth:`_time_event`)
        self._kink: _Buffered | None = None
        # a located event's round of events, in one call (:meth:`_fire_round`)
        self._events: _Buffered | None = None
        self._library_tried = False  # (the C library: :meth:`_compile_library`)
        self._library_lock = threading.Lock()
        self._actions = [_Buffered(f) for f in self.action_funs]
        self._assign = _Buffered(self.assign_fun) if self.assign_fun is not None else None
        g = self._g_fun
        if g is not None:
            self._init_newton = _Buffered(ca.rootfinder("init", "newton", g,
                                                        {"abstol": NEWTON_ABSTOL,
                                                         "max_iter": 100,
                                                         "error_on_fail": True}))
            self._init_kinsol = ca.rootfinder("init_k", "kinsol", g,
                                              {"abstol": NEWTON_ABSTOL, "max_iter": 500,
                                               "error_on_fail": True, "strategy": "linesearch",
                                               "disable_internal_warnings": True})

    _PLUGINS = ("_integrators", "_steppers", "_integrator_noic", "_grid_guards", "_gc",
                "_actions", "_assign", "_init_newton", "_init_kinsol", "_out_maps", "_settle",
                "_kinks", "_kink", "_kink_fun", "_events", "_events_fun", "_library_tried",
                "_library_lock", "_sens_jacobians", "_sens_forward")

    def outputs_at(self, X, ZZ, p, D, U, DU, T, n: int) -> np.ndarray:
        """The outputs (rows: :attr:`out_names`) at the columns of ``X, ZZ, D, U, DU, T``
        (at most ``n`` columns; ``p`` shared), through a buffered map of :attr:`out_fun`
        over ``n`` points built once per ``n`` (a short block is padded with its last
        column). Per NEDC run 6 ms, where building the map in every run and turning its
        CasADi matrices into numpy arrays took 30 ms (same numbers, to the bit)."""
        F = self._out_maps.get(n)
        if F is None:  # (compiled with the integrators for OUTPUT_CHUNK points)
            F = self._out_maps[n] = _Buffered(self._outputs_map(n))
        k = X.shape[1]
        cols = np.minimum(np.arange(n), k - 1)  # padding: the last column again
        args = [A[:, cols].ravel(order="F") for A in (X, ZZ)] + [p] + [
            A[:, cols].ravel(order="F") for A in (D, U, DU, T)]
        return F(*args)[0].reshape(n, -1).T[:, :k]

    @property
    def flat(self) -> FlatSystem:
        """The flat model compiled (its sympy equations are unpickled on first use
        after a load from the disk cache: 0.2-0.3 s a simulation does not need)."""
        flat = self.__dict__.get("_flat")
        if flat is None:
            flat = self._flat = pickle.loads(self._flat_pickle)
        return flat

    def __getstate__(self) -> dict:
        # pickled inside casadi.global_pickle_context() (the DAE is SX): see solver.cache
        state = {k: v for k, v in self.__dict__.items()
                 if k not in self._PLUGINS and k != "_flat"}
        if "_flat_pickle" not in state:
            state["_flat_pickle"] = pickle.dumps(self._flat, protocol=4)
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._make_solvers()

    def sensitivities(self, t, wrt, params: dict | None = None, inputs: dict | None = None,
                      margin: float = 1e-3, variables=None):
        """Simulate like :meth:`simulate` and return ``(ds, tangents)``: the Dataset and
        the run's forward sensitivities to the parameters ``wrt`` through its events
        (:class:`~fchv_dae.core.solver.sensitivity.Tangents`; how, and what its flags
        mean: :mod:`fchv_dae.core.solver.sensitivity`)."""
        from .sensitivity import run_tangents

        return run_tangents(self, t, params, inputs, wrt, margin=margin, variables=variables)

    # ------------------------------------------------------------------
    def simulate(self, t, params: dict | None = None, inputs: dict | None = None,
                 attrs: dict | None = None, variables=None, arrange=None, progress=None):
        """Integrate over the output times ``t`` and return an xarray.Dataset.

        SIGINT and SIGTERM are delivered between solver calls, never inside one
        (:mod:`fchv_dae.core.interrupts`): an interrupt stops the run with the
        previous handler's exception (``KeyboardInterrupt``) and is never taken
        for a failed step.

        Parameters
        ----------
        t : array_like
            Strictly increasing output times [s]; ``t[0]`` is the start time.
        params : dict, optional
            Parameter values by full name (``{"r.R": 50.0}``).
        inputs : dict, optional
            Time tables by input name: ``{"driver.v_ref": (times, values)}``.
        variables : list of str, optional
            Model variables to keep in the Dataset (default: all).
        arrange : callable, optional
            Orders (and may add to) the Dataset's variables before it is built
            (:func:`fchv_dae.core.results.make_dataset`); also applied to the partial
            Dataset of a failed run.
        progress : callable, optional
            ``progress(done, total)``: the time integrated since ``t[0]`` and the span
            [s], called as the integration advances (:mod:`fchv_dae.progress`); it only
            reads the time, so the Dataset is the same with or without it.
        """
        if variables is not None:
            variables = list(variables)
            unknown = sorted(set(variables) - set(output_names(self)))
            if unknown:
                raise ParameterError(f"unknown variable(s) {unknown} in variables; the model's "
                                     f"variables are its states, algebraics, discretes, inputs")
        with interrupts.deferred():
            return self._simulate(t, params, inputs, attrs, variables, arrange, progress)

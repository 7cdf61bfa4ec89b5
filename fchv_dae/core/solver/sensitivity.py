"""Forward sensitivities of a run of a hybrid DAE, through its events.

A run is simulated once as usual, its discrete decisions recorded
(:mod:`.trace`: which events fired when, which of those times were located
crossings). The *replay* then walks the same run from the start, one interval
between consecutive breakpoints (output times, table kinks, event times) at a
time, in the mode the run had there, and carries the tangents ``X = dx/dθ``,
``Z = dz/dθ``, ``D = dd/dθ`` and ``T = dt/dθ`` of the current point for the
``k`` chosen parameters θ:

* **between breakpoints** the tangents are CasADi's forward derivatives of the
  integrator call (``Function.forward(k)``: the sensitivity equations integrated
  with the states, by the model's own method and tolerances), seeded with the
  tangents of the start point, the parameters' unit directions and the start
  time's tangent ``T`` (the call's ``t0``; its length ``h`` then moves by ``-T``);
* **the implicit unknowns** follow the states on the algebraic manifold:
  ``Z = -A_z^-1 (A_x X + A_p + A_d D + A_t T)`` (``A``: the algebraic residual,
  ``A_t`` its explicit time derivative with the inputs' slopes);
* **at a located event** the guard ``g`` stays zero at the moved event time
  ``τ(θ)``; with the tangents at the nominal time (``X_τ``, ``Z_τ``) and the
  flow ``dx/dt`` there, ``dτ/dθ = -(g_x X_τ + g_z Z_τ + g_p + g_d D) / (dg/dt)``
  and the tangents of the pre-event point become ``X_τ + (dx/dt) dτ/dθ``
  (Galan, Feehery & Barton, Appl. Numer. Math. 31 (1999) 17, eq. 3.9-3.12;
  Hiskens & Pai, IEEE TCAS-I 47 (2000) 204, the same jump conditions for
  switched DAEs);
* **the events' actions** map the tangents as they map the values: a discrete or
  state set to ``a(x, z, p, d, u, t)`` gets the total derivative
  ``a_x X + a_z Z + a_p + a_d D + a_t T``, a value no action sets keeps its
  tangent; then the assignments, then the implicit unknowns again (a cascade's
  rounds one after the other, at the same ``T``);
* **at a time event** (a table kink, the start) the time is fixed: ``T = 0``.

The replay restarts from the run's own values at every output time (its tangents
go on), so its linearisation point is the run itself; at each output time it
keeps the tangents of the recorded states, unknowns and discretes, and at each
event the tangent of its time. A Dataset moved along one parameter's tangent
(:meth:`Tangents.moved`) is what the run would be at ``θ + ε`` to first order:
the metrics of a run, whatever they read of it, get their derivatives from two
such Datasets (central, the metrics' own formulas; their second-order error at
``ε = 1e-6`` relative is far below the integration error).

**Where the derivative does not exist or does not say much** (per parameter,
:attr:`Tangents.flags`; ``margin``: the relative parameter change it asks about):
a located guard crossed tangentially (``dg/dt`` ~ 0: ``dτ/dθ`` unbounded); two
guards crossed within one event location whose times move apart (the order of
two events swaps: a corner); a located event within ``|dτ/dθ| margin |θ|`` of a
table kink (the kink's side changes: one-sided derivatives); an enabled guard
within ``|dg/dθ| margin |θ|`` of its firing side at an output time where it
does not fire (a change of ``margin`` adds an event). A flag names the event and
its time; the derivative is still given (a one-sided or local value).

Why not IDAS's own forward sensitivities with event handling: CasADi's
integrators locate no events (the model's loop does, :mod:`.events`), and its
forward derivative of an integrator call is exactly the sensitivity integration
between two events; what happens at the events (the jump conditions) is what
this module adds. The replay re-integrates: the run's own calls are compiled
without derivatives (C code, :mod:`.codegen`), and an interval's forward call
integrates its nominal trajectory with the tangents.
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, field

import numpy as np

from ...errors import ParameterError, SimulationError
from ...log import solver_output
from .. import interrupts
from ..results import make_dataset
from . import trace as _trace
from .sensitivity_functions import forward as _forward
from .sensitivity_functions import jacobians as _jacobians
from .sensitivity_functions import width as _width


@dataclass
class Tangents:
    """A run and its tangents for the parameters :attr:`names` (:func:`run_tangents`)."""

    names: list[str]
    index: np.ndarray  # the parameters' positions in the model's parameter vector
    run: object  # what the run's Dataset was built from (:func:`.trace.capture`)
    d_rec: np.ndarray  # (rows of run.rec, output times, parameters)
    d_event_time: np.ndarray  # (event-log entries, parameters)
    flags: list[list[str]] = field(default_factory=list)  # per parameter
    stats: dict = field(default_factory=dict)

    def of(self, model, name: str) -> np.ndarray:
        """The tangents of a state, implicit unknown or discrete at the output times:
        an array (output times, parameters)."""
        rows = {n: i for i, n in enumerate([*model.x_names, *model.z_names,
                                            *model.d_names])}
        if name not in rows:
            raise ParameterError(f"sensitivities: {name!r} is not a state, implicit unknown "
                                 "or discrete of the model (other variables: moved())")
        return self.d_rec[rows[name]]

    def moved(self, model, j: int, eps: float):
        """The run's Dataset moved by ``eps`` along parameter ``j``'s tangent: the
        records, the parameter vector and the event times (the same variables,
        arrangement and attributes as the run's)."""
        r = self.run
        p = r.p.copy()
        p[self.index[j]] += eps
        log = [dict(e, time=e["time"] + eps * self.d_event_time[i, j])
               for i, e in enumerate(r.log)]
        return make_dataset(model, r.times, r.rec + eps * self.d_rec[:, :, j], p, log,
                            model.options, r.attrs, r.variables, r.arrange)


def run_tangents(model, t, params, inputs, wrt, margin=1e-3, attrs=None, variables=None,
                 arrange=None):
    """Simulate like :meth:`CompiledModel.simulate` and return ``(ds, tangents)``: the
    run's Dataset and its :class:`Tangents` for the parameters ``wrt`` (full names)."""
    check_wrt(model, wrt)
    ds, traced = traced_run(model, t, params, inputs, attrs, variables, arrange)
    return ds, replay(model, traced, wrt, margin)


def check_wrt(model, wrt) -> None:
    names = list(wrt)
    unknown = [n for n in names if n not in model.p_names]
    if unknown:
        raise ParameterError(f"sensitivities: unknown parameter(s) {unknown}; the model's "
                             "parameters are listed by `fchv params`")
    if not names:
        raise ParameterError("sensitivities: give one or more parameter names")
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ParameterError(f"sensitivities: {twice[0]!r} is given twice; name each "
                             "parameter once")


def traced_run(model, t, params, inputs, attrs=None, variables=None, arrange=None):
    """``(ds, traced)``: a run of :meth:`CompiledModel.simulate` and its trace, which
    :func:`replay` takes (as many times as wanted: it is only read)."""
    with _trace.tracing() as tr:
        ds = model.simulate(t, params=params, inputs=inputs, attrs=attrs,
                            variables=variables, arrange=arrange)
    return ds, tr


def replay(model, traced, wrt, margin=1e-3) -> Tangents:
    """The :class:`Tangents` of a traced run for the parameters ``wrt``."""
    check_wrt(model, wrt)
    names = list(wrt)
    started = _time.perf_counter()
    index = np.array([model.p_names.index(n) for n in names])
    with interrupts.deferred():
        tan = _Replay(model, traced.run, traced.rounds, index, margin).tangents(names)
    tan.stats["seconds"] = _time.perf_counter() - started
    return tan


# ------------------------------------------------------------------ the replay
class _Replay:
    """One replay of a traced run (see the module docstring)."""

    def __init__(self, model, run, rounds, index, margin):
        self.m, self.run, self.rounds = model, run, rounds
        self.n = len(index)  # the parameters asked for; the replay carries k >= n
        self.k = _width(self.n)  # directions (the others zero: one compiled width)
        self.index = index
        self.margin = margin
        self.E = np.zeros((len(model.p_names), self.k))
        self.E[index, np.arange(self.n)] = 1.0
        self.J = _jacobians(model)
        self.fwd = _forward(model, self.k)
        self.flags: list[list[str]] = [[] for _ in range(self.k)]
        self.near: dict = {}  # (parameter, guard) -> [closest gap, its time, points]
        self.calls = 0
        p = run.p
        self.scale = np.ones(self.k)
        self.scale[:self.n] = np.maximum(np.abs(p[index]), 1e-12)

    # -- tangents of a function's value: f_x X + f_z Z + f_p + f_d D + f_t T
    def _total(self, blocks, X, Z, D, T, with_p=True):
        jx, jz, jp, jd, jt = blocks
        out = jx @ X + jt[:, None] * T[None, :]
        if with_p:
            out = out + jp @ self.E
        if Z.size:
            out = out + jz @ Z
        if D.size:
            out = out + jd @ D
        return out

    def _blocks(self, f, x, z, d, u, du, t):
        return f(x, z, self.run.p, d, u, du, [t])

    def _z_tangent(self, x, z, d, u, du, t, X, D, T, with_p=True):
        """The implicit unknowns' tangent on the algebraic manifold."""
        m = self.m
        if not m.z_names:
            return np.zeros((0, X.shape[1]))
        b = self._blocks(self.J.alg, x, z, d, u, du, t)
        rhs = self._total(b, X, np.zeros((0, X.shape[1])), D, T, with_p)
        return -np.linalg.solve(b[1], rhs)

    def _settle(self, x, z, d, u, du, t):
        m = self.m
        return m._solve_alg(z.copy(), x, self.run.p, d, u, du, t) if m.z_names else z

    def _u(self, s, tt):
        """The inputs on segment ``s`` at ``tt``, and their slopes there."""
        r = self.run
        if not len(self.m.u_names):
            return np.zeros(0), np.zeros(0)
        return r.UA[s] + r.DU[s] * (tt - r.edges[s]), r.DU[s]

    def _segment(self, s, tt):
        """The input segment from ``s`` on that holds ``tt`` (a kink starts its own)."""
        e = self.run.edges
        while s + 1 < len(e) - 1 and e[s + 1] <= tt:
            s += 1
        return s

    def tangents(self, names) -> Tangents:
        m, r = self.m, self.run
        p, k = r.p, self.k
        times = r.times
        nx, nz, nd = len(m.x_names), len(m.z_names), len(m.d_names)
        d_rec = np.zeros((r.rec.shape[0], len(times), k))
        self.d_ev = np.zeros((len(r.log), k))
        self.n_log = 0
        # the start: the states' start values, the discretes' defaults, the unknowns
        # solved, the initial assignments; then the rounds the trace has at t0
        t0 = float(times[0])
        x = np.array(m.start_fun(p)).ravel()
        X = self.J.start(p)[0] @ self.E
        d = np.array([m.discretes[n] for n in m.d_names], dtype=float)
        D, T, s = np.zeros((nd, k)), np.zeros(k), 0
        u, du = self._u(0, t0)
        z = self._settle(x, m.guess.copy(), d, u, du, t0)
        if m.assign_fun is not None:
            d, D = self._assign(d, D)
            z = self._settle(x, z, d, u, du, t0)
        Z = self._z_tangent(x, z, d, u, du, t0, X, D, T)
        rounds = self.rounds
        self.ri = 0
        stops = np.unique(np.concatenate([times, r.edges, [e[1] for e in rounds]]))
        stops = stops[(stops >= t0) & (stops <= times[-1])]
        j, tc = 0, t0  # the next output time, the current time
        for i, tn in enumerate(stops):
            tn = float(tn)
            if i:  # integrate (tc, tn] in the current mode
                seg = self._segment(s, tc)
                u, du = self._u(seg, tc)
                if seg != s:  # a kink: the unknowns at the new slope (elsewhere they are
                    # the integrator's, the run's or the events' own, at this slope)
                    z = self._settle(x, z, d, u, du, tc)
                    Z = self._z_tangent(x, z, d, u, du, tc, X, D, T)
                s = seg
                x, z, X, Z = self._interval(x, z, d, u, du, tc, tn - tc, X, Z, D, T)
                T = np.zeros(k)
            tc = tn
            # the events at tn in the run's order: at the start before its output point
            # (the initial cascade), elsewhere after it (a point on a kink is recorded
            # before the kink's events)
            if i == 0:
                x, z, d, X, Z, D, T = self._events_at(tn, s, x, z, d, X, Z, D, T)
            if j < len(times) and times[j] == tn:
                # the output point: the run's own values (the replay's linearisation
                # point is the run), the tangents recorded
                col = r.rec[:, j]
                x, z, d = (col[:nx].copy(), col[nx:nx + nz].copy(),
                           col[nx + nz:nx + nz + nd].copy())
                u, du = self._u(s, tn)
                Z = self._z_tangent(x, z, d, u, du, tn, X, D, T)
                d_rec[:nx, j], d_rec[nx:nx + nz, j], d_rec[nx + nz:nx + nz + nd, j] = X, Z, D
                self._near_misses(x, z, d, u, du, tn, X, Z, D)
                j += 1
            if i:
                x, z, d, X, Z, D, T = self._events_at(tn, s, x, z, d, X, Z, D, T)
        if self.ri != len(rounds) or self.n_log != len(r.log) or j != len(times):
            raise SimulationError(f"sensitivities: the replay met {self.ri} of {len(rounds)} "
                                  f"event rounds, {self.n_log} of {len(r.log)} logged events "
                                  f"and {j} of {len(times)} output times (a bug: please "
                                  "report it with the model)")
        self._near_flags()
        n = self.n
        return Tangents(list(names), self.index, r, d_rec[:, :, :n].copy(), self.d_ev[:, :n],
                        [list(dict.fromkeys(f)) for f in self.flags[:n]],
                        {"intervals": len(stops) - 1, "forward_calls": self.calls,
                         "parameters": n, "directions": k})

    def _events_at(self, tn, s, x, z, d, X, Z, D, T):
        """The trace's rounds at ``tn`` (``s``: the segment integrated up to it)."""
        rounds = self.rounds
        if self.ri >= len(rounds) or rounds[self.ri][1] != tn:
            return x, z, d, X, Z, D, T
        located = rounds[self.ri][0] == "located"
        # a located event is on its segment's slope; a kink's events see the slope
        # after it (the loop's time event)
        u, du = self._u(s if located else self._segment(s, tn), tn)
        if not located:  # the time event: the unknowns at the new slope
            z = self._settle(x, z, d, u, du, tn)
        Z = self._z_tangent(x, z, d, u, du, tn, X, D, T)
        first = rounds[self.ri][2]
        if located:
            T, X, Z = self._event_time(first, x, z, d, u, du, tn, X, Z, D)
            self.ri += 1
        while (self.ri < len(rounds) and rounds[self.ri][1] == tn
               and rounds[self.ri][0] == "round"):
            fired = rounds[self.ri][2]
            x, z, d, X, Z, D = self._round(fired, x, z, d, u, du, tn, X, Z, D, T)
            self.d_ev[self.n_log:self.n_log + len(fired)] = T
            self.n_log += len(fired)
            self.ri += 1
        if located:
            self._near_kink(T, tn, first)
        return x, z, d, X, Z, D, T

    # -- one interval
    def _interval(self, x, z, d, u, du, t0, h, X, Z, D, T):
        m, k = self.m, self.k
        sc, zc = m._x_scale, m._z_scale
        P = np.concatenate([self.run.p, d, u, du, [t0, h]])
        seed_p = np.concatenate([self.E, D, du[:, None] * T[None, :], np.zeros((len(du), k)),
                                 T[None, :], -T[None, :]])
        with solver_output():
            try:
                xf = m._integrate(x, z, self.run.p, d, u, du, t0, h,
                                  u + du * h, t0 + h)
                fx, fz = self.fwd(x / sc, z / zc if m.z_names else z, P, X / sc[:, None],
                                  Z / zc[:, None] if m.z_names else Z, seed_p)
            except RuntimeError as exc:
                interrupts.check_failure(exc)
                raise SimulationError(f"sensitivities: the forward integration failed on "
                                      f"[{t0:.6g}, {t0 + h:.6g}] s ({m._failed(exc)})",
                                      time=t0) from exc
        interrupts.check()
        self.calls += 1
        x1, z1 = xf[0], xf[1]
        X1 = fx * sc[:, None]
        Z1 = fz * zc[:, None] if m.z_names else np.zeros((0, k))
        return x1, z1, X1, Z1

    # -- a located event's time
    def _event_time(self, fired, x, z, d, u, du, t, X, Z, D):
        m, k = self.m, self.k
        xdot = np.array(m.ode_fun(x, z, self.run.p, d, u, du, t)).ravel()
        # the unknowns' rate along the flow: the consistent tangent of (xdot, time 1)
        one = np.ones(1)
        zdot = (self._z_tangent(x, z, d, u, du, t, xdot[:, None], np.zeros((len(d), 1)), one,
                                with_p=False)[:, 0] if m.z_names else np.zeros(0))
        g = self._blocks(self.J.guard, x, z, d, u, du, t)
        N = self._total(g, X, Z, D, np.zeros(k))  # (guards, k)
        rate = (g[0] @ xdot + (g[1] @ zdot if m.z_names else 0.0) + g[4])  # dg/dt
        taus = []
        for e in fired:
            gt = rate[e]
            name = m.event_names[e]
            scale = np.abs(g[0][e]) @ np.abs(xdot) + abs(g[4][e]) + 1e-300
            if abs(gt) <= 1e-9 * scale:
                for jj in range(k):
                    self.flags[jj].append(f"{name!r} at t = {t:.6g} s is crossed tangentially "
                                          "(dg/dt = 0): its time's derivative is unbounded")
                taus.append(np.zeros(k))
                continue
            taus.append(-N[e] / gt)
        tau = taus[0]
        for e, other in zip(fired[1:], taus[1:], strict=True):
            off = np.abs(other - tau) > 1e-6 * np.maximum(np.abs(tau), np.abs(other)) + 1e-12
            for jj in np.flatnonzero(off):
                self.flags[jj].append(
                    f"{m.event_names[fired[0]]!r} and {m.event_names[e]!r} cross together at "
                    f"t = {t:.6g} s and move apart: their order changes (a corner)")
        X = X + xdot[:, None] * tau[None, :]
        Z = Z + zdot[:, None] * tau[None, :] if m.z_names else Z
        return tau, X, Z

    def _near_kink(self, tau, t, fired):
        """A located event that a change of ``margin`` moves across a table kink."""
        e = self.run.edges
        i = np.searchsorted(e, t)
        near = min(abs(t - e[max(i - 1, 0)]), abs(e[min(i, len(e) - 1)] - t))
        for jj in range(self.k):
            if 0 < near <= abs(tau[jj]) * self.margin * self.scale[jj] and fired:
                self.flags[jj].append(f"{self.m.event_names[fired[0]]!r} at t = {t:.6g} s is "
                                      f"{near:.2g} s from a table kink: a {self.margin:g} change "
                                      "moves it across (one-sided derivatives)")

    def _near_misses(self, x, z, d, u, du, t, X, Z, D):
        """Enabled guards on their non-firing side that a change of ``margin`` would
        push across at this output time (a new event); not those firing here."""
        m = self.m
        if not m.event_names:
            return
        g, en = m._guards_en(x, z, self.run.p, d, u, du, t)
        b = self._blocks(self.J.guard, x, z, d, u, du, t)
        dg = self._total(b, X, Z, D, np.zeros(self.k))
        side = m.event_dir * g  # <= 0: not fired
        here, q = set(), self.ri
        while q < len(self.rounds) and self.rounds[q][1] == t:
            here.update(self.rounds[q][2])
            q += 1
        for e in np.flatnonzero(en & (side < 0)):
            if e in here:
                continue
            reach = np.abs(dg[e]) * self.margin * self.scale
            for jj in np.flatnonzero(reach > -side[e]):
                near = self.near.setdefault((int(jj), int(e)), [np.inf, t, 0])
                near[2] += 1
                if -side[e] < near[0]:
                    near[:2] = -side[e], t

    def _near_flags(self) -> None:
        """One flag per parameter and guard for the near misses (the closest)."""
        for (jj, e), (gap, t, n) in sorted(self.near.items(), key=lambda kv: kv[1][1]):
            self.flags[jj].append(f"{self.m.event_names[e]!r} is {gap:.3g} from firing at "
                                  f"t = {t:.6g} s ({n} output time(s) within reach): a "
                                  f"{self.margin:g} change adds an event")

    # -- an event round
    def _round(self, fired, x, z, d, u, du, t, X, Z, D, T):
        m, p = self.m, self.run.p
        d_new, x_new = d.copy(), x.copy()
        D_new, X_new = D.copy(), X.copy()
        for e in fired:
            dk, xk = m._actions[e](x, z, p, d, u, du, [t])
            sets_d, sets_x = self.J.sets[e]
            d_new[sets_d], x_new[sets_x] = dk[sets_d], xk[sets_x]
            if len(sets_d) or len(sets_x):
                fd_, fx_ = self.J.act[e]
                bd, bx = (self._blocks(f, x, z, d, u, du, t) for f in (fd_, fx_))
                if len(sets_d):
                    D_new[sets_d] = self._total(bd, X, Z, D, T)[sets_d]
                if len(sets_x):
                    X_new[sets_x] = self._total(bx, X, Z, D, T)[sets_x]
        if m.assign_fun is not None:
            d_new, D_new = self._assign(d_new, D_new)
        if not np.array_equal(d_new, d) or not np.array_equal(x_new, x):
            z = self._settle(x_new, z, d_new, u, du, t)
        Z = self._z_tangent(x_new, z, d_new, u, du, t, X_new, D_new, T)
        return x_new, z, d_new, X_new, Z, D_new

    def _assign(self, d, D):
        m, p = self.m, self.run.p
        d2 = np.array(m._assign(d, p)[0]).ravel()
        jd, jp = self.J.assign(d, p)
        return d2, jd @ D + jp @ self.E

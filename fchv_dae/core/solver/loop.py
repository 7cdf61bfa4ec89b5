"""The compiled model's event loop: input segments, output times, events, and the
Dataset of a run (:class:`_LoopMixin`, a base of
:class:`~fchv_dae.core.solver.model.CompiledModel`)."""

from __future__ import annotations

import numpy as np
import sympy as sp

from ...errors import ParameterError, SimulationError
from .. import interrupts
from ..results import make_dataset
from . import trace
from .options import KINK_RUN


class _LoopMixin:
    """The integration loop of :meth:`CompiledModel.simulate`."""

    def _simulate(self, t, params, inputs, attrs, variables=None,  # noqa: C901
                  arrange=None, progress=None):
        # McCabe 58, the one exception outside the two dispatch tables: the run loop's
        # cases (checks, kinks, event rounds, outputs, interrupts) share its state; a
        # run-state object to split it by is issue #27's open part
        o = self.options
        tout = np.asarray(t, dtype=float)
        if tout.ndim != 1 or len(tout) < 2 or np.any(np.diff(tout) <= 0) \
                or not np.all(np.isfinite(tout)):
            raise ParameterError("t must be a 1-D array of at least two strictly increasing "
                                 "finite times [s]")
        p = self.parameter_vector(params)
        tabs = self._tables(inputs)
        t0, tf = float(tout[0]), float(tout[-1])
        # input segments: between table breakpoints the inputs are linear in time
        bps = [np.array([t0, tf])]
        for tt, yy in tabs:
            # the table's ends are kinks too: np.interp holds the end values outside
            kinks = np.concatenate([tt[:1], tt[1:-1][_slope_changes(tt, yy)], tt[-1:]])
            bps.append(kinks[(kinks > t0) & (kinks < tf)])
        edges = np.unique(np.concatenate(bps))
        nu = len(tabs)

        # the inputs on every segment [edges[s], edges[s+1]]: u = UA[s] + DU[s] (t - edges[s])
        UA, UB = (np.array([np.interp(e, tt, yy) for tt, yy in tabs]).T if nu
                  else np.zeros((len(edges) - 1, 0)) for e in (edges[:-1], edges[1:]))
        DU = (UB - UA) / np.diff(edges)[:, None]

        d = np.array([self.discretes[n] for n in self.d_names], dtype=float)
        x = np.array(self.start_fun(p)).ravel()
        u, du = UA[0], DU[0]
        self._check_start(x, p, d, u, du, t0, params)
        zz = self._solve_alg(self.guess.copy(), x, p, d, u, du, t0)
        log: list[dict] = []
        x, zz, d = self._cascade(t0, x, zz, p, d, u, du, log, initial=True)

        rec_t = []
        n_events = 0
        n_out = len(tout)
        j = 1  # next output time to record
        # the solver's state at each output time, one column per time: 8 bytes per
        # number (a list of small arrays cost ~1 KB per time in object overhead)
        rec = np.empty((len(x) + len(zz) + len(d) + 2 * nu, n_out))

        def record(tt, x, zz, d, u, du):
            rec[:, len(rec_t)] = np.concatenate([x, zz, d, u, du])
            rec_t.append(tt)

        rows = np.cumsum([0, len(x), len(zz), len(d), nu, nu])

        def record_block(ts, X, Z, d, U, du):  # several output times at once
            c = slice(len(rec_t), len(rec_t) + len(ts))
            for r, v in enumerate((X, Z, d[:, None], U, du[:, None])):
                rec[rows[r]:rows[r + 1], c] = v
            rec_t.extend(ts)

        def handle(cand, g0, xa, zza, x1, zz1, d, u_at, du, ta, h, en):
            nonlocal n_events
            te, x, zz, fired, g = self._locate(cand, g0, xa, zza, x1, zz1, p, d, u_at, du, ta,
                                               h, en)
            u_e = u_at(te)
            n_events += len(fired)
            r = self._fire_round(fired, te, x, zz, g, en, p, d, u_e, du, log)
            if r is None:  # (the loop's own rounds: see _fire_round)
                x, zz, d = self._fire(fired, te, x, zz, p, d, u_e, du, log)
                x, zz, d = self._cascade(te, x, zz, p, d, u_e, du, log)
                known = None
            else:
                x, zz, d, known = r
            if n_events > o.max_events:
                self._raise(f"more than {o.max_events} events: chattering",
                            te, d, x, zz, p, u_e, du)
            # the guards where the loop goes on; at the segment's end (te within rounding
            # of b) none: the next segment evaluates its own at its start
            return te, x, zz, d, (known if te < b - 1e-14 * max(1.0, abs(b)) else None)

        record(t0, x, zz, d, u, du)
        runs = self._uniform_runs(tout)
        n_seg = len(edges) - 1
        # runs of table-kink segments in one call (models with inputs and the one-call solve)
        W, jb, on_out = (self._kink_table(edges, tout, UA, DU) if self._kinks is not None
                         else (None, None, None))
        kr = self._kink_rows()  # (the rows of a run's result)
        ng = self._n_guards
        try:
            du_prev = du
            g_end = None
            si = 0
            no_run_before = 0  # (after a failed run: its segments are the loop's)
            while si < n_seg:
                a, b = edges[si], edges[si + 1]
                if progress is not None:
                    progress(a - t0, tf - t0)
                u_a, du = UA[si], DU[si]
                crossed = None
                if W is not None and W[0, si] and j == jb[si] and si >= no_run_before:
                    g_prev = (g_end[0] if g_end is not None
                              else self._guards(x, zz, p, d, u_a, du_prev, a))
                    n, R, crossed = self._kink_run(si, x, zz, g_prev, p, d, W)
                    if R is None:
                        no_run_before = si + KINK_RUN
                    D = R[kr[5]:kr[6]] if R is not None else None  # discretes after each kink
                    for col in range(n + bool(crossed)):  # the kinks' events, in order
                        self._log_fired(log, edges[si + col], R[kr[7]:kr[8], col],
                                        D[:, col - 1] if col else d, D[:, col])
                    if n:  # the segments taken; those ending on an output time recorded
                        k = np.flatnonzero(on_out[si:si + n])
                        c = slice(len(rec_t), len(rec_t) + len(k))
                        s_ = si + k
                        for r, v in enumerate((R[kr[0]:kr[1], k], R[kr[1]:kr[2], k], D[:, k],
                                               UA[s_].T + DU[s_].T * (edges[s_ + 1] - edges[s_]),
                                               DU[s_].T)):
                            rec[rows[r]:rows[r + 1], c] = v
                        rec_t.extend(edges[s_ + 1])
                        j += len(k)
                        si += n
                        last = R[:, n - 1]
                        x, zz, d = last[kr[0]:kr[1]], last[kr[1]:kr[2]], last[kr[5]:kr[6]]
                        g_end = (last[kr[2]:kr[3]], last[kr[6] + ng:kr[7]] > 0.5)
                        du_prev = DU[si - 1]
                        if not crossed and (n == KINK_RUN or si == n_seg):
                            continue  # (the next segment may start another run)
                        a, b = edges[si], edges[si + 1]
                        u_a, du = UA[si], DU[si]
                g_known = g_end  # guards at the current point, when already evaluated
                kinked = False  # (a time event at a: a single call from a is a kink's)
                if crossed:  # the run took the kink at a (and its events)
                    col = R[:, n]
                    x, zz, d = col[kr[3]:kr[4]], col[kr[4]:kr[5]], col[kr[5]:kr[6]]
                    g_known = (col[kr[6]:kr[6] + ng], col[kr[6] + ng:kr[7]] > 0.5)
                elif nu and not np.array_equal(du, du_prev):
                    # time event: an input's slope jumps at a table breakpoint, so
                    # algebraic variables (and guards) may jump: re-initialise, fire
                    # guards crossed by the jump, then settle the cascade
                    x, zz, d, g_known = self._time_event(
                        a, x, zz, p, d, u_a, du_prev, du, log,
                        g_old=g_end[0] if g_end is not None else None)
                    kinked = True
                du_prev = du
                tc = a

                def u_at(tt, u_a=u_a, du=du, a=a):
                    # one formula for the inputs on this segment, so that guards
                    # evaluated at the same time agree to the last bit
                    return u_a + du * (tt - a)

                if crossed:  # the run's call of this segment crossed a guard
                    g0, en = g_known
                    tc, x, zz, d, g_known = handle(self._crossed(g0, col[kr[2]:kr[3]], en), g0,
                                                   x, zz, col[kr[0]:kr[1]], col[kr[1]:kr[2]], d,
                                                   u_at, du, a, b - a, en)

                while tc < b - 1e-14 * max(1.0, abs(b)):
                    if progress is not None:
                        progress(tc - t0, tf - t0)
                    uc = u_at(tc)
                    if g_known is None:
                        g0, en = self._guards_en(x, zz, p, d, uc, du, tc)
                    else:
                        g0, en = g_known
                    g_known = None
                    k, dt = (self._uniform_ahead(tout, j, tc, b, runs) if o.chunk > 1
                             else (0, 0.0))
                    if k >= 2:
                        ts = tout[j:j + k]
                        U = (u_a[:, None] + du[:, None] * (ts - a)[None, :] if nu
                             else np.zeros((0, k)))
                        try:
                            X, Z, G = self._integrate_grid(x, zz, p, d, uc, du, tc, k * dt, k,
                                                           U, ts)
                        except RuntimeError as exc:
                            interrupts.check_failure(exc)  # an interrupt is no failed step
                            k = 0  # retry this stretch one output step at a time
                    if k >= 2:
                        i = self._first_crossing(g0, G, en)  # (k: no guard crossed)
                        if i:  # the points before the first crossing are kept
                            record_block(ts[:i], X[:, :i], Z[:, :i], d, U[:, :i], du)
                            j += i
                        if i == k:
                            tc, x, zz, g_known = ts[-1], X[:, -1], Z[:, -1], (G[:, -1], en)
                            continue
                        ta, xa, zza, ga = ((tc, x, zz, g0) if i == 0 else
                                           (ts[i - 1], X[:, i - 1], Z[:, i - 1], G[:, i - 1]))
                        tc, x, zz, d, g_known = handle(self._crossed(ga, G[:, i], en), ga, xa,
                                                       zza, X[:, i], Z[:, i], d, u_at, du, ta,
                                                       ts[i] - ta, en)
                        continue
                    target = min(tout[j], b) if j < n_out else b
                    h = min(target - tc, o.max_segment)
                    while True:
                        t1 = target if h == target - tc else tc + h
                        try:
                            x1, zz1, g1 = self._integrate(x, zz, p, d, uc, du, tc, h,
                                                          u_at(t1), t1,
                                                          kink=kinked and tc == a)
                            break
                        except RuntimeError as exc:
                            interrupts.check_failure(exc)  # an interrupt is no failed step
                            # a shorter step lets the guards see a mode switch that
                            # lies before the point where the old mode's equations
                            # lose their solution
                            if h > 1e-3 * o.max_segment:
                                h *= 0.5
                                continue
                            self._raise(f"{self._failed(exc)} on [{tc:.6g}, {tc + h:.6g}] s",
                                        tc, d, x, zz, p, uc, du)
                    cand = self._crossed(g0, g1, en)
                    if cand.size:
                        tc, x, zz, d, g_known = handle(cand, g0, x, zz, x1, zz1, d, u_at, du, tc,
                                                       h, en)
                        continue
                    x, zz, tc, g_known = x1, zz1, t1, (g1, en)
                    if j < n_out and tc == tout[j]:
                        record(tc, x, zz, d, u_at(tc), du)
                        j += 1
                if j < n_out and tout[j] <= b + 1e-14 * max(1.0, abs(b)):
                    # an event located within rounding of b ended the loop at b
                    record(tout[j], x, zz, d, u_at(tout[j]), du)
                    j += 1
                g_end = g_known
                si += 1
        except SimulationError as err:
            self._idas_outputs(rec, rows, rec_t, p)
            err.partial = make_dataset(self, np.array(rec_t), rec[:, :len(rec_t)], p, log, o,
                                       attrs or {}, variables, arrange)
            raise
        self._idas_outputs(rec, rows, rec_t, p)
        if progress is not None:
            progress(tf - t0, tf - t0)
        if trace.active() is not None:  # (a sensitivity pass replays this run)
            trace.capture(times=np.array(rec_t), rec=rec[:, :len(rec_t)].copy(), rows=rows,
                          p=p, log=log, edges=edges, UA=UA, DU=DU, attrs=attrs or {},
                          variables=variables, arrange=arrange)
        return make_dataset(self, np.array(rec_t), rec[:, :len(rec_t)], p, log, o,
                            attrs or {}, variables, arrange)

    def _check_start(self, x, p, d, u, du, t0, params):
        """ParameterError when the initial values already sit past a terminal
        event (e.g. a battery that starts empty), before the initial Newton solve
        runs into the model's singularities. Checks the terminal guards that
        depend on states, parameters, inputs and time only (not on the implicit
        unknowns, which are not solved yet)."""
        term = [k for k, tm in enumerate(self.terminal) if tm]
        if not term:
            return
        dz = np.array(self.guard_fun.sparsity_jac(1, 0)).astype(bool) if self.z_names \
            else np.zeros((self._n_guards, 0), dtype=bool)
        g = np.array(self.guard_fun(x, self.guess, p, d, u, du, t0)).ravel()
        for k in term:
            if dz[k].any() or not self.event_dir[k] * g[k] > 0:
                continue  # (on the guard's zero is not past it: a battery may start full)
            # parameters the guard depends on, directly or through the start values
            jx = np.array(self.guard_fun.sparsity_jac(0, 0)).astype(bool)[k]
            jp = np.array(self.guard_fun.sparsity_jac(2, 0)).astype(bool)[k]
            js = np.array(self.start_fun.sparsity_jac(0, 0)).astype(bool)
            dep = jp | js[jx].any(axis=0)
            names = [n for n, on in zip(self.p_names, dep, strict=True) if on]
            user = [n for n in names if n in (params or {})] or names
            ev = self.flat.events[k]
            raise ParameterError(
                f"initial values: terminal event {ev.name!r} holds already at t = {t0:g} s "
                f"(guard {sp.sstr(ev.guard)} = {g[k]:.6g}; {self.terminal[k]}); check "
                + ", ".join(f"{n} = {float(p[self.p_names.index(n)]):g}" for n in user))


def _slope_changes(tt, yy, rtol=1e-9):
    """Mask of a table's interior points where the slope changes (kinks).

    Points on a straight line (idling, constant acceleration in 1 Hz tables) are
    not segment ends: the input is linear across them, and IDAS need not restart.
    A slope change counts when it exceeds ``rtol`` times the table's largest
    slope (the scale of the input itself, whatever its unit); a table with no
    slope at all has no kink.
    """
    s = np.diff(yy) / np.diff(tt)
    ds = np.abs(np.diff(s))
    scale = np.max(np.abs(s)) if len(s) else 0.0
    return ds > rtol * scale

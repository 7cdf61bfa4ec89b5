"""The compiled model's events: guards and their crossings, event location, the
actions, the cascade and the event log (:class:`_EventsMixin`, a base of
:class:`~fchv_dae.core.solver.model.CompiledModel`)."""

from __future__ import annotations

import functools

import numpy as np

from ...errors import TerminalEventError
from ...log import solver_output
from .. import interrupts
from . import trace


class _EventsMixin:
    """Events of :class:`CompiledModel`: located, fired and logged."""

    def _guards_en(self, x, zz, p, d, u, du, t):
        """Guard values and which events are enabled (their condition holds)."""
        if not self.event_names:
            return np.zeros(0), np.zeros(0, dtype=bool)
        r = self._gc(np.concatenate([x, zz, p, d, u, du, [t]]))[0]
        k = self._n_guards
        return r[:k], r[k:] > 0.5

    def _guards(self, x, zz, p, d, u, du, t):
        return self._guards_en(x, zz, p, d, u, du, t)[0]

    def _crossing(self, g0, g1, en):
        """Which enabled guards cross from ``g0`` to ``g1`` in their direction: not on
        the firing side before, strictly on it after (``g0``, ``g1``: a vector, or a
        column per point)."""
        s = self.event_dir.reshape(-1, *[1] * (np.ndim(g1) - 1))
        en = en.reshape(s.shape)
        return en & (s * g0 <= 0) & (s * g1 > 0)

    def _crossed(self, g0, g1, en):
        if not g0.size:
            return np.zeros(0, dtype=int)
        return np.nonzero(self._crossing(g0, g1, en))[0]

    def _first_crossing(self, g0, G, en) -> int:
        """The first column of ``G`` (the guards at successive points after the point
        of ``g0``) where an enabled guard crosses, as :meth:`_crossed` decides;
        ``G.shape[1]`` when none does."""
        k = G.shape[1]
        if not g0.size:
            return k
        before = np.concatenate([g0[:, None], G[:, :-1]], axis=1)
        hit = self._crossing(before, G, en).any(axis=0)
        return int(np.argmax(hit)) if hit.any() else k

    def _locate(self, cand, g0, x0, zz0, x1, zz1, p, d, u_at, du, t0, h, en):
        """Earliest crossing among candidate guards; returns the firing-side state.

        ``u_at(t)``: the inputs at time ``t`` on the current segment."""
        s = self.event_dir
        lo, hi = 0.0, h
        xhi, zzhi = x1, zz1
        ghi = self._guards(x1, zz1, p, d, u_at(t0 + h), du, t0 + h)
        tol = self.options.event_tol
        for k in cand:
            # is guard k firing already at the current hi? (it is for the first candidate)
            if not (s[k] * ghi[k] > 0):
                continue
            a, b = lo, hi
            fa, fb = s[k] * g0[k], s[k] * ghi[k]
            side = 0
            xb, zzb, gb_all = xhi, zzhi, ghi
            xa, zza = x0, zz0  # state at the bracket's left end: trials integrate from it
            it, nudged = 0, False
            while b - a > tol and it < 200:
                it += 1
                m = b - fb * (b - a) / (fb - fa) if fb != fa else 0.5 * (a + b)
                if it % 8 == 0 or fa == 0.0:
                    # every 8th step, and on a guard that is flat zero at a (where
                    # the secant carries no information), bisect
                    m, nudged = 0.5 * (a + b), False
                elif a - tol < m < a + 0.5 * tol and not nudged:
                    # the secant puts the root at a (e.g. an input-driven guard, linear
                    # in time, evaluated on its root): test just past it. Without this
                    # the step lands on a itself and the search degrades to bisection.
                    m, nudged = a + 0.5 * tol, True
                elif not (a < m < b):
                    m, nudged = 0.5 * (a + b), False
                else:
                    nudged = False
                # keep trial points away from the ends so the bracket shrinks
                m = min(max(m, a + 0.25 * tol), b - 0.25 * tol)
                try:
                    xm, zzm, gm_all = self._integrate(xa, zza, p, d, u_at(t0 + a), du, t0 + a,
                                                      m - a, u_at(t0 + m), t0 + m)
                except RuntimeError as exc:
                    self._raise(f"{self._failed(exc)} while locating event "
                                f"{self.event_names[k]!r} on [{t0 + a:.9g}, {t0 + m:.9g}] s",
                                t0 + a, d, xa, zza, p, u_at(t0 + a), du)
                fm = s[k] * gm_all[k]
                if fm > 0:
                    b, fb, xb, zzb, gb_all = m, fm, xm, zzm, gm_all
                    if side == 1:
                        fa *= 0.5
                    side = 1
                else:
                    a, fa, xa, zza = m, fm, xm, zzm
                    if side == -1:
                        fb *= 0.5
                    side = -1
            if b - a > tol:
                self._raise(f"locating event {self.event_names[k]!r} did not converge "
                            f"(bracket [{t0 + a:.9g}, {t0 + b:.9g}] s after {it} trials)",
                            t0 + a, d, xa, zza, p, u_at(t0 + a), du)
            hi, xhi, zzhi, ghi = b, xb, zzb, gb_all
        fired = list(self._crossed(g0, ghi, en))
        trace.note("located", t0 + hi, fired)
        return t0 + hi, xhi, zzhi, fired, ghi

    def _fire_round(self, fired, te, x, zz, g, en, p, d, u, du, log):
        """The located events ``fired`` at ``te`` and the cascade after them in one call
        (:meth:`_build_events`; ``g``, ``en``: the guards and enabled flags at the
        located point, before the events), where one round is all there is. Returns
        ``(x, zz, d, known)`` (``known``: the guards and enabled flags after it), or None
        where :meth:`_fire` and :meth:`_cascade` must take the events (a terminal event,
        a second round, a solve that misses the tolerance, no compiled round). The same
        numbers as theirs, to the bit; per event it saves their 4-6 calls (the actions,
        assignments, re-initialisation, the cascade's guards and the loop's)."""
        if self._events is None:
            return None
        mask = np.zeros(self._n_guards)
        mask[fired] = 1.0
        try:
            x1, z1, d1, ok, gc = self._events(mask, x, zz, np.concatenate([g, en]), p, d, u,
                                              u, du, [te])
        except RuntimeError as exc:
            interrupts.check_failure(exc)
            return None
        interrupts.check()
        if not ok[0]:
            return None
        self._log_fired(log, te, mask, d, d1)
        k = self._n_guards
        return x1, z1, d1, (gc[:k], gc[k:] > 0.5)

    def _fire(self, fired, te, x, zz, p, d, u, du, log):
        d_new, x_new = d.copy(), x.copy()
        for k in fired:
            dk, xk = self._actions[k](x, zz, p, d, u, du, [te])
            changed = dk != d
            d_new[changed] = dk[changed]
            xc = xk != x
            x_new[xc] = xk[xc]
        if self.assign_fun is not None:
            d_new = self._assign(d_new, p)[0]
        trace.note("round", te, fired)
        for k in fired:
            log.append(self._log_entry(te, self.event_names[k], d, d_new))
            if self.terminal[k]:
                self._raise(f"terminal event {self.event_names[k]!r} at t = {te:.6g} s: "
                            f"{self.terminal[k]}", te, d, x, zz, p, u, du,
                            cls=TerminalEventError)
        if not np.array_equal(d_new, d) or not np.array_equal(x_new, x):
            zz = self._solve_alg(zz, x_new, p, d_new, u, du, te)
        return x_new, zz, d_new

    def _time_event(self, te, x, zz, p, d, u, du_old, du_new, log, g_old=None):
        """Input slope jump at ``te``; ``g_old``: the guards just before it, if known.

        Returns ``(x, zz, d, known)`` with ``known`` the guards and enabled flags where
        the integration starts, when known: after one round of events taken in one
        compiled call (:meth:`_build_kink`), or when nothing fired; else None."""
        if g_old is None:
            g_old = self._guards(x, zz, p, d, u, du_old, te)
        if self._kink is not None:  # the kink and its events in one call, where it can
            try:
                with solver_output():
                    x1, z1, d1, gc, fired, ok = self._kink(x, zz, g_old, p, d, u,
                                                           u + du_new * (te - te), du_new, [te])
            except RuntimeError as exc:
                interrupts.check_failure(exc)
                ok = [0.0]
            interrupts.check()
            if ok[0]:
                self._log_fired(log, te, fired, d, d1)
                k = self._n_guards
                return x1, z1, d1, (gc[:k], gc[k:] > 0.5)
        zz, known = self._settle_guards(zz, x, p, d, u, du_new, te)
        if not self.event_names:
            return x, zz, d, None
        g_new, en = known or self._guards_en(x, zz, p, d, u, du_new, te)
        fired = list(self._crossed(g_old, g_new, en))
        if fired:
            x, zz, d = self._fire(fired, te, x, zz, p, d, u, du_new, log)
            return (*self._cascade(te, x, zz, p, d, u, du_new, log), None)
        if not (en & self.event_has_cond & (self.event_dir * g_new > 0)).any():
            return x, zz, d, (g_new, en)  # the cascade would fire nothing
        return (*self._cascade(te, x, zz, p, d, u, du_new, log), None)

    def _cascade(self, te, x, zz, p, d, u, du, log, initial=False):
        if initial and self.assign_fun is not None:
            d2 = self._assign(d, p)[0]
            if not np.array_equal(d2, d):
                d = d2
                zz = self._solve_alg(zz, x, p, d, u, du, te)
        for _ in range(self.options.max_event_iterations):
            if not self.event_names:
                return x, zz, d
            g, en = self._guards_en(x, zz, p, d, u, du, te)
            fire = np.nonzero(en & self.event_has_cond & (self.event_dir * g > 0))[0]
            if not fire.size:
                return x, zz, d
            x, zz, d = self._fire(list(fire), te, x, zz, p, d, u, du, log)
        self._raise(f"event iteration did not settle after {self.options.max_event_iterations}"
                    " rounds (the guards keep firing each other)", te, d, x, zz, p, u, du)

    def _log_fired(self, log, te, fired, d_old, d_new) -> None:
        """The log entries of a compiled kink's events (``fired``: one 0/1 entry per
        event), in event order as :meth:`_fire` writes them."""
        on = np.flatnonzero(fired)
        if on.size:
            trace.note("round", te, on)
        for e in on:
            log.append(self._log_entry(te, self.event_names[e], d_old, d_new))

    @functools.cached_property
    def _primary(self) -> int | None:
        """The index of the first discrete with labels (the mode the log names), else of
        the first discrete (None: none)."""
        return next((i for i, n in enumerate(self.d_names) if self.info[n].labels),
                    0 if self.d_names else None)

    def _log_entry(self, te, name, d_old, d_new):
        k = self._primary

        def lab(v):
            labels = self.info[self.d_names[k]].labels
            return str(labels.get(int(round(v)), v)) if labels else f"{v:g}"

        # (the changed entries found by numpy)
        changed = np.flatnonzero(d_old != d_new)
        return {"time": float(te), "guard": name,
                "from": lab(d_old[k]) if k is not None else "",
                "to": lab(d_new[k]) if k is not None else "",
                "changes": ";".join(f"{self.d_names[i]}:{float(d_old[i]):g}->"
                                    f"{float(d_new[i]):g}" for i in changed)}

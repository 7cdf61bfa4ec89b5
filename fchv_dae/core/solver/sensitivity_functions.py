"""The functions the sensitivity replay (:mod:`.sensitivity`) calls: the Jacobian blocks of
the residual, the guards, the actions, the assignments and the start values, and the
forward derivative of one integrator call; built once per model (kept on it, not in its
disk-cache entry), the hot ones compiled to C beside the model's cache entry."""

from __future__ import annotations

import casadi as ca
import numpy as np

from .buffered import _Buffered

#: the numbers of directions the replay's forward function is built for; a replay of n
#: parameters carries the smallest width >= n (the other directions zero), more than the
#: largest in multiples of it. Choice: one width of 8, one compiled function per model
#: (the paper vehicle's forward function builds and compiles in 7 s at 4 directions,
#: 12 s at 8, 29 s at 16; its NEDC replay costs 1.5 s at 4, 1.8 s at 7, 2.1 s at 16)
WIDTHS = (8,)


def width(n: int) -> int:
    for w in WIDTHS:
        if n <= w:
            return w
    return WIDTHS[-1] * -(-n // WIDTHS[-1])


def jacobians(model):
    """The Jacobian blocks ``(f_x, f_z, f_p, f_d, f_t)`` of the algebraic residual, the
    guards and each event's actions, of the assignments and the start values; built
    once per model (kept on it, not in its disk-cache entry)."""
    J = model.__dict__.get("_sens_jacobians")
    if J is not None:
        return J
    from types import SimpleNamespace

    nx, nz, np_, nd, nu = (len(model.x_names), len(model.z_names), len(model.p_names),
                           len(model.d_names), len(model.u_names))
    x, z, p, d = (ca.SX.sym(n, k) for n, k in (("x", nx), ("z", nz), ("p", np_), ("d", nd)))
    u, du, t = ca.SX.sym("u", nu), ca.SX.sym("du", nu), ca.SX.sym("t")
    args = [x, z, p, d, u, du, t]

    def blocks(expr):
        parts = []
        for v in (x, z, p, d):
            parts.append(ca.densify(ca.jacobian(expr, v)) if v.numel() else
                         ca.SX(expr.numel(), 0))
        jt = ca.jacobian(expr, t) + (ca.mtimes(ca.jacobian(expr, u), du) if nu else 0)
        return [*parts, ca.densify(ca.vec(jt))]

    J = SimpleNamespace()
    # the two called at every interval and output time, compiled to C where the model's
    # integrators are (NEDC's replay of 7 parameters: 1.35 -> 1.16 s)
    hot = {}
    if nz:
        hot["sens_alg"] = ca.Function("sens_alg", args, blocks(model.alg_fun(*args)))
    if model.event_names:
        hot["sens_guard"] = ca.Function("sens_guard", args, blocks(model.guard_fun(*args)))
    if hot and model.options.jit and model._cache_key:
        from ..cache_folder import cache_dir
        from .codegen import compiled_library

        built = compiled_library([(n, lambda f=f: f) for n, f in hot.items()], cache_dir(),
                                 f"{model._cache_key}-sensj")
        hot = {n: b if b is not None else hot[n] for n, b in zip(hot, built, strict=True)}
    J.alg = _Matrices(hot["sens_alg"], (4,)) if nz else None
    J.guard = _Matrices(hot["sens_guard"], (4,)) if model.event_names else None
    J.act, J.sets = [], []
    dsym = {n: k for k, n in enumerate(model.d_names)}
    xsym = {n: k for k, n in enumerate(model.x_names)}
    for e, f in zip(model.flat.events, model.action_funs, strict=True):
        dn, xn = f(*args)
        J.act.append((_Matrices(ca.Function("sens_act_d", args, blocks(dn)), (4,)),
                      _Matrices(ca.Function("sens_act_x", args, blocks(xn)), (4,))))
        J.sets.append((np.array(sorted(dsym[str(s)] for s in e.actions), dtype=int),
                       np.array(sorted(xsym[str(s)] for s in e.reinit), dtype=int)))
    if model.assign_fun is not None:
        a = model.assign_fun(d, p)
        J.assign = _Matrices(ca.Function("sens_assign", [d, p],
                                         [ca.densify(ca.jacobian(a, d)),
                                          ca.densify(ca.jacobian(a, p))]))
    J.start = _Matrices(ca.Function("sens_start", [p],
                                    [ca.densify(ca.jacobian(model.start_fun(p), p))]))
    model.__dict__["_sens_jacobians"] = J
    return J


class _Matrices:
    """A CasADi Function through its buffers (:class:`.buffered._Buffered`: ~1 us a call
    instead of ~40 us and a conversion per output), its outputs as numpy matrices of
    their shapes (those of ``vectors``: 1-D arrays)."""

    def __init__(self, f: ca.Function, vectors=()):
        self.f = _Buffered(f)
        self.shapes = [(f.size1_out(i),) if i in vectors else f.size_out(i)
                       for i in range(f.n_out())]

    def __call__(self, *args):
        args = [np.ravel(a, order="F") for a in args]  # (column-major, as CasADi's)
        return [v.reshape(sh, order="F") for v, sh in zip(self.f(*args), self.shapes,
                                                            strict=True)]


def forward(model, k):
    """The forward derivative in ``k`` directions of one integrator call over a scaled
    interval (the model's method and tolerances; built once per model and ``k``):
    ``(xs0, zs0, P, dxs0, dzs0, dP) -> (dxs1, dzs1)``, compiled to C where the model's
    own integrators are."""
    cache = model.__dict__.setdefault("_sens_forward", {})
    F = cache.get(k)
    if F is None:
        o = dict(model._iopts)
        if model.options.method == "idas":
            # IDAS's own consistent start of the sensitivities too: without it the
            # fuel-cell-system vehicle's ECE15 replay failed at 57.7 s (IDA_ERR_FAIL);
            # the per-variable tolerances are sized for the states alone, and the
            # forward derivative's augmented system has (1 + k) times as many
            # (IDA_ILL_INPUT)
            o["calc_ic"] = True
            o.pop("abstolv", None)
        integ = ca.integrator("sens", model.options.method, model._dae, 0.0, 1.0, o)
        fwd = integ.forward(k)
        nx, nz = len(model.x_names), len(model.z_names)
        nP = model._dae["p"].numel()
        x0, z0, P = ca.MX.sym("x0", nx), ca.MX.sym("z0", nz), ca.MX.sym("p", nP)
        fx, fz, fp = ca.MX.sym("fx", nx, k), ca.MX.sym("fz", nz, k), ca.MX.sym("fp", nP, k)
        args = dict(x0=x0, p=P, fwd_x0=fx, fwd_p=fp)
        if nz:
            args.update(z0=z0, fwd_z0=fz)
        r = fwd(**args)
        F = ca.Function(f"sens_fwd{k}", [x0, z0, P, fx, fz, fp],
                        [ca.densify(r["fwd_xf"]), ca.densify(r["fwd_zf"]) if nz
                         else ca.MX(0, k)])
        if model.options.jit and model._cache_key and model.options.method == "rosenbrock":
            # compiled to C beside the model's cache entry, as the run's own integrators
            # (paper vehicle, 7 directions: NEDC's replay 6.7 -> 2.8 s, UDDS's 18.4 ->
            # 5.3 s, before the calls went through buffers; see WIDTHS)
            from ..cache_folder import cache_dir
            from .codegen import compiled_library

            built = compiled_library([(F.name(), lambda F=F: F)], cache_dir(),
                                     f"{model._cache_key}-sensf{k}")[0]
            F = built if built is not None else F
        cache[k] = _Matrices(F)
    return cache[k]

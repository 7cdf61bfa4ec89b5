"""``fchv study show`` and ``fchv study plot``: text and figures from the archive alone.

The report knows no kind: it reads the evaluations, the study file in ``study_toml`` and
optional results a kind may leave (``optimum`` attribute; ``predicted``/``confirmed``
over ``rounds``; a polynomial surface ``surface_powers``, ``objective_coef``,
``constraint_coef``, ``region_min/max`` and ``optimum_coded`` in coded units).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

from fchv_dae.errors import StudyError
from fchv_dae.study import doe
from fchv_dae.study.spec import Study
from fchv_dae.study.store import COMPLETE, STATUS, metric_units, records_of


def _points(ds: xr.Dataset) -> dict[str, dict]:
    """``{point id: {cycle: (status, metrics)}}`` from the evaluation table."""
    out: dict[str, dict] = {}
    for r in records_of(ds):
        out.setdefault(r["key"].split("@", 1)[1], {})[r["cycle"]] = (r["status"], r["metrics"])
    return out


def _measure(study: Study, recs: dict | None):
    if not recs or set(recs) != set(study.cycles) or any(s != "ok" for s, _ in recs.values()):
        return None
    return study.measure({c: m for c, (_, m) in recs.items()})


def _label(ds: xr.Dataset, name: str) -> str:
    return f"{name} [{ds[name].attrs.get('units', '?')}]" if name in ds else name


#: failed or invalid runs listed by :func:`summary_text` (then "... and N more")
SHOWN_NOT_OK = 5


def summary_text(ds: xr.Dataset) -> str:
    """The study in a few lines: runs by status, baseline, optimum, rounds."""
    study = Study.from_text(ds.attrs["study_toml"], "archive study_toml")
    unit = metric_units(study.objective.metrics[0])
    pts = _points(ds)
    base = _measure(study, pts.get("default"))
    lines = _runs_lines(ds, study)
    if base is not None:
        lines.append(f"baseline (defaults): {study.sense} {study.objective_text} = "
                     f"{base[0]:.6g} {unit}")
    if ds.attrs.get("optimum") is not None:
        lines += _optimum_lines(ds, study, pts, base, unit)
    if "confirmed" in ds:
        lines += _rounds_lines(ds)
    return "\n".join(lines)


def _runs_lines(ds: xr.Dataset, study: Study) -> list[str]:
    """The study's heading, its status when unfinished, the runs by status and the
    first failed or invalid ones."""
    st = [str(s) for s in ds["status"].values]
    lines = [f"study {study.name} (kind {study.kind}): vehicle {study.vehicle}"
             + (f", controller {study.controller}" if study.controller else "")
             + ", cycles " + ", ".join(f"{c} ({w:.3g})" for c, w in study.weights.items()),
             f"runs: {len(st)} - ok {st.count('ok')}, failed {st.count('failed')}, invalid "
             f"{st.count('invalid')} (physically invalid: kept out of fits)"]
    status = ds.attrs.get(STATUS)
    if status is not None and status != COMPLETE:
        lines.insert(1, f"status: {status}")
    bad = [i for i, s in enumerate(st) if s != "ok"]
    for i in bad[:SHOWN_NOT_OK]:
        lines.append(f"  {st[i]} {ds['key'].values[i]}: {ds['message'].values[i]}")
    if len(bad) > SHOWN_NOT_OK:
        lines.append(f"  ... and {len(bad) - SHOWN_NOT_OK} more failed or invalid runs "
                     f"(the archive's status and message variables list them all)")
    return lines


def _optimum_lines(ds: xr.Dataset, study: Study, pts, base, unit) -> list[str]:
    """The optimum's design values, its simulated objective and constraint margins."""
    opt = ds.attrs["optimum"]
    values = [float(v) for v in opt.split(",")]
    lines = ["optimum: " + ", ".join(
        f"{v.path} = {x:.5g} {ds[v.path].attrs.get('units', '1')}".removesuffix(" 1")
        for v, x in zip(study.variables, values, strict=True))]
    got = _measure(study, pts.get(opt))
    if got is None:
        return lines
    rel = f" ({100 * (got[0] / base[0] - 1):+.2f} % vs baseline)" if base else ""
    lines.append(f"  simulated {study.objective_text} = {got[0]:.6g} {unit}{rel}")
    for (name, _), row in zip(study.constraints, got[1], strict=True):
        lines.append(f"  constraint {name}: margin " + ", ".join(
            f"{c} {m:+.4g}" for c, m in zip(study.cycles, row, strict=True))
            + (" (holds)" if row.min() >= -1e-9 else " (VIOLATED)"))
    return lines


def _rounds_lines(ds: xr.Dataset) -> list[str]:
    """One line per round: predicted and simulated objective, the fit's R^2."""
    lines = ["round  predicted  simulated" + ("  R^2 / pred. R^2 (objective)"
                                             if "fit_r2" in ds else "")]
    for r in range(ds.sizes["rounds"]):
        pred = float(ds["predicted"][r]) if "predicted" in ds else np.nan
        fit = (f"  {float(ds['fit_r2'][r, 0]):.3f} / {float(ds['fit_r2_pred'][r, 0]):.3f}"
               if "fit_r2" in ds else "")
        lines.append(f"{r:>5}  {pred:>9.5g}  {float(ds['confirmed'][r]):>9.5g}{fit}")
    return lines


def varying_responses(ds: xr.Dataset, study: Study) -> list[str]:
    """The objective's and constraints' metrics that vary over the ``ok`` runs."""
    ok = ds["status"].values == "ok"
    return [m for m in study.responses if m in ds and ok.any() and np.ptp(ds[m].values[ok])
            > 1e-12 * max(1.0, float(np.abs(ds[m].values[ok]).max()))]


def plot_study(ds: xr.Dataset, path: str | Path, x: str | None = None,
               y: str | None = None) -> Path:
    """Figure: the fitted objective over ``x`` and ``y`` (default: the first two
    variables) with the constraint boundary, the round history, and each non-constant
    response over each variable. Units on every axis."""
    import matplotlib.pyplot as plt

    from fchv_dae.plot import save_figure

    study = Study.from_text(ds.attrs["study_toml"], "archive study_toml")
    names = study.variable_names
    for v in (x, y):
        if v is not None and v not in names:
            raise StudyError(f"--x/--y: {v!r} is not a variable of the study; use one of "
                             f"{', '.join(names)}")
    ok = ds["status"].values == "ok"
    resp = varying_responses(ds, study)
    trade = study.trade_off
    top = ["surface"] * ("objective_coef" in ds and len(names) > 1) + ["history"] * (
        "confirmed" in ds) + ["front"] * (trade in ds and study.objective_text in ds
                                          if trade else False)
    ncol = max(len(names), len(top), 1)
    fig, axes = plt.subplots(1 + len(resp), ncol, figsize=(4 * ncol, 3.2 * (1 + len(resp))),
                             squeeze=False)
    for ax in axes.ravel():
        ax.set_visible(False)
    if "surface" in top:
        _surface(ds, study, axes[0][0], x or names[0], y or names[1])
    if "history" in top:
        ax = axes[0][top.index("history")]
        ax.set_visible(True)
        r = np.arange(ds.sizes["rounds"])
        for name in ("predicted", "confirmed"):
            if name in ds:
                ax.plot(r, ds[name].values, "o-", label=name)
        ax.set(xlabel="round [1]", ylabel=f"{study.objective_text} "
               f"[{ds['confirmed'].attrs['units']}]", title="round history")
        ax.legend()
    if "front" in top:
        _front(ds, study, axes[0][top.index("front")], trade, ok)
    for i, m in enumerate(resp):
        for j, v in enumerate(names):
            ax = axes[1 + i][j]
            ax.set_visible(True)
            ax.scatter(ds[v].values[ok], ds[m].values[ok], s=10)
            ax.set(xlabel=_label(ds, v), ylabel=_label(ds, m))
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)
    return Path(path)


def pareto_front(a, b) -> np.ndarray:
    """Indices of the points no other point beats in both ``a`` and ``b`` (both
    minimised), in the order of ``a``."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    order = np.lexsort((b, a))
    keep, best = [], np.inf
    for i in order:
        if b[i] < best:
            keep.append(i)
            best = b[i]
    return np.array(keep, dtype=int)


def _front(ds: xr.Dataset, study: Study, ax, trade: str, ok) -> None:
    """The trade-off panel: every ok run, its Pareto front joined (both minimised;
    a maximised objective is negated for the front, drawn as it is)."""
    metric = study.objective_text
    cyc = ds["cycle"].values.astype(str) if "cycle" in ds else np.full(ok.shape, "")
    ax.set_visible(True)
    for k, name in enumerate(dict.fromkeys(cyc[ok])):  # one front per cycle
        sel = ok & (cyc == name)
        x, y = ds[trade].values[sel], ds[metric].values[sel]
        idx = pareto_front(x, y if study.sense == "minimize" else -y)
        ax.scatter(x, y, s=10, color=f"C{k}", alpha=0.4)
        ax.plot(x[idx], y[idx], "o-", color=f"C{k}", label=f"{name}: Pareto front")
    ax.set(xlabel=_label(ds, trade), ylabel=_label(ds, metric), title="trade-off")
    ax.legend(fontsize=8)


def _surface(ds: xr.Dataset, study: Study, ax, x: str, y: str) -> None:
    names = study.variable_names
    r = int(ds.attrs.get("selected_round", ds.sizes["rounds"] - 1))
    model = doe.PolynomialModel("", names, ds["surface_powers"].values)
    i, j = names.index(x), names.index(y)
    lo, hi = ds["region_min"].values[r], ds["region_max"].values[r]
    gx, gy = np.meshgrid(np.linspace(lo[i], hi[i], 60), np.linspace(lo[j], hi[j], 60))
    pts = np.repeat(ds["optimum_coded"].values[r][None, :], gx.size, axis=0)
    pts[:, i], pts[:, j] = gx.ravel(), gy.ravel()
    F = model.matrix(pts)
    flo, fhi = study.bounds
    nx, ny = (doe.to_natural(g, flo[n], fhi[n]) for g, n in ((gx, i), (gy, j)))
    ax.set_visible(True)
    cs = ax.contourf(nx, ny, (F @ ds["objective_coef"].values[r]).reshape(gx.shape), 20)
    ax.figure.colorbar(cs, ax=ax, label=f"{study.objective_text} "
                       f"[{ds['objective_coef'].attrs['units']}]")
    drawn = False  # a constraint's boundary inside the region (else no red, and the
    for row in ds["constraint_coef"].values[r]:  # title does not promise it)
        g = (F @ row).reshape(gx.shape)
        if np.nanmin(g) < 0.0 < np.nanmax(g):
            ax.contour(nx, ny, g, levels=[0.0], colors="red")
            drawn = True
    opt = doe.to_natural(ds["optimum_coded"].values[r], flo, fhi)
    ax.plot(opt[i], opt[j], "w*", ms=14, mec="k", label="optimum")
    ax.set(xlabel=_label(ds, x), ylabel=_label(ds, y),
           title=f"fitted objective, round {r}" + (" (red: constraint boundary)"
                                                     if drawn else ""))

"""The gap table: every strategy against the dynamic-programming optimum of the
same vehicle on the same cycle.

    python benchmarks/bench_strategies.py                    # NEDC, UDDS, HWFET, WLTC3b
    python benchmarks/bench_strategies.py --cycles NEDC UDDS --markdown

Rows per cycle: the paper HCU at its default thresholds, the paper HCU at the
optimum of ``studies/paper_nedc.toml`` (thresholds and cell number found on NEDC),
ECMS at its default tuning, the fuel cell alone, and the DP optimum (``fd.optimal``,
final SOC >= initial). Columns: hydrogen consumed, the SOC-corrected hydrogen of the
metrics (``h2_corrected_g``, the run's own mean stack efficiency), the final SOC,
the hydrogen at equal charge valued with the DP's marginal value of charge
(``h2 + lambda (SOC_final_DP - SOC_final)``, lambda = the DP's ``h2_value_of_soc_g``
of the same vehicle: the fair basis for a comparison with the optimum) and the gap
of that to the DP in %. A strategy and the DP of the study optimum's vehicle (120
cells) are compared with each other; every other row with the DP of the default
vehicle (117 cells).

``--study ARCHIVE`` takes the optimum from a study archive written by ``fchv study
run studies/paper_nedc.toml``; without it the optimum below is used (the archive
of that study on this model, 2 rounds of 30 D-optimal points, 2026-12-15).
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

#: optimum of studies/paper_nedc.toml on this model (fchv study show paper_nedc.nc)
PAPER_STUDY_OPTIMUM = {"hcu.ap_threshold": 0.26695, "hcu.v_threshold": 6.6159,
                       "hcu.p_threshold": 6816.1, "stack.n_cells": 120}


def study_optimum(path):
    """The optimum of a study archive: its variables' paths and values."""
    from fchv_dae.study import load
    from fchv_dae.study.spec import Study

    ds = load(path)
    study = Study.from_text(ds.attrs["study_toml"], "archive study_toml")
    values = [float(v) for v in ds.attrs["optimum"].split(",")]
    return {v.path: x for v, x in zip(study.variables, values, strict=True)}


def rows(cycle, optimum, vehicles):
    import fchv_dae as fd

    runs = [("paper HCU, defaults", "hcu", {}),
            ("paper HCU, study optimum", "hcu", optimum),
            ("ECMS", "ecms", {}),
            ("fuel cell alone", "fc_alone", {})]
    dp_params = {"defaults": {}, "optimum": {k: v for k, v in optimum.items()
                                             if k.startswith("stack.")}}
    dps = {}
    for key, p in dp_params.items():
        t0 = time.perf_counter()
        ds = fd.optimal(vehicles["hcu"], cycle, params=p)
        dps[key] = (ds.attrs, time.perf_counter() - t0)
    out = []
    for label, ctrl, p in runs:
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            a = fd.simulate(vehicles[ctrl], cycle, params=p).attrs
        dp = dps["optimum" if p is optimum and any(k.startswith("stack.") for k in p)
                 else "defaults"][0]
        fair = a["h2_consumed_g"] + dp["h2_value_of_soc_g"] * (dp["soc_final"] - a["soc_final"])
        out.append((label, a["h2_consumed_g"], a["h2_corrected_g"], a["soc_final"], fair,
                    100 * (fair / dp["h2_consumed_g"] - 1), a["trace_max_error_kmh"],
                    time.perf_counter() - t0))
    for key, label in (("defaults", "DP optimum (117 cells)"),
                       ("optimum", "DP optimum (study's cells)")):
        a, dt = dps[key]
        out.append((label, a["h2_consumed_g"], a["h2_corrected_g"], a["soc_final"],
                    a["h2_consumed_g"], 0.0, 0.0, dt))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", nargs="+", default=["NEDC", "UDDS", "HWFET", "WLTC3b"])
    ap.add_argument("--study", help="study archive to take the HCU optimum from")
    ap.add_argument("--markdown", action="store_true", help="print a Markdown table")
    a = ap.parse_args(argv)
    optimum = study_optimum(a.study) if a.study else PAPER_STUDY_OPTIMUM
    print("study optimum:", ", ".join(f"{k} = {v:g}" for k, v in optimum.items()))
    head = ("cycle", "strategy", "H2 [g]", "corrected H2 [g]", "SOC end",
            "H2 at DP's SOC [g]", "gap to DP", "max trace miss [km/h]", "run [s]")
    if a.markdown:
        print("| " + " | ".join(head) + " |")
        print("|" + "---|" * len(head))
    else:
        print(f"{head[0]:<7} {head[1]:<27} {'H2':>7} {'corr.':>7} {'SOC':>6} "
              f"{'@DP SOC':>8} {'gap':>7} {'miss':>6} {'run':>6}")
    import fchv_dae as fd

    # built (and compiled) once for every cycle
    vehicles = {c: fd.vehicles.paper_fchv(controller=c) for c in ("hcu", "ecms", "fc_alone")}
    for cycle in a.cycles:
        for label, h2, corr, soc, fair, gap, miss, dt in rows(cycle, optimum, vehicles):
            if a.markdown:
                print(f"| {cycle} | {label} | {h2:.2f} | {corr:.2f} | {soc:.3f} | {fair:.2f} "
                      f"| {gap:+.1f} % | {miss:.2g} | {dt:.1f} |", flush=True)
            else:
                print(f"{cycle:<7} {label:<27} {h2:7.2f} {corr:7.2f} {soc:6.3f} {fair:8.2f} "
                      f"{gap:+6.1f}% {miss:6.2g} {dt:6.1f}", flush=True)


if __name__ == "__main__":
    main()

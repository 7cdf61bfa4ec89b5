"""The DP optimum: run times (medians of several runs), results on the standard
cycles, grid convergence and the replay of the simulator's stack power.

    python benchmarks/bench_dp.py            # everything (a few minutes)
    python benchmarks/bench_dp.py --quick    # NEDC timing only
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def median_time(fn, n):
    """Median wall time and median CPU time of this process (the machine may be
    shared: the CPU time is what one core spends) of n calls, and the last result."""
    ts, cs, out = [], [], None
    for _ in range(n):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        ts.append(time.perf_counter() - t0)
        cs.append(time.process_time() - c0)
    return statistics.median(ts), statistics.median(cs), out


def step_means(ds, dt=1.0):
    t, p = ds.time.values, ds["p_fc"].values
    edges = np.arange(t[0], t[-1] + 1e-9, dt)
    cum = np.concatenate([[0.0], np.cumsum(np.diff(t) * (p[1:] + p[:-1]) / 2)])
    return np.diff(np.interp(edges, t, cum)) / np.diff(edges)


def main(quick=False):
    import fchv_dae as fd
    from fchv_dae.optimal import replay

    veh = fd.vehicles.paper_fchv()
    t0 = time.perf_counter()
    fd.optimal(veh, "NEDC")
    print(f"NEDC first run (compile the vehicle, solve the component relations, DP): "
          f"{time.perf_counter() - t0:.2f} s")
    n = 5
    med, cpu, ds = median_time(lambda: fd.optimal(veh, "NEDC"), n)
    print(f"NEDC median of {n}: {med:.2f} s wall, {cpu:.2f} s CPU (fine grid "
          f"{ds.attrs['n_soc']} SOC x {ds.attrs['n_power']} power x {ds.sizes['step']} "
          f"steps, after a coarse pass over the whole SOC range)")
    if quick:
        return
    print()
    print(f"{'cycle':<7} {'H2 [g]':>8} {'corr. [g]':>9} {'g/100km':>8} {'SOC end':>8} "
          f"{'CPU [s]':>8}  | HCU: {'H2 [g]':>7} {'corr. [g]':>9} {'SOC end':>8} "
          f"{'gap':>6}")
    for name in ("NEDC", "UDDS", "HWFET", "WLTC3b"):
        _, med, ds = median_time(lambda name=name: fd.optimal(veh, name), 3)
        a = ds.attrs
        s = fd.simulate(veh, fd.cycles.get(name)).attrs
        hcu_corr = s["h2_consumed_g"] - a["h2_value_of_soc_g"] * (s["soc_final"]
                                                                 - s["soc_initial"])
        print(f"{name:<7} {a['h2_consumed_g']:8.3f} {a['h2_corrected_g']:9.3f} "
              f"{a['h2_g_per_100km']:8.1f} {a['soc_final']:8.4f} {med:8.2f}  | "
              f"     {s['h2_consumed_g']:7.3f} {hcu_corr:9.3f} {s['soc_final']:8.4f} "
              f"{100 * (hcu_corr / a['h2_corrected_g'] - 1):5.1f}%")
    print("(HCU corrected with the DP's hydrogen value of charge, -dJ0/dSOC)")
    print()
    for name in ("ECE15", "NEDC"):
        base = fd.optimal(veh, name)
        t0 = time.process_time()
        fine = fd.optimal(veh, name, soc_step=base.attrs["soc_step"] / 2,
                          p_step=base.attrs["p_step_w"] / 2)
        tf = time.process_time() - t0
        for key in ("h2_consumed_g", "h2_corrected_g"):
            d = 100 * (fine.attrs[key] / base.attrs[key] - 1)
            print(f"grid convergence {name} {key}: {base.attrs[key]:.4f} -> "
                  f"{fine.attrs[key]:.4f} g with SOC and power steps halved ({d:+.3f} %)")
        print(f"  (halved grid: {tf:.1f} s CPU)")
    print()
    for name in ("ECE15", "NEDC", "UDDS"):
        cyc = fd.cycles.get(name)
        sim = fd.simulate(veh, cyc, output_step=0.05)
        r = replay(veh, cyc, step_means(sim))
        h2 = sim.attrs["h2_consumed_g"]
        print(f"replay {name}: simulator {h2:.4f} g, quasi-static {r['h2_g']:.4f} g "
              f"({100 * (r['h2_g'] / h2 - 1):+.3f} %); final SOC {sim.attrs['soc_final']:.5f} "
              f"vs {r['soc'][-1]:.5f}")


if __name__ == "__main__":
    main(quick="--quick" in sys.argv)

"""Timing against FASTSim 3.1 (NREL) on the same cycles, in one process (never a test).

    python benchmarks/bench_vs_fastsim.py [--runs 7] [--fastsim-site DIR]

FASTSim is not a dependency of fchv-dae. Install it anywhere, e.g. in a venv of its
own (``python -m venv /work/venv-fastsim && /work/venv-fastsim/bin/pip install
fastsim==3.1.0``), and point ``--fastsim-site`` at that venv's ``site-packages``
(appended to ``sys.path``, after this interpreter's own packages). Without an
importable fastsim the script says so and exits 0.

FASTSim's 2016 Toyota Prius HEV (its ``2016_TOYOTA_Prius_Two.yaml`` resource) is a
quasi-static model stepping at the cycle table's 1 s spacing; fchv-dae's paper
vehicle is a forward-facing hybrid DAE with located events. Both drive the same
speed/grade tables (fchv-dae's cycle tables, sampled at 1 Hz for FASTSim), timed
alternately (one run of each per round, after a warm-up), medians reported.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def fastsim_cycle(fsim, cycle):
    """FASTSim Cycle of an fchv-dae DriveCycle, sampled at 1 Hz."""
    t = np.arange(cycle.time[0], cycle.time[-1] + 1e-9, 1.0)
    v = np.interp(t, cycle.time, cycle.speed)
    g = np.interp(t, cycle.time, cycle.grade)
    tmpl = fsim.Cycle.from_resource("udds.csv").to_dict()
    n = len(t)
    d = dict(tmpl, time_seconds=t.tolist(), speed_meters_per_second=v.tolist(),
             grade=g.tolist(), dist_meters=[0.0] * n, elev_meters=[tmpl["init_elev_meters"]] * n,
             pwr_max_chrg_watts=[0.0] * n, pwr_solar_load_watts=[0.0] * n,
             temp_amb_air_kelvin=[tmpl["temp_amb_air_kelvin"][0]] * n)
    return fsim.Cycle.from_dict(d)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--cycles", default="NEDC,UDDS,HWFET,WLTC3b")
    ap.add_argument("--fastsim-site", help="site-packages folder holding fastsim")
    a = ap.parse_args(argv)
    if a.fastsim_site:
        sys.path.append(a.fastsim_site)
    try:
        import fastsim as fsim
    except ImportError as exc:
        print(f"fastsim is not importable ({exc}); skipped. Install fastsim==3.1.0 and pass "
              "--fastsim-site <its site-packages>.")
        return 0
    sys.path.insert(0, str(ROOT))
    import fchv_dae as fd

    prius = fsim.Vehicle.from_resource("2016_TOYOTA_Prius_Two.yaml")
    # the Prius misses the EUDC's 120 km/h by < 0.1 mph (0.3 kW short): FASTSim's
    # default stops with an error there, "Allow" carries on at the achieved speed
    sp = fsim.SimParams.default().to_dict()
    sp["trace_miss_opts"] = "Allow"
    params = fsim.SimParams.from_dict(sp)
    veh = fd.vehicles.paper_fchv()
    print(f"fastsim {fsim.__version__} (2016 Prius HEV) vs fchv-dae {fd.__version__} "
          f"(paper FCHV); medians of {a.runs}, alternating")
    print(f"{'cycle':<8} {'fastsim [s]':>12} {'fchv-dae [s]':>13} {'ratio':>7}")
    for name in a.cycles.split(","):
        cyc = fd.cycles.get(name)
        fcyc = fastsim_cycle(fsim, cyc)

        def run_fastsim(fcyc=fcyc):
            sd = fsim.SimDrive(prius, fcyc, params)
            sd.walk()

        def run_ours(cyc=cyc):
            fd.simulate(veh, cyc)

        run_fastsim()
        run_ours()
        ts = {"fastsim": [], "ours": []}
        for _ in range(a.runs):
            for k, fn in (("fastsim", run_fastsim), ("ours", run_ours)):
                t0 = time.perf_counter()
                fn()
                ts[k].append(time.perf_counter() - t0)
        mf, mo = statistics.median(ts["fastsim"]), statistics.median(ts["ours"])
        print(f"{name:<8} {mf:>12.3f} {mo:>13.3f} {mo / mf:>6.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())

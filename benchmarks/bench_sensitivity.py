"""The cost of a run with k exact sensitivities (``fd.sensitivity``) against the run
alone and against central finite differences (2k runs), paper vehicle (medians of
``--runs``, one process, the model and the replay's C library built first; never a
test).

    python benchmarks/bench_sensitivity.py [--runs 3] [--cycles NEDC,UDDS]
"""

from __future__ import annotations

import argparse
import statistics
import time
import warnings

import fchv_dae as fd

NAMES = ["body.mass", "body.area", "stack.n_cells", "hcu.ap_threshold", "hcu.v_threshold",
         "hcu.p_threshold", "battery.soc0", "body.cd", "body.crr", "battery.R",
         "fc_conv.eta", "batt_conv.eta", "battery.Q_rated", "hcu.soc_low", "hcu.soc_high",
         "stack.i_max"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--cycles", default="NEDC,UDDS")
    a = ap.parse_args()
    warnings.simplefilter("ignore")
    veh = fd.vehicles.paper_fchv()
    free = set(fd.sensitivities.free_parameters(veh))
    names = [n for n in NAMES if n in free]
    print(f"{'cycle':<6} {'k':>3} {'run [s]':>8} {'with k [s]':>11} {'ratio':>6} "
          f"{'2k runs [s]':>12}")
    for cyc in a.cycles.split(","):
        fd.simulate(veh, cyc, variables=[])
        t_run = []
        for _ in range(a.runs):
            t0 = time.perf_counter()
            fd.simulate(veh, cyc, variables=[])
            t_run.append(time.perf_counter() - t0)
        run = statistics.median(t_run)
        for k in (1, 2, 4, 8, 16):
            fd.sensitivity(veh, cyc, names[:k])  # (builds the replay's library for k)
            ts = []
            for _ in range(a.runs):
                t0 = time.perf_counter()
                fd.sensitivity(veh, cyc, names[:k])
                ts.append(time.perf_counter() - t0)
            s = statistics.median(ts)
            print(f"{cyc:<6} {k:>3} {run:>8.3f} {s:>11.3f} {s / run:>6.1f} {2 * k * run:>12.3f}",
                  flush=True)


if __name__ == "__main__":
    main()

"""Slip tyres (default) against rigid tyres (index reduction) on NEDC and UDDS:
hydrogen, road-load energy and run time (medians of 3 runs; never a test).

    python benchmarks/bench_tyres.py
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main():
    import fchv_dae as fd

    print(f"{'tyres':<6} {'cycle':<5} {'H2 [g]':>8} {'H2 corr. [g]':>12} {'road load [MJ]':>15} "
          f"{'slip [kJ]':>10} {'states':>6} {'first run [s]':>14} {'median run [s]':>15}")
    for tyres in ("slip", "rigid"):
        veh = fd.vehicles.paper_fchv(tyres=tyres)
        n_states = len(fd.core.flatten(veh).states)
        first = True
        for name in ("NEDC", "UDDS"):
            cyc = fd.cycles.get(name)
            t0 = time.perf_counter()
            ds = fd.simulate(veh, cyc)
            t_first = time.perf_counter() - t0 if first else float("nan")
            first = False
            ts = []
            for _ in range(3):
                t0 = time.perf_counter()
                fd.simulate(veh, cyc)
                ts.append(time.perf_counter() - t0)
            a = ds.attrs
            slip = sum(v for k, v in a.items() if k.endswith(".e_slip_J"))
            print(f"{tyres:<6} {name:<5} {a['h2_consumed_g']:>8.3f} {a['h2_corrected_g']:>12.3f} "
                  f"{a['energy_load_J'] / 1e6:>15.4f} {slip / 1e3:>10.2f} {n_states:>6} "
                  f"{t_first:>14.2f} {statistics.median(ts):>15.3f}")


if __name__ == "__main__":
    main()

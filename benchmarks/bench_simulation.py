"""Timing of the core and the vehicle (medians of several runs; never a test).

    python benchmarks/bench_simulation.py
"""

from __future__ import annotations

import statistics
import sys
import time

import numpy as np

sys.path.insert(0, "tests/core")


def median_time(fn, n=5):
    ts = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def main():
    import fchv_dae as fd
    from fchv_dae.core import compile_model
    from tests.core.conftest import hysteresis_circuit

    m = compile_model(hysteresis_circuit())
    t = np.linspace(0, 1.0, 101)
    print(f"hysteresis RC, 1 s, 9 events: {median_time(lambda: m.simulate(t)) * 1e3:.1f} ms")
    t2 = np.linspace(0, 1000.0, 1001)
    m2 = compile_model(hysteresis_circuit())
    print("hysteresis RC, 1000 s (~8000 events): "
          f"{median_time(lambda: m2.simulate(t2, params={'c.C': 1.0}), n=3):.2f} s")
    veh = fd.vehicles.paper_fchv()
    cyc = fd.cycles.get("NEDC")
    t0 = time.perf_counter()
    fd.simulate(veh, cyc)
    print(f"NEDC first run (flatten + compile + simulate): {time.perf_counter() - t0:.2f} s")
    med = median_time(lambda: fd.simulate(veh, cyc))
    print(f"NEDC median of 5: {med:.3f} s, real-time factor {cyc.duration / med:.0f}x")


if __name__ == "__main__":
    main()

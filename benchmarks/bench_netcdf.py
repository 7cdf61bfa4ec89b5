"""Size and write time of result files with and without zlib (never a test).

    python benchmarks/bench_netcdf.py
"""

from __future__ import annotations

import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main():
    import fchv_dae as fd
    from fchv_dae.core import save_netcdf

    veh = fd.vehicles.paper_fchv()
    folder = Path(tempfile.mkdtemp())
    for cycle in ("ECE15", "NEDC", "WLTC3b"):
        ds = fd.simulate(veh, cycle)
        for compress in (False, True):
            path = folder / f"{cycle}-{compress}.nc"
            ts = []
            for _ in range(5):
                t0 = time.perf_counter()
                save_netcdf(ds, path, compress=compress)
                ts.append(time.perf_counter() - t0)
            print(f"{cycle:<7} {ds.sizes['time']:>5} samples, zlib {'on ' if compress else 'off'}:"
                  f" {os.path.getsize(path) / 1e6:6.2f} MB, write median of 5 "
                  f"{statistics.median(ts):.3f} s")


if __name__ == "__main__":
    main()

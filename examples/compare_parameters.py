"""A parameter change and a comparison plot: a smaller fuel-cell stack.

    python examples/compare_parameters.py           # NEDC
    python examples/compare_parameters.py ECE15

Simulates the paper's vehicle with 117 cells (its default) and with 100 cells,
prints the hydrogen use and final SOC of both, and overlays them in
compare_parameters.png.
"""

import sys

import fchv_dae as fd

cycle = fd.cycles.get(sys.argv[1] if len(sys.argv) > 1 else "NEDC")
vehicle = fd.vehicles.paper_fchv()  # compiled once; other parameters need no recompilation

runs = {}
for n_cells in (117, 100):
    runs[n_cells] = fd.simulate(vehicle, cycle, params={"stack.n_cells": n_cells})

for n_cells, ds in runs.items():
    print(f"{n_cells} cells: {ds.attrs['h2_g_per_100km']:.1f} g H2/100 km, "
          f"SOC {ds.attrs['soc_initial']:.3f} -> {ds.attrs['soc_final']:.3f}")

fig = fd.plot(list(runs.values()), labels=[f"{n} cells" for n in runs],
              path="compare_parameters.png")
print(f"wrote compare_parameters.png ({len(fig.axes)} panels)")

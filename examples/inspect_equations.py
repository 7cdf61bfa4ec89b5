"""Inspecting the equations of a model: counts, structure, one component in LaTeX,
the equations active in one HCU mode, and the incidence matrix.

    python examples/inspect_equations.py

Writes incidence.png (equations x unknowns in BLT order, algebraic loops boxed).
"""

import fchv_dae as fd

vehicle = fd.vehicles.paper_fchv()
report = fd.inspect(vehicle)
print("counts:", report.counts())
print(report.structure_text())  # square check, DAE index, BLT blocks and loops

battery = fd.inspect(vehicle, component="battery")
print(battery.to_latex(names="path"))  # paste into a paper; Jupyter renders `battery`

cruise = fd.inspect(vehicle, component="hcu", mode="Cruise")  # mode names from the model
print(f"{len(cruise.equations())} HCU equations in Cruise mode")

for block in report.blocks():
    if block["size"] > 1:
        print("algebraic loop:", ", ".join(block["unknowns"]))

report.plot_incidence(path="incidence.png")
print("wrote incidence.png")

"""A small study from Python: design of experiments, response surface, SQP.

    python examples/small_study.py            # NEDC
    python examples/small_study.py ECE15      # quicker

Varies the HCU's accelerator-pedal threshold and the stack's cell number on a
few D-optimal points, fits quadratic response surfaces of hydrogen use and SOC,
minimises hydrogen subject to SOC recovery, confirms the optimum by simulation
and keeps everything in one netCDF archive (small_study.nc). The same study as a
TOML file runs with ``fchv study run``.
"""

import sys

import fchv_dae as fd

cycle = sys.argv[1] if len(sys.argv) > 1 else "NEDC"
study = fd.study.Study.from_text(f"""
[study]
name = "small-study"
vehicle = "paper_fchv"
cycles = ["{cycle}"]

[variables]
"hcu.ap_threshold" = {{ min = 0.2, max = 0.5 }}
"stack.n_cells" = {{ min = 100, max = 130, integer = true }}

[objective]
minimize = "h2_consumed_g"

[[constraints]]
name = "soc-recovery"
expr = "soc_final - soc_initial >= 0"

[design]
method = "d-optimal"
model = "quadratic"
points = 8
seed = 1
levels = 3
""")

archive = fd.study.run_study(study, "small_study.nc", workers=1, restart=True)
print(fd.study.summary_text(archive))

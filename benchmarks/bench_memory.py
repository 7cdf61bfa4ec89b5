"""Memory per output time of a vehicle simulation (never a test).

    python benchmarks/bench_memory.py [step]

Each configuration runs in a fresh process (peak RSS cannot be reset): the
vehicle is compiled and warmed up on ECE15, then NEDC runs at ``step`` (default
0.05 s: 23,601 output times). Reported per output time:

* ``dataset``: ``ds.nbytes`` of the result;
* ``rss peak``: rise of the process's peak resident memory during the run
  (includes CasADi's and the allocator's memory, not only Python objects);
* ``py peak``: tracemalloc's peak of Python allocations during the run (a
  second run of the same configuration; tracemalloc slows it down).

Measured on the project's machine (NEDC, 0.05 s), bytes per output time:

=====================================  ========  ========  =======
                                       dataset   rss peak  py peak
=====================================  ========  ========  =======
before (list of arrays, one map call)  1640      18378     9494
after, all 214 variables               1640      1995      1941
after, ``variables=[speed, p_fc, soc]``  256       732       662
=====================================  ========  ========  =======

Where it went: the record of the solver's values as a list of five small
arrays per output time (~1 KB of object overhead), the parameters repeated at
every output time for the mapped output function (107 numbers), and CasADi's
conversion of that one call's inputs and outputs (~32 bytes per number). The
record is now one preallocated array, the parameters are passed once, and the
outputs are evaluated 256 times at a time (``core.results.OUTPUT_CHUNK``).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, resource, sys, tracemalloc
sys.path.insert(0, {repo!r})
import fchv_dae as fd
veh = fd.vehicles.paper_fchv()
fd.simulate(veh, "ECE15", variables={variables!r})
kw = dict(output_step={step!r}, variables={variables!r})
if {trace!r}:
    tracemalloc.start()
    ds = fd.simulate(veh, "NEDC", **kw)
    peak = tracemalloc.get_traced_memory()[1]
    print(json.dumps({{"n": ds.sizes["time"], "py_peak": peak}}))
else:
    base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    ds = fd.simulate(veh, "NEDC", **kw)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    print(json.dumps({{"n": ds.sizes["time"], "rss": rss - base, "nbytes": ds.nbytes,
                       "nvars": len(ds.data_vars)}}))
"""


def measure(step, variables, trace):
    code = CHILD.format(repo=str(REPO), step=step, variables=variables, trace=trace)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main():
    step = float(sys.argv[1]) if len(sys.argv) > 1 else 0.05
    print(f"NEDC at {step:g} s, bytes per output time")
    print(f"{'variables':<28} {'kept':>5} {'dataset':>8} {'rss peak':>9} {'py peak':>8}")
    for label, variables in (("all", None), ("speed,p_fc,soc (+metrics)", ["speed", "p_fc",
                                                                           "soc"])):
        r = measure(step, variables, False)
        t = measure(step, variables, True)
        n = r["n"]
        print(f"{label:<28} {r['nvars']:>5} {r['nbytes'] / n:>8.0f} {r['rss'] / n:>9.0f} "
              f"{t['py_peak'] / t['n']:>8.0f}")


if __name__ == "__main__":
    main()

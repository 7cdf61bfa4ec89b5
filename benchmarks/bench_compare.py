"""Timing of this checkout against a git revision of it, in one process.

    python benchmarks/bench_compare.py REV [--cycles NEDC,UDDS] [--runs 7]

The machine's load changes from second to second, so timings taken in two
processes minutes apart are not comparable. This script extracts ``REV``'s
package (``git archive``) as ``fchv_dae_ref`` in a temporary directory, imports
both it and the working tree's ``fchv_dae``, and times them alternately on
each cycle (medians of ``--runs`` runs each, after one warm-up run). It also
prints both answers (hydrogen, energy balance, events), so that a speed change
is checked for changing the results. Never a test.
"""

from __future__ import annotations

import argparse
import importlib
import re
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def extract(rev: str, dest: Path) -> None:
    """``rev``'s fchv_dae package under ``dest/fchv_dae_ref`` (absolute imports renamed)."""
    tar = dest / "ref.tar"
    with open(tar, "wb") as fh:
        subprocess.run(["git", "-C", str(ROOT), "archive", rev, "fchv_dae"], stdout=fh,
                       check=True)
    with tarfile.open(tar) as tf:
        tf.extractall(dest, filter="data")
    (dest / "fchv_dae").rename(dest / "fchv_dae_ref")
    pat = re.compile(r"\b(from|import) fchv_dae\b")
    for py in (dest / "fchv_dae_ref").rglob("*.py"):
        text = py.read_text()
        new = pat.sub(r"\1 fchv_dae_ref", text)
        if new != text:
            py.write_text(new)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rev", help="git revision to compare with (e.g. HEAD, main, a commit)")
    ap.add_argument("--cycles", default="NEDC,UDDS,HWFET,WLTC3b")
    ap.add_argument("--runs", type=int, default=7)
    a = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    with tempfile.TemporaryDirectory() as tmp:
        extract(a.rev, Path(tmp))
        sys.path.insert(0, tmp)
        new = importlib.import_module("fchv_dae")
        ref = importlib.import_module("fchv_dae_ref")
        print(f"new: {Path(new.__file__).parent}\nref: {a.rev}")
        peers = {"ref": (ref, ref.vehicles.paper_fchv()), "new": (new, new.vehicles.paper_fchv())}
        for name in a.cycles.split(","):
            times = {k: [] for k in peers}
            answers = {}
            for k, (fd, veh) in peers.items():  # warm-up (compilation) and the answers
                ds = fd.simulate(veh, fd.cycles.get(name))
                answers[k] = ds.attrs
            for _ in range(a.runs):
                for k, (fd, veh) in peers.items():
                    cyc = fd.cycles.get(name)
                    t0 = time.perf_counter()
                    fd.simulate(veh, cyc)
                    times[k].append(time.perf_counter() - t0)
            med = {k: statistics.median(v) for k, v in times.items()}
            h_ref, h_new = answers["ref"]["h2_consumed_g"], answers["new"]["h2_consumed_g"]
            print(f"{name:7s} median of {a.runs}: ref {med['ref']:.3f} s, new {med['new']:.3f} s"
                  f" (new/ref {med['new'] / med['ref']:.2f})")
            print(f"        H2 ref {h_ref:.6f} g, new {h_new:.6f} g (rel. diff "
                  f"{abs(h_new - h_ref) / abs(h_ref):.1e}); energy balance ref "
                  f"{answers['ref']['energy_balance_error']:.1e}, new "
                  f"{answers['new']['energy_balance_error']:.1e}; events ref "
                  f"{answers['ref']['n_events']}, new {answers['new']['n_events']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

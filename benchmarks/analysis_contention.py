"""Benchmark (issue 17): how much the analysis process beside the MD slows LAMMPS itself.

The default ``expand`` in a fresh process each, alternating: with the analysis beside the MD
(the default) and after it (``concurrent_analysis=False``: LAMMPS alone on the machine while it
runs); printed per run, LAMMPS's own Pair time summed over the run's ``log.lammps``.

Usage::

    python benchmarks/analysis_contention.py [--rounds 2] [--side 64]
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = r"""
import sys
from pyspam.analysis_worker import start_early
concurrent = sys.argv[1] == "beside"
if concurrent:
    start_early()
from pyspam.runs import expand
from pyspam.scenes import FreeExpansion
expand(FreeExpansion(side=int(sys.argv[3])), sys.argv[2], force=True,
       concurrent_analysis=concurrent)
"""
PAIR = re.compile(r"^Pair\s*\|\s*[0-9.eE+-]+\s*\|\s*([0-9.eE+-]+)", re.M)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--rounds", type=int, default=2)
    p.add_argument("--side", type=int, default=64)
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="pyspam-contention-") as tmp:
        for r in range(args.rounds):
            for mode in ("beside", "after"):
                out = Path(tmp) / mode
                subprocess.run([sys.executable, "-c", CHILD, mode, str(out), str(args.side)],
                               check=True, capture_output=True)
                pair = sum(float(t) for t in PAIR.findall((out / "log.lammps").read_text()))
                print(f"round {r + 1}: analysis {mode} the MD: LAMMPS Pair {pair:.3f} s",
                      flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

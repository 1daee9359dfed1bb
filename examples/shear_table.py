"""The shear viscosity of the Lucy fluid from Python: a small Table I (paper Sec. IV).

Each rate is an isoenergetic SLLOD run (Lees-Edwards images, a LAMMPS triclinic box deformed at
constant rate, the total energy held by a Gaussian multiplier); eta = -Pxy/eps is averaged over
its second half with a block error. ``pyspam.shear_table`` prints each run's report and the table
beside the paper's values and stores it (table1.csv, table1.md); the rows come back as dicts.
These runs are far shorter and smaller than the paper's (N = 1024, up to 30000 time units), so
eta differs from Table I by many of its own errors: the example shows the API, not the physics.

    python examples/shear_table.py           # N = 256, three of Table I's rates, under a minute
    python examples/shear_table.py --quick   # N = 64, two rates, a few seconds
"""

from __future__ import annotations

import argparse
import math
import tempfile

import pyspam


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="N = 64, two rates, 20 time units")
    p.add_argument("--out", default=None, help="directory (default: a temporary one)")
    args = p.parse_args(argv)
    out = args.out or tempfile.mkdtemp(prefix="pyspam-shear-")

    if args.quick:
        base, rates, time = pyspam.Shear(side=8, dt=0.01, t_melt=5.0), [0.1, 0.05], 20.0
    else:
        base, rates, time = pyspam.Shear(side=16, dt=0.005, t_melt=10.0), [0.1, 0.05, 0.02], 100.0
    rows, root = pyspam.shear_table(rates, times=time, out=f"{out}/table", force=True, base=base,
                                    echo=print)
    print(f"{'eps':>5} {'eta':>7} {'+-':>6} {'Table I':>8} {'kT':>7}")
    for r in rows:
        paper = r.get("paper_eta", math.nan)  # NaN for a rate Table I does not have
        print(f"{r['eps']:5g} {r['eta']:7.3f} {r['eta_error']:6.3f} {paper:8.3f} {r['kT']:7.4f}")
    return {"rows": rows, "root": root}


if __name__ == "__main__":
    main()

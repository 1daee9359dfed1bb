"""The confined free expansion from Python: run it, open the run, print its entropies.

Hoover and Posch's Fig. 3 in a few lines of the public API: an L x L block of Lucy particles
(h = 6) in a periodic 2L x 2L box, run by LAMMPS to t = 2 tau, analysed by pyspam.SPAMAnalysis.
The Lagrangian entropy S_lag climbs as the gas fills four times its area (by 1.12 at N = 1024
and 1.01 at N = 256 here, short of the continuum's ln 4 = 1.386 at these small N) while the
energy stays put.

    python examples/free_expansion.py               # N = 1024, a few seconds
    python examples/free_expansion.py --quick       # N = 256, about a second
"""

from __future__ import annotations

import argparse
import math
import tempfile

import pyspam


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="N = 256 instead of 1024")
    p.add_argument("--out", default=None, help="run directory (default: a temporary one)")
    args = p.parse_args(argv)
    out = args.out or tempfile.mkdtemp(prefix="pyspam-example-")

    scene = pyspam.FreeExpansion(side=16 if args.quick else 32, h=6.0, t_end=2.0, frames=21)
    report = pyspam.expand(scene, f"{out}/run", force=True)
    run = pyspam.open_run(report.run_dir)

    t, s_lag, s_lab = run["t_over_tau"], run["S_lag"], run["S_lab"]
    print(f"N = {run.n}, h = {scene.h:g}, tau = {scene.tau:g}, {run.attrs['method']}")
    print(f"{'t/tau':>6} {'S_lab':>9} {'S_lag':>9}")
    for k in range(0, len(t), 4):
        print(f"{t[k]:6.2f} {s_lab[k]:9.4f} {s_lag[k]:9.4f}")
    rise = float(s_lag[-1] - s_lag[0])
    print(f"S_lag rose by {rise:.3f} (ln 4 = {math.log(4):.3f}); "
          f"largest energy error {run.attrs['energy_error_max']:.1e}")
    print(f"figures: {', '.join(str(p) for p in run.figures.values())}")
    return {"run_dir": run.path, "rise": rise, "energy_error_max": run.attrs["energy_error_max"],
            "frames": len(t)}


if __name__ == "__main__":
    main()

"""A new scene from Python: the slab against its exact solution (Ritter's dam break).

A layer L thick along x, at rest, in a box 2L long: both faces are centred rarefactions into
vacuum, rho = rho0 (2 - xi)^2 / 9 and u = (2/3)(c0 + s/t) for the paper's gas (README,
``--scene slab``; ``pyspam/exact.py``), exact until the fans' heads meet. Per frame the run's
series hold ``rho_error`` (mean over particles of |rho_i - rho_exact(x_i)| / rho0) and ``u_error``;
a rarefaction makes no entropy, so S_lag stays near its start while S_lab rises.

    python examples/exact_slab.py            # L = 64
    python examples/exact_slab.py --quick    # L = 32

Either takes 6-7 s on the project's slower 2-core machines (2026-12-21, ``/usr/bin/time``), most
of it importing MDAnalysis, numba and matplotlib in the analysis process; the MD under a second.
"""

from __future__ import annotations

import argparse
import tempfile

import pyspam


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="L = 32 instead of 64")
    p.add_argument("--out", default=None, help="run directory (default: a temporary one)")
    args = p.parse_args(argv)
    out = args.out or tempfile.mkdtemp(prefix="pyspam-slab-")

    scene = pyspam.FreeExpansion(shape="slab", side=32 if args.quick else 64, h=6.0, frames=11)
    run = pyspam.open_run(pyspam.expand(scene, f"{out}/slab", force=True).run_dir)

    print(f"slab: N = {run.n}, L = {scene.side}, width {run.attrs['width']}, h = {scene.h:g}, "
          f"to t = {run['time'][-1]:g}")
    print(f"{'t':>6} {'rho_error':>10} {'u_error':>9} {'S_lab':>9} {'S_lag':>9}")
    for k in range(len(run["time"])):
        print(f"{run['time'][k]:6.2f} {run['rho_error'][k]:10.4f} {run['u_error'][k]:9.4f} "
              f"{run['S_lab'][k]:9.4f} {run['S_lag'][k]:9.4f}")
    drift = float(abs(run["S_lag"][-1] - run["S_lag"][0]))
    print(f"last frame: rho_error {run['rho_error'][-1]:.4f}; S_lag moved {drift:.4f} while S_lab "
          f"rose {run['S_lab'][-1] - run['S_lab'][0]:.4f}")
    return {"rho_error": float(run["rho_error"][-1]), "S_lag_drift": drift,
            "S_lab_rise": float(run["S_lab"][-1] - run["S_lab"][0]), "run_dir": run.path}


if __name__ == "__main__":
    main()

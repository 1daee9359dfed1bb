"""Make the reference data beside the tests (run from the repository root; real LAMMPS).

    python tests/data/make_reference.py

* ``lepton_forces.npz``: a disordered 2D state (N = 120 in a 16 x 16 periodic box, seed 7, at
  rho = 0.47: positions uniform, so close pairs occur) and LAMMPS's forces, potential energy and
  virial pressure on it with ``pair_style lepton`` (the exact Lucy potential phi = m D^2 w, h = 6).
* ``expand_side8.lammpstrj`` and ``expand_side8_series.npz``: ``pyspam expand --side 8 --t-end 0.5
  --frames 6`` (LAMMPS, table, seed 1): its full-precision dump and the series pyspam wrote.

The tests compare the numpy engine and the analysis against these without running LAMMPS; a
test that does run LAMMPS checks that the data still come out of it.
"""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

from pyspam.kernels import Lucy
from pyspam.lammps_engine import lammps_forces
from pyspam.results import read_results
from pyspam.runs import expand
from pyspam.scenes import FreeExpansion
from pyspam.pair_spec import LeptonSpec

HERE = Path(__file__).resolve().parent
BOX = 16.0
N = 120
SEED = 7


def disordered_state():
    return np.random.default_rng(SEED).uniform(0.0, BOX, (N, 2))


def main() -> int:
    work = Path(tempfile.mkdtemp(prefix="pyspam-ref-"))
    x = disordered_state()
    f, pe, press = lammps_forces(work / "forces", x, np.zeros(2), np.full(2, BOX),
                                 LeptonSpec(Lucy(6.0)))
    np.savez(HERE / "lepton_forces.npz", x=x, box=np.full(2, BOX), f=f, pe=pe, press=press, h=6.0)
    scene = FreeExpansion(side=8, t_end=0.5, frames=6)
    rep = expand(scene, work / "expand")
    shutil.copy(rep.run_dir / "trajectory.lammpstrj", HERE / "expand_side8.lammpstrj")
    _, series = read_results(rep.run_dir / "results.h5")
    np.savez(HERE / "expand_side8_series.npz", **{k: np.asarray(v) for k, v in series.items()},
             dt=scene.dt, tau=scene.tau, grid=scene.grid)
    shutil.rmtree(work)
    return 0


if __name__ == "__main__":
    sys.exit(main())

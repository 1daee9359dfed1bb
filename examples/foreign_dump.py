"""SPAMAnalysis on anyone's data: a LAMMPS run pyspam did not set up, analysed from its dump.

The input below is written by hand, as a LAMMPS user would: a block of particles made by
``lattice`` and ``create_atoms`` (not pyspam's lattice), random velocities from LAMMPS's own
``velocity create``, Lucy's pair potential typed into ``pair_style lepton`` (phi = m D^2 w(r),
paper Sec. II), and a dump whose columns are in another order, with an extra one, at LAMMPS's
default 6-digit precision and not sorted by id. pyspam knows nothing of that run: the
kernel, its range h and the equation of state are given to :class:`pyspam.SPAMAnalysis`
explicitly, and the trajectory is read by MDAnalysis's own LAMMPS reader. The same frames are
then written in another format MDAnalysis reads (H5MD) and analysed again. Both give the same
S_lag as the command line's ``pyspam analyze`` of the dump (``tests/test_examples.py`` checks it).

    python examples/foreign_dump.py --out runs/foreign            # N = 1089, a few seconds
    python examples/foreign_dump.py --quick --out runs/foreign    # N = 289, about a second
    pyspam analyze runs/foreign/gas.lammpstrj --out runs/foreign/cli.h5   # the same S_lag
"""

from __future__ import annotations

import argparse
import tempfile
import warnings
from pathlib import Path

import numpy as np

H = 6.0      # Lucy's range, in lattice spacings
DT = 0.05    # time step, reduced units m/(D rho0)

INPUT = """\
units           lj
dimension       2
boundary        p p p
atom_style      atomic
lattice         sq 1.0
region          box block -{L} {L} -{L} {L} -0.5 0.5
create_box      1 box
region          gas block -{half} {half} -{half} {half} -0.5 0.5
create_atoms    1 region gas
mass            1 1.0
velocity        all create 0.02 4928 dist gaussian mom yes loop geom
pair_style      lepton {h}
pair_coeff      1 1 "{amplitude}*(1+3*r/{h})*(1-r/{h})^3"
neighbor        1.0 bin
fix             move all nve
fix             flat all enforce2d
timestep        {dt}
dump            gas all custom {every} {dump} id type vx vy vz x y z
run             {steps}
"""


def run_lammps(directory: Path, side: int, steps: int, every: int) -> Path:
    """Run the hand-written input with LAMMPS's Python module; return the dump's path."""
    from pyspam import Lucy
    from pyspam.lammps_session import load_lammps

    lammps = load_lammps()  # the lammps class, with the MPI library of the mpich wheel loaded

    dump = directory / "gas.lammpstrj"
    text = INPUT.format(L=side, half=(side - 1) / 2, h=H, amplitude=Lucy(H).w0, dt=DT,
                        every=every, dump=dump, steps=steps)
    (directory / "in.gas").write_text(text)
    lmp = lammps(cmdargs=["-log", str(directory / "log.lammps"), "-screen", "none"])
    try:
        lmp.commands_string(text)
    finally:
        lmp.close()
    return dump


def analyse(universe, tau: float):
    """S_lab, S_lag, S_grid of every frame of ``universe``, the paper's gas given explicitly."""
    import pyspam

    kernel = pyspam.Lucy(h=H, dim=2)
    gas = pyspam.make_eos("ideal", dim=2)  # P = (D^2/2m) rho^2, m = D = 1
    ana = pyspam.SPAMAnalysis(universe.atoms, kernel, m=1.0, eos=gas, grid_spacing=1.0, tau=tau)
    return ana.run().results


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="a 17 x 17 block instead of 33 x 33")
    p.add_argument("--out", default=None, help="directory (default: a temporary one)")
    args = p.parse_args(argv)
    out = Path(args.out or tempfile.mkdtemp(prefix="pyspam-foreign-"))
    out.mkdir(parents=True, exist_ok=True)

    side = 17 if args.quick else 33            # atoms per row of the block; box 2 side wide
    tau = 2.0 * side                            # sound-traversal time 2L / c0, c0 = 1
    steps = int(round(2 * tau / DT))            # to t = 2 tau
    dump = run_lammps(out, side, steps, every=steps // 20)

    import MDAnalysis as mda

    with warnings.catch_warnings():  # a LAMMPS dump carries no masses: MDAnalysis guesses 1
        warnings.simplefilter("ignore", UserWarning)
        u = mda.Universe(str(dump), format="LAMMPSDUMP", dt=DT)
    from_dump = analyse(u, tau)

    h5md = out / "gas.h5md"                     # the same frames in another format
    # reduced units, never converted: the file says it has none
    with mda.Writer(str(h5md), n_atoms=u.atoms.n_atoms, velocities=True,
                    convert_units=False) as w:
        for _ in u.trajectory:
            w.write(u.atoms)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        u2 = mda.Universe(str(dump), str(h5md), topology_format="LAMMPSDUMP",
                          convert_units=False)
    from_h5md = analyse(u2, tau)

    print(f"LAMMPS run of in.gas: N = {u.atoms.n_atoms}, box {u.dimensions[0]:g} x "
          f"{u.dimensions[1]:g}, {u.trajectory.n_frames} frames, h = {H:g}")
    print(f"{'t/tau':>6} {'S_lab':>9} {'S_lag':>9} {'S_grid':>9} {'S_lag (H5MD)':>13}")
    for k in range(0, len(from_dump.S_lag), 4):
        print(f"{from_dump.t_over_tau[k]:6.2f} {from_dump.S_lab[k]:9.4f} {from_dump.S_lag[k]:9.4f}"
              f" {from_dump.S_grid[k]:9.4f} {from_h5md.S_lag[k]:13.4f}")
    diff = float(np.max(np.abs(from_dump.S_lag - from_h5md.S_lag)))
    print(f"S_lag rose by {from_dump.S_lag[-1] - from_dump.S_lag[0]:.3f}; dump and H5MD differ by "
          f"at most {diff:.1e}")
    print(f"compare: pyspam analyze {dump} --h {H:g} --dt {DT:g} --out {out / 'cli.h5'}")
    return {"dump": dump, "h5md": h5md, "S_lag": np.asarray(from_dump.S_lag),
            "S_lag_h5md": np.asarray(from_h5md.S_lag), "n": u.atoms.n_atoms, "tau": tau}


if __name__ == "__main__":
    main()

"""Cross-validation of LAMMPS against the numpy SPAM engine, and the numpy engine in the pipeline."""

import csv
from typing import NamedTuple

import numpy as np
import pytest

from helpers import run_cli
from pyspam.results import read_results
from pyspam.runs import expand
from pyspam.scenes import FreeExpansion
from pyspam.validate import lyapunov_fit, validate


class Row(NamedTuple):
    """A check as ``validation.csv`` holds it (the figure to the 6 digits written there)."""

    name: str
    figure: float
    bound: float | None
    passed: bool | None


@pytest.fixture(scope="module")
def validation(tmp_path_factory):
    """``pyspam validate --side 16`` as a user runs it, in a process of its own, once: its
    checks read back from the table it wrote, its run directory, and the process."""
    run_dir = tmp_path_factory.mktemp("val") / "v"
    p = run_cli("validate", "--side", 16, "--out", run_dir)
    with open(run_dir / "validation.csv", newline="") as fh:
        checks = [Row(r["check"], float(r["figure"]), float(r["bound"]) if r["bound"] else None,
                      {"PASS": True, "FAIL": False}.get(r["status"]))
                  for r in csv.DictReader(fh)]
    return checks, run_dir, p


#: each check's figure against a bound stated here, not read from pyspam's own pass flags (which
#: could be loosened without a test failing); measured figures at side 16 in the comments
PINNED = {
    # table force error about 1e-4 of the largest force (0.1): 1.1e-7 (lattice), 3.1e-6 (disordered)
    "forces, lattice: numpy vs LAMMPS table": ("<", 1e-5),
    "forces, disordered: numpy vs LAMMPS table": ("<", 1e-5),
    # SPAM form against the exact pair potential: round-off (5e-16, 1.8e-15)
    "forces, lattice: numpy vs LAMMPS lepton": ("<", 1e-13),
    "forces, disordered: numpy vs LAMMPS lepton": ("<", 1e-13),
    "trajectories: separation after the first sample": ("<", 1e-12),  # 1.1e-14
    "trajectories: exponential growth (chaos) fit, r": (">", 0.95),  # 0.997
    "largest Lyapunov exponent estimate": ("in", (0.03, 0.2)),  # 0.075 (NOTES: about 0.08)
    "expansion: total energy, LAMMPS vs numpy": ("<", 1e-6),  # 4.4e-9
    "expansion: S_lab, LAMMPS vs numpy": ("<", 1e-5),  # 3.0e-7
    "expansion: S_lag, LAMMPS vs numpy": ("<", 1e-5),  # 1.9e-7
    "expansion: S_grid, LAMMPS vs numpy": ("<", 1e-5),  # 1.0e-7
    "expansion: S_gibbs, LAMMPS vs numpy": ("<", 1e-5),  # 1.4e-7
    "convergence order, numpy rk4 (cluster, pairs inside h)": ("in", (3.8, 4.2)),  # 3.98
    "convergence order, numpy verlet (cluster, pairs inside h)": ("in", (1.9, 2.1)),  # 2.00
    # pairs crossing h, where the third derivative of w jumps: RK4 drops to order 3 (NOTES): 3.07
    "convergence order, numpy rk4 (free expansion)": ("in", (2.8, 4.2)),
    "convergence order, LAMMPS verlet (lepton, free expansion)": ("in", (1.9, 2.1)),  # 2.00
    "time reversal, LAMMPS verlet (100 steps)": ("<", 1e-12),  # 3.6e-15
    "time reversal, numpy verlet (100 steps)": ("<", 1e-12),  # 1.1e-14
}


def test_every_check_passes(validation):
    checks, run_dir, p = validation
    assert p.returncode == 0, p.stdout + p.stderr
    assert "PASS" in p.stdout and "FAIL" not in p.stdout
    assert f"{len(checks)} of {len(checks)} checks passed or informed, 0 failed" in p.stdout
    failed = [(c.name, c.figure, c.bound) for c in checks if c.passed is False]
    assert not failed
    by_name = {c.name: c.figure for c in checks}
    assert set(by_name) == set(PINNED)
    for name, (op, bound) in PINNED.items():
        fig = by_name[name]
        ok = {"<": lambda: fig < bound, ">": lambda: fig > bound,
              "in": lambda: bound[0] < fig < bound[1]}[op]()
        assert ok, (name, fig, op, bound)
    names = " ".join(c.name for c in checks)
    for what in ("numpy vs LAMMPS table", "numpy vs LAMMPS lepton", "trajectories",
                 "expansion: S_lag", "convergence order, numpy rk4", "time reversal, LAMMPS"):
        assert what in names
    for f in ("validation.csv", "separation.csv", "separation.png"):
        assert (run_dir / f).stat().st_size > 0


#: the same checks for another gas and in 3D (LAMMPS as EAM), pinned; measured in the comments
PINNED_EAM = {
    # EAM table force error about 6e-8 (2D) / 8e-8 (3D) of the largest force
    "forces, lattice: numpy vs LAMMPS eam": ("<", 1e-6),  # 1.3e-9 (2D 1.4), 5.4e-11 (3D)
    "forces, disordered: numpy vs LAMMPS eam": ("<", 1e-6),  # 1.0e-7, 1.3e-7
    "trajectories: separation after the first sample": ("<", 1e-6),  # 3.4e-10, 4.4e-10
    "expansion: total energy, LAMMPS vs numpy": ("<", 1e-6),  # 2.8e-9, 6.9e-11
    "time reversal, LAMMPS verlet (100 steps)": ("<", 1e-12),  # 9.8e-15, 8.9e-15
    "time reversal, numpy verlet (100 steps)": ("<", 1e-12),  # 7.1e-15, 8.9e-15
}


@pytest.mark.parametrize("kw, extra", [
    ({"eos_name": "polytrope", "gamma": 1.4},  # energies (no entropy): 3.3e-7, 8.7e-7 per particle
     {"expansion: E_internal/N, LAMMPS vs numpy": ("<", 1e-4),
      "expansion: K_comoving/N, LAMMPS vs numpy": ("<", 1e-4)}),
    pytest.param({"dim": 3},  # the 3D ideal gas's entropies: 1.3e-8, 3.2e-8, 6.9e-9
                 {"expansion: S_lab, LAMMPS vs numpy": ("<", 1e-5),
                  "expansion: S_lag, LAMMPS vs numpy": ("<", 1e-5),
                  "expansion: S_gibbs, LAMMPS vs numpy": ("<", 1e-5)}, marks=pytest.mark.slow),
])
def test_validate_eam_and_3d(tmp_path, kw, extra):
    """pyspam validate --eos polytrope --gamma 1.4 (and, slow, --dim 3): LAMMPS's EAM against
    the numpy SPAM sums, every figure against a bound pinned here."""
    checks, _ = validate(None, tmp_path / "v", progress=lambda m: None, **kw)
    assert not [(c.name, c.figure) for c in checks if c.passed is False]
    by_name = {c.name: c.figure for c in checks}
    pinned = {**PINNED_EAM, **extra}
    assert set(pinned) <= set(by_name)
    for name, (_, bound) in pinned.items():
        assert by_name[name] < bound, (name, by_name[name], bound)


def test_isomorphism_to_round_off(validation):
    """The SPAM form (numpy) and the pair potential (LAMMPS lepton) give the same forces."""
    checks, _, _ = validation
    lep = [c for c in checks if "lepton" in c.name and c.name.startswith("forces")]
    assert len(lep) == 2 and all(c.figure < 1e-13 for c in lep)


def test_separation_grows_from_round_off(validation):
    _, run_dir, _ = validation
    t, sep = np.loadtxt(run_dir / "separation.csv", delimiter=",", skiprows=1).T
    assert sep[0] == 0.0 and 0 < sep[1] < 1e-12
    assert sep[-1] > 100 * sep[1]  # chaos amplifies the round-off difference


def test_lyapunov_fit_recovers_a_known_rate():
    t = np.linspace(0, 30, 61)
    rate, r, n = lyapunov_fit(t, 1e-14 * np.exp(0.7 * t))
    assert rate == pytest.approx(0.7, rel=1e-9) and r == pytest.approx(1.0) and n > 10


@pytest.mark.parametrize("integrator", ["verlet", "rk4"])
def test_numpy_engine_expansion_shows_the_paper_picture(tmp_path, integrator):
    """The numpy engine's run directory has the same layout and the Sec. IV picture."""
    scene = FreeExpansion(side=24, frames=33)
    rep = expand(scene, tmp_path / "run", engine="numpy", integrator=integrator)
    attrs, s = read_results(rep.results_file)
    assert attrs["engine"] == "numpy" and attrs["integrator"] == integrator
    assert attrs["method"] == f"numpy-{integrator}"
    t = s["t_over_tau"]
    rise = s["S_lag"][t >= 1.5].mean() - s["S_lag"][0]
    early = np.searchsorted(t, 0.125)
    assert 0.5 < rise < np.log(4)
    assert s["S_lag"][early] - s["S_lag"][0] < 0.1 * rise
    assert s["S_lab"][early] - s["S_lab"][0] > 0.3 * (s["S_lab"][-1] - s["S_lab"][0])
    bound = 1e-5 if integrator == "verlet" else 1e-8
    assert np.max(np.abs(s["E_total_md"] / s["E_total_md"][0] - 1)) < bound
    assert (rep.run_dir / "trajectory.lammpstrj").exists() and not (rep.run_dir / "in.lammps").exists()


def test_cli_engine_errors(tmp_path):
    for args, needle in [(["--engine", "gromacs"], "--engine must be one of lammps, numpy"),
                         (["--integrator", "rk4"], "--integrator must be one the lammps engine offers"),
                         (["--engine", "numpy", "--integrator", "euler"],
                          "--integrator must be one the numpy engine offers: verlet, rk4"),
                         (["--checkpoint-every", "0"],
                          "--checkpoint-every must be an integer >= 1")]:
        p = run_cli("expand", "--side", 8, *args, "--out", tmp_path / "x")
        assert p.returncode == 2 and needle in p.stderr
        assert len(p.stderr.strip().splitlines()) == 1 and not (tmp_path / "x").exists()
    p = run_cli("validate", "--side", 3, "--out", tmp_path / "w")
    assert p.returncode == 2 and "--side must be larger than h" in p.stderr

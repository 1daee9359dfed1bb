"""Cross-checks against reference data stored beside the tests (tests/data, made by
tests/data/make_reference.py with real LAMMPS): the numpy engine and the analysis are checked
without running LAMMPS, and one test checks that LAMMPS still gives the data."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pyspam.analysis import analyze_universe, open_dump
from pyspam.eos import IsomorphicIdealGas
from pyspam.kernels import Lucy
from pyspam.spam import density, spam_accelerations

DATA = Path(__file__).resolve().parent / "data"


@pytest.fixture(scope="module")
def forces():
    with np.load(DATA / "lepton_forces.npz") as z:
        return {k: z[k] for k in z.files}


def test_numpy_forces_equal_stored_lepton_forces(forces):
    """A disordered state (N = 120, box 16, uniform positions: close pairs included): the numpy
    engine's SPAM accelerations (densities first, then P/rho^2) equal LAMMPS's exact-Lucy pair
    forces to round-off (1.1e-16 against forces up to 0.096, measured), and the pair energy
    sum_i e_i - N w(0)/2 equals LAMMPS's PE."""
    k = Lucy(float(forces["h"]))
    a, rho = spam_accelerations(forces["x"], forces["box"], k, IsomorphicIdealGas())
    scale = np.abs(forces["f"]).max()
    assert np.abs(a - forces["f"]).max() < 1e-12 * scale
    pe = 0.5 * float(np.sum(rho)) - 0.5 * len(rho) * k.w0
    assert pe == pytest.approx(float(forces["pe"]), rel=1e-12)
    np.testing.assert_array_equal(rho, density(forces["x"], forces["box"], k))


def test_analysis_reproduces_the_stored_series():
    """The analysis of the stored dump (MDAnalysis, float32 frames) gives the series pyspam stored
    when it made the run (bit for bit on the machine that made it; 1e-12 allows another CPU's
    compiled sums to differ at round-off): an analysis regression that needs no MD."""
    with np.load(DATA / "expand_side8_series.npz") as z:
        ref = {k: z[k] for k in z.files}
    u = open_dump(DATA / "expand_side8.lammpstrj", dt=float(ref["dt"]))
    res = analyze_universe(u, Lucy(6.0), 1.0, None, float(ref["grid"]), float(ref["tau"]))
    for key in ("S_lab", "S_lag", "S_grid", "S_gibbs", "E_total", "K_comoving", "step"):
        np.testing.assert_allclose(res[key], ref[key], rtol=1e-12, atol=1e-12, err_msg=key)
    assert ref["S_lag"][-1] > ref["S_lag"][0]  # the entropy rose (a run, not a constant)


def test_lammps_still_gives_the_stored_forces(forces, tmp_path):
    """The same state through LAMMPS now (pair_style lepton): the stored forces to 1e-12, so the
    stored data stay a valid stand-in for a live LAMMPS."""
    from pyspam.lammps_engine import lammps_forces
    from pyspam.pair_spec import LeptonSpec

    f, pe, _ = lammps_forces(tmp_path, forces["x"], np.zeros(2), forces["box"],
                             LeptonSpec(Lucy(float(forces["h"]))))
    assert np.abs(f - forces["f"]).max() < 1e-12 * np.abs(forces["f"]).max()
    assert pe == pytest.approx(float(forces["pe"]), rel=1e-12)

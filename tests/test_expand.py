"""The whole pipeline: ``pyspam expand`` and ``pyspam analyze`` as a user runs them."""

import math

import h5py
import numpy as np
import pytest

from helpers import run_cli, run_here, run_main
from pyspam.analysis import SERIES
from pyspam.results import read_results


def test_free_expansion_shows_the_paper_picture(small_expansion):
    """Paper Sec. IV on N = 1024: S_lab rises at once, during the nearly isentropic rarefaction;
    S_lag stays put until the fans meet (about tau/5) and then rises; most of the rise is done
    within one sound-traversal time; pairs per particle fall to about 15."""
    _, report = small_expansion
    s = report.series
    t = s["t_over_tau"]
    final = t >= 1.5
    rise_lab = s["S_lab"][final].mean() - s["S_lab"][0]
    rise_lag = s["S_lag"][final].mean() - s["S_lag"][0]
    early = np.searchsorted(t, 0.15)
    assert 0.5 < rise_lag < math.log(4)
    assert s["S_lab"][early] - s["S_lab"][0] > 0.4 * rise_lab
    assert s["S_lag"][early] - s["S_lag"][0] < 0.1 * rise_lag
    assert s["S_lag"][np.searchsorted(t, 0.5)] - s["S_lag"][0] > 0.8 * rise_lag
    assert np.all(np.abs(s["S_lag"][t >= 1.0] - s["S_lag"][0] - rise_lag) < 0.15 * rise_lag)
    assert 12 < s["pairs_per_particle"][-1] < 16 < 40 < s["pairs_per_particle"][0]
    assert np.max(np.abs(s["energy_error"])) < 1e-5


def test_results_file_layout(small_expansion):
    scene, report = small_expansion
    attrs, series = read_results(report.results_file)
    assert set(SERIES) <= set(series)
    assert all(series[k].shape == (41,) for k in SERIES)
    assert series["E_total"][0] == pytest.approx(scene.n / 2, rel=2e-6)
    for key in ("side", "N", "h", "dt", "tau", "seed", "frames", "table_force_error",
                "table_energy_error", "wall_md", "wall_analysis", "wall_total", "version_lammps",
                "version_mdanalysis", "version_numpy", "version_h5py", "version_pyspam",
                "command_line", "units", "engine"):
        assert key in attrs, key
    assert attrs["N"] == 1024 and attrs["tau"] == 64.0 and attrs["engine"] == "lammps"
    from importlib.metadata import version  # the analysis process's modules: the installed ones

    for key, package in (("version_mdanalysis", "MDAnalysis"), ("version_scipy", "scipy"),
                         ("version_h5py", "h5py")):
        assert attrs[key] == report.attrs[key] == version(package), key
    with h5py.File(report.results_file) as f:
        assert f["series/S_lag"].attrs["units"] == "k per particle"
    for name in ("in.lammps", "log.lammps", "trajectory.lammpstrj", "results.h5", "entropy.png"):
        assert (report.run_dir / name).stat().st_size > 0


def test_cli_expand_and_analyze(tmp_path):
    out = tmp_path / "run"
    p = run_cli("expand", "--side", 12, "--t-end", 0.5, "--frames", 3, "--out", out, "--quiet")
    assert p.returncode == 0, p.stderr
    assert "t/tau" in p.stdout and "energy error" in p.stdout and "MD " in p.stdout
    attrs, series = read_results(out / "results.h5")
    assert attrs["command_line"].startswith("pyspam expand --side 12")
    # the same dump through `pyspam analyze` gives the same series
    p = run_cli("analyze", out / "trajectory.lammpstrj", "--out", tmp_path / "again.h5", "--quiet")
    assert p.returncode == 0, p.stderr
    _, again = read_results(tmp_path / "again.h5")
    for key in SERIES:
        np.testing.assert_allclose(again[key], series[key], rtol=1e-12, err_msg=key)


@pytest.mark.parametrize("engine, integrator, bound", [("lammps", "verlet", 1e-12),
                                                        ("numpy", "verlet", 1e-12),
                                                        ("numpy", "rk4", 1e-6)])
def test_reversal_check_reported(tmp_path, engine, integrator, bound):
    """--reversal K: the paper's accuracy check, stored and printed beside the energy error.
    Verlet returns to round-off; RK4's error is its truncation error (small but not round-off)."""
    p = run_here("expand", "--side", 10, "--t-end", 0.2, "--frames", 2, "--engine", engine,
                 "--integrator", integrator, "--reversal", 100, "--out", tmp_path / "r", "--quiet")
    assert p.returncode == 0, p.stderr
    attrs, _ = read_results(tmp_path / "r" / "results.h5")
    assert attrs["reversal_steps"] == 100 and 0 <= attrs["reversal_error"] < bound
    if integrator == "rk4":
        assert attrs["reversal_error"] > 1e-12
    assert "reversal" in p.stdout.splitlines()[-1]


def test_default_and_relative_run_directories(tmp_path):
    """Without --out, a new runs/expand-L<side>-NNN under the working directory; never reused."""
    for k in (1, 2):
        p = run_here("expand", "--side", 8, "--t-end", 0.1, "--frames", 2, "--quiet", cwd=tmp_path)
        assert p.returncode == 0, p.stderr
        assert (tmp_path / "runs" / f"expand-L8-{k:03d}" / "results.h5").exists()
    p = run_here("expand", "--side", 8, "--t-end", 0.1, "--frames", 2, "--quiet", "--out", "rel",
                 cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "rel" / "entropy.png").exists()


def test_existing_output_is_never_overwritten(tmp_path):
    out = tmp_path / "run"
    assert run_here("expand", "--side", 8, "--t-end", 0.1, "--frames", 2, "--out", out,
                    "--quiet").returncode == 0
    before = (out / "results.h5").read_bytes()
    p = run_cli("expand", "--side", 8, "--t-end", 0.1, "--frames", 2, "--out", out, "--quiet")
    assert p.returncode == 2 and "--force" in p.stderr and len(p.stderr.splitlines()) == 1
    assert (out / "results.h5").read_bytes() == before
    p = run_here("expand", "--side", 8, "--t-end", 0.1, "--frames", 2, "--out", out, "--quiet",
                 "--force")
    assert p.returncode == 0, p.stderr
    p = run_here("analyze", out / "trajectory.lammpstrj", "--out", out / "results.h5")
    assert p.returncode == 2 and "exists" in p.stderr


@pytest.mark.parametrize("args, needle", [
    (["--h", "nan"], "--h must be a finite number > 0"),
    (["--h", "-2"], "--h must be a finite number > 0"),
    (["--h", "inf"], "--h must be a finite number > 0"),
    (["--dt", "0"], "--dt must be a finite number > 0"),
    (["--dt", "nan"], "--dt must be a finite number > 0"),
    (["--t-end", "-1"], "--t-end must be a finite number > 0"),
    (["--t-end", "inf"], "--t-end must be a finite number > 0"),
    (["--side", "0"], "--side must be an integer in [1, 1024]"),
    (["--side", "1025"], "--side must be an integer in [1, 1024]"),
    (["--side", "ten"], "argument --side: not an integer"),
    (["--frames", "1"], "--frames must be an integer >= 2"),
    (["--side", "5"], "--side must be larger than h = 6"),
    (["--side", "10", "--h", "12"], "--side must be larger than h = 12"),
    (["--grid", "-1"], "--grid must be a finite number > 0"),
    (["--engine", "x"], "--engine must be one of lammps, numpy"),
    (["--pair", "spline"], "--pair must be one of table, lepton"),
    (["--engine", "numpy", "--pair", "lepton"], "--pair must be left at its default"),
    (["--energy", "-1"], "--energy must be above the lattice's internal energy"),
    (["--energy", "nan"], "--energy must be a finite number"),
    (["--reversal", "-3"], "--reversal must be an integer >= 0"),
    (["--cell", "round"], "--cell must be one of square, hex"),
    (["--cell", "hex", "--engine", "numpy", "--side", "8"], "--side must be at least 11 for the "
     "hexagonal cell with --engine numpy"),
    (["--energy", "0.2"], "--energy must be above the lattice's internal energy"),
])
def test_bad_expand_input(tmp_path, capsys, args, needle):
    out = tmp_path / "run"
    code, _, err = run_main(["expand", *args, "--out", out], capsys)
    assert code == 2
    assert needle in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not out.exists()


def test_bad_analyze_input(tmp_path, capsys):
    dump = tmp_path / "t.dump"
    dump.write_text("ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n2\nITEM: BOX BOUNDS pp pp pp\n"
                    "0 20\n0 20\n-0.5 0.5\nITEM: ATOMS id x y z\n1 1 1 0\n2 2 2 0\n")
    cases = [
        ([tmp_path / "nope.dump"], "no such file"),
        ([dump], "lacks column(s) vx vy vz"),
        ([dump, "--h", "0"], "--h must be a finite number > 0"),
    ]
    for args, needle in cases:
        code, _, err = run_main(["analyze", *args, "--out", tmp_path / "r.h5"], capsys)
        assert code == 2, err
        assert needle in err and len(err.strip().splitlines()) == 1
        assert not (tmp_path / "r.h5").exists()


def test_numpy_engine_runs_the_hexagonal_cell_as_lammps_does(tmp_path, capsys):
    """--cell hex in both engines: the numpy engine's tilted cell (its own Verlet list and a
    triclinic dump that MDAnalysis reads) gives LAMMPS's series to within the table's error and
    the chaos of a short run, and conserves energy as well."""
    common = ["expand", "--cell", "hex", "--side", 14, "--t-end", 4, "--frames", 5, "--quiet"]
    series = {}
    for engine in ("lammps", "numpy"):
        out = tmp_path / engine
        code, _, err = run_main([*common, "--engine", engine, "--out", out], capsys)
        assert code == 0, err
        attrs, series[engine] = read_results(out / "results.h5")
        assert attrs["cell"] == "hex" and attrs["box_tilt"] > 0
        assert np.max(np.abs(series[engine]["energy_error"])) < 1e-5
    lmp, npy = series["lammps"], series["numpy"]
    assert len(lmp["S_lag"]) == len(npy["S_lag"]) == 5
    assert np.ptp(lmp["S_lag"]) > 0.1  # the gas expands: the comparison is not of constants
    for key in ("S_lab", "S_lag", "S_grid"):  # per particle
        np.testing.assert_allclose(npy[key], lmp[key], atol=1e-4, err_msg=key)
    # extensive (N = 196, about 28): the table's energy error and the float32 dump, 1e-4 of it
    np.testing.assert_allclose(npy["E_internal"], lmp["E_internal"], rtol=1e-4)

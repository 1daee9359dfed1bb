"""The public Python API: ``pyspam``'s re-exports, ``pyspam.open_run`` on real run directories, and
the same validation and exceptions as the command line."""

from __future__ import annotations

import contextlib
import doctest
import importlib
import io
import subprocess
import sys

import numpy as np
import pytest

import pyspam
from helpers import run_main
from pyspam import cli
from pyspam.results import read_results


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    """``pyspam expand --side 16 --quiet --out DIR`` and what it printed."""
    out = tmp_path_factory.mktemp("api") / "run16"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert cli.main(["expand", "--side", "16", "--quiet", "--out", str(out)]) == 0
    return out, buf.getvalue()


def test_every_public_name_is_its_modules_object():
    for name in pyspam.__all__:
        if name == "__version__":
            continue
        module = importlib.import_module(f"pyspam.{pyspam._EXPORTS[name]}")
        assert getattr(pyspam, name) is getattr(module, pyspam._RENAMED.get(name, name)), name
        assert name in dir(pyspam)
    with pytest.raises(AttributeError):
        pyspam.no_such_name  # noqa: B018


def test_import_pyspam_stays_light():
    """The re-exports load on first use: ``import pyspam`` (and so every command's start) imports
    neither MDAnalysis nor LAMMPS nor matplotlib."""
    code = ("import sys, pyspam; print(sorted(m for m in ('MDAnalysis', 'lammps', 'matplotlib', "
            "'numba', 'h5py') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_building_a_scene_stays_light():
    """A scene is built in the pipeline's own process before LAMMPS starts: the block and the 2D
    exact scenes (their window, their lattice's energy in numpy) import neither numba nor
    MDAnalysis, which cost that process 2.5 s before the slab's MD here (issue 17)."""
    code = ("import sys; from pyspam.scenes import FreeExpansion as F; "
            "[F(**k).energy for k in ({}, {'shape': 'slab', 'side': 32}, "
            "{'shape': 'slab', 'side': 32, 'u0': 0.5}, {'shape': 'ball', 'side': 24})]; "
            "print(sorted(m for m in ('MDAnalysis', 'numba', 'scipy', 'lammps') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("module, least", [
    ("pyspam", 3), ("pyspam.scenes", 4), ("pyspam.runs", 1), ("pyspam.analyze_dump", 1),
    ("pyspam.shear_pipeline", 2), ("pyspam.analysis", 1), ("pyspam.kernels", 1),
    ("pyspam.rundir", 0), ("pyspam.movie", 0)])
def test_the_docstring_examples_run(module, least):
    """The examples of the API's docstrings run (those that need a run directory are skipped)."""
    result = doctest.testmod(importlib.import_module(module), optionflags=doctest.ELLIPSIS)
    assert result.attempted >= least and result.failed == 0


def test_open_run_reads_what_the_command_wrote(cli_run):
    path, printed = cli_run
    run = pyspam.open_run(path)
    attrs, series = read_results(path / "results.h5")
    assert run.kind == "expand" and run.complete and run.n == 256 == attrs["N"]
    assert set(run.series) == set(series)
    for key in series:
        np.testing.assert_array_equal(run[key], series[key])
    assert run.units["S_lag"] == "k per particle" and run.units["time"] == "m/(D rho0)"
    assert run.parameters["scene"]["side"] == 16
    assert run.parameters["command_line"] == f"pyspam expand --side 16 --quiet --out {path}"
    assert run.scene() == pyspam.FreeExpansion(side=16)
    assert run.figures == {"entropy": path / "entropy.png"}
    assert run.universe.trajectory.n_frames == len(run["S_lag"]) == 41
    assert run.universe.atoms.n_atoms == 256
    assert run.summary() in printed  # the table the command printed
    assert "Run expand" in repr(run) and "41 rows" in repr(run)
    with pytest.raises(pyspam.ParameterError, match="series must be one of"):
        run["S_nothing"]


def test_open_run_of_an_analysis_and_its_movie(cli_run, tmp_path):
    """``pyspam.analyze`` of a dump, opened as a run (its results file, not a directory), animated
    through the run object."""
    path, _ = cli_run
    dump = path / "trajectory.lammpstrj"
    report = pyspam.analyze(dump, tmp_path / "again.h5", h=6.0, dt=0.05, tau=32.0)
    run = pyspam.open_run(report.results_file)
    assert run.kind == "analysis" and run.parameters == {} and run.figures == {}
    assert run.dump == dump.resolve()
    np.testing.assert_array_equal(run["S_lag"], pyspam.open_run(path)["S_lag"])
    movie = run.movie(tmp_path / "again.gif", dpi=20, fps=50)
    assert movie.frames == 41


def test_open_run_refuses_what_is_not_a_run(tmp_path):
    with pytest.raises(pyspam.ParameterError, match="run must be a pyspam run directory"):
        pyspam.open_run(tmp_path)
    with pytest.raises(pyspam.ParameterError, match="run must be a pyspam run directory"):
        pyspam.open_run(tmp_path / "nothing")
    bad = tmp_path / "bad.h5"
    bad.write_bytes(b"not hdf5")
    with pytest.raises(pyspam.DumpError, match="not .*a pyspam results file|cannot read"):
        pyspam.open_run(bad)


@pytest.mark.parametrize("call, argv", [
    (lambda d, t: pyspam.FreeExpansion(side=0), ["expand", "--side", "0"]),
    (lambda d, t: pyspam.FreeExpansion(side=16, h=-1.0), ["expand", "--side", "16", "--h", "-1"]),
    (lambda d, t: pyspam.analyze(d, t / "x.h5", dt=-1.0), ["analyze", "DUMP", "--dt", "-1"]),
    (lambda d, t: pyspam.analyze(d, t / "x.h5", grid=0.0), ["analyze", "DUMP", "--grid", "0"]),
    (lambda d, t: pyspam.analyze(d, t / "x.h5", tau=float("nan")),
     ["analyze", "DUMP", "--tau", "nan"]),
    (lambda d, t: pyspam.make_movie(d.parent, t / "x.gif", fps=-2),
     ["movie", "RUN", "--fps", "-2"]),
])
def test_the_api_raises_what_the_command_line_reports(cli_run, tmp_path, capsys, call, argv):
    """One validation: the API raises ParameterError naming the parameter; the command line says
    the same in one line with exit status 2; nothing is written either way."""
    path, _ = cli_run
    dump = path / "trajectory.lammpstrj"
    with pytest.raises(pyspam.ParameterError) as exc:
        call(dump, tmp_path)
    argv = [str(dump) if a == "DUMP" else str(path) if a == "RUN" else a for a in argv]
    code, out, err = run_main([*argv, "--out", tmp_path / ("x.gif" if "movie" in argv else "x.h5"),
                               "--quiet"], capsys)
    assert code == 2 and err.count("\n") == 1
    assert f"must be {exc.value.allowed}, got" in err
    assert err.startswith(f"pyspam {argv[0]}: --{exc.value.name}")
    assert list(tmp_path.iterdir()) == []


def test_an_existing_run_is_not_overwritten(cli_run):
    path, _ = cli_run
    before = (path / "results.h5").read_bytes()
    with pytest.raises(pyspam.OutputExistsError, match="already holds a run"):
        pyspam.expand(pyspam.FreeExpansion(side=16), path)
    assert (path / "results.h5").read_bytes() == before

"""Any barotropic equation of state through LAMMPS's embedded-atom method (issue 14): the EAM forces
are the SPAM forces, the pressure of a uniform lattice is the equation of state's, the density
guard stops a run before it leaves the table, and an EAM run resumes bit for bit."""

import json

import numpy as np
import pytest

from helpers import assert_identical_runs, run_cli, run_main
from pyspam.eos import make_eos
from pyspam.errors import InstabilityError
from pyspam.kernels import Lucy
from pyspam.lammps_engine import lammps_forces, run_free_expansion
from pyspam.pair_spec import EamSpec
from pyspam.results import read_results
from pyspam.scenes import FreeExpansion, square_lattice
from pyspam.spam import density, spam_accelerations

EOS = {"gamma 1.4": make_eos("polytrope", gamma=1.4), "isothermal": make_eos("isothermal"),
       "gamma 3": make_eos("polytrope", gamma=3.0)}


@pytest.mark.parametrize("name", list(EOS))
def test_eam_forces_are_the_spam_forces(tmp_path, name):
    """A disordered 2D state (a jittered lattice squeezed by a sine wave: densities vary by a
    third): LAMMPS's eam/alloy forces and energy against the numpy engine's SPAM sums, the
    independent form of the same equations (densities first, then P/rho^2), to the table's
    error (1e-6 of the largest force)."""
    eos = EOS[name]
    rng = np.random.default_rng(3)
    x = square_lattice(16, 1.0, 0.5) + rng.uniform(-0.45, 0.45, (256, 2))
    x[:, 0] += 0.4 * 16 / (2 * np.pi) * np.sin(2 * np.pi * x[:, 0] / 16)
    box = np.full(2, 16.0)
    spec = EamSpec(Lucy(6.0), eos)
    f, pe, _ = lammps_forces(tmp_path, x % 16.0, [0, 0], box, spec)
    a, rho = spam_accelerations(x, box, Lucy(6.0), eos)
    assert np.ptp(rho) > 0.3  # really disordered: P/rho^2 differs from particle to particle
    scale = np.max(np.abs(a))
    assert np.max(np.abs(f - a)) < 1e-6 * scale
    assert pe == pytest.approx(float(np.sum(eos.energy_per_mass(rho))), rel=1e-9)


def test_eam_check_measures_the_table_from_lammps(tmp_path):
    """The error every EAM run records: measured, small, and larger for a coarser table."""
    eos = EOS["gamma 1.4"]
    fine = EamSpec(Lucy(6.0), eos).check(tmp_path / "fine")
    coarse = EamSpec(Lucy(6.0), eos, n_r=101, n_rho=101).check(tmp_path / "coarse")
    assert 0 < fine["table_force_error"] < 1e-6
    assert fine["table_energy_error"] < 1e-8
    assert coarse["table_force_error"] > 10 * fine["table_force_error"]
    assert json.loads((tmp_path / "fine" / "eam_check.json").read_text()) == fine


@pytest.mark.parametrize("name", ["gamma 1.4", "isothermal"])
@pytest.mark.parametrize("spacing", [1.0, 0.8])
def test_uniform_lattice_pressure_is_the_equation_of_state(tmp_path, name, spacing):
    """The virial pressure LAMMPS reports for a uniform square lattice at rest (zero forces) equals
    the SPAM pressure of a uniform state, (P/rho^2) m^2 S / (d a^2) with S = sum_j -w'(r_j) r_j
    over one particle's lattice neighbours (summed here by brute force), to the table's error;
    and P(rho) itself to the lattice sum's quadrature error (2e-4 at h = 6)."""
    eos = EOS[name]
    k = Lucy(6.0)
    side = 16
    x = square_lattice(side, spacing, 0.5)
    box = np.full(2, side * spacing)
    f, _, press = lammps_forces(tmp_path, x, [0, 0], box, EamSpec(k, eos))
    rho = density(x, box, k)
    assert np.ptp(rho) < 1e-12 and np.max(np.abs(f)) < 1e-12
    n = np.arange(-side, side + 1) * spacing
    gx, gy = np.meshgrid(n, n)
    r = np.hypot(gx, gy).ravel()
    r = r[(r > 0) & (r < k.h)]
    s = float(np.sum(-k.dwdr(r) * r))
    virial = float(eos.p_over_rho2(rho[0])) * s / (2 * spacing**2)
    assert press == pytest.approx(virial, rel=1e-6)
    assert press == pytest.approx(float(eos.pressure(rho[0])), rel=1e-3)


def test_density_guard_stops_before_the_table_ends(tmp_path):
    """A converging flow compresses the gas past the table's rho_max = 1.3: LAMMPS is stopped at
    the first step any density passes it (checked against the numpy engine's densities of the
    same trajectory: below at the step before, above at that step), with one line and the step."""
    from pyspam import numpy_engine

    scene = FreeExpansion(side=16, eos_name="polytrope", gamma=1.4, t_end=1, frames=11)
    st = scene.initial_state()
    v = -0.4 * st.x / 8.0
    spec = EamSpec(scene.kernel, scene.eos, rho_max=1.3)
    with pytest.raises(InstabilityError) as err:
        run_free_expansion(tmp_path, st.x, v, st.box_lo, st.box_hi, pair=spec, dt=scene.dt,
                           dump_every=scene.dump_every, frames=scene.frames)
    step = err.value.step
    assert "density passed the EAM table's largest, rho = 1.3" in str(err.value)
    assert "\n" not in str(err.value) and 0 < step < scene.steps
    X, _ = numpy_engine.sample_trajectory(st.x - st.box_lo, v, st.box, scene.kernel, scene.eos,
                                          dt=scene.dt, every=1, samples=step + 1)
    rho_max = [float(np.max(density(xx, st.box, scene.kernel))) for xx in X[-2:]]
    assert rho_max[0] <= 1.3 < rho_max[1]


def test_polytrope_expansion_lammps_eam_against_numpy(tmp_path, capsys):
    """pyspam expand --eos polytrope --gamma 1.4 in both engines: the same energies until chaos
    grows the round-off (the first quarter tau here), total energy conserved by both, no entropy
    (not the ideal gas), the EAM table's measured error recorded."""
    common = ["expand", "--eos", "polytrope", "--gamma", 1.4, "--side", 24, "--t-end", 0.25,
              "--frames", 6, "--quiet"]
    series = {}
    for engine in ("lammps", "numpy"):
        out = tmp_path / engine
        code, stdout, err = run_main([*common, "--engine", engine, "--out", out], capsys)
        assert code == 0, err
        attrs, series[engine] = read_results(out / "results.h5")
        assert attrs["eos"] == "polytrope" and attrs["eos_gamma"] == 1.4
        assert "none (NaN)" in attrs["entropies"] and np.all(np.isnan(series[engine]["S_lag"]))
        assert np.max(np.abs(series[engine]["energy_error"])) < 1e-5
        assert "E_int/N" in stdout
    attrs, _ = read_results(tmp_path / "lammps" / "results.h5")
    assert attrs["pair_style"] == "eam/alloy" and 0 < attrs["table_force_error"] < 1e-6
    lmp, npy = series["lammps"], series["numpy"]
    assert np.ptp(lmp["E_internal"]) > 0.05 * lmp["E_internal"][0]  # it expands
    for key in ("E_internal", "K_lab", "K_comoving"):
        np.testing.assert_allclose(npy[key], lmp[key], rtol=1e-6,
                                   atol=1e-9 * abs(lmp["E_total"][0]), err_msg=key)


@pytest.mark.parametrize("args, needle", [
    (["--eos", "vdw"], "--eos must be one of ideal, polytrope, isothermal"),
    (["--eos", "polytrope"], "--gamma must be given with --eos polytrope"),
    (["--eos", "polytrope", "--gamma", "1"], "--gamma must be > 1"),
    (["--eos", "polytrope", "--gamma", "0.5"], "--gamma must be > 1"),
    (["--eos", "isothermal", "--gamma", "1.4"], "--gamma must be left out with --eos isothermal"),
    (["--eos", "polytrope", "--gamma", "1.4", "--pair", "table"], "--pair must be eam"),
    (["--eos", "isothermal", "--pair", "lepton"], "--pair must be eam"),
    (["--eos", "isothermal", "--eam-points", "41"], "--eam-points must be more than 41: that "
     "table's force error"),
    (["--eos", "isothermal", "--eam-points", "3"], "--eam-points must be an integer in [5, 200000]"),
    (["--eos", "isothermal", "--max-table-error", "0"], "--max-table-error must be a finite number"),
])
def test_bad_eos_input(tmp_path, capsys, args, needle):
    out = tmp_path / "run"
    code, _, err = run_main(["expand", *args, "--side", 16, "--out", out], capsys)
    assert code == 2, err
    assert needle in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not out.exists()


def test_eam_run_resumes_bit_for_bit(tmp_path):
    """An EAM run interrupted by a real signal and resumed (EAM is not in restart files: the pair
    is given again) gives the uninterrupted run's dump and series bit for bit."""
    from helpers import INTERRUPTIBLE, interrupt_at_frame, run_here

    eos = ["--eos", "polytrope", "--gamma", "1.4"]
    whole = tmp_path / "whole"
    p = run_here("expand", *INTERRUPTIBLE, *eos, "--out", whole)
    assert p.returncode == 0, p.stderr
    out = tmp_path / "run"
    interrupt_at_frame(["expand", *INTERRUPTIBLE, *eos], out, 5)
    p = run_here("expand", "--resume", out, "--quiet")
    assert p.returncode == 0, p.stderr
    assert_identical_runs(out, whole)


def test_eam_over_mpi_ranks_and_threads(tmp_path):
    """--np 2 and --threads 2 run the EAM table too (eam/alloy/omp; the spec reaches the ranks
    through the job file) and give the serial run's energies to round-off over a short run."""
    from helpers import run_here

    common = ["expand", "--eos", "polytrope", "--gamma", 1.4, "--side", 32, "--t-end", 0.25,
              "--frames", 4, "--quiet"]
    series = {}
    for name, extra in (("serial", []), ("np2", ["--np", 2]), ("threads2", ["--threads", 2])):
        p = (run_cli if extra else run_here)(*common, *extra, "--out", tmp_path / name)
        assert p.returncode == 0, p.stderr
        attrs, series[name] = read_results(tmp_path / name / "results.h5")
        assert attrs["pair_style"] == "eam/alloy"
    for name in ("np2", "threads2"):
        for key in ("E_internal", "K_lab", "E_total"):
            np.testing.assert_allclose(series[name][key], series["serial"][key], rtol=1e-9,
                                       err_msg=f"{name} {key}")

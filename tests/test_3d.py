"""The three-dimensional free expansion (the paper's Sec. IV end, issue 14): the 3D SPAM sums, the
monatomic ideal gas P ~ rho^(5/3) as an embedded-atom system in LAMMPS, the 3D analysis."""

import math

import numpy as np
import pytest

from helpers import run_main
from pyspam.analysis import analyze_universe, frame_quantities, open_dump
from pyspam.eos import make_eos
from pyspam.kernels import Lucy
from pyspam.lammps_engine import DUMP_FILE, lammps_forces, run_free_expansion
from pyspam.pair_spec import EamSpec
from pyspam.results import read_results
from pyspam.scenes import FreeExpansion
from pyspam.spam import density, spam_accelerations, spam_energy

K3 = Lucy(4.0, dim=3)
IDEAL3 = make_eos(dim=3)


def _gas(n_side=9, spacing=1.0, jitter=0.35, seed=4):
    g = (np.arange(n_side) + 0.5) * spacing
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    x += np.random.default_rng(seed).uniform(-jitter, jitter, x.shape)
    return x, np.full(3, n_side * spacing)


def test_3d_forces_are_minus_the_energy_gradient():
    """The numpy engine's 3D SPAM accelerations equal -grad(internal energy)/m by central
    differences (an oracle that does not use the force code), and the total force vanishes."""
    x, box = _gas()
    a, rho = spam_accelerations(x, box, K3, IDEAL3)
    assert np.ptp(rho) > 0.05
    np.testing.assert_allclose(a.sum(axis=0), 0.0, atol=1e-12)
    step = 1e-5  # round-off of E (about 500) over 2 step: 1e-8; truncation O(step^2)
    for p, c in ((0, 0), (17, 1), (400, 2)):
        xp, xm = x.copy(), x.copy()
        xp[p, c] += step
        xm[p, c] -= step
        e = [spam_energy(y, np.zeros_like(y), box, K3, IDEAL3).internal for y in (xp, xm)]
        assert a[p, c] == pytest.approx(-(e[0] - e[1]) / (2 * step), abs=1e-7)
        assert abs(a[p, c]) > 1e-4  # a real force, not a trivially small one


def test_3d_lattice_density_is_normalised():
    """Lucy's 3D normalisation 105/(16 pi h^3): a simple cubic lattice of spacing a has the SPAM
    density m/a^3 to the lattice sum's quadrature error."""
    for spacing in (1.0, 0.7):
        x, box = _gas(n_side=12, spacing=spacing, jitter=0.0)
        rho = density(x, box, K3)
        assert np.ptp(rho) < 1e-12
        assert rho[0] == pytest.approx(1.0 / spacing**3, rel=2e-3)


def test_3d_eam_forces_and_uniform_pressure(tmp_path):
    """LAMMPS's eam/alloy in 3D (dimension 3) against the numpy SPAM sums on a disordered gas,
    to the table's error; the virial pressure of a uniform cubic lattice against the SPAM
    pressure (P/rho^2) m^2 S / (d a^3), S = sum_j -w'(r_j) r_j summed by brute force."""
    x, box = _gas()
    spec = EamSpec(K3, IDEAL3, rho_max=2.0)
    f, pe, _ = lammps_forces(tmp_path / "gas", x % box, np.zeros(3), box, spec)
    a, rho = spam_accelerations(x, box, K3, IDEAL3)
    assert np.max(np.abs(f - a)) < 1e-6 * np.max(np.abs(a))
    assert pe == pytest.approx(float(np.sum(IDEAL3.energy_per_mass(rho))), rel=1e-9)
    x, box = _gas(n_side=10, jitter=0.0)
    _, _, press = lammps_forces(tmp_path / "lattice", x, np.zeros(3), box, spec)
    rho = density(x, box, K3)[0]
    n = np.arange(-10, 11)
    r = np.sqrt(np.sum(np.stack(np.meshgrid(n, n, n), axis=-1).reshape(-1, 3) ** 2, axis=1))
    r = r[(r > 0) & (r < K3.h)]
    virial = float(IDEAL3.p_over_rho2(rho)) * float(np.sum(-K3.dwdr(r) * r)) / 3
    assert press == pytest.approx(virial, rel=1e-6)
    assert press == pytest.approx(float(IDEAL3.pressure(rho)), rel=5e-3)


def test_3d_entropy_of_a_uniform_state_is_closed_form():
    """The 3D ideal gas at rest on a uniform lattice: e = (3/2) K rho^(2/3), so
    S_lab = S_lag = mean ln(e^(3/2) / rho) = (3/2) ln(3K/2) whatever the density."""
    k_poly = IDEAL3.K
    for spacing in (1.0, 0.8):
        x, box = _gas(n_side=12, spacing=spacing, jitter=0.0)
        q = frame_quantities(x, np.zeros_like(x), box, K3, eos=IDEAL3)
        assert q["S_lab"] == pytest.approx(1.5 * math.log(1.5 * k_poly), abs=1e-12)
        assert q["S_lag"] == pytest.approx(1.5 * math.log(1.5 * k_poly), abs=1e-12)
        assert math.isnan(q["S_grid"])  # the grid sums are 2D: not computed in 3D


def test_3d_dump_analysis_equals_float64(tmp_path):
    """A 3D LAMMPS run's dump (dimension 3, x y z) read by MDAnalysis: the analysis of its last
    frame equals that of LAMMPS's own float64 arrays to float32 precision."""
    scene = FreeExpansion(dim=3, side=8, h=4.0, t_end=0.2, frames=3)
    st = scene.initial_state()
    spec = EamSpec(scene.kernel, scene.eos, rho_max=2.0)
    md = run_free_expansion(tmp_path, st.x, st.v, st.box_lo, st.box_hi, pair=spec,
                            dt=scene.dt, dump_every=scene.dump_every, frames=scene.frames)
    assert md.x_final.shape == (512, 3)
    assert md.E_total[0] == pytest.approx(scene.n * scene.energy, rel=1e-6)
    res = analyze_universe(open_dump(tmp_path / DUMP_FILE, dt=scene.dt), scene.kernel,
                           eos=scene.eos, tau=scene.tau)
    exact = frame_quantities(md.x_final - st.box_lo, md.v_final, st.box, scene.kernel,
                             eos=scene.eos)
    for key in ("S_lab", "S_lag", "S_gibbs"):
        assert res[key][-1] == pytest.approx(exact[key], abs=2e-6), key


def test_pyspam_expand_dim3_lammps_against_numpy(tmp_path, capsys):
    """pyspam expand --dim 3 in both engines: LAMMPS EAM and the numpy SPAM sums give the same
    series over a short run, the entropy rises, and the 3D gas's entropy is recorded as defined."""
    common = ["expand", "--dim", 3, "--side", 10, "--h", 4, "--t-end", 0.3, "--frames", 4,
              "--quiet"]
    series = {}
    for engine in ("lammps", "numpy"):
        out = tmp_path / engine
        code, _, err = run_main([*common, "--engine", engine, "--out", out], capsys)
        assert code == 0, err
        attrs, series[engine] = read_results(out / "results.h5")
        assert attrs["dim"] == 3 and attrs["N"] == 1000
        assert attrs["entropies"] == "the 3D ideal gas's"
        assert np.max(np.abs(series[engine]["energy_error"])) < 1e-4
    lmp, npy = series["lammps"], series["numpy"]
    assert lmp["S_lag"][-1] - lmp["S_lag"][0] > 0.5  # the gas expands into 8 times its volume
    for key in ("S_lab", "S_lag", "S_gibbs"):
        np.testing.assert_allclose(npy[key], lmp[key], atol=1e-6, err_msg=key)
    np.testing.assert_allclose(npy["E_internal"], lmp["E_internal"], rtol=1e-7)


@pytest.mark.parametrize("args, needle", [
    (["--dim", "4"], "--dim must be 1, 2 or 3"),
    (["--dim", "1"], "--dim must be 2 or 3 unless the scene is the slab"),
    (["--dim", "3", "--cell", "hex"], "--cell must be square in 3D"),
    (["--dim", "3", "--side", "6"], "--side must be larger than h = 6"),
    (["--dim", "3", "--side", "8", "--pair", "table"], "--pair must be eam"),
])
def test_bad_3d_input(tmp_path, capsys, args, needle):
    out = tmp_path / "run"
    code, _, err = run_main(["expand", *args, "--out", out], capsys)
    assert code == 2, err
    assert needle in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_dim3_over_mpi_ranks_equals_serial(tmp_path):
    """--dim 3 --np 2: the ranks rebuild the EAM spec from the job file with its 3D kernel (a 2D
    kernel there once gave wrong densities, which the density guard stopped at step 1), and the
    energies equal the serial run's to round-off."""
    from helpers import run_cli, run_here

    common = ["expand", "--dim", 3, "--side", 10, "--h", 4, "--t-end", 0.3, "--frames", 4,
              "--quiet"]
    series = {}
    for name, extra in (("serial", []), ("np2", ["--np", 2])):
        p = (run_cli if extra else run_here)(*common, *extra, "--out", tmp_path / name)
        assert p.returncode == 0, p.stderr
        _, series[name] = read_results(tmp_path / name / "results.h5")
    for key in ("E_internal", "K_lab", "S_lag"):
        np.testing.assert_allclose(series["np2"][key], series["serial"][key], rtol=1e-9,
                                   err_msg=key)


def test_analyze_takes_the_dumps_dimension(tmp_path, capsys):
    """pyspam analyze of a 3D dump is a 3D analysis by default (its S_lag equals the run's own),
    and --dim 2 on it is refused in one line rather than silently dropping z."""
    run = tmp_path / "run"
    common = ["--dim", 3, "--side", 8, "--h", 4, "--t-end", 0.2, "--frames", 3, "--quiet"]
    code, _, err = run_main(["expand", *common, "--out", run], capsys)
    assert code == 0, err
    code, _, err = run_main(["analyze", run / DUMP_FILE, "--h", 4, "--out", tmp_path / "a.h5",
                             "--quiet"], capsys)
    assert code == 0, err
    attrs, a = read_results(tmp_path / "a.h5")
    _, b = read_results(run / "results.h5")
    assert attrs["dim"] == 3
    np.testing.assert_array_equal(a["S_lag"], b["S_lag"])
    code, _, err = run_main(["analyze", run / DUMP_FILE, "--h", 4, "--dim", 2, "--out",
                             tmp_path / "b.h5"], capsys)
    assert code == 2 and "--dim must be 3 for this dump" in err
    assert not (tmp_path / "b.h5").exists()

import math

import numpy as np
import pytest

from pyspam.analysis import (SERIES, SPAMAnalysis, analyze_universe, frame_quantities,
                             grid_fields, grid_fields_numpy, open_dump, particle_fields,
                             particle_fields_pairs)
from pyspam.dump import write_frame
from pyspam.errors import DumpError, ParameterError
from pyspam.kernels import Lucy
from pyspam.lammps_engine import DUMP_FILE, run_free_expansion
from pyspam.scenes import FreeExpansion
from pyspam.pair_spec import TableSpec

LN_HALF = math.log(0.5)  # ln(e/rho) = ln(D^2/2m) for any state at rest


def lattice(side):
    g = np.arange(side) + 0.5
    gx, gy = np.meshgrid(g, g, indexing="ij")
    return np.column_stack([gx.ravel(), gy.ravel()])


@pytest.mark.parametrize("h", [3.0, 6.0])
def test_uniform_lattice_at_rest(h):
    """At rest, e_i/rho_i = D^2/2m exactly: S_lab = S_lag = ln(1/2); S_grid is the same up to the
    grid's quadrature of the mass, sum_g rho_g dA / (N m) (identity on a uniform state)."""
    x, k = lattice(16), Lucy(h)
    q = frame_quantities(x, np.zeros_like(x), [16, 16], k, grid_spacing=0.5)
    assert q["S_lab"] == pytest.approx(LN_HALF, abs=1e-15)
    assert q["S_lag"] == pytest.approx(LN_HALF, abs=1e-15)
    g = grid_fields(x, np.zeros_like(x), [16, 16], k, 0.5)
    mass_ratio = g["rho"].sum() * g["dA"] / len(x)
    assert abs(mass_ratio - 1) < 1e-4
    assert q["S_grid"] == pytest.approx(mass_ratio * q["S_lag"], rel=1e-12)
    assert q["K_lab"] == 0.0 and q["S_gibbs"] == -math.inf
    n = np.arange(-int(h), int(h) + 1)
    r = np.hypot(*np.meshgrid(n, n))
    assert q["pairs_per_particle"] == np.count_nonzero((r > 0) & (r < h)) / 2  # lattice vectors


def test_uniform_lattice_in_uniform_motion():
    """A boosted uniform lattice: closed forms for every entropy and energy (Galilean invariance of
    the comoving quantities)."""
    x, k = lattice(16), Lucy(6.0)
    u = np.array([0.3, -0.2])
    v = np.tile(u, (len(x), 1))
    q = frame_quantities(x, v, [16, 16], k, grid_spacing=1.0)
    rho = particle_fields(x, v, [16, 16], k)["rho"][0]
    u2 = u @ u
    assert q["S_lab"] == pytest.approx(math.log(0.5 + u2 / (2 * rho)), abs=1e-13)
    assert q["S_lag"] == pytest.approx(LN_HALF, abs=1e-13)
    assert q["S_gibbs"] == pytest.approx(math.log(1.0 * u2 / 2), abs=1e-13)  # V/N = 1
    assert q["K_lab"] == pytest.approx(len(x) * u2 / 2, rel=1e-13)
    assert abs(q["K_comoving"]) < 1e-12
    assert q["E_internal"] == pytest.approx(len(x) * rho / 2, rel=1e-13)
    # grid points coincide with lattice sites (spacing 1): rho_g = rho_i, so S_grid = rho S_lag
    assert q["S_grid"] == pytest.approx(rho * LN_HALF, rel=1e-12)


def test_single_particle_reproduces_kernel_on_grid():
    """One particle: rho_g = m w(|g - x|) at every grid point, periodic images included."""
    k = Lucy(6.0)
    x = np.array([[0.7, 13.1]])
    v = np.array([[0.5, -1.5]])
    g = grid_fields(x, v, [14.0, 14.0], k, 0.5)
    nx, ny = g["shape"]
    gx = (np.arange(nx) + 0.5) * 0.5
    gy = (np.arange(ny) + 0.5) * 0.5
    dx = (gx[:, None] - x[0, 0] + 7) % 14 - 7
    dy = (gy[None, :] - x[0, 1] + 7) % 14 - 7
    expect = k.w(np.hypot(dx, dy))
    np.testing.assert_allclose(g["rho"], expect, rtol=1e-13, atol=1e-16)
    np.testing.assert_allclose(g["rho_v"][..., 1], -1.5 * expect, rtol=1e-13, atol=1e-16)
    np.testing.assert_allclose(g["rho_v2"], 2.5 * expect, rtol=1e-13, atol=1e-16)


def test_density_against_brute_force():
    rng = np.random.default_rng(3)
    box = np.array([15.0, 13.0])
    x = rng.uniform(0, 1, (300, 2)) * box
    k = Lucy(6.0)
    rho = particle_fields(x, np.zeros_like(x), box, k)["rho"]
    d = x[:, None, :] - x[None, :, :]
    d -= box * np.rint(d / box)
    expect = k.w(np.sqrt((d**2).sum(-1))).sum(1)
    np.testing.assert_allclose(rho, expect, rtol=1e-12)


def test_box_too_small_refused():
    with pytest.raises(ParameterError, match="box must be wider than 2h = 12"):
        frame_quantities(lattice(10), np.zeros((100, 2)), [10, 10], Lucy(6.0))


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    """A real LAMMPS run of a small expansion: its dump and its final float64 state."""
    d = tmp_path_factory.mktemp("short")
    scene = FreeExpansion(side=16)
    st = scene.initial_state()
    md = run_free_expansion(d, st.x, st.v, st.box_lo, st.box_hi, pair=TableSpec(scene.kernel),
                            dt=0.05, dump_every=150, frames=3)
    return scene, st, md, d / DUMP_FILE


def test_dump_analysis_equals_float64_analysis(short_run):
    """The MDAnalysis path (float32 positions, box shifted to the origin) agrees with LAMMPS's own
    float64 arrays. Tolerance: float32 keeps 24 bits, |x| < 32 -> 2e-6 absolute in positions,
    which moves per-particle sums by ~1e-6 relative; entropies within 2e-6, energies 2e-6."""
    scene, st, md, dump = short_run
    res = analyze_universe(open_dump(dump, dt=0.05), scene.kernel, tau=scene.tau)
    exact = frame_quantities(md.x_final - st.box_lo, md.v_final, st.box, scene.kernel)
    for key in ("S_lab", "S_lag", "S_grid", "S_gibbs"):
        assert res[key][-1] == pytest.approx(exact[key], abs=2e-6), key
    for key in ("E_total", "E_internal", "K_lab", "K_comoving"):
        assert res[key][-1] == pytest.approx(exact[key], rel=2e-6), key
    assert res["pairs_per_particle"][-1] == pytest.approx(exact["pairs_per_particle"], abs=0.02)
    np.testing.assert_array_equal(res["step"], [0, 150, 300])
    np.testing.assert_allclose(res["time"], [0, 7.5, 15.0])
    np.testing.assert_allclose(res["t_over_tau"], np.array([0, 7.5, 15.0]) / 32)
    assert res["energy_error"][0] == 0.0
    np.testing.assert_allclose(res["energy_error"], md.energy_error, atol=1e-6)
    assert set(SERIES) <= set(res.keys())


def test_analysis_base_progress_and_frames(short_run, capsys):
    scene, _, _, dump = short_run
    u = open_dump(dump, dt=0.05)
    ana = SPAMAnalysis(u.atoms, scene.kernel, grid_spacing=None, tau=scene.tau).run(
        verbose=True, start=1)
    assert ana.results["S_lab"].shape == (2,) and np.all(np.isnan(ana.results["S_grid"]))
    assert "2/2" in capsys.readouterr().err  # MDAnalysis's own progress bar


def _frames(path):
    lines = open(path).read().splitlines()
    n = int(lines[3])
    return [lines[k:k + n + 9] for k in range(0, len(lines), n + 9)]


def test_column_and_atom_order_do_not_matter(short_run, tmp_path):
    scene, _, _, dump = short_run
    frames = _frames(dump)
    rng = np.random.default_rng(0)
    out = []
    for fr in frames:
        header, rows = fr[:8], [r.split() for r in fr[9:]]
        perm = [5, 2, 0, 6, 1, 3, 4]  # vy y id vz x z vx
        names = "id x y z vx vy vz".split()
        rows = [rows[i] for i in rng.permutation(len(rows))]
        out += header + ["ITEM: ATOMS " + " ".join(names[p] for p in perm) + " c_extra"]
        out += [" ".join(r[p] for p in perm) + " 42" for r in rows]
    shuffled = tmp_path / "shuffled.dump"
    shuffled.write_text("\n".join(out) + "\n")
    a = analyze_universe(open_dump(dump, dt=0.05), scene.kernel, tau=scene.tau)
    b = analyze_universe(open_dump(shuffled, dt=0.05), scene.kernel, tau=scene.tau)
    for key in SERIES:
        np.testing.assert_array_equal(a[key], b[key])


def test_bad_dumps(short_run, tmp_path):
    _, _, _, dump = short_run
    text = dump.read_text().splitlines()
    with pytest.raises(DumpError, match="no such file"):
        open_dump(tmp_path / "missing.dump")
    (tmp_path / "empty.dump").write_text("")
    with pytest.raises(DumpError, match="not a LAMMPS text dump"):
        open_dump(tmp_path / "empty.dump")
    (tmp_path / "trunc.dump").write_text("\n".join(text[:-5]) + "\n")
    with pytest.raises(DumpError, match="truncated"):
        open_dump(tmp_path / "trunc.dump")
    novel = [" ".join(line.split()[:4]) if i % 265 >= 9 else line for i, line in enumerate(text)]
    novel = [("ITEM: ATOMS id x y z" if line.startswith("ITEM: ATOMS") else line) for line in novel]
    (tmp_path / "novel.dump").write_text("\n".join(novel) + "\n")
    with pytest.raises(DumpError, match="lacks column.*vx vy vz"):
        open_dump(tmp_path / "novel.dump")
    bad = list(text)
    bad[20] = "17 abc 1 0 0 0 0"
    (tmp_path / "bad.dump").write_text("\n".join(bad) + "\n")
    with pytest.raises(DumpError, match="unreadable|cannot read"):
        analyze_universe(open_dump(tmp_path / "bad.dump"), Lucy(6.0))


def test_written_dump_matches_lammps_format(short_run, tmp_path):
    """pyspam.dump.write_frame (used by engines other than LAMMPS) round-trips through MDAnalysis."""
    scene, st, _, _ = short_run
    path = tmp_path / "own.dump"
    with open(path, "w") as fh:
        write_frame(fh, 0, st.box_lo, st.box_hi, st.x, st.v)
    res = analyze_universe(open_dump(path, dt=0.05), scene.kernel, tau=scene.tau)
    exact = frame_quantities(st.x - st.box_lo, st.v, st.box, scene.kernel)
    assert res["S_lag"][0] == pytest.approx(exact["S_lag"], abs=2e-6)
    assert res["E_total"][0] == pytest.approx(scene.n / 2, rel=2e-6)


def test_parallel_backend_identical_to_serial(short_run):
    """MDAnalysis's multiprocessing backend splits the frames over processes: identical results."""
    scene, _, _, dump = short_run
    a = analyze_universe(open_dump(dump, dt=0.05), scene.kernel, tau=scene.tau)
    b = analyze_universe(open_dump(dump, dt=0.05), scene.kernel, tau=scene.tau,
                         backend="multiprocessing", n_workers=2)
    for key in SERIES:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def test_bad_backend():
    with pytest.raises(ParameterError, match="backend must be one of serial"):
        analyze_universe(None, Lucy(6.0), backend="threads")
    with pytest.raises(ParameterError, match="workers must be an integer >= 1"):
        analyze_universe(None, Lucy(6.0), backend="multiprocessing", n_workers=0)


def triangular_cell(L):
    a = math.sqrt(2 / math.sqrt(3))
    i, j = (g.ravel() for g in np.meshgrid(np.arange(L), np.arange(L), indexing="ij"))
    x = np.column_stack([(i + 0.5) * a + (j + 0.5) * a / 2, (j + 0.5) * a * math.sqrt(3) / 2])
    s = L * a
    return x, (s, s * math.sqrt(3) / 2), s / 2


def test_hexagonal_cell_matches_brute_force_images():
    """The 60-degree cell analysed as a rectangle holding it twice: densities equal a direct sum
    over periodic images of the hexagonal lattice, to round-off."""
    rng = np.random.default_rng(8)
    x, box, tilt = triangular_cell(14)
    x = x + rng.normal(0, 0.3, x.shape)
    k = Lucy(6.0)
    f = particle_fields(x, np.zeros_like(x), box, k, tilt=tilt)
    A1, A2 = np.array([box[0], 0.0]), np.array([tilt, box[1]])
    rho, pairs = np.zeros(len(x)), 0
    for n in range(-2, 3):
        for m in range(-2, 3):
            d = x[:, None, :] - (x[None, :, :] + n * A1 + m * A2)
            r = np.sqrt((d**2).sum(-1))
            rho += k.w(r).sum(1)
            pairs += np.count_nonzero((r < 6.0) & (r > 0))
    np.testing.assert_allclose(f["rho"], rho, rtol=1e-13)
    assert f["n_pairs"] == pairs // 2


def test_hexagonal_uniform_state():
    x, box, tilt = triangular_cell(16)
    q = frame_quantities(x, np.zeros_like(x), box, Lucy(6.0), grid_spacing=0.5, tilt=tilt)
    assert q["S_lag"] == pytest.approx(LN_HALF, abs=1e-15)
    assert q["S_grid"] == pytest.approx(LN_HALF, abs=1e-6)  # grid quadrature of the mass
    with pytest.raises(ParameterError, match="60-degree hexagonal"):
        frame_quantities(x, np.zeros_like(x), box, Lucy(6.0), tilt=tilt / 2)


def test_hexagonal_run_dump_equals_float64(tmp_path):
    """--cell hex through LAMMPS (a triclinic box) and MDAnalysis (which shifts the box to the
    origin): the dump's analysis equals that of LAMMPS's own float64 arrays."""
    scene = FreeExpansion(side=14, cell="hex")
    st = scene.initial_state()
    md = run_free_expansion(tmp_path, st.x, st.v, st.box_lo, st.box_hi,
                            pair=TableSpec(scene.kernel), dt=0.05, dump_every=100, frames=3,
                            tilt=st.tilt)
    assert md.E_total[0] == pytest.approx(scene.n * scene.energy, rel=1e-6)
    assert np.max(np.abs(md.energy_error)) < 1e-5
    res = analyze_universe(open_dump(tmp_path / DUMP_FILE, dt=0.05), scene.kernel, tau=scene.tau)
    exact = frame_quantities(md.x_final - st.box_lo, md.v_final, st.box, scene.kernel,
                             tilt=st.tilt)
    for key in ("S_lab", "S_lag", "S_grid"):
        assert res[key][-1] == pytest.approx(exact[key], abs=2e-6), key


@pytest.mark.parametrize("box, n, h, tilt", [
    ((12.5, 30.0), 300, 6.0, 0.0),     # two cells across x: the minimum image per pair
    ((20.0, 20.0), 400, 6.0, 0.0),     # three cells a side: fixed image shifts
    ((64.0, 40.0), 2000, 6.0, 0.0),
    ((50.0, 50.0), 1500, 3.3, 0.0),
    ((40.0, 40.0 * math.sqrt(3) / 2), 900, 6.0, 20.0),  # the hexagonal cell
])
def test_compiled_sums_equal_the_numpy_reference(box, n, h, tilt):
    """The compiled cell-list sums (pyspam.fastsum) against the pair-list and grid references on
    random clustered states: same pair count, fields equal to round-off (1e-13 relative: sums of
    ~100 terms in another order), and the same bits on a second call (determinism)."""
    rng = np.random.default_rng(n)
    box = np.array(box)
    x = rng.random((n, 2)) * box
    x[: n // 3] = x[0] + rng.normal(scale=0.5, size=(n // 3, 2))  # a dense clump, some outside
    v = rng.normal(size=(n, 2))
    if tilt:  # keep positions inside the rhombus the way a dump has them
        x[:, 0] = np.mod(x[:, 0], box[0]) + x[:, 1] / box[1] * tilt
        x[:, 1] = np.mod(x[:, 1], box[1])
    k = Lucy(h)
    a = particle_fields(x, v, box, k, tilt=tilt)
    b = particle_fields_pairs(x, v, box, k, tilt=tilt)
    assert a["n_pairs"] == b["n_pairs"] > n
    for key in ("rho", "v_mean", "v2_mean", "v2"):
        np.testing.assert_allclose(a[key], b[key], rtol=1e-13, atol=1e-15, err_msg=key)
    again = particle_fields(x, v, box, k, tilt=tilt)
    assert all(np.array_equal(a[key], again[key]) for key in a if key != "n_pairs")
    if not tilt:
        g, r = grid_fields(x, v, box, k, 0.7), grid_fields_numpy(x, v, box, k, 0.7)
        assert g["shape"] == r["shape"] and g["dA"] == r["dA"]
        for key in ("rho", "rho_v", "rho_v2"):
            np.testing.assert_allclose(g[key], r[key], rtol=1e-13, atol=1e-15, err_msg=key)


@pytest.mark.parametrize("cell", ["square", "hex"])
def test_fast_reader_reads_what_the_stock_reader_reads(tmp_path, small_expansion, cell):
    """pyspam's FastDumpReader (MDAnalysis's DumpReader with a vectorised atom block) gives the
    stock reader's float32 positions, velocities, boxes and steps, bit for bit."""
    import warnings

    import MDAnalysis as mda

    if cell == "square":
        path = small_expansion[1].run_dir / DUMP_FILE
    else:
        scene = FreeExpansion(side=24, t_end=0.5, frames=4, cell="hex")
        st = scene.initial_state()
        run_free_expansion(tmp_path, st.x, st.v, st.box_lo, st.box_hi,
                           pair=TableSpec(scene.kernel), dt=scene.dt,
                           dump_every=scene.dump_every, frames=scene.frames, tilt=st.tilt)
        path = tmp_path / DUMP_FILE
    fast = open_dump(path, dt=0.05)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        stock = mda.Universe(str(path), format="LAMMPSDUMP", topology_format="LAMMPSDUMP",
                             dt=0.05)
    assert len(fast.trajectory) == len(stock.trajectory) > 1
    for a, b in zip(fast.trajectory, stock.trajectory):
        assert a.positions.dtype == b.positions.dtype == np.float32
        np.testing.assert_array_equal(a.positions, b.positions)
        np.testing.assert_array_equal(a.velocities, b.velocities)
        np.testing.assert_array_equal(a.dimensions, b.dimensions)
        assert a.data["step"] == b.data["step"] and a.time == b.time


def test_the_analysis_takes_an_equation_of_state():
    """e_i = e(rho_i) comes from the EOS object: on a uniform lattice at rest with the 2D ideal
    gas's isentrope at another constant, P = K rho^2 (e = K rho), E_internal = N K rho and
    S_lab = S_lag = ln K (S_grid = rho ln K per area); with the polytrope P = K rho^3 (not the 2D
    ideal gas) E_internal = N K rho^2 / 2 and no entropy (NaN), with rho from the density sum
    itself (closed forms, not the code's own e); the paper's gas given explicitly gives the
    default's numbers bit for bit."""
    from pyspam.eos import IsomorphicIdealGas, Polytrope

    x, k = lattice(16), Lucy(6.0)
    v = np.zeros_like(x)
    rho = particle_fields(x, v, [16, 16], k)["rho"][0]
    q = frame_quantities(x, v, [16, 16], k, eos=Polytrope(K=0.7, gamma=2.0), grid_spacing=1.0)
    assert q["E_internal"] == pytest.approx(len(x) * 0.7 * rho, rel=1e-12)
    assert q["S_lab"] == pytest.approx(math.log(0.7), abs=1e-12)
    assert q["S_lag"] == pytest.approx(math.log(0.7), abs=1e-12)
    assert q["S_grid"] == pytest.approx(rho * math.log(0.7), rel=1e-10)
    q = frame_quantities(x, v, [16, 16], k, eos=Polytrope(K=0.7, gamma=3.0), grid_spacing=1.0)
    assert q["E_internal"] == pytest.approx(len(x) * 0.7 * rho**2 / 2, rel=1e-12)
    for key in ("S_lab", "S_lag", "S_grid", "S_gibbs"):
        assert math.isnan(q[key]), key
    default = frame_quantities(x, v, [16, 16], k, grid_spacing=1.0)
    explicit = frame_quantities(x, v, [16, 16], k, eos=IsomorphicIdealGas(D=1.0), grid_spacing=1.0)
    assert default == explicit
    class FourD:
        h, dim = 6.0, 4

    with pytest.raises(ParameterError, match="^kernel must be a 1D, 2D or 3D kernel"):
        SPAMAnalysis(_tiny_universe(), FourD())


def _tiny_universe():
    import MDAnalysis as mda

    u = mda.Universe.empty(4, trajectory=True, velocities=True)
    u.dimensions = [20.0, 20.0, 1.0, 90.0, 90.0, 90.0]
    return u.atoms

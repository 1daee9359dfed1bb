import json
import math

import numpy as np
import pytest

from pyspam.analysis import frame_quantities
from pyspam.errors import LammpsError, ParameterError
from pyspam.kernels import Lucy
from pyspam.lammps_engine import (CHECKPOINT_FILE, CHECKPOINT_RESTARTS, DUMP_FILE, INPUT_FILE,
                                  LOG_FILE, THERMO_FILE, checkpoint_interval, fill_template,
                                  load_lammps, run_free_expansion, sort_interval)
from pyspam.scenes import FreeExpansion
from pyspam.pair_spec import TableSpec


def run(tmp_path, x, v, lo, hi, h=6.0, dt=0.05, dump_every=10, frames=3, **kw):
    return run_free_expansion(tmp_path, x, v, lo, hi, pair=TableSpec(Lucy(h)), dt=dt,
                              dump_every=dump_every, frames=frames, **kw)


def uniform_lattice(side):
    g = np.arange(side) + 0.5
    gx, gy = np.meshgrid(g, g, indexing="ij")
    return np.column_stack([gx.ravel(), gy.ravel()])


def test_energy_conserved_short_run(tmp_path):
    """|energy_error| < 1e-5 over 400 steps at dt = 0.05 (velocity Verlet, table forces)."""
    scene = FreeExpansion(side=24)
    st = scene.initial_state()
    md = run(tmp_path, st.x, st.v, st.box_lo, st.box_hi, dump_every=100, frames=5)
    assert md.E_total[0] == pytest.approx(scene.n / 2, rel=1e-6)  # table energy error only
    assert np.max(np.abs(md.energy_error)) < 1e-5
    assert list(md.step) == [0, 100, 200, 300, 400]


def test_virial_pressure_is_the_equation_of_state(tmp_path):
    """A uniform lattice at rest: the MD virial pressure is (D^2/2m) rho0^2 = 1/2 (paper Sec. II)."""
    x = uniform_lattice(16)
    md = run(tmp_path, x, np.zeros_like(x), [0, 0], [16, 16], frames=2)
    assert md.press[0] == pytest.approx(0.5, abs=5e-4)
    assert md.ke[0] == 0.0


def test_self_term_bookkeeping(tmp_path):
    """LAMMPS PE + N m D^2 w(0)/2 equals sum_i m e_i of the SPAM density sums."""
    scene = FreeExpansion(side=12)
    st = scene.initial_state()
    md = run(tmp_path, st.x, st.v, st.box_lo, st.box_hi, frames=2)
    q = frame_quantities(st.x - st.box_lo, st.v, st.box, scene.kernel, grid_spacing=None)
    assert md.pe[0] + md.e_self == pytest.approx(q["E_internal"], rel=1e-6)


def test_dump_and_input_files(tmp_path):
    scene = FreeExpansion(side=8)
    st = scene.initial_state()
    md = run(tmp_path, st.x, st.v, st.box_lo, st.box_hi, dump_every=7, frames=4)
    text = (tmp_path / DUMP_FILE).read_text().splitlines()
    assert len(text) == 4 * (64 + 9)
    assert text[8] == "ITEM: ATOMS id x y z vx vy vz"
    ids = [int(line.split()[0]) for line in text[9:73]]
    assert ids == list(range(1, 65))
    vx = float(text[9].split()[4])
    assert vx == st.v[0, 0]  # full precision: the dump round-trips float64 exactly
    commands = (tmp_path / INPUT_FILE).read_text()
    assert "pair_style      table linear 20000" in commands and "\nrun 7\n" in commands
    assert "write_restart checkpoint-a.restart" in commands  # a checkpoint at every frame
    assert (tmp_path / LOG_FILE).exists()
    np.testing.assert_array_equal(md.step, [0, 7, 14, 21])


def test_coincident_particles_refused_before_lammps(tmp_path):
    """Two coincident particles are closer than any table's inner point (LAMMPS would abort) and
    give Lepton a NaN force: refused with a message that says what to use instead."""
    from pyspam.errors import PyspamError
    from pyspam.pair_spec import LeptonSpec

    x = uniform_lattice(14)
    x[1] = x[0]
    for pair in (TableSpec(Lucy(6.0)), LeptonSpec(Lucy(6.0))):
        with pytest.raises(PyspamError, match="particles 1 and 2 .*engine numpy") as err:
            run_free_expansion(tmp_path, x, np.zeros_like(x), [0, 0], [14, 14], pair=pair,
                               dt=0.05, dump_every=10, frames=2)
        assert "\n" not in str(err.value)


def test_lammps_error_is_one_line_and_keeps_files(tmp_path):
    """A LAMMPS abort mid-run (lost atoms at an absurd dt, with pyspam's own energy guard switched
    off): LAMMPS's own message in one line, what to change, and the run directory keeps the log,
    the input and the frames so far."""
    scene = FreeExpansion(side=16)
    st = scene.initial_state()
    with pytest.raises(LammpsError) as err:
        run_free_expansion(tmp_path, st.x, st.v, st.box_lo, st.box_hi, pair=TableSpec(Lucy(6.0)),
                           dt=12.8, dump_every=1, frames=6, energy_threshold=math.inf)
    msg = str(err.value)
    assert "\n" not in msg and "Lost atoms" in msg and "try --dt" in msg
    assert (tmp_path / LOG_FILE).exists() and (tmp_path / INPUT_FILE).exists()
    assert (tmp_path / DUMP_FILE).read_text().count("ITEM: TIMESTEP") >= 1


def test_energy_guard_stops_unstable_run(tmp_path):
    """Past the stability limit the run stops at the step where the energy error passes the
    threshold, names it, and suggests a dt from the stability estimate."""
    from pyspam.errors import InstabilityError

    scene = FreeExpansion(side=16)
    st = scene.initial_state()
    with pytest.raises(InstabilityError) as err:
        run_free_expansion(tmp_path, st.x, st.v, st.box_lo, st.box_hi, pair=TableSpec(Lucy(6.0)),
                           dt=3.2, dump_every=4, frames=6)
    assert err.value.step == 4
    assert "step 4" in str(err.value) and "try --dt 0.2" in str(err.value)


def test_template_takes_only_numbers_and_words():
    good = {"skin": 1.0, "dt": 0.05, "dump_every": 5, "sort_every": 5, "restart_every": 10,
            "restart_first": "checkpoint-b.restart", "restart_second": "checkpoint-a.restart"}
    lines = fill_template("free_expansion", good)
    assert "timestep        0.050000000000000003" in lines
    dump = {"dump_every": 5, "dump_file": "t.dump", "append": "no", "dump_delay": 0}
    assert any(line.startswith("dump ") and " t.dump " in line
               for line in fill_template("dump_text", dump))
    for name, values, key, bad in [
            ("dump_text", dump, "dump_file", "t.dump\nshell rm -rf /"),
            ("dump_text", dump, "dump_file", "a b"), ("dump_text", dump, "dump_file", "${x}"),
            ("free_expansion", good, "dt", "0.05"), ("free_expansion", good, "dump_every", True),
            ("dump_frames", {"dump_every": 5, "dump_delay": 0}, "dump_delay", "0 shell ls")]:
        with pytest.raises(TypeError):
            fill_template(name, {**values, key: bad})
    with pytest.raises(ParameterError):
        fill_template("free_expansion", {**good, "dt": math.nan})
    with pytest.raises(KeyError):
        fill_template("free_expansion", {k: v for k, v in good.items() if k != "dt"})


def test_lepton_and_table_agree(tmp_path):
    """The exact Lepton formula and the table give the same forces within the table's measured
    error, and the same energy within its energy error (per pair, times the pair count)."""
    from pyspam.lammps_engine import lammps_forces
    from pyspam.pair_spec import LeptonSpec

    rng = np.random.default_rng(5)
    x = rng.uniform(0, 14, (200, 2))
    k = Lucy(6.0)
    (tmp_path / "t").mkdir(), (tmp_path / "l").mkdir()
    table = TableSpec(k)
    ft, pet, _ = lammps_forces(tmp_path / "t", x, [0, 0], [14, 14], table)
    fl, pel, _ = lammps_forces(tmp_path / "l", x, [0, 0], [14, 14], LeptonSpec(k))
    err = table.measured_error(tmp_path / "t")
    n_pairs = 200 * 199 / 2 * np.pi * 36 / 196  # upper estimate of pairs within h
    assert np.max(np.abs(ft - fl)) < 60 * err["table_force_error"] * table.force_max
    assert abs(pet - pel) < n_pairs * err["table_energy_error"] * table.energy_max
    assert np.max(np.abs(ft - fl)) > 0  # they are different evaluations
    np.testing.assert_allclose(fl.sum(axis=0), 0.0, atol=1e-12)


@pytest.mark.parametrize("every, sort", [(128, 128), (62, 62), (300, 100), (5000, 100),
                                         (150, 75), (1009, 1009), (7, 7)])
def test_sort_interval_divides_the_frame_interval(every, sort):
    """The frames' steps are sort steps (a resumed run's set-up sorts), about 100 steps apart."""
    assert sort_interval(every) == sort and every % sort == 0


def restart_step(path) -> int:
    """The step a LAMMPS restart file holds (read back)."""
    lmp = load_lammps()(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
    try:
        lmp.command(f"read_restart {path}")
        return lmp.extract_global("ntimestep")
    finally:
        lmp.close()


def test_frames_go_on_without_set_ups_and_each_checkpoint_holds_its_step(tmp_path):
    """After the guard's chunk the frames' runs go on without LAMMPS's set-up (``pre no``), and
    the checkpoint names the restart file LAMMPS wrote on the last frame's step (read back)."""
    scene = FreeExpansion(side=8)
    st = scene.initial_state()
    run(tmp_path, st.x, st.v, st.box_lo, st.box_hi, dump_every=7, frames=4)
    lines = (tmp_path / INPUT_FILE).read_text().splitlines()
    assert [c for c in lines if c.startswith("run ")] == ["run 0", "run 7", "run 7 pre no",
                                                          "run 7 pre no"]
    assert "atom_modify     sort 7 0.0" in lines
    ckpt = json.loads((tmp_path / CHECKPOINT_FILE).read_text())
    assert ckpt["frame"] == 3 and ckpt["restart_file"] == CHECKPOINT_RESTARTS[1]
    for name, step in zip(CHECKPOINT_RESTARTS, (14, 21)):  # frames 2 and 3, alternating
        assert restart_step(tmp_path / name) == step, name


@pytest.mark.parametrize("every, frames", [(128, 8), (1024, 1), (16, 62), (5000, 1), (300, 3),
                                           (7, 143)])
def test_checkpoints_come_about_a_thousand_steps_apart(every, frames):
    assert checkpoint_interval(every) == frames


def test_checkpoints_every_few_frames_and_a_resume_repeats_the_frames_after_the_last(tmp_path):
    """With a checkpoint every second frame LAMMPS writes its restart files on those frames'
    steps only; checkpoint.json counts every frame and names the last checkpoint (frame 4 of
    0-5). Resumed from it, the run repeats frame 5 and ends bit for bit as the whole run did:
    positions, velocities, thermo and the dump's bytes."""
    st = FreeExpansion(side=8).initial_state()
    whole = run(tmp_path, st.x, st.v, st.box_lo, st.box_hi, dump_every=7, frames=6,
                checkpoint_every=2)
    assert "restart         14 checkpoint-b.restart checkpoint-a.restart" in (
        tmp_path / INPUT_FILE).read_text().splitlines()
    ckpt = json.loads((tmp_path / CHECKPOINT_FILE).read_text())
    assert (ckpt["frame"], ckpt["checkpoint_frame"], ckpt["checkpoint_step"]) == (5, 4, 28)
    assert ckpt["restart_file"] == CHECKPOINT_RESTARTS[0] and ckpt["checkpoint_every"] == 2
    assert [restart_step(tmp_path / f) for f in CHECKPOINT_RESTARTS] == [28, 14]
    dump = (tmp_path / DUMP_FILE).read_bytes()
    again = run(tmp_path, st.x, st.v, st.box_lo, st.box_hi, dump_every=7, frames=6,
                checkpoint_every=1, resume=True)  # the checkpoint's interval, not this one
    assert "restart         14 " in (tmp_path / INPUT_FILE).read_text()
    for name in ("x_final", "v_final", "step", "pe", "ke", "press"):
        np.testing.assert_array_equal(getattr(again, name), getattr(whole, name), err_msg=name)
    assert (tmp_path / DUMP_FILE).read_bytes() == dump


def test_a_checkpoint_whose_restart_file_holds_another_step_is_refused(tmp_path):
    scene = FreeExpansion(side=8)
    st = scene.initial_state()
    run(tmp_path, st.x, st.v, st.box_lo, st.box_hi, dump_every=7, frames=4)
    path = tmp_path / CHECKPOINT_FILE
    ckpt = json.loads(path.read_text())
    ckpt.update(frame=1, checkpoint_frame=1, checkpoint_step=7)
    path.write_text(json.dumps(ckpt))  # frame 1's checkpoint, naming frame 3's restart file
    thermo = (tmp_path / THERMO_FILE).read_bytes()
    with pytest.raises(LammpsError, match="holds step 21, not the checkpoint's 7"):
        run_free_expansion(tmp_path, st.x, st.v, st.box_lo, st.box_hi, pair=TableSpec(Lucy(6.0)),
                           dt=0.05, dump_every=7, frames=4, resume=True)
    assert (tmp_path / THERMO_FILE).read_bytes() == thermo  # the record kept as it was


def thermo_rows(run_dir):
    return [json.loads(line) for line in (run_dir / THERMO_FILE).read_text().splitlines()]


def test_the_thermo_is_appended_a_line_a_frame_and_checkpoint_json_does_not_grow(tmp_path):
    """Each frame appends [step, pe, ke, press] to THERMO_FILE, the run's own float64 numbers
    bit for bit; checkpoint.json holds no per-frame lists, so rewriting it at every frame costs
    the same at frame 40 as at frame 4 (it held the whole record once: 3.8 s of a 23 s run of
    1001 frames, issue 17)."""
    st = FreeExpansion(side=8).initial_state()
    sizes = {}
    for frames in (4, 40):
        out = tmp_path / f"f{frames}"
        md = run(out, st.x, st.v, st.box_lo, st.box_hi, dump_every=3, frames=frames)
        rows = thermo_rows(out)
        assert len(rows) == frames
        for i, key in enumerate(("step", "pe", "ke", "press")):
            np.testing.assert_array_equal([r[i] for r in rows], getattr(md, key), err_msg=key)
        ckpt = json.loads((out / CHECKPOINT_FILE).read_text())
        assert ckpt["frame"] == frames - 1 and not set(ckpt) & {"step", "pe", "ke", "press"}
        sizes[frames] = len((out / CHECKPOINT_FILE).read_bytes())
    assert abs(sizes[40] - sizes[4]) < 40, sizes  # digits of the frame and step numbers only


def test_a_run_checkpointed_with_its_thermo_in_checkpoint_json_resumes_as_before(tmp_path):
    """A run directory from before THERMO_FILE (the record's lists in checkpoint.json) resumes to
    the same thermo, and goes on with THERMO_FILE."""
    st = FreeExpansion(side=8).initial_state()
    whole = run(tmp_path, st.x, st.v, st.box_lo, st.box_hi, dump_every=7, frames=6,
                checkpoint_every=2)
    rows = thermo_rows(tmp_path)
    path = tmp_path / CHECKPOINT_FILE
    ckpt = json.loads(path.read_text())
    ckpt.update({k: [r[i] for r in rows] for i, k in enumerate(("step", "pe", "ke", "press"))})
    path.write_text(json.dumps(ckpt, indent=1, sort_keys=True))
    (tmp_path / THERMO_FILE).unlink()
    again = run(tmp_path, st.x, st.v, st.box_lo, st.box_hi, dump_every=7, frames=6, resume=True)
    for name in ("step", "pe", "ke", "press", "x_final"):
        np.testing.assert_array_equal(getattr(again, name), getattr(whole, name), err_msg=name)
    assert thermo_rows(tmp_path) == rows


@pytest.mark.parametrize("damage, match", [
    ("short", "its thermo record holds 3 frames, not the 5 up to the checkpoint"),
    ("garbled", "line 2 of .* is not a frame's thermo"),
    ("missing", "is missing")])
def test_a_resume_whose_thermo_record_is_damaged_is_refused_and_loses_nothing(tmp_path, damage,
                                                                             match):
    st = FreeExpansion(side=8).initial_state()
    run(tmp_path, st.x, st.v, st.box_lo, st.box_hi, dump_every=7, frames=6, checkpoint_every=2)
    path = tmp_path / THERMO_FILE
    lines = path.read_text().splitlines(keepends=True)
    if damage == "missing":
        path.unlink()
    else:
        path.write_text("".join(lines[:3]) if damage == "short"
                        else lines[0] + "[1, 2\n" + "".join(lines[2:]))
    kept = {f: (tmp_path / f).read_bytes() for f in (CHECKPOINT_FILE, DUMP_FILE)}
    kept_thermo = path.read_bytes() if path.exists() else None
    with pytest.raises(LammpsError, match=match):
        run(tmp_path, st.x, st.v, st.box_lo, st.box_hi, dump_every=7, frames=6, resume=True)
    assert {f: (tmp_path / f).read_bytes() for f in kept} == kept
    assert (path.read_bytes() if path.exists() else None) == kept_thermo

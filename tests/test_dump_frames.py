"""The dump as binary frames made into the text dump beside the MD (issue 17, pyspam.dump_frames):
the text dump's bytes are those LAMMPS writes itself, in every cell and dimension; frames the
analysis process did not format are formatted by the pipeline; a run killed outright resumes
bit for bit; a damaged frame is refused by name."""

import signal
import struct
import subprocess
import sys
import time

import numpy as np
import pytest

from helpers import assert_identical_runs, run_here, wait_for, wait_for_frames
from pyspam.dump_frames import FRAMES_DIR, frame_steps, read_binary_frame
from pyspam.errors import DumpError
from pyspam.runs import expand
from pyspam.scenes import FreeExpansion

#: a square cell, a triclinic (hexagonal) one and 3D
CELLS = [FreeExpansion(side=16, t_end=0.5, frames=9),
         FreeExpansion(side=16, t_end=0.5, frames=5, cell="hex"),
         FreeExpansion(dim=3, side=8, h=4.0, t_end=0.2, frames=3)]


@pytest.mark.parametrize("scene", CELLS, ids=["square", "hex", "3d"])
def test_text_dump_formatted_beside_is_the_one_lammps_writes(tmp_path, scene):
    beside = expand(scene, tmp_path / "beside")  # binary frames, formatted by the worker
    direct = expand(scene, tmp_path / "direct", concurrent_analysis=False)  # LAMMPS's text dump
    assert "frames/trajectory.*.bin" in (tmp_path / "beside" / "in.lammps").read_text()
    assert "trajectory.lammpstrj.part" in (tmp_path / "direct" / "in.lammps").read_text()
    assert_identical_runs(tmp_path / "beside", tmp_path / "direct")  # series and dump bytes
    assert beside.attrs["analysis_beside_md"] and not direct.attrs["analysis_beside_md"]
    assert not (tmp_path / "beside" / FRAMES_DIR).exists()  # every frame converted, then removed


@pytest.mark.parametrize("scene", CELLS, ids=["square", "hex", "3d"])
def test_a_binary_frame_gives_the_timestep_its_text_gives(tmp_path, scene):
    """The analysis process analyses each binary frame from its doubles (set_frame), not from
    the text it formats: the Timestep is, bit for bit, the one the text dump reads back as."""
    from MDAnalysis.coordinates.timestep import Timestep

    from pyspam.dump_frames import complete_text_dump, frame_path
    from pyspam.dump_reader import FastDumpReader, set_frame
    from pyspam.lammps_engine import run_free_expansion
    from pyspam.pair_spec import TableSpec

    run = tmp_path / "run"
    st = scene.initial_state()
    run_free_expansion(run, st.x, st.v, st.box_lo, st.box_hi, pair=TableSpec(scene.kernel),
                       dt=scene.dt, dump_every=scene.dump_every, frames=scene.frames,
                       tilt=st.tilt, binary_frames=True)
    from_binary = []
    for k, step in enumerate(frame_steps(run)):
        frame = read_binary_frame(frame_path(run, step))
        ts = Timestep(scene.n, velocities=True, dt=scene.dt)
        ts.frame = k
        set_frame(ts, frame.step, frame.bounds, frame.tilt if frame.triclinic else None,
                  frame.data[:, 1:4], frame.data[:, 4:7])
        from_binary.append(ts.copy())
    assert len(from_binary) == scene.frames and bool(from_binary[0].triclinic_dimensions[1, 0]) \
        == (scene.cell == "hex")
    complete_text_dump(run, scene.n, scene.dim, scene.dump_every)
    reader = FastDumpReader(run / "trajectory.lammpstrj.part", dt=scene.dt)
    assert reader.n_frames == scene.frames
    for a, b in zip(from_binary, reader):
        assert a.frame == b.frame and a.data["step"] == b.data["step"] and a.time == b.time
        for name in ("positions", "velocities", "dimensions"):
            x, y = getattr(a, name), getattr(b, name)
            assert x.dtype == y.dtype == np.float32 and np.array_equal(x, y), name


def _one_frame(tmp_path):
    scene = FreeExpansion(side=12, t_end=0.25, frames=3)
    run = tmp_path / "run"
    from pyspam.lammps_engine import run_free_expansion
    from pyspam.pair_spec import TableSpec

    st = scene.initial_state()
    run_free_expansion(run, st.x, st.v, st.box_lo, st.box_hi, pair=TableSpec(scene.kernel),
                       dt=scene.dt, dump_every=scene.dump_every, frames=scene.frames,
                       binary_frames=True)
    assert frame_steps(run) == [0, scene.dump_every, 2 * scene.dump_every]
    assert not (run / "trajectory.lammpstrj").exists()  # the caller's to finish
    return scene, run / FRAMES_DIR / "trajectory.0.bin"


def test_binary_frame_read_exactly_and_damage_refused(tmp_path):
    scene, path = _one_frame(tmp_path)
    frame = read_binary_frame(path)
    st = scene.initial_state()
    assert frame.step == 0 and frame.columns == ("id", "x", "y", "z", "vx", "vy", "vz")
    assert (frame.data[:, 0] == range(1, scene.n + 1)).all()
    assert (frame.data[:, 1:3] == st.x).all() and (frame.data[:, 4:6] == st.v).all()  # exact
    data = path.read_bytes()
    cut = tmp_path / "cut.bin"
    cut.write_bytes(data[:len(data) // 2])
    with pytest.raises(DumpError, match="cut short"):
        read_binary_frame(cut)
    other = tmp_path / "other.bin"
    other.write_bytes(struct.pack("<q", -8) + b"DUMPATOM" + data[18:])
    with pytest.raises(DumpError, match="not a LAMMPS dump custom binary"):
        read_binary_frame(other)


def test_killed_run_resumes_bit_for_bit(tmp_path):
    """SIGKILL of the pipeline (a lost job): the analysis process ends with it, binary frames
    and a begun text dump, maybe cut mid-frame, are left; resume formats the frames up to the
    checkpoint, drops the later ones, and gives the uninterrupted run's results and dump bytes."""
    # N = 1600, MD 5.9 s here: the analysis process, its imports paid, starts formatting the
    # frames as text at frame 26-28 of 41 (measured), so the kill finds frames of both kinds
    args = ["--side", 40, "--t-end", 2.0, "--frames", 41, "--quiet"]
    whole = tmp_path / "whole"
    assert run_here("expand", *args, "--out", whole).returncode == 0
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "pyspam.cli", "expand", *map(str, args),
                             "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    part = out / "trajectory.lammpstrj.part"
    wait_for_frames(out, 12, proc)
    wait_for(lambda: part.exists() and part.stat().st_size > 0, proc,
             what="the analysis process did not start the text dump mid-run")
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=60)
    assert not (out / "trajectory.lammpstrj").exists()  # the run never finished its dump
    # the analysis process died with the pipeline: nothing formats frames behind resume's back
    left, size = frame_steps(out), part.stat().st_size
    time.sleep(1.0)
    assert frame_steps(out) == left and (part.stat().st_size if part.exists() else 0) == size
    p = run_here("expand", "--resume", out, "--quiet")
    assert p.returncode == 0, p.stderr
    assert_identical_runs(out, whole)
    assert not (out / FRAMES_DIR).exists()


def test_force_clears_old_frames_only(tmp_path):
    """--force over a run directory removes an old run's binary frames, not other files."""
    from pyspam.dump_frames import clear_frames, frame_path

    (tmp_path / FRAMES_DIR).mkdir()
    frame_path(tmp_path, 128).write_bytes(b"old")
    mine = tmp_path / FRAMES_DIR / "notes.txt"
    mine.write_text("a user's file")
    clear_frames(tmp_path)
    assert frame_steps(tmp_path) == [] and mine.read_text() == "a user's file"
    mine.unlink()
    clear_frames(tmp_path)
    assert not (tmp_path / FRAMES_DIR).exists()


def test_text_dump_cut_to_no_frame(tmp_path):
    """A worker killed after writing frame 0's text but before deleting its binary file: the
    text dump is cut to zero frames (finalize_dump kept one frame when asked for none) and frame
    0 is formatted again, once."""
    from pyspam.dump_frames import complete_text_dump
    from pyspam.lammps_session import DUMP_PART, reopen_dump

    scene, path = _one_frame(tmp_path)
    run = path.parent.parent
    frame0 = path.read_bytes()
    complete_text_dump(run, scene.n, 2, scene.dump_every)  # all three frames into the text
    whole = (run / DUMP_PART).read_bytes()
    assert reopen_dump(run, scene.n, 0) == 0 and (run / DUMP_PART).read_bytes() == b""
    (run / DUMP_PART).write_bytes(whole)
    (run / FRAMES_DIR / "trajectory.0.bin").write_bytes(frame0)  # its binary, not yet deleted
    assert complete_text_dump(run, scene.n, 2, scene.dump_every) == 1
    first = b"".join(whole.splitlines(keepends=True)[:scene.n + 9])
    assert (run / DUMP_PART).read_bytes() == first  # frame 0, whole and once


@pytest.mark.parametrize("boundary, dim", [("p p p", 2), ("f f p", 2), ("s s p", 2), ("m m p", 2),
                                           ("fs sm p", 2), ("pp fm sf", 3)])
def test_text_frame_gives_the_boundary_lammps_gives(tmp_path, boundary, dim):
    """The binary frame's boundary flags (0 p, 1 f, 2 s, 3 m) become the text header's letters as
    LAMMPS's own text dump writes them, for every style (pyspam's runs are periodic)."""
    from pyspam.dump_frames import TextDump
    from pyspam.lammps_engine import load_lammps
    from pyspam.lammps_session import DUMP_PART

    lmp = load_lammps()(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
    for c in ("units lj", f"dimension {dim}", "atom_style atomic", f"boundary {boundary}",
              "lattice sq 1.0" if dim == 2 else "lattice sc 1.0",
              "region box block 0 4 0 4 " + ("-0.5 0.5" if dim == 2 else "0 4"),
              "create_box 1 box", "create_atoms 1 box", "mass 1 1.0",
              "displace_atoms all random 0.2 0.2 0.0 4821", "velocity all create 1.0 9137",
              "pair_style zero 1.0", "pair_coeff * *"):
        lmp.command(c)
    cols = "id x y z vx vy vz"
    lmp.command(f"write_dump all custom {tmp_path}/lammps.txt {cols} modify sort id "
                "format float %.17g")
    lmp.command(f"write_dump all custom {tmp_path}/frame.bin {cols} modify sort id")
    lmp.close()
    with TextDump(tmp_path, dim) as text:
        text.append(tmp_path / "frame.bin")
    ours = (tmp_path / DUMP_PART).read_text()
    assert ours == (tmp_path / "lammps.txt").read_text()
    assert ours.splitlines()[4] == "ITEM: BOX BOUNDS " + " ".join(
        b if len(b) == 2 else 2 * b for b in boundary.split())

"""``pyspam movie``: one movie frame per dumped frame (read back from the GIF and the MP4), the
progress bar and ``--quiet``, and bad input as one line, exit status 2, nothing written."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from PIL import Image

from helpers import main_status, run_main
from pyspam.kernels import Lucy
from pyspam.movie import frame_fields, make_movie
from pyspam.results import read_results


#: the run's frames: fewer than the default 41, since drawing them is most of what these tests cost
FRAMES = 11


@pytest.fixture(scope="module")
def run16(tmp_path_factory):
    """A quick run: ``pyspam expand --side 16 --frames 11 --quiet --out DIR``."""
    out = tmp_path_factory.mktemp("movie") / "run16"
    code = main_status(["expand", "--side", "16", "--frames", FRAMES, "--quiet", "--out", out])
    assert code == 0
    return out


def dumped_frames(dump) -> int:
    """Frames in a LAMMPS text dump, counted from its headers (not through MDAnalysis)."""
    with open(dump) as fh:
        return sum(line.startswith("ITEM: TIMESTEP") for line in fh)


def test_gif_has_one_frame_per_dumped_frame(run16, tmp_path, capsys):
    gif = tmp_path / "all.gif"
    code, out, err = run_main(["movie", run16, "--field", "all", "--fps", 20, "--dpi", 40,
                               "--out", gif, "--quiet"], capsys)
    assert code == 0, err
    assert err == ""  # --quiet: no progress bar
    frames = dumped_frames(run16 / "trajectory.lammpstrj")
    assert frames == FRAMES == len(read_results(run16 / "results.h5")[1]["S_lag"])
    assert f"wrote {gif} ({frames} frames, all" in out
    with Image.open(gif) as im:
        assert im.n_frames == frames
        assert im.info["duration"] == 50  # 20 frames per second
        im.seek(0)
        first = np.asarray(im.convert("L"), dtype=float)
        im.seek(frames - 1)
        last = np.asarray(im.convert("L"), dtype=float)
    assert first.shape == last.shape and np.mean(first != last) > 0.01  # the gas moved
    assert not list(tmp_path.glob(".*tmp*"))  # no temporary file left


def test_mp4_when_asked_with_a_progress_bar(run16, tmp_path, capsys):
    import imageio_ffmpeg

    mp4 = tmp_path / "particles.mp4"
    code, out, err = run_main(["movie", run16 / "trajectory.lammpstrj", "--fps", 10, "--dpi", 40,
                               "--out", mp4], capsys)
    assert code == 0, err
    # the progress bar, to its end
    assert "movie particles (mp4)" in err and f"{FRAMES}/{FRAMES}" in err
    n, secs = imageio_ffmpeg.count_frames_and_secs(str(mp4))
    assert n == dumped_frames(run16 / "trajectory.lammpstrj")
    assert secs == pytest.approx(n / 10, abs=0.15)


def test_grid_fields_hold_the_mass(run16):
    """The density panel integrates to the particles' mass (N m, m = 1), also for a hexagonal cell
    drawn as the rectangle that holds it twice (2N)."""
    from pyspam.analysis import open_dump

    u = open_dump(run16 / "trajectory.lammpstrj", dt=0.05)
    u.trajectory[FRAMES // 2]
    box = u.dimensions[:2].astype(float)
    f = frame_fields(u.atoms.positions, u.atoms.velocities, box, 0.0, Lucy(6.0), 1.0)
    dA = np.prod(f["extent"]) / f["density"].size
    assert f["density"].sum() * dA == pytest.approx(u.atoms.n_atoms, rel=1e-5)  # quadrature
    assert np.all(f["comoving-energy"] >= 0) and f["comoving-energy"].max() > 0
    side = 20.0
    hexbox = (side, side * np.sqrt(3) / 2)
    rng = np.random.default_rng(0)
    x = rng.random((300, 2)) * hexbox
    g = frame_fields(x, rng.normal(size=(300, 2)), hexbox, side / 2, Lucy(3.0), 0.5)
    assert g["x"].shape == (600, 2)
    assert tuple(g["extent"]) == pytest.approx((side, 2 * hexbox[1]))
    dA = np.prod(g["extent"]) / g["density"].size
    assert g["density"].sum() * dA == pytest.approx(600, rel=1e-4)


@pytest.mark.parametrize("options, says", [
    (["--field", "speed"], "--field must be one of particles, density, comoving-energy, all"),
    (["--fps", "0"], "--fps must be a finite number > 0"),
    (["--fps", "500"], "--fps must be a number in (0, 100]"),
    (["--dpi", "5"], "--dpi must be an integer in [20, 300]"),
    (["--grid", "-1"], "--grid must be a finite number > 0"),
])
def test_bad_options_are_one_line_and_exit_2(run16, tmp_path, capsys, options, says):
    out = tmp_path / "m.gif"
    code, stdout, err = run_main(["movie", run16, *options, "--out", out, "--quiet"], capsys)
    assert code == 2 and stdout == ""
    assert err.startswith(f"pyspam movie: {says}") and err.count("\n") == 1, err
    assert not out.exists()


def test_nothing_is_overwritten_and_the_suffix_is_checked(run16, tmp_path, capsys):
    old = tmp_path / "old.gif"
    old.write_bytes(b"keep me")
    code, _, err = run_main(["movie", run16, "--out", old, "--quiet"], capsys)
    assert code == 2 and "exists; use --force" in err and err.count("\n") == 1
    assert old.read_bytes() == b"keep me"
    code, _, err = run_main(["movie", run16, "--out", tmp_path / "m.png", "--quiet"], capsys)
    assert code == 2 and "--out must be a file name ending in .gif or .mp4" in err
    code, _, err = run_main(["movie", tmp_path / "nothing", "--out", tmp_path / "m.gif"], capsys)
    assert code == 2 and err.startswith("pyspam movie: run must be a run directory")


def test_a_dump_without_velocities_is_one_line_and_exit_2(run16, tmp_path, capsys):
    """The comoving energy needs vx, vy (and MDAnalysis's reader vz): a dump without them is
    refused by name, before anything is written."""
    run = tmp_path / "novel"
    run.mkdir()
    shutil.copy(run16 / "results.h5", run / "results.h5")
    with open(run16 / "trajectory.lammpstrj") as src, \
            open(run / "trajectory.lammpstrj", "w") as dst:
        for line in src:
            words = line.split()
            if line.startswith("ITEM: ATOMS"):
                dst.write("ITEM: ATOMS id x y z\n")
            elif len(words) == 7 and not line.startswith("ITEM"):
                dst.write(" ".join(words[:4]) + "\n")
            else:
                dst.write(line)
    out = tmp_path / "m.gif"
    code, stdout, err = run_main(["movie", run, "--out", out, "--quiet"], capsys)
    assert code == 2 and stdout == "" and "Traceback" not in err
    assert err.count("\n") == 1 and "lacks column(s) vx vy vz" in err, err
    assert not out.exists()


def test_a_dump_that_does_not_match_its_results_is_refused(run16, tmp_path, capsys):
    run = tmp_path / "short"
    run.mkdir()
    shutil.copy(run16 / "results.h5", run / "results.h5")
    lines = (run16 / "trajectory.lammpstrj").read_text().splitlines(keepends=True)
    (run / "trajectory.lammpstrj").write_text("".join(lines[:10 * (256 + 9)]))
    code, _, err = run_main(["movie", run, "--out", tmp_path / "m.gif", "--quiet"], capsys)
    assert code == 2 and "(10 frames of 256 atoms) does not match" in err, err
    (run / "results.h5").unlink()
    code, _, err = run_main(["movie", run, "--out", tmp_path / "m.gif", "--quiet"], capsys)
    assert code == 2 and "no results.h5 beside" in err and "pyspam analyze" in err


def test_the_api_returns_what_it_wrote(run16, tmp_path):
    movie = make_movie(run16, tmp_path / "rho.gif", field="comoving-energy", fps=25, dpi=30)
    assert movie.frames == FRAMES and movie.field == "comoving-energy"
    assert movie.path == tmp_path / "rho.gif" and movie.path.stat().st_size > 1000


def test_a_3d_run_is_refused_by_name(tmp_path, capsys):
    run = tmp_path / "cube"
    assert main_status(["expand", "--dim", "3", "--side", "6", "--h", "4", "--quiet",
                        "--out", run]) == 0
    capsys.readouterr()
    code, _, err = run_main(["movie", run, "--out", tmp_path / "m.gif", "--quiet"], capsys)
    assert code == 2 and err == "pyspam movie: run must be a 2D run (the movie draws the xy " \
        "plane), got 'a 3D run'\n"
    assert not (tmp_path / "m.gif").exists()

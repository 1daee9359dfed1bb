"""Engine layer, LAMMPS: the dump written as binary frames and made into the text dump beside the
MD.

Formatting the text dump (seven columns at ``%.17g``) cost LAMMPS 0.25 s of the default run's
5.7 s, against 0.01 s for the same frames as binary files (``benchmarks/lammps_variants.py``,
issue 17), and LAMMPS does it on the MD's own core. So when the analysis runs in a second process
(:mod:`pyspam.analysis_worker`), LAMMPS writes each frame as a binary file
(``frames/trajectory.<step>.bin``: exact doubles, sorted by id, ``lammps_inputs/dump_frames.in``)
and that process appends it to the text dump (:class:`TextDump`) with the compiled formatter of
:mod:`pyspam.text_frame`, which writes the very bytes LAMMPS writes directly (tested against a
text dump of the same run, square, hexagonal and 3D, and for every boundary style) in a fifth of
the time LAMMPS's own ``write_dump`` takes (10 ms against 50 ms a frame at N = 16384, the binary
frame 1 ms: ``benchmarks/text_dump_cost.py``); on two cores taken by the MD's threads, the time
a LAMMPS formatting there took was the MD's.
Frames the analysis process did not convert (it failed, the run was interrupted, or the
process was killed) are converted by the pipeline itself (:func:`complete_text_dump`); a
resumed run converts those up to its checkpoint first. The text dump stays the one trajectory
users and ``pyspam analyze`` read; the binary files are deleted once converted.
"""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import DumpError
from .lammps_session import DUMP_PART, reopen_dump

FRAMES_DIR = "frames"
#: the columns of the dump, in the order the analysis reads them
COLUMNS = ("id", "x", "y", "z", "vx", "vy", "vz")
_MAGIC = b"DUMPCUSTOM"


def frame_steps(run_dir) -> list[int]:
    """The steps of the binary frames waiting in ``run_dir/frames``, in order."""
    d = Path(run_dir) / FRAMES_DIR
    if not d.is_dir():
        return []
    steps = []
    for f in d.iterdir():
        parts = f.name.split(".")
        if len(parts) == 3 and parts[0] == "trajectory" and parts[2] == "bin" and parts[1].isdigit():
            steps.append(int(parts[1]))
    return sorted(steps)


def frame_path(run_dir, step: int) -> Path:
    return Path(run_dir) / FRAMES_DIR / f"trajectory.{int(step)}.bin"


@dataclass
class BinaryFrame:
    """One frame of a LAMMPS ``dump custom`` binary file (format revision 2)."""

    step: int
    triclinic: int
    bounds: np.ndarray  # xlo xhi ylo yhi zlo zhi (the bounding box if triclinic)
    tilt: np.ndarray    # xy xz yz (zeros if not triclinic)
    columns: tuple
    data: np.ndarray    # (natoms, len(columns)), float64
    boundary: str = "pp pp pp"  # as the text dump's header gives it


def read_binary_frame(path) -> BinaryFrame:
    """Read a one-frame LAMMPS binary dump file (``dump custom`` to a ``.bin`` name): a
    negative magic-string length, ``DUMPCUSTOM``, endianness 1, revision 2, then the step, the
    atom count, the box, the columns and the data in chunks (one per writing rank)."""
    buf = Path(path).read_bytes()
    pos = 0

    def take(fmt: str):
        nonlocal pos
        try:
            out = struct.unpack_from("<" + fmt, buf, pos)
        except struct.error:
            raise DumpError(f"{path}: a binary frame cut short at byte {pos}") from None
        pos += struct.calcsize("<" + fmt)
        return out if len(out) > 1 else out[0]

    magic_len = -take("q")
    if buf[pos:pos + magic_len] != _MAGIC:
        raise DumpError(f"{path}: not a LAMMPS dump custom binary file")
    pos += magic_len
    endian, revision = take("ii")
    if (endian, revision) != (1, 2):
        raise DumpError(f"{path}: binary dump endianness {endian} / revision {revision} "
                        "(this reader knows 1 / 2)")
    step, natoms, triclinic = take("q"), take("q"), take("i")
    flags = take("6i")  # the boundary flags: 0 p, 1 f, 2 s, 3 m, lower and upper per axis
    try:
        boundary = " ".join("pfsm"[flags[2 * k]] + "pfsm"[flags[2 * k + 1]] for k in range(3))
    except IndexError:
        raise DumpError(f"{path}: boundary flags {flags} unknown") from None
    bounds = np.array(take("6d"))
    tilt = np.array(take("3d")) if triclinic else np.zeros(3)
    size_one = take("i")
    n_units = take("i")  # the unit style (empty unless dump_modify units yes)
    pos += n_units
    if take("b"):  # the time (dump_modify time yes)
        take("d")
    n_col = take("i")
    columns = tuple(buf[pos:pos + n_col].decode().split())
    pos += n_col
    chunks = []
    for _ in range(take("i")):
        n = take("i")
        if pos + 8 * n > len(buf):
            raise DumpError(f"{path}: a binary frame cut short at byte {pos}")
        chunks.append(np.frombuffer(buf, "<f8", n, pos))
        pos += 8 * n
    data = np.concatenate(chunks) if chunks else np.empty(0)
    if pos != len(buf) or data.size != natoms * size_one or len(columns) != size_one:
        raise DumpError(f"{path}: a binary frame of {natoms} atoms x {size_one} columns does not "
                        f"match its {data.size} values and columns {columns}")
    return BinaryFrame(int(step), int(triclinic), bounds, tilt, columns,
                       data.reshape(int(natoms), int(size_one)), boundary)


class TextDump:
    """Appends binary frames to the run's text dump (``trajectory.lammpstrj.part``) as LAMMPS's
    ``dump custom`` with ``format float %.17g`` and ``sort id`` writes them
    (:func:`pyspam.text_frame.format_frame`).

    The first frame fixes the atom count and, for an orthogonal box, the box; a later frame that
    differs, lacks an atom or is not sorted by id is refused by name. Use as a context manager;
    :meth:`append` converts one binary frame and deletes it.
    """

    def __init__(self, run_dir, dim: int):
        self.run_dir = Path(run_dir).resolve()
        self.dim = int(dim)
        self.n = None
        self._bounds = None
        self._out = None

    def __enter__(self):
        self._out = open(self.run_dir / DUMP_PART, "ab")
        return self

    def __exit__(self, *exc):
        if self._out is not None:
            self._out.close()
            self._out = None
        return False

    def append(self, path) -> BinaryFrame:
        """Append the binary frame at ``path`` to the text dump, then delete it; returns it."""
        from .text_frame import format_frame

        frame = read_binary_frame(path)
        n = len(frame.data) if self.n is None else self.n
        if frame.columns != COLUMNS or len(frame.data) != n:
            raise DumpError(f"{path}: columns {frame.columns} for {len(frame.data)} atoms; the "
                            f"run dumps {COLUMNS} for {n}")
        if not np.array_equal(frame.data[:, 0], np.arange(1, n + 1)):
            raise DumpError(f"{path}: atoms not sorted by id")
        if not frame.triclinic:
            if self._bounds is None:
                self._bounds = frame.bounds
            elif not np.array_equal(frame.bounds, self._bounds):
                raise DumpError(f"{path}: the box {frame.bounds.tolist()} is not the run's "
                                f"{self._bounds.tolist()}")
        self.n = n
        self._out.write(format_frame(frame.step, frame.bounds, frame.tilt, frame.triclinic,
                                     frame.data[:, 0].astype(np.int64), frame.data[:, 1:],
                                     COLUMNS, frame.boundary))
        self._out.flush()  # the frame is whole in the file before the analysis says so
        os.unlink(path)
        return frame


def complete_text_dump(run_dir, n_atoms: int, dim: int, dump_every: int,
                       up_to: int | None = None) -> int:
    """Convert the binary frames still waiting (those at steps up to ``up_to``, if given; later
    ones are deleted) after cutting the text dump to the whole frames before the first of them;
    returns the frames converted. The text dump keeps its ``.part`` name."""
    steps = frame_steps(run_dir)
    if up_to is not None:
        for s in [s for s in steps if s > up_to]:
            frame_path(run_dir, s).unlink()
        steps = [s for s in steps if s <= up_to]
    if not steps:
        return 0
    before = steps[0] // int(dump_every)  # frames 0, 1, ... before the first one waiting
    kept = reopen_dump(run_dir, n_atoms, before)  # cuts a half-written frame, keeps .part
    if kept != before:
        raise DumpError(f"the text dump holds {kept} whole frames, but the binary frames waiting "
                        f"start at frame {before}: frames are missing")
    with TextDump(run_dir, dim) as text:
        for s in steps:
            text.append(frame_path(run_dir, s))
    return len(steps)


def clear_frames(run_dir) -> None:
    """Remove the binary frames left in ``run_dir/frames``, and the directory once it is empty
    (a file of any other name in it is not pyspam's: it stays, and so does the directory)."""
    d = Path(run_dir) / FRAMES_DIR
    for s in frame_steps(run_dir):
        frame_path(run_dir, s).unlink()
    try:
        d.rmdir()
    except OSError:  # absent, or holding what is not a frame
        pass

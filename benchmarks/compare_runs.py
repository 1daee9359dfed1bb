"""Compare two run directories for issue 17's "nothing lost": every dataset of ``series`` in
``results.h5`` bit for bit, every attribute that is physics (not a wall time, version, command
line or path), and the dump's bytes (if either run has one). Prints what differs (a series: by how much, against its
largest value, and from which frame); exit status 1 if anything does.

Usage::

    python benchmarks/compare_runs.py BASE_RUN NEW_RUN
"""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path

import h5py
import numpy as np

#: attributes that are not physics: timings, where and how the run was started
SKIP = ("wall_", "peak_rss")
SKIP_NAMES = {"command_line", "dump", "resumed", "us_per_step"}


def digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _how_much(x, y) -> str:
    """By how much two series of one shape differ: the largest difference against the largest
    value of the base series, and the first frame that differs."""
    if x.shape != y.shape or x.dtype.kind != "f" or y.dtype.kind != "f":
        return ""
    d = np.abs(x.astype(float) - y.astype(float))
    differ = ~((x == y) | (np.isnan(x) & np.isnan(y)))
    scale = np.nanmax(np.abs(x)) if np.any(np.isfinite(x)) else 1.0
    first = int(np.argmax(differ.reshape(len(x), -1).any(axis=1))) if x.ndim else 0
    return f" by up to {np.nanmax(d) / (scale or 1.0):.1e} of its largest value, from frame {first}"


def main(argv=None) -> int:
    base, new = (Path(a) for a in (argv or sys.argv[1:]))
    bad = []
    with h5py.File(base / "results.h5", "r") as a, h5py.File(new / "results.h5", "r") as b:
        if set(a["series"]) != set(b["series"]):
            bad.append(f"series names differ: {sorted(set(a['series']) ^ set(b['series']))}")
        for k in sorted(set(a["series"]) & set(b["series"])):
            x, y = a["series"][k][()], b["series"][k][()]
            if x.dtype != y.dtype or x.shape != y.shape or not np.array_equal(x, y,
                                                                             equal_nan=True):
                bad.append(f"series/{k} differs" + _how_much(x, y))
            if dict(a["series"][k].attrs) != dict(b["series"][k].attrs):
                bad.append(f"series/{k} attributes differ")
        keys = {k for k in set(a.attrs) | set(b.attrs) if not k.startswith(SKIP) and k not in SKIP_NAMES}
        for k in sorted(keys):
            if k not in a.attrs or k not in b.attrs:
                bad.append(f"attribute {k} only in one")
                continue
            x, y = a.attrs[k], b.attrs[k]
            same = (np.array_equal(x, y, equal_nan=True) if isinstance(x, np.ndarray) or
                    isinstance(y, np.ndarray) else (x == y or (x != x and y != y)))
            if not same:
                bad.append(f"attribute {k}: {x!r} != {y!r}")
        n_series, n_attrs = len(a["series"]), len(keys)
    dumps = [d / "trajectory.lammpstrj" for d in (base, new)]
    da, db = (digest(d) if d.exists() else "none" for d in dumps)
    if da != db:
        bad.append("trajectory.lammpstrj bytes differ" if "none" not in (da, db)
                   else "a trajectory dump is in one run only")
    for line in bad:
        print(line)
    print(f"{'DIFFERENT' if bad else 'identical'}: {n_series} series, {n_attrs} physics "
          f"attributes, dump sha256 {db[:12]}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())

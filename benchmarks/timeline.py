"""Benchmark (issue 17): where a default ``pyspam expand`` spends its wall time, in one process.

Runs ``pyspam expand --quiet`` (extra arguments are passed on) through ``pyspam.cli.main`` with
time marks around its phases (the command-line parser, the initial state, loading LAMMPS,
``run_lammps``, the chunk loop, the series and the writing of results.h5 and the figure), then
prints each mark's time since the start and since the mark before. Process start-up itself is
not included (``python -c pass`` takes about 0.03 s here).

Usage::

    python benchmarks/timeline.py [--side 64 ...]
"""

from __future__ import annotations

import sys
import tempfile
import time

T0 = time.perf_counter()
MARKS: list[tuple[str, float]] = []


def mark(name: str) -> None:
    MARKS.append((name, time.perf_counter() - T0))


def wrap_function(mod, name: str) -> None:
    f = getattr(mod, name)

    def g(*a, **k):
        mark(f"{name} start")
        try:
            return f(*a, **k)
        finally:
            mark(f"{name} end")

    setattr(mod, name, g)


def main(argv=None) -> int:
    import pyspam.cli as cli
    from pyspam.analysis_worker import start_early

    mark("import pyspam.cli")
    start_early()  # as cli.main does for expand, before it builds the parser
    mark("start_early")
    cli.build_parser()
    mark("build_parser")
    import pyspam.lammps_loop as loop
    import pyspam.runs as runs
    import pyspam.scenes as scenes
    from pyspam.analysis_worker import ConcurrentAnalysis

    for name in ("versions", "run_lammps"):
        wrap_function(runs, name)
    for cls, name in ((scenes.FreeExpansion, "initial_state"), (loop.ChunkLoop, "run"),
                      (ConcurrentAnalysis, "state"), (ConcurrentAnalysis, "series"),
                      (ConcurrentAnalysis, "write")):
        wrap_function(cls, name)
    out = tempfile.mkdtemp(prefix="pyspam-timeline-")
    argv = sys.argv[1:] if argv is None else argv
    rc = cli.main(["expand", "--quiet", "--out", out, "--force", *argv])
    mark("main end")
    prev = 0.0
    print(file=sys.stderr)
    for name, t in MARKS:
        print(f"{t:8.3f} s (+{t - prev:6.3f}) {name}", file=sys.stderr)
        prev = t
    return rc


if __name__ == "__main__":
    sys.exit(main())

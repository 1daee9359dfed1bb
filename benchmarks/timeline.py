"""Benchmark (issue 17): where a default ``pyspam expand`` spends its wall time, in one process.

Runs ``pyspam expand --quiet`` (extra arguments are passed on) through ``pyspam.cli.main`` with
time marks around its phases (the command-line parser, the initial state, loading LAMMPS,
``run_lammps``, the chunk loop, the series and the writing of results.h5 and the figure), then
prints each mark's time since the start and since the mark before. Process start-up itself is
not in the marks; the last lines print LAMMPS's own loop times from the run's log and the time
outside them, from the process's start (``/proc/self/stat``, to 0.01 s) to the end of ``main``.

Usage::

    python benchmarks/timeline.py [--side 64 ...]
"""

from __future__ import annotations

import os
import re
import sys
import tempfile
import time
from pathlib import Path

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


TOTALS: dict[str, list] = {}


def total_function(owner, name: str, key=None) -> None:
    """Add every call's time of ``owner.name`` to :data:`TOTALS` (under ``key(args)`` if given)."""
    f = getattr(owner, name)

    def g(*a, **k):
        tic = time.perf_counter()
        try:
            return f(*a, **k)
        finally:
            cell = TOTALS.setdefault(key(a) if key else name, [0, 0.0])
            cell[0] += 1
            cell[1] += time.perf_counter() - tic

    setattr(owner, name, g)


def watch_state_reply(cls) -> None:
    """Mark when the analysis process's reply to the initial-state request becomes readable (a
    thread waiting on its pipe, reading nothing), beside the pipeline's own "state start" (when
    it asks for the reply): how far ahead of the pipeline the other process's path is."""
    import select
    import threading

    f = cls.request_state

    def g(self, *a, **k):
        mark("state requested")
        r = f(self, *a, **k)
        fd = self._proc.stdout.fileno()

        def wait():
            select.select([fd], [], [])
            mark("state readable (the analysis process's reply)")

        threading.Thread(target=wait, daemon=True).start()
        return r

    cls.request_state = g


def main(argv=None) -> int:
    import pyspam.cli as cli
    from pyspam.analysis_worker import start_early

    mark("import pyspam.cli")
    start_early()  # as cli.main does for expand, before it builds the parser
    mark("start_early")
    cli.build_parser("expand")  # as cli.main does for pyspam expand
    mark("build_parser")
    import pyspam.lammps_loop as loop
    import pyspam.runs as runs
    import pyspam.scenes as scenes
    from pyspam.analysis_worker import ConcurrentAnalysis

    for name in ("core_versions", "run_lammps"):
        wrap_function(runs, name)
    watch_state_reply(ConcurrentAnalysis)
    for cls, name in ((scenes.FreeExpansion, "initial_state"), (loop.ChunkLoop, "run"),
                      (ConcurrentAnalysis, "state"), (ConcurrentAnalysis, "series"),
                      (ConcurrentAnalysis, "write")):
        wrap_function(cls, name)
    import pyspam.lammps_engine as engine
    import pyspam.lammps_session as session

    # LAMMPS commands by their first word (run, write_restart, pair_write, ...) and the
    # chunks' own Python work, summed over the run
    total_function(session.LammpsSession, "command", key=lambda a: (a[1].split() or ["(blank)"])[0])
    for name in ("atoms_by_id", "thermo"):
        total_function(session.LammpsSession, name)
    for name in ("write_json_atomic", "write_npz_atomic"):
        total_function(engine, name)
    total_function(ConcurrentAnalysis, "frames_ready")
    out = tempfile.mkdtemp(prefix="pyspam-timeline-")
    argv = sys.argv[1:] if argv is None else argv
    rc = cli.main(["expand", "--quiet", "--out", out, "--force", *argv])
    mark("main end")
    prev = 0.0
    print(file=sys.stderr)
    for name, t in MARKS:
        print(f"{t:8.3f} s (+{t - prev:6.3f}) {name}", file=sys.stderr)
        prev = t
    print("\ncalls summed over the run (count, seconds):", file=sys.stderr)
    for name, (count, t) in sorted(TOTALS.items(), key=lambda kv: -kv[1][1]):
        print(f"{t:8.3f} s  {count:5d}  {name}", file=sys.stderr)
    log = Path(out) / "log.lammps"
    if log.exists():  # LAMMPS's own loop times: the MD without the runs' set-ups
        loop = sum(float(t) for t in re.findall(r"^Loop time of ([0-9.eE+-]+)", log.read_text(),
                                                re.M))
        before = started_before()
        print(f"\nLAMMPS loop times (log.lammps): {loop:.3f} s; outside them, from this "
              f"process's start to the end of main: {MARKS[-1][1] + before - loop:.3f} s "
              f"(the process started {before:.3f} s before the first mark's clock; "
              "its exit is not included: time the whole command to see it)", file=sys.stderr)
    return rc


def started_before() -> float:
    """Seconds from this process's start (``/proc/self/stat``) to :data:`T0`."""
    ticks = int(Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()[19])
    uptime = float(Path("/proc/uptime").read_text().split()[0])
    since_start = uptime - ticks / os.sysconf("SC_CLK_TCK")  # at this call
    return since_start - (time.perf_counter() - T0)


if __name__ == "__main__":
    sys.exit(main())

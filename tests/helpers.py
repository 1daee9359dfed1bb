"""Helpers the tests share (not fixtures): running ``pyspam`` as a process, or in this process."""

from __future__ import annotations

import subprocess
import sys

from pyspam import cli


def run_cli(*args, cwd=None):
    """Run ``pyspam`` as a user would (a fresh Python process); return the CompletedProcess. For
    what needs a process of its own: signals, MPI, the whole start-up."""
    return subprocess.run([sys.executable, "-m", "pyspam.cli", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=600)


def run_main(argv, capsys):
    """``pyspam ARGV`` in this process (argument errors need no fresh interpreter): returns
    ``(exit status, stdout, stderr)``."""
    try:
        code = cli.main([str(a) for a in argv])
    except SystemExit as exc:  # argparse's own exit (usage errors)
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err

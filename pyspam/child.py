"""Pipeline layer: how pyspam starts a Python of its own (the analysis process, the MPI ranks).

:func:`module_command` runs a module of this very pyspam, whatever the working directory holds,
with :func:`child_env`'s path: ``python -P -m`` (``-m`` alone puts the working directory first on
the path, where a checkout of another pyspam version would be the one imported: seen) and this
pyspam's root first on ``PYTHONPATH`` (an editable or a source checkout is importable so too).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path


def module_command(module: str) -> list[str]:
    """The command that runs ``module`` (``"pyspam.analysis_serve"``, ...) in a fresh Python."""
    return [sys.executable, "-P", "-m", module]


def child_env(**extra: str) -> dict:
    """This process's environment with this pyspam's root first on ``PYTHONPATH``, and
    ``extra``'s variables."""
    import pyspam

    env = dict(os.environ)
    root = str(Path(pyspam.__file__).resolve().parent.parent)
    env["PYTHONPATH"] = os.pathsep.join([root] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH")
                                                  else []))
    env.update(extra)
    return env

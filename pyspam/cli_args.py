"""Command-line layer: the argument types and checks every subcommand shares (one spelling, one
message), so that subcommand modules need not import :mod:`pyspam.cli`."""

from __future__ import annotations

import argparse

from .errors import ParameterError


def number(text: str) -> float:
    """A float argument (``nan`` and ``inf`` pass here; the scene refuses them by name)."""
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None


def integer(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None


def check_resume_alone(argv) -> None:
    """``--resume DIR`` takes the run's parameters from its run.json: refuse any other option
    (``--quiet`` aside)."""
    given = [a.split("=")[0] for a in argv if a.startswith("--")
             and a.split("=")[0] not in ("--resume", "--quiet")]
    if given:
        raise ParameterError("--resume", "given alone (the run's parameters are in its run.json)",
                             " ".join(given))

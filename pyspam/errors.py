"""Error classes of pyspam.

Every error a user can cause is a :class:`PyspamError`. Each also subclasses the builtin that fits
(``ValueError``, ``FileExistsError``, ``RuntimeError``), so callers can catch either way. The command
line turns a :class:`PyspamError` into one line on stderr and an exit status (:attr:`exit_status`):
2 for bad input, 1 for a run that failed on its way.
"""

from __future__ import annotations


class PyspamError(Exception):
    """Base class: an error with a one-line message meant for the user."""

    exit_status = 2


class ParameterError(PyspamError, ValueError):
    """A parameter is out of its allowed range; the message names it and what is allowed."""

    def __init__(self, name: str, allowed: str, got: object):
        self.name, self.allowed, self.got = name, allowed, got
        super().__init__(f"{name} must be {allowed}, got {got!r}")


class DumpError(PyspamError, ValueError):
    """A trajectory dump is missing, truncated, or lacks a column the analysis needs."""


class OutputExistsError(PyspamError, FileExistsError):
    """An output would overwrite an existing result."""


class LammpsError(PyspamError, RuntimeError):
    """LAMMPS stopped with an error during a run (the message is LAMMPS's own)."""

    exit_status = 1


class SetupError(PyspamError, RuntimeError):
    """The environment lacks something pyspam needs (for instance the MPI library LAMMPS links to)."""

    exit_status = 1


class InstabilityError(PyspamError, RuntimeError):
    """A run went unstable (energy drift past the threshold, or non-finite values); the message
    names the step and suggests a time step from the stability estimate."""

    exit_status = 1

    def __init__(self, message: str, step: int | None = None):
        self.step = step
        super().__init__(message)


class Interrupted(PyspamError):
    """The run was stopped by SIGINT or SIGTERM at a safe point; the work so far was kept."""

    def __init__(self, message: str, signum: int = 2, step: int | None = None):
        self.signum, self.step = signum, step
        self.exit_status = 128 + signum
        super().__init__(message)

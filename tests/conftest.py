"""Shared fixtures: small real runs (real LAMMPS, real dumps, real HDF5), made once per session."""

from __future__ import annotations

import pytest

from pyspam.runs import expand
from pyspam.scenes import FreeExpansion


@pytest.fixture(scope="session")
def small_expansion(tmp_path_factory):
    """A full N = 1024 expansion to t = 2 tau, 41 frames (about 3 s)."""
    scene = FreeExpansion(side=32, t_end=2.0, frames=41)
    return scene, expand(scene, tmp_path_factory.mktemp("expand32") / "run")

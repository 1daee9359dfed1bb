"""The density sum in numpy (pyspam.density_sum, issue 17): the compiled sums' bits exactly, so
that a 2D block's initial state needs no numba and a run starts 0.2-0.3 s sooner."""

import numpy as np
import pytest

from pyspam.density_sum import NUMPY_MAX_N, lattice_density, lucy_density_sums
from pyspam.errors import ParameterError
from pyspam.fastsum import lucy_sums
from pyspam.fields import particle_fields, wrap
from pyspam.kernels import Lucy
from pyspam.scenes import FreeExpansion, thermal_velocities


def _cases():
    rng = np.random.default_rng(7)
    for side in (8, 12, 32, 64):
        scene = FreeExpansion(side=side)
        yield f"block {side}", scene.lattice() - scene.box_lo, scene.box_extent, 6.0
    # random states, dense and thin; 2 cells a side (the minimum image per pair) and many
    for n, box, h in ((600, (13.0, 14.3), 6.0), (2500, (30.0, 33.0), 3.0),
                      (1500, (25.0, 25.0), 6.0), (300, (40.0, 12.5), 2.5)):
        yield f"random {n}", rng.uniform(0.0, 1.0, (n, 2)) * box, box, h
    # coincident particles and particles exactly on cell edges
    x = np.repeat(np.arange(0.0, 24.0, 6.0), 2)
    yield "edges", np.column_stack([x, x[::-1]]), (24.0, 24.0), 6.0


@pytest.mark.parametrize("name, x, box, h", list(_cases()), ids=lambda v: v if isinstance(v, str) else "")
def test_the_compiled_sums_bits(name, x, box, h):
    box = np.asarray(box, float)
    xw = np.ascontiguousarray(wrap(x, box))
    k = Lucy(h)
    compiled = lucy_sums(xw, np.zeros_like(xw), box, float(h), float(k.w0))[0][:, 0]
    assert np.array_equal(lucy_density_sums(xw, box, float(h), float(k.w0)), compiled)
    assert np.array_equal(lattice_density(x, box, k, 1.5),
                          particle_fields(x, np.zeros_like(x), box, k, 1.5)["rho"])


def test_scene_states_are_those_of_the_compiled_sums():
    scene = FreeExpansion(side=32, seed=3)
    assert scene.state_in_numpy
    st = scene.initial_state()
    rho = particle_fields(st.x - scene.box_lo, np.zeros_like(st.x), scene.box_extent,
                          scene.kernel, scene.m)["rho"]
    e = scene.eos.internal_energy(rho, scene.m)
    v = thermal_velocities(scene.n, scene.seed, scene.n * scene.energy - e, scene.m, 2)
    assert np.array_equal(st.v, v)  # the state of the compiled sums, bit for bit
    # the hexagonal cell, 3D and the largest blocks keep the compiled or pair-list sums
    assert not FreeExpansion(side=16, cell="hex").state_in_numpy
    assert not FreeExpansion(side=8, dim=3, h=4.0).state_in_numpy
    assert FreeExpansion(side=16, shape="slab").state_in_numpy
    side = int(np.sqrt(NUMPY_MAX_N)) + 1
    assert not FreeExpansion(side=side).state_in_numpy


def test_a_box_too_small_is_refused():
    with pytest.raises(ParameterError, match="wider than 2h"):
        lattice_density(np.zeros((2, 2)), (11.0, 20.0), Lucy(6.0))

"""pyspam.lammps_access: the per-step views of LAMMPS's arrays are the module's own memory and
numbers, follow LAMMPS when it moves an array, and a fix external callback registered through them
acts on the run; errors are LammpsErrors."""

import numpy as np
import pytest

from pyspam.errors import LammpsError
from pyspam.lammps_access import StepAccess, set_external_callback
from pyspam.lammps_session import load_lammps

SETUP = """units lj
dimension 2
atom_style atomic
boundary p p p
region box block 0 20 0 20 -0.5 0.5
create_box 1 box
create_atoms 1 random {n} 12345 NULL overlap 0.5
mass 1 1.0
velocity all create 1.0 4321 loop geom
pair_style lj/cut 2.5
pair_coeff * * 0.1 0.5
compute virial all pressure NULL virial
fix integrate all nve
run 0"""


@pytest.fixture
def lmp():
    lmp = load_lammps()(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
    lmp.commands_string(SETUP.format(n=30))
    yield lmp
    lmp.close()


def _module_view(lmp, name, n):
    a = lmp.numpy.extract_atom(name)
    return a[:n, :3] if a.ndim == 2 else a[:n]


def test_views_are_the_modules_memory_and_follow_a_moved_array(lmp):
    access = StepAccess(lmp)
    n = lmp.extract_setting("nlocal")
    for name in ("x", "v", "f"):
        view = access.rows(name, n)
        ref = _module_view(lmp, name, n)
        assert view.shape == (n, 3) and view.dtype == np.float64
        assert np.shares_memory(view, ref) and np.array_equal(view, ref)
        assert access.rows(name, n) is view  # kept while LAMMPS leaves the array where it is
    for name in ("id", "image", "type"):
        view = access.vector(name, n)
        assert np.array_equal(view, _module_view(lmp, name, n)), name
    assert sorted(access.vector("id", n)) == list(range(1, n + 1))
    old = access.rows("v", n)
    lmp.commands_string("create_atoms 1 random 3000 99 NULL\nrun 0")  # grows the arrays
    m = lmp.extract_setting("nlocal")
    new = access.rows("v", m)
    assert new is not old and new.shape == (m, 3)
    assert np.shares_memory(new, _module_view(lmp, "v", m))
    assert np.array_equal(new, _module_view(lmp, "v", m))


def test_computes_read_bit_for_bit(lmp):
    access = StepAccess(lmp)
    lmp.command("run 10")
    assert access.scalar("thermo_pe") == lmp.extract_compute("thermo_pe", 0, 0) != 0.0
    vir = lmp.numpy.extract_compute("virial", 0, 1)
    assert np.array_equal(access.global_vector("virial", 6), vir[:6])
    with pytest.raises(LammpsError, match="LAMMPS error"):
        access.scalar("no_such_compute")
    with pytest.raises(ValueError, match="rows: name must be one of x, v, f, got 'nonsense'"):
        access.rows("nonsense", 3)
    with pytest.raises(ValueError, match="vector: name must be one of id, image, type"):
        access.vector("x", 3)
    assert access.rows("x", 0).shape == (0, 3) and access.vector("id", 0).shape == (0,)


def test_an_external_callback_sees_the_state_and_its_force_acts(lmp):
    """A constant external force F on every atom, pair forces off: after k steps of velocity
    Verlet each velocity has changed by exactly k dt F / m (to round-off), and the callback saw
    the atom ids and positions the module shows."""
    lmp.commands_string("pair_style zero 2.5\npair_coeff * *\n"
                        "fix ext all external pf/callback 1 1")
    n = lmp.extract_setting("nlocal")
    seen = []

    def push(step, nlocal, tag, x, fext):
        seen.append((step, nlocal, np.array(tag), np.array(x)))
        fext[:, 0] = 0.5
        fext[:, 1:] = 0.0

    keep = set_external_callback(lmp, "ext", push)
    v0 = _module_view(lmp, "v", n).copy()
    lmp.command("run 40")
    assert keep is not None and len(seen) == 41  # the set-up and every step
    step, nlocal, tag, x = seen[-1]
    assert (step, nlocal) == (40, n)
    assert np.array_equal(tag, _module_view(lmp, "id", n))
    dv = _module_view(lmp, "v", n) - v0
    dt = lmp.extract_global("dt")
    np.testing.assert_allclose(dv[:, 0], 40 * dt * 0.5, rtol=1e-12)
    np.testing.assert_array_equal(dv[:, 1], 0.0)
    with pytest.raises(LammpsError, match="LAMMPS error"):
        set_external_callback(lmp, "no_such_fix", push)

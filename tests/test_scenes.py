import math

import numpy as np
import pytest

from pyspam.analysis import particle_fields
from pyspam.errors import ParameterError
from pyspam.scenes import FreeExpansion


@pytest.mark.parametrize("side, seed", [(8, 0), (16, 1), (33, 7)])
def test_initial_energy_exactly_half_N(side, seed):
    """Total SPAM energy (self term included) is N rho0 D^2 / 2 to round-off (paper Sec. III)."""
    scene = FreeExpansion(side=side, seed=seed)
    st = scene.initial_state()
    rho = particle_fields(st.x - st.box_lo, st.v, st.box, scene.kernel)["rho"]
    total = 0.5 * rho.sum() + 0.5 * np.sum(st.v**2)
    assert total == pytest.approx(scene.n / 2, rel=1e-13)
    np.testing.assert_allclose(st.v.sum(axis=0), 0.0, atol=1e-12)


@pytest.mark.parametrize("energy", [0.45, 2.0, 50.0])
def test_energy_per_particle_option(energy):
    scene = FreeExpansion(side=16, energy=energy)
    st = scene.initial_state()
    rho = particle_fields(st.x - st.box_lo, st.v, st.box, scene.kernel)["rho"]
    assert 0.5 * rho.sum() + 0.5 * np.sum(st.v**2) == pytest.approx(scene.n * energy, rel=1e-13)


def test_energy_below_the_lattice_refused():
    with pytest.raises(ParameterError, match="energy must be above the lattice's internal energy"):
        FreeExpansion(side=16, energy=0.3).initial_state()


def test_geometry():
    scene = FreeExpansion(side=16)
    st = scene.initial_state()
    assert st.x.shape == (256, 2)
    assert np.all(st.x > st.box_lo) and np.all(st.x < st.box_hi)
    assert np.all(st.box == 32.0)
    # square lattice, spacing sqrt(m/rho0) = 1, centred in the 2L box
    assert sorted(set(np.round(st.x[:, 0], 12))) == list(np.arange(16) - 7.5)
    assert scene.tau == 32.0 and scene.c0 == 1.0


def test_seed_decides_velocities():
    a = FreeExpansion(side=8, seed=1).initial_state().v
    b = FreeExpansion(side=8, seed=1).initial_state().v
    c = FreeExpansion(side=8, seed=2).initial_state().v
    assert np.array_equal(a, b) and not np.allclose(a, c)


def test_frames_evenly_spaced_through_t_end():
    scene = FreeExpansion(side=16, t_end=2.0, frames=41, dt=0.05)
    assert scene.dump_every == 32 and scene.steps == 1280
    assert scene.steps * scene.dt == pytest.approx(2.0 * scene.tau)


@pytest.mark.parametrize("kw, message", [
    ({"side": 0}, "side must be an integer in [1, 1024]"),
    ({"side": 2000}, "side must be an integer in [1, 1024]"),
    ({"side": 6}, "side must be larger than h = 6"),
    ({"side": 10, "h": 5.5}, None),
    ({"h": math.nan}, "h must be a finite number > 0"),
    ({"h": -1.0}, "h must be a finite number > 0"),
    ({"dt": 0.0}, "dt must be a finite number > 0"),
    ({"dt": math.inf}, "dt must be a finite number > 0"),
    ({"t_end": -2.0}, "t-end must be a finite number > 0"),
    ({"frames": 1}, "frames must be an integer >= 2"),
    ({"frames": 10**6}, "frames must be at most"),
    ({"seed": -1}, "seed must be an integer >= 0"),
    ({"grid": 0.0}, "grid must be a finite number > 0"),
    ({"grid": 1000.0}, "grid must be a spacing in"),
    ({"energy": math.nan}, "energy must be a finite number"),
    ({"energy": math.inf}, "energy must be a finite number"),
    ({"dim": 4}, "dim must be 1, 2 or 3"),
    ({"dim": 3, "cell": "hex"}, "cell must be square in 3D"),
    ({"dim": 3, "side": 200}, "side must be an integer in [1, 128]"),
    ({"eos_name": "vdw"}, "eos must be one of ideal, polytrope, isothermal"),
])
def test_validation(kw, message):
    if message is None:
        FreeExpansion(**kw)
        return
    with pytest.raises(ParameterError) as err:
        FreeExpansion(**kw)
    assert str(err.value).startswith(message)


def test_hexagonal_cell_geometry():
    """--cell hex: a 60-degree cell four times the gas's area, density rho0, energy N/2."""
    scene = FreeExpansion(side=12, cell="hex")
    st = scene.initial_state()
    lx, ly = st.box
    assert st.tilt == pytest.approx(lx / 2) and ly == pytest.approx(lx * math.sqrt(3) / 2)
    assert lx * ly == pytest.approx(4 * scene.n)  # fourfold expansion at rho0 = 1
    rho = particle_fields(st.x - st.box_lo, st.v, st.box, scene.kernel, tilt=st.tilt)["rho"]
    assert 0.5 * rho.sum() + 0.5 * np.sum(st.v**2) == pytest.approx(scene.n / 2, rel=1e-13)
    assert scene.tau == pytest.approx(lx)
    with pytest.raises(ParameterError, match="cell must be one of square, hex"):
        FreeExpansion(cell="round")
    with pytest.raises(ParameterError, match=r"side must be larger than h = 6 / 1.0746 \(at least 6\)"):
        FreeExpansion(side=5, cell="hex")
    FreeExpansion(side=6, cell="hex")  # 2 L a = 12.9 > 2h


@pytest.mark.parametrize("energy", [0.0, -1.0, 0.47])
def test_energy_below_the_lattice_is_refused_when_the_state_is_made(energy):
    """E/N may be any finite number (an isothermal gas's u can be negative), but not below the
    lattice's own internal energy: there is no kinetic energy to give (0.478 for side 64)."""
    with pytest.raises(ParameterError, match="^energy must be above the lattice's internal"):
        FreeExpansion(energy=energy).initial_state()


def test_slab_halves_moving_apart():
    """u0: the slab's halves at -+u0 along x (the middle particle of an odd L at rest), zero
    momentum, the energy the lattice's internal energy plus N u0^2/2 (less the middle one's)."""
    rest = FreeExpansion(shape="slab", side=33)
    scene = FreeExpansion(shape="slab", side=33, u0=0.7)
    st = scene.initial_state()
    assert set(np.round(st.v[:, 0], 12)) == {-0.7, 0.0, 0.7} and np.all(st.v[:, 1] == 0.0)
    assert np.all(st.v[st.x[:, 0] == 0.0] == 0.0)
    assert np.all(np.sign(st.v[:, 0]) == np.sign(st.x[:, 0]))
    np.testing.assert_allclose(st.v.sum(axis=0), 0.0, atol=1e-12)
    moving = scene.n - scene.width
    assert scene.energy * scene.n == pytest.approx(rest.energy * rest.n + moving * 0.49 / 2,
                                                   rel=1e-13)
    assert rest.u0 == 0.0 and np.all(rest.initial_state().v == 0.0)
    assert FreeExpansion.from_arguments(scene.arguments()) == scene
    assert scene.parameters()["u0"] == 0.7 and "u0" not in FreeExpansion().parameters()


@pytest.mark.parametrize("kw, message", [
    ({"shape": "slab", "u0": -0.1}, "u0 must be a finite number >= 0"),
    ({"shape": "slab", "u0": math.nan}, "u0 must be a finite number >= 0"),
    ({"shape": "slab", "u0": math.inf}, "u0 must be a finite number >= 0"),
    ({"u0": 0.5}, "u0 must be left out unless the scene is the slab"),
    ({"shape": "ball", "side": 48, "u0": 0.0}, "u0 must be left out unless the scene is the slab"),
])
def test_bad_u0(kw, message):
    with pytest.raises(ParameterError) as err:
        FreeExpansion(**kw)
    assert str(err.value).startswith(message)


def test_ball_tau_is_twice_its_diameter_over_c0():
    """The ball's sound-traversal time (issue 15): tau = 2 (2 R0)/c0, R0 its initial radius; the
    default run still ends at the end of its exact window (t_end tau = that time)."""
    for dim, side in ((2, 48), (3, 16)):
        scene = FreeExpansion(shape="ball", side=side, dim=dim, h=3.0 if dim == 3 else 6.0)
        assert scene.tau == pytest.approx(4.0 * scene.ball_r0)
        assert scene.t_end * scene.tau == pytest.approx(scene.exact_valid_until)
    assert FreeExpansion(shape="ball", side=48).tau == pytest.approx(4 * 34.0, rel=0.02)

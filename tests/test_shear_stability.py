"""Long-run stability of the isoenergetic SLLOD scheme and the guard every shear run keeps (issue 12).

The scheme before issue 12 reused the constraint's multiplier in the next first half kick. The
constraint fixes only a whole step's friction, so the multiplier had a free period-2 mode, growing
as exp(zeta t): at eps = 0.1 it destroyed the fluid's shear stress after about 1100 time units
(pyspam.numpy_shear, module notes). These tests seed that mode directly, with a start whose energy
is off the target (the first step's correction is a kick of the multiplier), at eps = 1 where
zeta ~ 0.2, so that a few thousand steps show what took 10^5 at eps = 0.1.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import pyspam.shear_ergostat as shear_ergostat
from pyspam import cli
from pyspam.eos import IsomorphicIdealGas
from pyspam.errors import InstabilityError, OutputExistsError
from pyspam.numpy_engine import density
from pyspam.numpy_shear import ShearGuard, half_kick_force, run_shear
from pyspam.results import read_results
from pyspam.shear import QUANTITIES, Shear
from pyspam.shear_engine import ShearStart, run_lammps_shear
from pyspam.shear_pipeline import resume_shear


def seeded_start(scene: Shear, rate: float, disorder: float = 0.0):
    """Lattice positions (optionally displaced by up to ``disorder``), lab velocities, and the
    exact-Lucy energy of that state."""
    x, c = scene.lattice_state()
    if disorder:
        x = (x + np.random.default_rng(0).uniform(-disorder, disorder, x.shape)) % scene.box
    e = 0.5 * float(np.sum(density(x, scene.box, scene.kernel))) + 0.5 * float(np.sum(c * c))
    v = c.copy()
    v[:, 0] += rate * x[:, 1]
    return x, v, e


def test_seeded_period_two_mode_dies_at_once_numpy():
    """N = 81, eps = 1, 2000 steps, the target energy 1e-4 above the start's: the first step's
    correction kicks the multiplier. Afterwards zeta is smooth from step to step (largest second
    difference 5e-6 measured; the old scheme kept an alternation of 0.18 that grew), and the
    identity <zeta>/<zeta_G> - 1 holds to 1e-5 (7.5e-7 measured; old scheme 2.8e-4)."""
    scene = Shear(rate=1.0, side=9, time=10.0, t_melt=0.0, blocks=2)
    x, v, e0 = seeded_start(scene, 1.0, disorder=0.5)
    r = run_shear(x, v, scene.box, scene.kernel, IsomorphicIdealGas(), rate=1.0, dt=0.005,
                  steps=2000, energy=e0 * (1.0 + 1e-4))
    z = r.zeta
    second_difference = z[2:-1] - 0.5 * (z[1:-2] + z[3:])
    assert np.abs(second_difference[2:]).max() < 1e-4
    assert abs(z[2:].mean() / r.zeta_gauss[2:].mean() - 1.0) < 1e-5
    np.testing.assert_allclose(r.total[1:], e0 * (1.0 + 1e-4), rtol=1e-12)
    assert r.guard["guard_start_correction"] == pytest.approx(-1e-4, rel=0.01)
    assert r.guard["guard_step_error_max"] < 1e-7


def test_seeded_period_two_mode_dies_at_once_lammps(tmp_path):
    """The same seed in LAMMPS (N = 81, eps = 1, 20 time units, peculiar velocities 1e-3 too fast
    for the target energy): after the first sample the multiplier removes the shear work sample by
    sample to 1e-4 (about 1e-6 measured) and over the run to 1e-5; the old scheme's mismatch grew
    from 1e-3 to 1.6e-2 over the same run."""
    scene = Shear(rate=1.0, side=9, time=20.0, t_melt=0.0, blocks=2)
    x, c = scene.lattice_state()
    v = c * (1.0 + 1e-3)
    v[:, 0] += 1.0 * x[:, 1]
    run = run_lammps_shear(scene, tmp_path, ShearStart(x, v, {}), checkpoints=2)
    z = run.samples[1:, QUANTITIES.index("zeta")]
    zg = run.samples[1:, QUANTITIES.index("zeta_gauss")]
    assert np.abs(z / zg - 1.0).max() < 1e-4
    assert abs(z.mean() / zg.mean() - 1.0) < 1e-5
    guard = run.extra["guard"]
    assert guard["guard_start_correction"] > 1e-3  # the seed: 2e-3 of K, 1.5e-3 of E
    assert guard["guard_step_error_max"] < 1e-7 and abs(guard["guard_identity_final"]) < 1e-5
    assert guard["guard_momentum_max"] < 1e-9


def feed(guard: ShearGuard, zetas, zeta_gauss, kinetic=50.0, momentum=(0.0, 0.0)):
    for z, zg in zip(zetas, zeta_gauss):
        guard.step(kinetic, z, zg, momentum)


def test_guard_passes_a_consistent_run_and_names_each_failure():
    """ShearGuard on made-up per-step values (E = 100, K = 50, dt = 0.005, 200 steps a sample):
    zeta = zeta_G passes; an alternation of +-0.01 fails the step check (its rms energy error
    K dt 0.01 / E = 2.5e-5 > 1e-5); a bias of 1 % fails the identity (1e-2 > 1e-3) but not the
    step check (2.5e-7); a peculiar momentum of 1e-3 sqrt(2mK) after a zero-sum start fails;
    NaN fails."""
    zg = np.full(200, 0.1)
    g = ShearGuard(100.0, 0.005)
    feed(g, zg, zg)
    assert g.check() is None and g.identity == 0.0
    g = ShearGuard(100.0, 0.005)
    feed(g, zg + 0.01 * (-1.0) ** np.arange(200), zg)
    assert "energy error of a step" in g.check()
    g = ShearGuard(100.0, 0.005)
    feed(g, 1.01 * zg, zg)
    msg = g.check()
    assert "energy-balance identity" in msg and g.identity == pytest.approx(0.01, rel=0.01)
    g = ShearGuard(100.0, 0.005)
    feed(g, zg[:1], zg[:1])  # a zero-sum start ...
    feed(g, zg, zg, momentum=(1e-3 * 10.0, 0.0))  # ... that gains momentum
    assert "peculiar momentum" in g.check()
    g = ShearGuard(100.0, 0.005)  # a start with momentum on purpose is not held to zero
    feed(g, zg, zg, momentum=(1e-3 * 10.0, 0.0))
    assert g.check() is None and not g.momentum_checked
    g = ShearGuard(100.0, 0.005)
    feed(g, [0.1, 0.1, math.nan], [0.1] * 3)
    assert "not finite" in g.check()
    # the first step is the start's correction, not counted
    g = ShearGuard(100.0, 0.005)
    feed(g, np.r_[5.0, zg], np.r_[0.1, zg])
    assert g.check() is None and g.start_correction == pytest.approx(50 * 0.005 * 4.9 / 100)
    # the state round-trips (for checkpoints)
    h = ShearGuard(100.0, 0.005)
    h.restore(g.state())
    assert h.state() == g.state()


def test_wrong_multiplier_stops_the_run_invalid(tmp_path, monkeypatch, capsys):
    """A deliberately wrong multiplier (the first half kick's Gaussian force 1.5 times too large;
    the constraint still holds the energy exactly) through ``pyspam shear`` in-process: the run
    stops at the first sample (t = 0.5), exit status 1 with one line, results.h5 marked invalid with the
    reason and the time and the samples so far, no eta; --resume refuses it."""
    def wrong(c, f, virial_xy, rate, m, ensemble, coupling=1.0):
        fe, zeta = half_kick_force(c, f, virial_xy, rate, m, ensemble, coupling)
        return 1.5 * fe, zeta

    monkeypatch.setattr(shear_ergostat, "half_kick_force", wrong)
    out = tmp_path / "run"
    rc = cli.main(["shear", "--rate", "0.1", "--time", "20", "--side", "9", "--out", str(out),
                   "--quiet"])
    err = capsys.readouterr().err
    assert rc == 1
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert "shear stopped at t = 0.5 (step 100)" in err and "invalid" in err
    attrs, series = read_results(out / "results.h5")
    assert not attrs["valid"] and not attrs["complete"]
    assert attrs["invalid_time"] == pytest.approx(0.5) and "energy" in attrs["invalid_reason"]
    assert "eta" not in attrs
    assert len(series["sample_time"]) == attrs["samples_done"] >= 1
    with pytest.raises(OutputExistsError, match="invalid"):
        resume_shear(out)


def test_numpy_engine_guard_raises(monkeypatch):
    """The numpy engine keeps the same guard: a start 1e-2 off the target energy is corrected in
    the first step (not counted) and passes; the wrong multiplier of the test above stops the
    run at the first check, with the time."""
    import pyspam.numpy_shear as numpy_shear

    scene = Shear(rate=0.3, side=9, time=5.0, t_melt=0.0, blocks=2)
    x, v, e0 = seeded_start(scene, 0.3)
    r = run_shear(x, v, scene.box, scene.kernel, IsomorphicIdealGas(), rate=0.3, dt=0.005,
                  steps=400, energy=e0 * 1.01)
    assert r.guard["guard_step_error_max"] < 1e-7

    def wrong(c, f, virial_xy, rate, m, ensemble, coupling=1.0):
        fe, zeta = half_kick_force(c, f, virial_xy, rate, m, ensemble, coupling)
        return 1.5 * fe, zeta

    monkeypatch.setattr(numpy_shear, "half_kick_force", wrong)
    with pytest.raises(InstabilityError, match="stopped at t = 1 "):
        run_shear(x, v, scene.box, scene.kernel, IsomorphicIdealGas(), rate=0.3, dt=0.005,
                  steps=400)

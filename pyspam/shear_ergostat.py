"""Engine layer, shear: the Gaussian ergostat, a ``fix external`` callback that holds a LAMMPS
shear run at constant energy (or kinetic energy) and keeps its guard and samples.

How it fits the LAMMPS construction of the shear is told in :mod:`pyspam.shear_engine`; the
scheme and why it is stable, in :mod:`pyspam.numpy_shear`.

* The isoenergetic Gaussian multiplier: a Python callback of ``fix external``
  (:class:`GaussianErgostat`), called after the forces of each step, solves the constraint
  exactly so that PE + N m D^2 w(0)/2 + sum m c^2/2 equals the target after every full step: it
  sets the half-step velocities so that ``fix nve``'s second half kick ends on the constrained
  ``c + u``, and the external force ``-zeta_G m c`` of the *next* first half kick from the state
  alone (the continuous Gaussian multiplier ``zeta_G``). Scheme and why in
  :mod:`pyspam.numpy_shear`: until issue 12 the first half kick reused the constraint's ``zeta``,
  which left the multiplier a period-2 mode growing as ``exp(zeta t)``; past about 1100 time units
  at eps = 0.1 it wiped out the shear stress (eta 0.0013 instead of 0.307 at t = 3000, exit
  status 0). LAMMPS's energy and virial are tallied every step (``fix ave/time 1 1 1``) so that
  the callback can read them.
* Its reads of LAMMPS (velocities, forces, image flags, the energy and virial) go through
  :class:`pyspam.lammps_access.StepAccess`, views kept between steps: at N = 64 the LAMMPS
  module's own wrapping of those reads was about a third of a step.
* The guard (:class:`pyspam.numpy_shear.ShearGuard`), kept by every run (the melt too): the
  energy-balance identity ``<zeta>/<zeta_G> - 1`` over the run so far (at most 1e-3), the energy
  error of a single step (rms over a sample, at most 1e-5 of the total energy) and the total
  peculiar momentum (at most 1e-6 of sqrt(2mK)), checked once per sample. When one fails, the
  callback stops LAMMPS after that step, ``results.h5`` is written with ``valid = 0``,
  ``invalid_reason``, ``invalid_time`` and the samples so far (no eta), and
  :class:`~pyspam.errors.InstabilityError` says what happened in one line (exit status 1). The
  tolerances and the largest values seen are stored as ``guard_*`` attributes of every run.
"""

from __future__ import annotations

import numpy as np

from .lammps_access import StepAccess
from .numpy_shear import ShearGuard, constrain_full_step, half_kick_force, peculiar
from .shear import QUANTITIES, Shear


def _plain(value):
    """A JSON-ready copy of a scalar (None, int or float; numpy scalars included)."""
    if value is None:
        return None
    return int(value) if isinstance(value, (int, np.integer)) else float(value)


class GaussianErgostat:
    """The ``fix external`` callback: the Gaussian multiplier of SLLOD, solved exactly every step.

    Called by LAMMPS in ``post_force`` with the positions of the new step; the velocities are then
    the half-step ones and ``f`` holds the pair forces. It sets the external force so that the
    second half kick of ``fix nve`` ends on the constrained velocities (scheme of
    :mod:`pyspam.numpy_shear`), and accumulates the per-step pressure tensor, energies and
    multipliers into samples of ``sample_every`` steps. A repeated call at the same step (the
    set-up of a continued ``run``) puts back the force held by :meth:`hold_force` (which must be
    called between runs). :meth:`state` and :meth:`restore` carry it over a restart.
    """

    def __init__(self, lmp, scene: Shear, rate: float, *, ylo: float = 0.0, ly: float | None = None,
                 ensemble: str | None = None, record: bool = True, remap: bool = True):
        self.lmp = lmp
        self.access = StepAccess(lmp)  # the step's arrays and computes, through kept views
        self.c_function = None  # the C callback LAMMPS calls, kept alive here once registered
        ly = scene.box_side if ly is None else ly
        self.rate = rate
        self.dt = scene.dt
        self.m = scene.m
        self.n = scene.n
        self.ylo = ylo
        self.volume = scene.volume
        self.ensemble = ensemble or scene.ensemble
        self.coupling = scene.coupling if rate > 0 else 1.0
        self.pe_target = scene.e_total - scene.e_self  # target of LAMMPS PE + peculiar K
        self.sample_every = scene.sample_every
        self.record = record
        self.k_fixed = None
        self.last_step = None
        self.acc = np.zeros(len(QUANTITIES))
        self.count = 0
        self.samples: list[np.ndarray] = []
        self.sample_steps: list[int] = []
        self.calls = 0
        self.ly = ly
        self.img_bits = int(lmp.extract_setting("IMGBITS"))
        self.img_mask = int(lmp.extract_setting("IMGMASK"))
        self.img_max = int(lmp.extract_setting("IMGMAX"))
        self.image_y = np.zeros(scene.n + 1, dtype=np.int64)  # by atom id
        self.remaps = 0
        self.remap = remap
        self.held_force = None
        self.guard = ShearGuard(scene.e_total, scene.dt, scene.m)
        self.steps_since_check = 0
        self.failure = None  # (step, one line) once an invariant failed

    def _remap_velocities(self, tag, v, nlocal, first: bool) -> None:
        """Lees-Edwards velocity remap from the y image flags: ``v_x -= k rate Ly`` for an atom
        wrapped ``k`` times upward since the last call (LAMMPS wraps atoms at re-neighbouring and,
        without touching velocities, at box flips, so ``remap v`` would miss the latter)."""
        image = self.access.vector("image", nlocal).astype(np.int64)
        iy = ((image >> self.img_bits) & self.img_mask) - self.img_max
        tag = np.asarray(tag[:nlocal]).reshape(-1)
        if not first:
            dk = iy - self.image_y[tag]
            moved = np.nonzero(dk)[0]
            if moved.size:
                v[moved, 0] -= dk[moved] * (self.rate * self.ly)
                self.remaps += int(np.abs(dk[moved]).sum())
        self.image_y[tag] = iy

    #: the scalar part of :meth:`state` (the rest are arrays)
    STATE_SCALARS = ("last_step", "k_fixed", "count", "calls", "remaps", "steps_since_check")

    def hold_force(self) -> None:
        """Keep LAMMPS's total force (pair + this fix) of the last step, by atom id, for the
        set-up of the next run (call between runs).

        A run's set-up recomputes the pair forces, but with the box of the *next* step (the box
        runs one step ahead, ``lammps_inputs/shear_box.in``): wrong for the pairs across the
        tilted boundary. So the set-up call puts back the held force instead, and the chunked
        run equals one long run (the neighbour list is rebuilt at the set-up, a round-off
        difference only)."""
        nlocal = int(self.lmp.extract_setting("nlocal"))
        ids = np.asarray(self.lmp.numpy.extract_atom("id")[:nlocal]).reshape(-1)
        held = np.zeros((self.n + 1, 2))
        held[ids] = self.lmp.numpy.extract_atom("f")[:nlocal, :2]
        self.held_force = held

    def state(self) -> dict:
        """Everything a resumed run needs to continue this callback bit for bit (after
        :meth:`hold_force`): the scalars of :data:`STATE_SCALARS`, the accumulators, the samples
        so far, the y image flags (by atom id) and the held force."""
        out = {k: _plain(getattr(self, k)) for k in self.STATE_SCALARS}
        out["guard"] = self.guard.state()
        out.update(held_force=self.held_force, image_y=self.image_y.copy(), acc=self.acc.copy(),
                   samples=np.array(self.samples).reshape(-1, len(QUANTITIES)),
                   sample_steps=np.array(self.sample_steps, dtype=np.int64))
        return out

    def restore(self, state: dict) -> None:
        """Continue from a :meth:`state`: the next call, the set-up of the resumed run at the
        checkpoint's step, puts back the held force."""
        for k in self.STATE_SCALARS:
            setattr(self, k, state[k])
        self.guard.restore(state["guard"])
        self.image_y = np.array(state["image_y"], dtype=np.int64)
        self.acc = np.array(state["acc"], dtype=np.float64)
        self.samples = list(np.asarray(state["samples"], dtype=np.float64))
        self.sample_steps = [int(k) for k in state["sample_steps"]]
        self.held_force = np.asarray(state["held_force"], dtype=np.float64)

    def __call__(self, step, nlocal, tag, x, fext):
        """One step (registered with :func:`pyspam.lammps_access.set_external_callback`):
        ``tag``, ``x`` and ``fext`` are views of the atom ids, positions and this fix's force."""
        access = self.access
        if step == self.last_step:  # the set-up of a continued run
            if self.held_force is not None:
                ids = np.asarray(tag[:nlocal]).reshape(-1)
                access.rows("f", nlocal)[:, :2] = self.held_force[ids]
                fext[:, :] = 0.0
                self.held_force = None
                return
            raise RuntimeError("GaussianErgostat: a run was set up without hold_force()")
        self.calls += 1
        v = access.rows("v", nlocal)[:, :2]
        if self.remap:
            self._remap_velocities(tag, v, nlocal, self.last_step is None)
        f = access.rows("f", nlocal)[:, :2]
        xy = x[:nlocal, :2]
        pe = access.scalar("thermo_pe")
        vir = access.global_vector("virial", 6)
        vxx, vyy, vxy = (float(vir[0]) * self.volume, float(vir[1]) * self.volume,
                         float(vir[3]) * self.volume)
        m, rate = self.m, self.rate
        if self.last_step is None:  # set-up of the first run: v is a full-step velocity
            c = peculiar(xy, v, rate, self.ylo)
            if self.k_fixed is None:
                self.k_fixed = 0.5 * m * float(np.sum(c * c))
            fe, _ = half_kick_force(c, f, vxy, rate, m, self.ensemble, self.coupling)
            fext[:, :2] = fe
            fext[:, 2] = 0.0
            self.last_step = step
            return
        k_target = self.pe_target - pe if self.ensemble == "isoenergetic" else self.k_fixed
        c, zeta, g = constrain_full_step(v, f, xy, rate, self.dt, m, k_target, self.coupling,
                                         self.ylo)
        # the next first half kick: the Gaussian force of this state (scheme step 4 of
        # pyspam.numpy_shear); the second half kick of fix nve must end on c + u, so the half-step
        # velocity is set to what, with f + fe, gets there
        fe, zg = half_kick_force(c, f, vxy, rate, m, self.ensemble, self.coupling)
        fext[:, :2] = fe
        fext[:, 2] = 0.0
        half = 0.5 * self.dt / m
        v[:, 0] = c[:, 0] + rate * (xy[:, 1] - self.ylo) - half * (f[:, 0] + fe[:, 0])
        v[:, 1] = c[:, 1] - half * (f[:, 1] + fe[:, 1])
        self.last_step = step
        two_k = m * float(g[0, 0] + g[1, 1])
        self.guard.step(0.5 * two_k, zeta, zg, m * c.sum(axis=0))
        self.steps_since_check += 1
        if self.steps_since_check == self.sample_every:
            self.steps_since_check = 0
            failure = self.guard.check()
            if failure is not None and self.failure is None:
                self.failure = (int(step), failure)
                self.lmp.force_timeout()  # LAMMPS ends the run after this step
        if not self.record:
            return
        n = self.n
        pk_xy = m * float(g[0, 1])
        acc = self.acc
        acc[0] += m * g[0, 0] / n
        acc[1] += vxx / n
        acc[2] += pk_xy / n
        acc[3] += vxy / n
        acc[4] += m * g[1, 1] / n
        acc[5] += vyy / n
        acc[6] += 0.5 * two_k / (n - 1)
        acc[7] += 0.5 * two_k
        acc[8] += pe
        acc[9] += zeta
        acc[10] += zg
        self.count += 1
        if self.count == self.sample_every:
            self.samples.append(acc / self.count)
            self.sample_steps.append(int(step))
            self.acc = np.zeros(len(QUANTITIES))
            self.count = 0

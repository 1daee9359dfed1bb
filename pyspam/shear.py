"""Shear scene: the shear viscosity of the Lucy fluid by isoenergetic homogeneous shear (Table I).

Hoover and Posch, Sec. IV, Table I: 1024 particles, Lucy's w with h = 6, rho = rho0/4, total energy
(N/2) D^2 rho0 (self terms included), dt = 0.005, homogeneous shear u_x = eps y, and
eta = -P_xy/eps from the last half of the run, with P_xx, P_xy, P_yy times V/N each as kinetic +
potential.

Layers, as in the rest of pyspam: :class:`Shear` is the scene (validated parameters, the lattice),
:func:`fluid_start` makes its initial state, :func:`run_lammps_shear` is the LAMMPS engine (template
``lammps_inputs/shear.in``), :mod:`pyspam.numpy_shear` the numpy engine with the same discrete scheme
(:func:`run_numpy_shear`), :func:`summarize` the analysis (block averages), :func:`shear` the pipeline
to ``results.h5``, :func:`shear_table` the Table I comparison, and :func:`add_shear_parser` /
:func:`run_shear_command` the command line.

The LAMMPS construction
-----------------------
* Lees-Edwards images: a triclinic box whose xy tilt grows at the engineering rate eps
  (``fix deform 1 xy erate eps``; flips keep the tilt within half the box). A particle that
  leaves through the top re-enters at the bottom with ``v_x -= eps Ly``: the callback applies this
  from the change of the atom's y image flag. Not ``remap v``: LAMMPS applies that remap only when it
  wraps atoms at re-neighbouring, while a box flip wraps the atoms that crossed since the last
  re-neighbouring through ``Domain::remap``, which leaves velocities alone. Such an atom keeps a
  peculiar velocity off by eps Ly (6.4 at eps = 0.1), the Gaussian multiplier then cools everyone
  else, and the run drifts into a spurious zero-stress ordered state (seen at t = 320 at eps = 0.1
  before this was fixed; analysis/table1_results.md).
* The box runs one step ahead: ``fix deform`` sets the tilt at the end of a step, after the
  forces, so the template starts the tilt at ``eps Ly dt`` and the forces of every step see the
  box of their own time. With the plain one-step lag the discrete energy balance is off at first
  order in dt, by an excess that grows during the run (1e-3 of the shear work after 400 time
  units at eps = 0.1; 4e-8 without it; :mod:`pyspam.numpy_shear`).
* SLLOD. For planar shear the SLLOD equations for the peculiar velocity ``c = v - eps (y - ylo) e_x``
  are exactly Newton's equations for the lab velocity ``v`` with these images (the term
  ``-eps c_y`` in ``dc_x/dt`` is the convective change of the streaming velocity), so the lab
  velocities are integrated by ``fix nve``.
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
* The guard (:class:`pyspam.numpy_shear.ShearGuard`), kept by every run (the melt too): the
  energy-balance identity ``<zeta>/<zeta_G> - 1`` over the run so far (at most 1e-3), the energy
  error of a single step (rms over a sample, at most 1e-5 of the total energy) and the total
  peculiar momentum (at most 1e-6 of sqrt(2mK)), checked once per sample. When one fails, the
  callback stops LAMMPS after that step, ``results.h5`` is written with ``valid = 0``,
  ``invalid_reason``, ``invalid_time`` and the samples so far (no eta), and
  :class:`~pyspam.errors.InstabilityError` says what happened in one line (exit status 1). The
  tolerances and the largest values seen are stored as ``guard_*`` attributes of every run.
* LAMMPS's own ``fix nvt/sllod`` (Nose-Hoover) is not used. In this LAMMPS (22 Jul 2025, legacy
  integrator) it subtracts ``eps c_y dt`` from the *lab* ``v_x`` each step, on top of the images:
  the kinetic shear coupling is doubled, ``dc_x/dt = F_x/m - 2 eps c_y`` (measured in
  ``tests/test_shear.py``; fixed upstream in LAMMPS PR #4781). That is the isothermal discrepancy
  of issue 5; ``variant="lammps-legacy"`` reproduces it with the Gaussian multiplier.

Fluid start
-----------
``side x side`` square lattice with spacing 2 in the periodic ``2 side x 2 side`` box (N/V = 1/4),
zero-sum Gaussian velocities scaled to the target energy, run ``t_melt`` time units at rate 0 with
the same isoenergetic construction (so the energy stays exactly the target while the lattice
melts), then the streaming profile ``eps (y - ylo)`` is added to the velocities.

Rate 0 is allowed: an equilibrium run (P_xy averages to zero, eta is reported as NaN).

Checkpoints, interruption, resume
---------------------------------
The shear is a sequence of LAMMPS runs (:func:`chunk_ends`), each with its own set-up, and after
each a checkpoint: a restart file, the callback's state (accumulators, samples, image flags, the
last step's force and positions) and ``checkpoint.json``. A resumed run repeats the same sequence
from the last checkpoint, so it is bit-identical to an uninterrupted one. Three things make that
hold: the set-up of a run puts back the held force (its own pair forces would see the next
step's box, :meth:`GaussianErgostat.hold_force`); chunk ends keep 3 steps from a box flip (a
restart does not carry a pending flip); a resumed run puts back the positions (``read_restart``
round-trips a triclinic box's positions through box units).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import shlex
import time
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

import numpy as np

from . import results as _results
from .errors import LammpsError, OutputExistsError, ParameterError
from .eos import IsomorphicIdealGas
from .kernels import check_nonnegative, check_positive
from .lammps_engine import LammpsSession, fill_template, setup_commands
from .numpy_engine import density, wrap_positions
from .numpy_shear import (ENSEMBLES, VARIANTS, ShearGuard, constrain_full_step,
                          half_kick_force, reduce_tilt, run_shear, shear_stretch)
from .results import write_json_atomic, write_npz_atomic, write_results
from .scenes import ReducedScene, check_int
from .table import TableSpec

RESULTS_FILE = "results.h5"
MELT_DIR = "melt"
NEIGHBOUR_SKIN = 1.0
MAX_SIDE = 256
MIN_RATE = 1e-6  # smallest positive shear rate accepted (Table I goes down to 1e-4)
FIX_ERGOSTAT = "ergostat"  # the fix external ID in lammps_inputs/shear.in
DEFAULT_CHUNKS = 20  # checkpoints (and LAMMPS energy checks) per shear run by default
RUN_FILE = "run.json"  # the parameters of a run, for --resume
START_FILE = "start.npz"  # the melted fluid start, kept so that a resumed run need not melt again
CHECKPOINT_FILE = "checkpoint.json"
#: alternating (restart file, callback state) pairs; checkpoint.json names the last one written
CHECKPOINT_SETS = (("checkpoint-a.restart", "checkpoint-a.npz"),
                   ("checkpoint-b.restart", "checkpoint-b.npz"))

#: Table I of the paper: (tau, eps, eta, Pxx_kin, Pxx_pot, Pxy_kin, Pxy_pot, Pyy_kin, Pyy_pot),
#: pressures times V/N; tau is the total run time, the last half of which was averaged.
TABLE_I = (
    (200000, 0.0001, 28.5, 0.3586, 0.1225, -0.0114, 0.0000, 0.3582, 0.1225),
    (86500, 0.0002, 27, 0.3618, 0.1225, -0.0212, 0.0001, 0.3551, 0.1225),
    (18000, 0.0004, 29, 0.3763, 0.1224, -0.0472, 0.0001, 0.3410, 0.1224),
    (20000, 0.0005, 29, 0.4005, 0.1223, -0.0582, 0.0001, 0.3174, 0.1223),
    (180000, 0.0050, 7.99, 0.5161, 0.1217, -0.1606, 0.0007, 0.2032, 0.1226),
    (70000, 0.0100, 4.356, 0.5547, 0.1214, -0.1750, 0.0008, 0.1641, 0.1231),
    (30000, 0.0200, 2.094, 0.5993, 0.1211, -0.1684, 0.0009, 0.1196, 0.1236),
    (80000, 0.0500, 0.720, 0.6461, 0.1208, -0.1447, 0.0008, 0.0730, 0.1242),
    (30000, 0.1000, 0.307, 0.6706, 0.1207, -0.1234, 0.0006, 0.0486, 0.1246),
)
TABLE_I_COLUMNS = ("tau", "eps", "eta", "Pxx_kin", "Pxx_pot", "Pxy_kin", "Pxy_pot", "Pyy_kin",
                   "Pyy_pot")
#: the Table I rates the validation runs (``pyspam shear --table`` default)
TABLE_RATES = (0.1, 0.05, 0.02, 0.01)

#: the quantities averaged: pressures times V/N (kinetic, potential), kT, energies, multipliers
QUANTITIES = ("Pxx_kin", "Pxx_pot", "Pxy_kin", "Pxy_pot", "Pyy_kin", "Pyy_pot", "kT", "K", "PE",
              "zeta", "zeta_gauss")

_SERIES_UNITS = {
    "Pxx_kin": "m D^2 rho0 (P V/N)", "Pxx_pot": "m D^2 rho0 (P V/N)",
    "Pxy_kin": "m D^2 rho0 (P V/N)", "Pxy_pot": "m D^2 rho0 (P V/N)",
    "Pyy_kin": "m D^2 rho0 (P V/N)", "Pyy_pot": "m D^2 rho0 (P V/N)",
    "Pxx": "m D^2 rho0 (P V/N)", "Pxy": "m D^2 rho0 (P V/N)", "Pyy": "m D^2 rho0 (P V/N)",
    "kT": "m D^2 rho0", "K": "m D^2 rho0", "PE": "m D^2 rho0", "zeta": "D rho0/m",
    "zeta_gauss": "D rho0/m", "sample_time": "m/(D rho0)", "checkpoint_step": "1",
    "checkpoint_time": "m/(D rho0)", "checkpoint_E_total": "m D^2 rho0",
    "checkpoint_energy_error": "1", "checkpoint_Pxy_lammps": "m D^2 rho0 (P V/N)",
}
# register the shear series' units with the storage layer (results.h5 stores a units attribute
# for every series)
for _k, _u in _SERIES_UNITS.items():
    _results.SERIES_UNITS.setdefault(_k, _u)


def enskog_eta(kT: float, h: float = 6.0, m: float = 1.0, D: float = 1.0) -> float:
    """Enskog estimate of the intrinsic SPAM viscosity, eta = (sqrt(m kT)/h) (kT h^2/(m D^2))^2
    (paper Sec. IV; 19 D rho0 at kT = 0.375 D^2 rho0, h = 6)."""
    return math.sqrt(m * kT) / h * (kT * h * h / (m * D * D)) ** 2


def table_i_row(rate: float) -> dict | None:
    """The Table I row at ``rate`` (a dict keyed by :data:`TABLE_I_COLUMNS`), or None."""
    for row in TABLE_I:
        if math.isclose(row[1], rate, rel_tol=1e-9):
            return dict(zip(TABLE_I_COLUMNS, row))
    return None


@dataclass(frozen=True)
class Shear(ReducedScene):
    """Homogeneous isoenergetic shear of the Lucy fluid (paper Sec. IV, Table I).

    Parameters
    ----------
    rate : float
        Shear rate eps = du_x/dy (finite, >= 0; 0 is an equilibrium run), in D rho0/m.
    time : float
        Shear run length (> 0), in m/(D rho0); the last half is averaged.
    dt : float
        Time step (> 0); the paper's 0.005.
    side : int
        N = side^2 particles in a periodic ``2 side x 2 side`` box (N/V = rho0/4); 32 gives the
        paper's N = 1024. At least 8: the box must exceed twice h stretched by the tilt (the numpy
        engine, with its neighbour skin of 1, needs 9).
    seed : int
        Seed of the lattice velocities (>= 0).
    energy : float
        Total energy per particle (internal with the self term, plus peculiar kinetic), in
        m D^2 rho0; the paper's rho0 D^2 / 2 = 0.5.
    h : float
        Lucy kernel range (> 0); the paper's 6.
    t_melt : float
        Time (>= 0) of the equilibrium isoenergetic run that melts the lattice before shearing.
    blocks : int
        Blocks (>= 2) of the second half for the statistical errors (the larger of the errors from
        ``blocks`` and ``blocks // 2`` blocks is reported).
    ensemble : {"isoenergetic", "isokinetic"}
        What the Gaussian multiplier holds: the total energy (the paper) or the peculiar kinetic
        energy (for comparison with isothermal runs).
    variant : {"sllod", "lammps-legacy"}
        SLLOD, or LAMMPS's legacy nvt/sllod coupling (kinetic shear term doubled), kept to explain
        the isothermal discrepancy.
    """

    rate: float = 0.1
    time: float = 1000.0
    dt: float = 0.005
    side: int = 32
    seed: int = 1
    energy: float = 0.5
    h: float = 6.0
    t_melt: float = 50.0
    blocks: int = 10
    ensemble: str = "isoenergetic"
    variant: str = "sllod"
    m: float = 1.0
    D: float = 1.0
    rho0: float = 1.0

    def __post_init__(self):
        set_ = lambda k, val: object.__setattr__(self, k, val)  # noqa: E731 (frozen dataclass)
        set_("rate", check_nonnegative("rate", self.rate))
        if 0.0 < self.rate < MIN_RATE:
            raise ParameterError("rate", f"0 or at least {MIN_RATE:g} (below that the shear "
                                 "stress, eta*rate, is lost in the fluid's equilibrium stress "
                                 "fluctuations in any feasible run, and eta = -Pxy/rate "
                                 "overflows)", self.rate)
        set_("time", check_positive("time", self.time))
        set_("dt", check_positive("dt", self.dt))
        set_("side", check_int("side", self.side, 1, MAX_SIDE))
        set_("seed", check_int("seed", self.seed, 0))
        set_("energy", check_positive("energy", self.energy))
        set_("h", check_positive("h", self.h))
        set_("t_melt", check_nonnegative("t-melt", self.t_melt))
        set_("blocks", check_int("blocks", self.blocks, 2, 1000))
        if self.ensemble not in ENSEMBLES:
            raise ParameterError("ensemble", f"one of {', '.join(ENSEMBLES)}", self.ensemble)
        if self.variant not in VARIANTS:
            raise ParameterError("variant", f"one of {', '.join(VARIANTS)}", self.variant)
        self._check_units()
        need = 2.0 * self.h * shear_stretch(0.5)
        if self.box_side <= need:
            raise ParameterError(
                "side", f"larger than {need / 2:.4g} (the periodic box 2*side must exceed 2h = "
                f"{2 * self.h:g} stretched by the Lees-Edwards tilt, up to half the box: {need:.4g})",
                self.side)
        max_rate = 0.5 * NEIGHBOUR_SKIN / (self.box_side * self.dt)
        if self.rate > max_rate:
            raise ParameterError(
                "rate", f"at most {max_rate:.4g} at dt = {self.dt:g}, side = {self.side} (the "
                "images above the box move rate*2*side*dt per step, at most half the neighbour skin)",
                self.rate)
        if self.steps < 2 * self.blocks:
            raise ParameterError("time", f"at least {2 * self.blocks * self.dt:g} (2 x {self.blocks} "
                                 f"blocks of at least one step of dt = {self.dt:g})", self.time)
        if self.dt > 0.1:
            raise ParameterError("dt", "at most 0.1 (the Lucy fluid's collision time is about 1)",
                                 self.dt)

    # ---------------------------------------------------------------- derived numbers
    # (kernel and n from ReducedScene)
    @property
    def box_side(self) -> float:
        return 2.0 * self.side

    @property
    def box(self) -> np.ndarray:
        return np.full(2, self.box_side)

    @property
    def volume(self) -> float:
        return self.box_side**2

    @property
    def steps(self) -> int:
        return int(round(self.time / self.dt))

    @property
    def melt_steps(self) -> int:
        return int(round(self.t_melt / self.dt))

    @property
    def sample_every(self) -> int:
        """Steps per stored sample: 1 time unit at dt = 0.005 (200 steps), fewer for short runs so
        that the second half holds at least 2 samples per block."""
        return max(1, min(int(round(1.0 / self.dt)), self.steps // (4 * self.blocks)))

    @property
    def e_total(self) -> float:
        """Target total energy, N * energy (self terms included)."""
        return self.n * self.energy

    @property
    def e_self(self) -> float:
        """Self terms N m D^2 w(0)/2 (LAMMPS's PE omits them)."""
        return 0.5 * self.n * self.m * self.D**2 * self.kernel.w0

    @property
    def coupling(self) -> float:
        return VARIANTS[self.variant]

    def lattice(self) -> np.ndarray:
        """Square lattice (N, 2), spacing 2, points at odd coordinates in ``[0, 2 side)^2``."""
        g = 2.0 * np.arange(self.side) + 1.0
        gx, gy = np.meshgrid(g, g, indexing="ij")
        return np.column_stack([gx.ravel(), gy.ravel()])

    def lattice_state(self):
        """Lattice positions and zero-sum Gaussian velocities with the total energy exactly
        ``N * energy`` (exact Lucy densities, self terms included). Returns ``(x, v)``."""
        x = self.lattice()
        rho = density(x, self.box, self.kernel, self.m)
        k_target = self.e_total - 0.5 * self.D**2 * float(np.sum(rho))
        if k_target <= 0.0:
            raise ParameterError("energy", f"above the lattice's internal energy per particle "
                                 f"{(self.e_total - k_target) / self.n:.6g}", self.energy)
        rng = np.random.default_rng(self.seed)
        v = rng.standard_normal((self.n, 2))
        v -= v.mean(axis=0)
        v *= math.sqrt(k_target / (0.5 * self.m * np.sum(v * v)))
        return x, v

    def arguments(self) -> dict:
        """The constructor arguments (enough to rebuild the scene: :meth:`from_arguments`)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_arguments(cls, args: dict) -> "Shear":
        return cls(**args)

    def chunks(self, checkpoint_every: float | None = None) -> int:
        """How many LAMMPS runs the shear is split into: one checkpoint every ``checkpoint_every``
        time units (> 0; default a twentieth of the run), at least 1 and at most one per step."""
        if checkpoint_every is None:
            return min(DEFAULT_CHUNKS, self.steps)
        every = check_positive("checkpoint-every", checkpoint_every)
        return max(1, min(self.steps, math.ceil(self.steps * self.dt / every - 1e-9)))

    def parameters(self) -> dict:
        return {"scene": "shear", "rate": self.rate, "time": self.time, "dt": self.dt,
                "side": self.side, "N": self.n, "box_side": self.box_side, "seed": self.seed,
                "energy_per_particle": self.energy, "E_total_target": self.e_total,
                "h": self.h, "t_melt": self.t_melt, "blocks": self.blocks,
                "ensemble": self.ensemble, "variant": self.variant, "steps": self.steps,
                "melt_steps": self.melt_steps, "sample_every": self.sample_every,
                "m": self.m, "D": self.D, "rho0": self.rho0, "number_density": self.n / self.volume,
                "e_self": self.e_self}


# ------------------------------------------------------------------------------------------------
# the LAMMPS engine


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
        image = self.lmp.numpy.extract_atom("image")[:nlocal].astype(np.int64)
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

    def __call__(self, caller, step, nlocal, tag, x, fext):
        lmp = self.lmp
        if step == self.last_step:  # the set-up of a continued run
            if self.held_force is not None:
                ids = np.asarray(tag[:nlocal]).reshape(-1)
                lmp.numpy.extract_atom("f")[:nlocal, :2] = self.held_force[ids]
                fext[:, :] = 0.0
                self.held_force = None
                return
            raise RuntimeError("GaussianErgostat: a run was set up without hold_force()")
        self.calls += 1
        v = lmp.numpy.extract_atom("v")[:nlocal, :2]
        if self.remap:
            self._remap_velocities(tag, v, nlocal, self.last_step is None)
        f = lmp.numpy.extract_atom("f")[:nlocal, :2]
        xy = x[:nlocal, :2]
        pe = float(lmp.extract_compute("thermo_pe", 0, 0))
        vir = lmp.numpy.extract_compute("virial", 0, 1)
        vxx, vyy, vxy = (float(vir[0]) * self.volume, float(vir[1]) * self.volume,
                         float(vir[3]) * self.volume)
        m, rate = self.m, self.rate
        if self.last_step is None:  # set-up of the first run: v is a full-step velocity
            c = np.array(v)
            c[:, 0] -= rate * (xy[:, 1] - self.ylo)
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
        kin = 0.5 * m * float(g[0, 0] + g[1, 1])
        self.guard.step(kin, zeta, zg, m * c.sum(axis=0))
        self.steps_since_check += 1
        if self.steps_since_check == self.sample_every:
            self.steps_since_check = 0
            failure = self.guard.check()
            if failure is not None and self.failure is None:
                self.failure = (int(step), failure)
                lmp.force_timeout()  # LAMMPS ends the run after this step
        if not self.record:
            return
        n = self.n
        two_k = m * float(g[0, 0] + g[1, 1])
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


@dataclass
class ShearRun:
    """What a LAMMPS shear run returns.

    ``samples`` (S, len(QUANTITIES)) are means over ``sample_every`` steps ending at
    ``sample_steps``; ``checkpoints`` hold LAMMPS's own thermo (PE, temp/deform kinetic energy,
    the P_xy of ``compute pressure`` with ``temp/deform``) at a few steps, an independent check.
    """

    samples: np.ndarray
    sample_steps: np.ndarray
    checkpoint_step: np.ndarray
    checkpoint_E_total: np.ndarray
    checkpoint_Pxy_lammps: np.ndarray
    x_final: np.ndarray
    v_final: np.ndarray
    tilt_final: float
    wall_md: float
    wall_setup: float
    table_error: dict
    lammps_version: str
    callback_calls: int
    extra: dict = field(default_factory=dict)


def chunk_ends(steps: int, chunks: int, flip_every: float = math.inf) -> np.ndarray:
    """The last step of each of ``chunks`` nearly equal runs of ``steps`` steps, none of them near
    a box flip.

    ``fix deform ... flip yes`` decides at the end of a step that the box must flip and flips it
    during the next one; a restart file does not carry that decision, so a run resumed from such
    a step would flip one step late. The flips come at the steps ``k`` with
    ``(k + 1) eps Ly dt`` (the tilt, one step ahead) passing ``(j + 1/2) Lx``: ``flip_every`` is
    ``Lx / (eps Ly dt)`` steps (inf without shear), and ends within 2 steps of one are moved 3
    steps earlier."""
    ends = np.unique(np.linspace(0, steps, min(chunks, steps) + 1).round().astype(np.int64))[1:]
    if math.isfinite(flip_every):
        for i, e in enumerate(ends[:-1]):
            j = math.floor((e + 1) / flip_every - 0.5)  # the flips just before and after e
            for c in (math.floor((j + 0.5) * flip_every), math.floor((j + 1.5) * flip_every)):
                if abs(e - c) <= 2:
                    e = c - 3
            ends[i] = e
        ends = np.unique(ends[ends > 0])
    return ends


def _load_checkpoint(run_dir: Path) -> dict:
    """The last checkpoint of ``run_dir``: ``checkpoint.json`` with the callback's arrays from the
    state file it names."""
    ckpt = json.loads((run_dir / CHECKPOINT_FILE).read_text())
    with np.load(run_dir / ckpt["state_file"]) as z:
        ckpt["callback"].update({k: z[k] for k in z.files})
    return ckpt


def _lammps_run(scene: Shear, run_dir: Path, x, v, *, rate: float, steps: int, pair,
                record: bool = True, checkpoints: int = 20, dump_every: int = 0,
                progress=None, lammps_remap: bool = False, stop=None, save: bool = False,
                resume: bool = False) -> ShearRun:
    """One LAMMPS session of the shear template (also the melt, at rate 0).

    The run is split into ``checkpoints`` chunks, each one LAMMPS ``run`` with its own set-up;
    after each, LAMMPS's own energy and P_xy are read and, with ``save=True``, a checkpoint is
    written (a restart file, the callback's state in an ``.npz``, then ``checkpoint.json`` naming
    them; two alternating sets, so a crash while writing leaves the previous one whole).
    ``resume=True`` continues from ``run_dir``'s checkpoint with the same sequence of chunks, so
    the result is that of the uninterrupted run bit for bit (``x``, ``v`` then only give N).
    ``stop`` (:class:`pyspam.interrupt.StopRequest`): a signal makes LAMMPS stop within a step
    (its soft timeout) and :class:`~pyspam.errors.Interrupted` is raised, carrying the samples
    so far in ``exc.samples`` (and ``exc.sample_steps``).

    ``lammps_remap=True`` leaves the velocity remap to LAMMPS's ``remap v`` (which misses atoms
    wrapped at box flips): only for the study that shows the consequence.
    """
    from .errors import InstabilityError, Interrupted
    from .lammps_engine import DUMP_PART, finalize_dump, reopen_dump

    run_dir = Path(run_dir).resolve()
    run_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    lo, hi = np.zeros(2), scene.box
    thermo_every = max(1, steps // max(1, checkpoints))
    values = {"skin": NEIGHBOUR_SKIN, "dt": scene.dt, "rate": rate, "ergostat": FIX_ERGOSTAT,
              "thermo_every": thermo_every, "remap": "v" if lammps_remap else "none"}
    n = scene.n
    ckpt = _load_checkpoint(run_dir) if resume else None
    if ckpt is None:
        lines = (setup_commands(run_dir, x, v, lo, hi, pair)
                 + fill_template("shear_box", {"tilt0": rate * scene.box_side * scene.dt})
                 + fill_template("shear", values))
        ck_step, ck_e, ck_pxy, wall_md, done = [], [], [], 0.0, 0
    else:
        pair.prepare(run_dir)
        lines = ([f"# --- resumed from the checkpoint at step {int(ckpt['step'])} ---"]
                 + fill_template("resume", {"restart_file": ckpt["restart_file"]})
                 + fill_template(pair.template, pair.template_values())
                 + fill_template("shear", values))
        ck_step, ck_e, ck_pxy = ckpt["ck_step"], ckpt["ck_e"], ckpt["ck_pxy"]
        wall_md, done = float(ckpt["wall_md"]), int(ckpt["step"])
        if dump_every:  # keep the frames up to the checkpoint's; the rest is written again
            reopen_dump(run_dir, n, done // dump_every + 1)
    with LammpsSession(run_dir, append=resume) as s:
        version = str(s.lmp.version())
        s.commands(lines)
        if dump_every:
            s.command(f"dump trajectory all custom {int(dump_every)} {DUMP_PART} id x y z vx vy vz")
            s.command("dump_modify trajectory sort id format float %.17g"
                      + (f" append yes delay {done + 1}" if resume else ""))
        terr = pair.measured_error(run_dir)
        blo, bhi = s.lmp.extract_box()[:2]
        cb = GaussianErgostat(s.lmp, scene, rate, ylo=float(blo[1]), ly=float(bhi[1] - blo[1]),
                              record=record, remap=not lammps_remap)
        if ckpt is not None:
            cb.restore(ckpt["callback"])
            s.set_positions(ckpt["callback"]["x_by_id"])
        s.lmp.set_fix_external_callback(FIX_ERGOSTAT, cb, None)

        def checkpoint():
            step = int(s.lmp.get_thermo("step"))
            pe = s.thermo("pe")
            t_def = float(s.lmp.extract_compute("tdeform", 0, 0))
            k = t_def * (n - 1)  # temp/deform in 2D: dof = 2N - 2
            p = s.lmp.numpy.extract_compute("pdeform", 0, 1)
            ck_step.append(step)
            ck_e.append(pe + k + scene.e_self)
            ck_pxy.append(float(p[3]) * scene.volume / n)

        def save_checkpoint(k: int):
            restart, state_file = CHECKPOINT_SETS[k % 2]
            s.command(f"write_restart {restart}")
            state = cb.state()
            # read_restart maps a triclinic box's atoms to box units and back (the last bits of x
            # change): keep the positions this run continues from, put back on resume
            state["x_by_id"] = s.atoms_by_id("x")
            arrays = {key: state.pop(key) for key in list(state) if isinstance(state[key],
                                                                               np.ndarray)}
            write_npz_atomic(run_dir / state_file, **arrays)
            write_json_atomic(run_dir / CHECKPOINT_FILE, {
                "step": done, "restart_file": restart, "state_file": state_file,
                "callback": state, "wall_md": wall_md, "ck_step": ck_step, "ck_e": ck_e,
                "ck_pxy": ck_pxy})

        if stop is not None:
            stop.on_signal(s.lmp.force_timeout)
        # steps between box flips, Lx / (rate Ly dt) (inf without shear, or if it underflows)
        per_step = rate * scene.dt
        flip_every = 1.0 / per_step if per_step > 0.0 else math.inf

        def interrupted(step: int) -> Interrupted:
            exc = Interrupted(f"interrupted by {stop.describe()} at step {step}",
                              stop.signum or 2, step)
            exc.samples = np.array(cb.samples).reshape(-1, len(QUANTITIES))
            exc.sample_steps = np.array(cb.sample_steps, dtype=np.int64)
            return exc

        def guard_failed() -> InstabilityError:
            bad_step, what = cb.failure
            exc = InstabilityError(f"{'melt' if rate == 0.0 and not record else 'shear'} stopped "
                                   f"at t = {bad_step * scene.dt:g} (step {bad_step}): {what}",
                                   bad_step)
            exc.samples = np.array(cb.samples).reshape(-1, len(QUANTITIES))
            exc.sample_steps = np.array(cb.sample_steps, dtype=np.int64)
            exc.reason, exc.guard = what, cb.guard.summary()
            return exc

        try:
            for k, end in enumerate(chunk_ends(steps, checkpoints, flip_every)):
                if end <= done:
                    continue
                if stop is not None and stop.requested:  # (a signal before LAMMPS was told)
                    raise interrupted(done)
                tic = time.perf_counter()
                s.command(f"run {int(end - done)}")
                wall_md += time.perf_counter() - tic
                step = int(s.lmp.get_thermo("step"))
                if cb.failure is not None:  # an invariant failed: the callback stopped LAMMPS
                    raise guard_failed()
                if step != end:  # the soft timeout of a signal stopped the run
                    raise interrupted(step)
                done = step
                checkpoint()
                cb.hold_force()
                if save:
                    save_checkpoint(k)
                if progress is not None:
                    progress(done, steps)
        finally:
            if stop is not None:
                stop.remove(s.lmp.force_timeout)
            if dump_every:
                s.close_dumps()
                finalize_dump(run_dir, n)
        if cb.calls != steps + 1:
            raise LammpsError(f"LAMMPS error: the ergostat callback ran {cb.calls} times for "
                              f"{steps} steps (expected {steps + 1})")
        xf, vf = s.atoms_by_id("x"), s.atoms_by_id("v")
        box = s.lmp.extract_box()
        # the box runs one step ahead (lammps_inputs/shear.in): the tilt at the final time is
        lx = float(box[1][0] - box[0][0])
        tilt = reduce_tilt(float(box[2]) - rate * (box[1][1] - box[0][1]) * scene.dt, lx)
    wall_all = wall_md  # a resumed run's checkpoint carries the MD time of the sessions before
    wall_md -= float(ckpt["wall_md"]) if ckpt else 0.0
    wall_setup = time.perf_counter() - t0 - wall_md
    samples = np.array(cb.samples).reshape(-1, len(QUANTITIES))
    return ShearRun(samples=samples, sample_steps=np.array(cb.sample_steps, dtype=np.int64),
                    checkpoint_step=np.array(ck_step), checkpoint_E_total=np.array(ck_e),
                    checkpoint_Pxy_lammps=np.array(ck_pxy), x_final=xf, v_final=vf,
                    tilt_final=tilt, wall_md=wall_md, wall_setup=wall_setup, table_error=terr,
                    lammps_version=version, callback_calls=cb.calls,
                    extra={"velocity_remaps": cb.remaps, "wall_md_all_sessions": wall_all,
                           "guard": cb.guard.summary()})


@dataclass(frozen=True)
class ShearStart:
    """The fluid start: positions in ``[0, 2 side)^2`` and lab velocities (peculiar + eps y),
    with how it was made."""

    x: np.ndarray
    v: np.ndarray
    info: dict


def fluid_start(scene: Shear, run_dir, *, pair=None, stop=None) -> ShearStart:
    """Melt the lattice at constant energy (rate 0, ``t_melt``) in LAMMPS, in ``run_dir/melt``;
    then add the streaming profile ``rate * y`` to the velocities.

    The melt runs the same isoenergetic construction as the shear, so the melted state has total
    energy ``N * energy`` to round-off in LAMMPS's (table) energy; its exact-Lucy energy differs by
    at most the table's energy error (both stored).
    """
    pair = pair or TableSpec(scene.kernel, m=scene.m, D=scene.D)
    x, v = scene.lattice_state()
    t0 = time.perf_counter()
    info = {"start": "lattice, spacing 2, Gaussian velocities at the target energy"}
    if scene.melt_steps > 0:
        melt_scene = replace(scene, ensemble="isoenergetic")
        r = _lammps_run(melt_scene, Path(run_dir) / MELT_DIR, x, v, rate=0.0,
                        steps=scene.melt_steps, pair=pair, record=False, checkpoints=1,
                        stop=stop)
        x = wrap_positions(r.x_final, scene.box)
        v = r.v_final - r.v_final.mean(axis=0)
        info["start"] = (f"lattice, spacing 2, Gaussian velocities, then {scene.t_melt:g} time units"
                         " at rate 0 and constant total energy")
        info["melt_energy_error"] = float(abs(r.checkpoint_E_total[-1] - scene.e_total) / scene.e_total)
    rho = density(x, scene.box, scene.kernel, scene.m)
    k = 0.5 * scene.m * float(np.sum(v * v))
    info["start_energy_exact_lucy"] = 0.5 * scene.D**2 * float(np.sum(rho)) + k
    info["start_kT"] = k / (scene.n - 1)
    info["wall_melt"] = time.perf_counter() - t0
    v = v.copy()
    v[:, 0] += scene.rate * x[:, 1]
    return ShearStart(x=x, v=v, info=info)


def saved_start(scene: Shear, run_dir, *, pair=None, stop=None) -> ShearStart:
    """:func:`fluid_start`, kept in ``run_dir/start.npz`` (written atomically once the melt is
    done): a resumed run reads it instead of melting again."""
    path = Path(run_dir) / START_FILE
    if path.is_file():
        with np.load(path) as z:
            return ShearStart(x=z["x"], v=z["v"], info=json.loads(str(z["info"])))
    start = fluid_start(scene, run_dir, pair=pair, stop=stop)
    write_npz_atomic(path, x=start.x, v=start.v, info=json.dumps(start.info))
    return start


def run_lammps_shear(scene: Shear, run_dir, start: ShearStart, *, pair=None, dump: bool = False,
                     checkpoints: int = DEFAULT_CHUNKS, progress=None, stop=None,
                     save: bool = False, resume: bool = False) -> ShearRun:
    """Run the shear in LAMMPS from ``start`` (template ``lammps_inputs/shear.in``).

    Parameters
    ----------
    scene : Shear
    run_dir : path
        Receives ``in.lammps``, ``log.lammps``, the data and table files (and the dump).
    start : ShearStart
    pair : TableSpec or LeptonSpec, optional
        How LAMMPS evaluates Lucy's potential (default the pyspam table).
    dump : bool
        Write ``trajectory.lammpstrj`` every ``sample_every`` steps.
    checkpoints : int
        How many times LAMMPS's own energy and P_xy are read (the run is split into that many
        ``run`` commands); with ``save``, a checkpoint is written after each.
    stop, save, resume
        Interruption, checkpoints and resume, as in :func:`_lammps_run`.
    """
    pair = pair or TableSpec(scene.kernel, m=scene.m, D=scene.D)
    return _lammps_run(scene, run_dir, start.x, start.v, rate=scene.rate, steps=scene.steps,
                       pair=pair, checkpoints=checkpoints,
                       dump_every=scene.sample_every if dump else 0, progress=progress,
                       stop=stop, save=save, resume=resume)


def run_numpy_shear(scene: Shear, start: ShearStart, steps: int | None = None):
    """The same scene in the numpy engine (:func:`pyspam.numpy_shear.run_shear`), exact Lucy."""
    return run_shear(start.x, start.v, scene.box, scene.kernel,
                     IsomorphicIdealGas(D=scene.D, m=scene.m), rate=scene.rate, dt=scene.dt,
                     steps=scene.steps if steps is None else steps, energy=scene.e_total,
                     m=scene.m, ensemble=scene.ensemble, variant=scene.variant,
                     skin=NEIGHBOUR_SKIN)


def measure_sllod_coupling(workdir, rate: float = 0.1, n: int = 400) -> dict:
    """The SLLOD coupling alpha in dc_x/dt = F_x/m - alpha eps c_y, measured on an ideal gas
    (pair_style zero, ``n`` atoms, 100 steps of 0.001) for LAMMPS's fix nvt/sllod (thermostat
    switched off by a huge damping time) and for fix nve with the Lees-Edwards box (pyspam's
    construction without the multiplier). SLLOD is alpha = 1; LAMMPS 22 Jul 2025's nvt/sllod
    gives 2 (the isothermal discrepancy of issue 5, fixed upstream in PR #4781)."""
    from .lammps_engine import write_data_file

    workdir = Path(workdir).resolve()
    workdir.mkdir(parents=True, exist_ok=True)
    out = {}
    rng = np.random.default_rng(1)
    side = 20.0
    x = rng.uniform(0, side, (n, 2))
    c = rng.standard_normal((n, 2))
    c -= c.mean(axis=0)
    v = c.copy()
    v[:, 0] += rate * x[:, 1]
    for name, fix in (("nvt/sllod", "fix s all nvt/sllod temp 1 1 1e12"), ("nve", "fix s all nve")):
        with LammpsSession(workdir) as s:
            write_data_file(workdir / "ideal.data", x, v, [0, 0], [side, side])
            s.commands(["units lj", "dimension 2", "boundary p p p", "atom_style atomic",
                        "atom_modify map array", "read_data ideal.data", "mass 1 1",
                        "change_box all triclinic", "pair_style zero 1.0", "pair_coeff * *",
                        "neighbor 0.3 bin", "timestep 0.001",
                        f"fix d all deform 1 xy erate {rate} remap v", fix, "run 100"])
            xf, vf = s.atoms_by_id("x"), s.atoms_by_id("v")
        keep = np.abs(xf[:, 1] - x[:, 1]) < 1.0  # atoms that did not cross the y boundary
        cx = vf[keep, 0] - rate * xf[keep, 1]
        alpha = -(cx - c[keep, 0]) / (rate * c[keep, 1] * 0.1)
        out[name] = float(np.median(alpha))
    return out


# ------------------------------------------------------------------------------------------------
# analysis


def block_error(values, blocks: int) -> tuple[float, float]:
    """Mean and its standard error from ``blocks`` equal consecutive blocks of ``values`` (1-D);
    samples that do not fill a block are dropped from the start."""
    values = np.asarray(values, dtype=np.float64)
    per = len(values) // blocks
    if per < 1:
        return float(np.mean(values)) if len(values) else math.nan, math.nan
    v = values[len(values) - per * blocks:]
    means = v.reshape(blocks, per).mean(axis=1)
    return float(v.mean()), float(means.std(ddof=1) / math.sqrt(blocks))


def stat_error(values, blocks: int) -> tuple[float, float]:
    """Mean and the larger of the standard errors from ``blocks`` and ``blocks // 2`` blocks.

    The stress of this fluid has correlation times of tens to hundreds of time units, and the block
    error still grows between 20, 10 and 5 blocks of the runs in analysis/table1_results.md (by up
    to 1.4x from 10 to 5): the 10-block error alone is too small.
    """
    mean, e1 = block_error(values, blocks)
    _, e2 = block_error(values, max(2, blocks // 2))
    return mean, max(e1, e2) if math.isfinite(e2) else e1


def summarize(scene: Shear, samples: np.ndarray) -> dict:
    """Second-half averages and block errors of every quantity, eta and the Enskog estimate.

    Returns a dict with ``<q>`` and ``<q>_error`` (:func:`stat_error`) for each of
    :data:`QUANTITIES`, the totals ``Pxx``, ``Pxy``, ``Pyy`` (kinetic + potential),
    ``eta = -Pxy (N/V) / rate`` with ``eta_error`` (NaN at rate 0), ``enskog_eta`` at the measured
    kT, ``averaged_time``.
    """
    samples = np.asarray(samples)
    half = samples[len(samples) // 2:]
    out = {}
    for k, q in enumerate(QUANTITIES):
        out[q], out[f"{q}_error"] = stat_error(half[:, k], scene.blocks)
    for comp in ("xx", "xy", "yy"):
        tot = half[:, QUANTITIES.index(f"P{comp}_kin")] + half[:, QUANTITIES.index(f"P{comp}_pot")]
        out[f"P{comp}"], out[f"P{comp}_error"] = stat_error(tot, scene.blocks)
    rho_n = scene.n / scene.volume
    if scene.rate > 0:
        out["eta"] = -out["Pxy"] * rho_n / scene.rate
        out["eta_error"] = out["Pxy_error"] * rho_n / scene.rate
    else:
        out["eta"] = out["eta_error"] = math.nan
    out["enskog_eta"] = enskog_eta(out["kT"], scene.h, scene.m, scene.D)
    out["enskog_eta_paper"] = enskog_eta(0.375, scene.h, scene.m, scene.D)
    out["averaged_time"] = len(half) * scene.sample_every * scene.dt
    out["zeta_minus_gauss_rms"] = float(np.sqrt(np.mean(
        (half[:, QUANTITIES.index("zeta")] - half[:, QUANTITIES.index("zeta_gauss")]) ** 2)))
    return out


def paper_uncertainty(summary: dict, row: dict, key: str) -> float:
    """An estimate of Table I's statistical error of ``key``: our block error scaled by the square
    root of the ratio of averaging times (ours over the paper's tau/2), combined with the rounding
    of the printed value (half a unit of its last digit, over sqrt 3)."""
    ours = summary[f"{key}_error"]
    scaled = ours * math.sqrt(summary["averaged_time"] / (row["tau"] / 2.0))
    text = f"{row[key]}"
    digits = len(text.split(".")[1]) if "." in text else 0
    rounding = 0.5 * 10.0**(-digits) / math.sqrt(3.0)
    return math.hypot(scaled, rounding)


def compare_table_i(scene: Shear, summary: dict) -> dict:
    """Our values against Table I's at this rate: for eta and each pressure part, the difference,
    the combined uncertainty and ``z = diff / combined``. Empty if the rate is not in Table I."""
    row = table_i_row(scene.rate)
    if row is None:
        return {}
    out = {"paper_tau": row["tau"]}
    for key in ("eta", "Pxx_kin", "Pxx_pot", "Pxy_kin", "Pxy_pot", "Pyy_kin", "Pyy_pot"):
        sp = paper_uncertainty(summary, row, key)
        comb = math.hypot(summary[f"{key}_error"], sp)
        diff = summary[key] - row[key]
        out[f"paper_{key}"] = row[key]
        out[f"paper_{key}_error_estimate"] = sp
        out[f"{key}_z"] = diff / comb if comb > 0 else math.inf
    return out


# ------------------------------------------------------------------------------------------------
# the pipeline


@dataclass
class ShearReport:
    run_dir: Path
    results_file: Path
    attrs: dict
    series: dict
    summary: dict


def _sample_series(scene: Shear, samples: np.ndarray, sample_steps: np.ndarray) -> dict:
    series = {"sample_time": np.asarray(sample_steps) * scene.dt}
    for k, q in enumerate(QUANTITIES):
        series[q] = samples[:, k]
    for comp in ("xx", "xy", "yy"):
        series[f"P{comp}"] = series[f"P{comp}_kin"] + series[f"P{comp}_pot"]
    return series


def _resume_hint(run_dir: Path) -> str:
    return f"resume with: pyspam shear --resume {shlex.quote(str(run_dir))}"


def _clear_checkpoints(run_dir: Path) -> None:
    """A new run in an old directory (``--force``) must never resume the old run's state."""
    for name in (RESULTS_FILE, CHECKPOINT_FILE, START_FILE, *sum(CHECKPOINT_SETS, ())):
        (run_dir / name).unlink(missing_ok=True)


def shear(scene: Shear, out=None, *, force: bool = False, dump: bool = False,
          verbose: bool = False, command_line: str = "", pair=None,
          checkpoint_every: float | None = None, resume: bool = False) -> ShearReport:
    """Fluid start, LAMMPS shear run, second-half analysis, ``results.h5`` in the run directory.

    Attributes written: every scene parameter, ``eta``, ``eta_error`` and each averaged quantity
    with its ``_error``, the Table I values and z-scores at this rate, the Enskog estimates,
    ``energy_error_max`` (LAMMPS's own PE + temp/deform kinetic energy + self terms against the
    target, at the checkpoints), wall times and versions. Series: per-sample means of the pressure
    parts, kT, K, PE and the multipliers, and the checkpoints.

    Faults: a checkpoint is written every ``checkpoint_every`` time units (default a twentieth of
    the run; :meth:`Shear.chunks`). SIGINT or SIGTERM stops LAMMPS within a step; the samples so
    far go into a ``results.h5`` marked incomplete (``complete = 0``, ``incomplete_reason``,
    ``last_step``; eta from them if they fill the blocks) and
    :class:`~pyspam.errors.Interrupted` is raised with the resume command. ``resume=True`` (see
    :func:`resume_shear`) continues ``out`` from its last checkpoint (or from the melted start, or
    the beginning, if it got no further) and gives the uninterrupted run's results bit for bit.
    """
    from .errors import InstabilityError, Interrupted
    from .interrupt import StopRequest
    from .runs import new_run_dir, progress_bar, versions
    from .table import LeptonSpec

    t0 = time.perf_counter()
    chunks = scene.chunks(checkpoint_every)
    pair = pair or TableSpec(scene.kernel, m=scene.m, D=scene.D)
    if resume:
        run_dir = Path(out)
    else:
        run_dir = new_run_dir(out, force, f"shear-eps{scene.rate:g}")
        _clear_checkpoints(run_dir)
        write_json_atomic(run_dir / RUN_FILE, {
            "scene": scene.arguments(), "command_line": command_line,
            "options": {"dump": bool(dump), "checkpoint_every": checkpoint_every,
                        "pair": "lepton" if isinstance(pair, LeptonSpec) else "table"}})
    base_attrs = {**scene.parameters(), "engine": "lammps",
                  "integrator": "verlet (fix nve) + Gaussian multiplier (fix external)",
                  "pair_style": pair.pair_style, "neighbour_skin": NEIGHBOUR_SKIN,
                  "checkpoints": chunks, "box_one_step_ahead": True,
                  "command_line": command_line, **versions()}
    try:
        with (progress_bar(verbose, scene.steps, f"shear eps={scene.rate:g} (steps)", "step")
              as progress, StopRequest() as stop):
            start = saved_start(scene, run_dir, pair=pair, stop=stop)
            md = run_lammps_shear(scene, run_dir, start, pair=pair, dump=dump, progress=progress,
                                  checkpoints=chunks, stop=stop, save=True,
                                  resume=resume and (run_dir / CHECKPOINT_FILE).is_file())
    except Interrupted as exc:
        samples = getattr(exc, "samples", np.zeros((0, len(QUANTITIES))))
        steps = getattr(exc, "sample_steps", np.zeros(0, dtype=np.int64))
        attrs = {**base_attrs, "complete": False, "incomplete_reason": f"Interrupted: {exc}",
                 "last_step": -1 if exc.step is None else int(exc.step),
                 "samples_done": len(samples)}
        if len(samples) >= 2 * scene.blocks:
            attrs.update(summarize(scene, samples))
        write_results(run_dir / RESULTS_FILE, attrs, _sample_series(scene, samples, steps),
                      force=True)
        raise Interrupted(f"{exc}; {RESULTS_FILE} (incomplete) holds the {len(samples)} samples "
                          f"so far; {_resume_hint(run_dir)}", exc.signum, exc.step) from None
    except InstabilityError as exc:  # a guarded invariant failed: keep the samples, no eta
        samples = getattr(exc, "samples", np.zeros((0, len(QUANTITIES))))
        steps = getattr(exc, "sample_steps", np.zeros(0, dtype=np.int64))
        attrs = {**base_attrs, **getattr(exc, "guard", {}), "complete": False, "valid": False,
                 "invalid_reason": getattr(exc, "reason", str(exc)),
                 "invalid_step": -1 if exc.step is None else int(exc.step),
                 "invalid_time": math.nan if exc.step is None else exc.step * scene.dt,
                 "samples_done": len(samples)}
        write_results(run_dir / RESULTS_FILE, attrs, _sample_series(scene, samples, steps),
                      force=True)
        raise InstabilityError(f"{exc}; {RESULTS_FILE} (marked invalid) keeps the "
                               f"{len(samples)} samples so far", exc.step) from None
    except LammpsError as exc:
        exc.run_dir = run_dir
        raise
    summary = summarize(scene, md.samples)
    cmp = compare_table_i(scene, summary)
    e_err = np.abs(md.checkpoint_E_total - scene.e_total) / scene.e_total
    series = _sample_series(scene, md.samples, md.sample_steps)
    series.update({"checkpoint_step": md.checkpoint_step,
                   "checkpoint_time": md.checkpoint_step * scene.dt,
                   "checkpoint_E_total": md.checkpoint_E_total,
                   "checkpoint_energy_error": (md.checkpoint_E_total - scene.e_total) / scene.e_total,
                   "checkpoint_Pxy_lammps": md.checkpoint_Pxy_lammps})
    attrs = {**base_attrs, **summary, **cmp, **start.info, **md.table_error,
             "energy_error_max": float(e_err.max()) if len(e_err) else math.nan,
             "wall_md": md.wall_md, "wall_md_setup": md.wall_setup,
             "us_per_step": 1e6 * md.wall_md / scene.steps,
             "tilt_final": md.tilt_final, "velocity_remaps": md.extra["velocity_remaps"],
             "wall_md_all_sessions": md.extra["wall_md_all_sessions"],
             "work_balance": summary["zeta"] / summary["zeta_gauss"] - 1.0
             if summary["zeta_gauss"] else math.nan,
             **md.extra["guard"], "complete": True, "valid": True, "resumed": bool(resume)}
    attrs["wall_total"] = time.perf_counter() - t0
    path = write_results(run_dir / RESULTS_FILE, attrs, series, force=True)
    return ShearReport(run_dir, path, attrs, series, summary)


def _read_run(run_dir: Path) -> dict:
    spec = Path(run_dir) / RUN_FILE
    if not spec.is_file():
        raise OutputExistsError(f"resume: {str(run_dir)!r} holds no pyspam shear run "
                                f"({RUN_FILE} missing)")
    data = json.loads(spec.read_text())
    if data.get("scene", {}).get("rate") is None and "table" not in data:
        raise OutputExistsError(f"resume: {str(run_dir)!r} holds no pyspam shear run")
    return data


def _refuse_invalid(run_dir: Path) -> None:
    """A run its guard stopped is not resumed: its last checkpoint leads to the same failure."""
    from .results import read_results

    path = Path(run_dir) / RESULTS_FILE
    if path.is_file():
        attrs = read_results(path)[0]
        if attrs.get("valid") is not None and not attrs["valid"]:
            raise OutputExistsError(
                f"resume: the run in {str(run_dir)!r} was stopped as invalid at t = "
                f"{attrs.get('invalid_time', math.nan):g} ({attrs.get('invalid_reason', '')}); "
                "start a new run instead")


def _complete(run_dir: Path) -> bool:
    from .results import read_results

    path = Path(run_dir) / RESULTS_FILE
    return path.is_file() and bool(read_results(path)[0].get("complete"))


def resume_shear(run_dir, *, verbose: bool = False, command_line: str = "", echo=print):
    """Continue an interrupted ``pyspam shear`` run (or ``--table``) from its last checkpoint.

    Returns the :class:`ShearReport` of a single run, or ``(rows, root)`` of a table, whose
    finished rates are read back and whose interrupted one is resumed."""
    from .table import LeptonSpec

    run_dir = Path(run_dir)
    data = _read_run(run_dir)
    note = data.get("command_line", "") + (f" (resumed: {command_line})" if command_line else "")
    if "table" in data:
        t = data["table"]
        return shear_table(t["rates"], times=t["times"], out=run_dir, verbose=verbose,
                           base=Shear.from_arguments(data["scene"]), command_line=note,
                           checkpoint_every=t.get("checkpoint_every"), echo=echo, resume=True)
    if _complete(run_dir):
        raise OutputExistsError(f"resume: the run in {str(run_dir)!r} is already complete")
    _refuse_invalid(run_dir)
    scene = Shear.from_arguments(data["scene"])
    opts = data["options"]
    pair = (LeptonSpec if opts["pair"] == "lepton" else TableSpec)(scene.kernel, m=scene.m,
                                                                    D=scene.D)
    return shear(scene, run_dir, dump=opts["dump"], verbose=verbose, command_line=note,
                 pair=pair, checkpoint_every=opts["checkpoint_every"], resume=True)


def report_lines(scene: Shear, attrs: dict) -> list[str]:
    """A short human report of one run (eta with its error beside Table I and Enskog)."""
    def pm(k, fmt=".4f"):
        return f"{attrs[k]:{fmt}} +- {attrs[k + '_error']:{fmt.replace('f', 'f')}}"

    lines = [f"shear: N = {scene.n}, eps = {scene.rate:g}, time {scene.time:g} (averaged "
             f"{attrs['averaged_time']:g}), dt = {scene.dt:g}, {scene.ensemble} {scene.variant}"]
    eta = (f"eta = {attrs['eta']:.4g} +- {attrs['eta_error']:.2g}" if scene.rate > 0
           else "eta: undefined at rate 0")
    paper = f"; Table I {attrs['paper_eta']:g} (z = {attrs['eta_z']:+.2f})" if "paper_eta" in attrs else ""
    lines.append(f"{eta}{paper}; Enskog {attrs['enskog_eta']:.3g} at kT = {attrs['kT']:.4f} "
                 f"({attrs['enskog_eta_paper']:.3g} at kT = 0.375)")
    for comp in ("xx", "xy", "yy"):
        s = f"P{comp} V/N = {pm(f'P{comp}_kin')} + {pm(f'P{comp}_pot')}"
        if f"paper_P{comp}_kin" in attrs:
            s += f"   (Table I {attrs[f'paper_P{comp}_kin']:.4f} + {attrs[f'paper_P{comp}_pot']:.4f})"
        lines.append(s)
    lines.append(f"energy error {attrs['energy_error_max']:.1e} (LAMMPS PE + temp/deform KE + self "
                 f"terms vs target); multiplier vs shear work <zeta>/<zeta_gauss> - 1 = "
                 f"{attrs['work_balance']:.1e} (guarded: largest step energy error "
                 f"{attrs['guard_step_error_max']:.1e}); table error "
                 f"{attrs['table_energy_error']:.1e} energy")
    lines.append(f"run time:"
                 f" MD {attrs['wall_md']:.1f} s ({attrs['us_per_step']:.0f} us/step), total "
                 f"{attrs['wall_total']:.1f} s")
    return lines


# ------------------------------------------------------------------------------------------------
# Table I


def table_rows(scenes_and_attrs) -> list[dict]:
    rows = []
    for scene, a in scenes_and_attrs:
        row = {"eps": scene.rate, "time": scene.time, "averaged_time": a["averaged_time"],
               "wall_md_s": a["wall_md"], "kT": a["kT"], "kT_error": a["kT_error"],
               "eta": a["eta"], "eta_error": a["eta_error"]}
        for key in ("Pxx_kin", "Pxx_pot", "Pxy_kin", "Pxy_pot", "Pyy_kin", "Pyy_pot"):
            row[key], row[f"{key}_error"] = a[key], a[f"{key}_error"]
        p = table_i_row(scene.rate)
        if p is not None:
            row["paper_tau"] = p["tau"]
            for key in ("eta", "Pxx_kin", "Pxx_pot", "Pxy_kin", "Pxy_pot", "Pyy_kin", "Pyy_pot"):
                row[f"paper_{key}"] = p[key]
                row[f"{key}_z"] = a.get(f"{key}_z", math.nan)
        rows.append(row)
    return rows


def format_table(rows: list[dict]) -> str:
    """Markdown table in the shape of Table I: ours (with 1-sigma block errors) beside the paper."""
    def pm(v, e, d=4):
        return f"{v:.{d}f}±{e:.{d}f}"

    head = ("| tau (ours / paper) | eps | eta ours | eta paper | z | PxxV/N ours kin+pot | paper |"
            " PxyV/N ours kin+pot | paper | PyyV/N ours kin+pot | paper | kT | wall MD (s) |")
    lines = [head, "|" + "---|" * 13]
    for r in rows:
        p = "paper_eta" in r

        def paper(k):
            return f"{r[f'paper_{k}_kin']:.4f}+{r[f'paper_{k}_pot']:.4f}" if p else "-"

        eta_d = 3 if r["eta"] < 10 else 1
        lines.append(
            f"| {r['time']:g} / {r.get('paper_tau', '-')} | {r['eps']:g} | "
            f"{pm(r['eta'], r['eta_error'], eta_d)} | {r.get('paper_eta', '-')} | "
            f"{r.get('eta_z', math.nan):+.2f} | "
            f"{pm(r['Pxx_kin'], r['Pxx_kin_error'])}+{pm(r['Pxx_pot'], r['Pxx_pot_error'])} | "
            f"{paper('Pxx')} | "
            f"{pm(r['Pxy_kin'], r['Pxy_kin_error'])}+{pm(r['Pxy_pot'], r['Pxy_pot_error'])} | "
            f"{paper('Pxy')} | "
            f"{pm(r['Pyy_kin'], r['Pyy_kin_error'])}+{pm(r['Pyy_pot'], r['Pyy_pot_error'])} | "
            f"{paper('Pyy')} | {r['kT']:.4f} | {r['wall_md_s']:.0f} |")
    return "\n".join(lines)


def write_table(rows: list[dict], path_stem) -> tuple[Path, Path]:
    """Write ``<stem>.csv`` (every number) and ``<stem>.md`` (:func:`format_table`)."""
    stem = Path(path_stem)
    keys = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    csv_path, md_path = stem.with_suffix(".csv"), stem.with_suffix(".md")
    with open(csv_path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow(r)
    md_path.write_text(format_table(rows) + "\n")
    return csv_path, md_path


#: default shear run lengths for the table (time units): those of the validation
#: (analysis/table1_results.md), which give eta to 0.5-1 % (1 sigma) in 1-8 minutes of one core
DEFAULT_TIMES = {0.1: 400.0, 0.05: 800.0, 0.02: 1600.0, 0.01: 3000.0}


def default_time(rate: float) -> float:
    """A run length for ``rate``: :data:`DEFAULT_TIMES`, else 30 / rate (the transient lasts about
    10 strain units), at least 400 and at most 20000; 1000 at rate 0."""
    for r, t in DEFAULT_TIMES.items():
        if math.isclose(r, rate, rel_tol=1e-9):
            return t
    return 1000.0 if rate == 0 else float(min(20000.0, max(400.0, 30.0 / rate)))


def shear_table(rates=TABLE_RATES, *, times=None, out=None, force: bool = False,
                base: Shear | None = None, verbose: bool = False, command_line: str = "",
                echo=print, checkpoint_every: float | None = None,
                resume: bool = False) -> tuple[list[dict], Path]:
    """Run the shear at each rate, print the table in the shape of Table I, store it.

    Parameters
    ----------
    rates : sequence of float
    times : float, sequence of float or None
        Run lengths (one for all, one per rate, or :func:`default_time`).
    out : path, optional
        Directory; each run goes to ``out/eps-<rate>/``, the table to ``out/table1.csv`` and
        ``out/table1.md`` (default a new ``runs/shear-table-NNN``).
    base : Shear, optional
        The other parameters (side, dt, seed, energy, ...).
    checkpoint_every : float, optional
        Checkpoint interval of each run (:func:`shear`).
    resume : bool
        Continue the table in ``out`` (:func:`resume_shear`): finished rates are read back, the
        interrupted one resumed, the rest run.
    """
    from .errors import Interrupted
    from .results import read_results
    from .runs import new_run_dir

    rates = [float(r) for r in rates]
    if not rates:
        raise ParameterError("rates", "at least one rate", rates)
    if times is None:
        times = [default_time(r) for r in rates]
    elif np.ndim(times) == 0:
        times = [float(times)] * len(rates)
    if len(times) != len(rates):
        raise ParameterError("time", f"one run length or one per rate ({len(rates)})", times)
    base = base or Shear()
    scenes = [replace(base, rate=r, time=t) for r, t in zip(rates, times)]  # validates all first
    for sc in scenes:
        sc.chunks(checkpoint_every)
    if resume:
        root = Path(out)
    else:
        root = new_run_dir(out, force, "shear-table")
        write_json_atomic(root / RUN_FILE, {
            "scene": base.arguments(), "command_line": command_line,
            "table": {"rates": rates, "times": [float(t) for t in times],
                      "checkpoint_every": checkpoint_every}})
    done = []
    for sc in scenes:
        sub = root / f"eps-{sc.rate:g}"
        try:
            if resume and _complete(sub):
                attrs = read_results(sub / RESULTS_FILE)[0]
            else:
                again = resume and (sub / RUN_FILE).is_file()
                attrs = shear(sc, sub, force=force or resume, verbose=verbose,
                              command_line=command_line, checkpoint_every=checkpoint_every,
                              resume=again).attrs
        except Interrupted as exc:  # point at the table, which resumes this run and the rest
            raise Interrupted(str(exc).replace(_resume_hint(sub), _resume_hint(root)),
                              exc.signum, exc.step) from None
        for line in report_lines(sc, attrs):
            echo(line)
        done.append((sc, attrs))
    rows = table_rows(done)
    write_table(rows, root / "table1")
    echo(format_table(rows))
    return rows, root


# ------------------------------------------------------------------------------------------------
# command line


from .cli import _integer, _number, check_resume_alone  # noqa: E402  (the command line's own)


def add_shear_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``pyspam shear`` to an ``argparse`` subparsers object; return the new parser."""
    p = subparsers.add_parser(
        "shear", help="shear viscosity by isoenergetic homogeneous shear (Table I)",
        description="Isoenergetic SLLOD shear of the Lucy fluid (Hoover and Posch, Sec. IV, "
        "Table I): N = side^2 particles at rho0/4, Lees-Edwards images, the total energy held "
        "constant; eta = -Pxy/eps from the last half; results in DIR/results.h5.")
    p.add_argument("--rate", type=_number, default=None, metavar="EPS",
                   help="shear rate du_x/dy (>= 0; required unless --table)")
    p.add_argument("--time", type=_number, default=None, metavar="T",
                   help="shear run length (default: by rate: 400 at 0.1 ... 3000 at 0.01, else "
                   "30/EPS)")
    p.add_argument("--dt", type=_number, default=0.005, help="time step (default 0.005)")
    p.add_argument("--side", type=_integer, default=32, help="N = side^2, box 2 side (default 32)")
    p.add_argument("--seed", type=_integer, default=1, help="seed of the start velocities")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="run directory (default a new runs/shear-eps<EPS>-NNN)")
    p.add_argument("--force", action="store_true", help="overwrite the outputs of a previous run")
    p.add_argument("--table", action="store_true",
                   help="run several rates and print a table in the shape of Table I")
    p.add_argument("--rates", type=_number, nargs="+", default=None, metavar="EPS",
                   help=f"rates for --table (default {' '.join(f'{r:g}' for r in TABLE_RATES)})")
    p.add_argument("--dump", action="store_true",
                   help="also write a trajectory dump (every sample, 1 time unit)")
    p.add_argument("--checkpoint-every", type=_number, default=None, metavar="T",
                   help="write a checkpoint every T time units (default a twentieth of the run)")
    p.add_argument("--resume", default=None, metavar="DIR",
                   help="continue an interrupted run (or --table) from its last checkpoint (its "
                   "parameters come from DIR/run.json; give no other run options)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def run_shear_command(args, command_line: str = "", argv=()) -> int:
    """Run ``pyspam shear`` from parsed arguments; raise ParameterError/PyspamError on bad input.
    ``argv`` (the command line's arguments) is checked for options given beside ``--resume``."""
    if args.resume is not None:
        check_resume_alone(argv)
        rep = resume_shear(args.resume, verbose=not args.quiet, command_line=command_line)
        if isinstance(rep, ShearReport):
            print(f"run directory: {rep.run_dir}  (resumed)")
            for line in report_lines(Shear.from_arguments(_read_run(rep.run_dir)["scene"]),
                                     rep.attrs):
                print(line)
        return 0
    if args.table:
        if args.rate is not None:
            raise ParameterError("rate", "not given with --table (use --rates)", args.rate)
        rates = args.rates if args.rates else list(TABLE_RATES)
        for r in rates:
            check_nonnegative("rates", r)
        base = Shear(dt=args.dt, side=args.side, seed=args.seed)
        shear_table(rates, times=args.time, out=args.out, force=args.force, base=base,
                    verbose=not args.quiet, command_line=command_line,
                    checkpoint_every=args.checkpoint_every)
        return 0
    if args.rates is not None:
        raise ParameterError("rates", "given only with --table", args.rates)
    if args.rate is None:
        raise ParameterError("rate", "given (--rate EPS, a finite number >= 0) unless --table",
                             None)
    rate = check_nonnegative("rate", args.rate)
    scene = Shear(rate=rate, time=default_time(rate) if args.time is None else args.time,
                  dt=args.dt, side=args.side, seed=args.seed)
    rep = shear(scene, args.out, force=args.force, dump=args.dump, verbose=not args.quiet,
                command_line=command_line, checkpoint_every=args.checkpoint_every)
    print(f"run directory: {rep.run_dir}")
    for line in report_lines(scene, rep.attrs):
        print(line)
    return 0

"""Scene layer, shear: the shear viscosity of the Lucy fluid by isoenergetic homogeneous shear (Table I).

Hoover and Posch, Sec. IV, Table I: 1024 particles, Lucy's w with h = 6, rho = rho0/4, total energy
(N/2) D^2 rho0 (self terms included), dt = 0.005, homogeneous shear u_x = eps y, and
eta = -P_xy/eps from the last half of the run, with P_xx, P_xy, P_yy times V/N each as kinetic +
potential.

The shear is split by layer: this module is the scene (:class:`Shear`, validated parameters and the
lattice; Table I's numbers; what a run measures, :data:`QUANTITIES`, and their units);
:mod:`pyspam.shear_engine` runs it (the LAMMPS construction with its Gaussian ergostat, the fluid
start, checkpoints; the numpy engine's adapter); :mod:`pyspam.shear_stats` averages the samples;
:mod:`pyspam.shear_pipeline` goes from scene to ``results.h5`` and the Table I comparison; and
:mod:`pyspam.shear_cli` is ``pyspam shear``. Data flows one way through them, in that order.

Rate 0 is allowed: an equilibrium run (P_xy averages to zero, eta is reported as NaN).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from .errors import ParameterError
from .kernels import check_nonnegative, check_positive
from .spam import density
from .numpy_shear import ENSEMBLES, VARIANTS, shear_stretch
from .scenes import ReducedScene, check_int, square_lattice, thermal_velocities

NEIGHBOUR_SKIN = 1.0  # Verlet skin of both engines (also bounds the rate: images move per step)
MAX_SIDE = 256
MIN_RATE = 1e-6  # smallest positive shear rate accepted (Table I goes down to 1e-4)
DEFAULT_CHUNKS = 20  # checkpoints (and LAMMPS energy checks) per shear run by default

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

#: units of the shear series in results.h5 (passed to the results writer)
SERIES_UNITS = {
    "Pxx_kin": "m D^2 rho0 (P V/N)", "Pxx_pot": "m D^2 rho0 (P V/N)",
    "Pxy_kin": "m D^2 rho0 (P V/N)", "Pxy_pot": "m D^2 rho0 (P V/N)",
    "Pyy_kin": "m D^2 rho0 (P V/N)", "Pyy_pot": "m D^2 rho0 (P V/N)",
    "Pxx": "m D^2 rho0 (P V/N)", "Pxy": "m D^2 rho0 (P V/N)", "Pyy": "m D^2 rho0 (P V/N)",
    "kT": "m D^2 rho0", "K": "m D^2 rho0", "PE": "m D^2 rho0", "zeta": "D rho0/m",
    "zeta_gauss": "D rho0/m", "sample_time": "m/(D rho0)", "checkpoint_step": "1",
    "checkpoint_time": "m/(D rho0)", "checkpoint_E_total": "m D^2 rho0",
    "checkpoint_energy_error": "1", "checkpoint_Pxy_lammps": "m D^2 rho0 (P V/N)",
}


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
        return square_lattice(self.side, 2.0, 0.5)

    def lattice_state(self):
        """Lattice positions and zero-sum Gaussian velocities with the total energy exactly
        ``N * energy`` (exact Lucy densities, self terms included). Returns ``(x, v)``."""
        x = self.lattice()
        rho = density(x, self.box, self.kernel, self.m)
        k_target = self.e_total - 0.5 * self.D**2 * float(np.sum(rho))
        if k_target <= 0.0:
            raise ParameterError("energy", f"above the lattice's internal energy per particle "
                                 f"{(self.e_total - k_target) / self.n:.6g}", self.energy)
        return x, thermal_velocities(self.n, self.seed, k_target, self.m)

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

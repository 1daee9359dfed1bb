"""Scene layer: validated parameters and initial states.

A scene knows its physics parameters, checks them once (one name, one validation, passed down),
derives the run's numbers (N, tau, steps, dump interval) and builds the initial state. It also says
what the run must dump and analyse; engines and analysis take only what it hands them.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from .analysis import particle_fields
from .errors import ParameterError
from .kernels import Lucy, check_positive

MAX_SIDE = 1024


def check_int(name: str, value, lo: int, hi: int | None = None) -> int:
    """``value`` as an int in ``[lo, hi]`` (``hi`` None: no upper bound), else ParameterError."""
    allowed = f"an integer >= {lo}" if hi is None else f"an integer in [{lo}, {hi}]"
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        else:
            raise ParameterError(name, allowed, value)
    if value < lo or (hi is not None and value > hi):
        raise ParameterError(name, allowed, value)
    return int(value)


@dataclass(frozen=True)
class InitialState:
    """Positions ``x`` (N, 2) inside ``[box_lo, box_hi)``, velocities ``v`` (N, 2), float64."""

    x: np.ndarray
    v: np.ndarray
    box_lo: np.ndarray
    box_hi: np.ndarray

    @property
    def box(self) -> np.ndarray:
        return self.box_hi - self.box_lo


@dataclass(frozen=True)
class FreeExpansion:
    """The confined free expansion of paper Secs. III-IV.

    An ``side x side`` square lattice (spacing sqrt(m/rho0) = 1, N = side^2) at the centre of a
    periodic ``2 side x 2 side`` box, ``[-side, side)^2``; zero-sum Gaussian random velocities from
    ``seed``, scaled so that the total SPAM energy, sum_i (D^2/2) rho_i (self term included) plus
    sum_i m v_i^2/2, is exactly N times ``energy`` (default N rho0 D^2/2, the large-system static
    limit of Sec. III).

    Parameters
    ----------
    side : int
        Lattice side L, in [1, 1024], with 2L > 2h.
    h : float
        Lucy kernel range (> 0).
    dt : float
        Time step (> 0), in m/(D rho0).
    t_end : float
        Run length in sound-traversal times tau = 2L/c0, c0 = D sqrt(rho0/m) = 1 (> 0).
    frames : int
        Number of dumped and analysed frames, evenly spaced, t = 0 included (>= 2).
    seed : int
        Seed of the random velocities (>= 0).
    grid : float or None
        Grid spacing for S_grid (> 0, at most the box side), or None for no grid.
    energy : float
        Total energy per particle, E/N (> 0), in m D^2 rho0; default rho0 D^2/2, the paper's.
        Larger values make a hot gas (interpenetrating collisions).
    """

    side: int = 64
    h: float = 6.0
    dt: float = 0.05
    t_end: float = 2.0
    frames: int = 41
    seed: int = 1
    grid: float | None = 1.0
    energy: float = 0.5
    m: float = 1.0
    D: float = 1.0
    rho0: float = 1.0

    def __post_init__(self):
        set_ = lambda k, val: object.__setattr__(self, k, val)  # noqa: E731 (frozen dataclass)
        set_("side", check_int("side", self.side, 1, MAX_SIDE))
        for name in ("h", "dt", "t_end", "energy"):
            set_(name, check_positive(name.replace("_", "-"), getattr(self, name)))
        set_("frames", check_int("frames", self.frames, 2))
        set_("seed", check_int("seed", self.seed, 0))
        if self.side <= self.h:
            raise ParameterError(
                "side", f"larger than h = {self.h:g} (the 2L x 2L periodic box must be wider than "
                f"2h, or particles meet their own images)", self.side)
        if self.grid is not None:
            g = check_positive("grid", self.grid)
            if g > 2 * self.side:
                raise ParameterError("grid", f"a spacing in (0, {2 * self.side}] (the box side) "
                                     "or off", self.grid)
            set_("grid", g)
        if self.m != 1.0 or self.D != 1.0 or self.rho0 != 1.0:
            raise ParameterError("m, D, rho0", "1 (pyspam's reduced units)", (self.m, self.D, self.rho0))
        if self.dump_every < 1:
            raise ParameterError("frames", f"at most {self.total_steps_requested + 1} for "
                                 f"t-end = {self.t_end:g} tau at dt = {self.dt:g}", self.frames)

    @property
    def kernel(self) -> Lucy:
        return Lucy(self.h)

    @property
    def n(self) -> int:
        return self.side**2

    @property
    def c0(self) -> float:
        """Sound speed c0 = D sqrt(rho0/m) (c^2 = dP/drho = D^2 rho/m)."""
        return self.D * math.sqrt(self.rho0 / self.m)

    @property
    def tau(self) -> float:
        """Sound-traversal time 2L/c0."""
        return 2.0 * self.side / self.c0

    @property
    def total_steps_requested(self) -> int:
        return int(round(self.t_end * self.tau / self.dt))

    @property
    def dump_every(self) -> int:
        """Steps between frames: t_end spread over ``frames - 1`` equal intervals, rounded."""
        return int(round(self.t_end * self.tau / self.dt / (self.frames - 1)))

    @property
    def steps(self) -> int:
        return self.dump_every * (self.frames - 1)

    @property
    def box_lo(self) -> np.ndarray:
        return np.full(2, -float(self.side))

    @property
    def box_hi(self) -> np.ndarray:
        return np.full(2, float(self.side))

    def lattice(self) -> np.ndarray:
        """Square-lattice positions (N, 2), spacing 1, centred on the origin."""
        g = np.arange(self.side) - (self.side - 1) / 2.0
        gx, gy = np.meshgrid(g, g, indexing="ij")
        return np.column_stack([gx.ravel(), gy.ravel()])

    def initial_state(self) -> InitialState:
        """Lattice positions and random velocities with total SPAM energy exactly N * energy."""
        x = self.lattice()
        rho = particle_fields(x - self.box_lo, np.zeros_like(x), self.box_hi - self.box_lo,
                              self.kernel, self.m)["rho"]
        e_internal = 0.5 * self.D**2 * float(np.sum(rho))
        k_target = self.n * self.energy - e_internal
        if k_target <= 0.0:
            raise ParameterError("energy", f"above the lattice's internal energy per particle, "
                                 f"{e_internal / self.n:.6g}, for side {self.side}", self.energy)
        rng = np.random.default_rng(self.seed)
        v = rng.standard_normal((self.n, 2))
        v -= v.mean(axis=0)
        v *= math.sqrt(k_target / (0.5 * self.m * np.sum(v * v)))
        return InitialState(x=x, v=v, box_lo=self.box_lo, box_hi=self.box_hi)

    def arguments(self) -> dict:
        """The constructor arguments (enough to rebuild the scene: :meth:`from_arguments`)."""
        return {k: getattr(self, k) for k in ("side", "h", "dt", "t_end", "frames", "seed",
                                              "grid", "energy")}

    @classmethod
    def from_arguments(cls, args: dict) -> "FreeExpansion":
        return cls(**args)

    def parameters(self) -> dict:
        """Every parameter and derived number, for the results file's attributes."""
        return {"scene": "free_expansion", "side": self.side, "N": self.n, "h": self.h,
                "dt": self.dt, "t_end_tau": self.t_end, "t_end": self.steps * self.dt,
                "frames": self.frames, "seed": self.seed, "energy_per_particle": self.energy,
                "grid_spacing": "off" if self.grid is None else self.grid,
                "m": self.m, "D": self.D, "rho0": self.rho0, "c0": self.c0, "tau": self.tau,
                "steps": self.steps, "dump_every": self.dump_every}

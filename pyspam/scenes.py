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

from .errors import ParameterError
from .eos import EquationOfState, IsomorphicIdealGas, make_eos
from .kernels import Lucy, check_finite, check_nonnegative, check_positive

MAX_SIDE = 1024
MAX_SIDE_3D = 128  # N = 128^3 = 2.1 million, with about 900 neighbours each at h = 6
CELLS = ("square", "hex")
SHAPES = ("block", "slab", "ball")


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
    tilt: float = 0.0

    @property
    def box(self) -> np.ndarray:
        """``(lx, ly)``: the sides of a rectangle, or the base and height of a tilted cell."""
        return self.box_hi - self.box_lo


def square_lattice(side: int, spacing: float = 1.0, shift: float = 0.0) -> np.ndarray:
    """A ``side x side`` square lattice (N, 2): the points ``(k + shift) * spacing`` in x and in y,
    ``k = 0 .. side-1``, x-major (point ``a * side + b`` is at ``(g_a, g_b)``)."""
    g = (np.arange(side) + shift) * spacing
    gx, gy = np.meshgrid(g, g, indexing="ij")
    return np.column_stack([gx.ravel(), gy.ravel()])


def thermal_velocities(n: int, seed: int, kinetic: float, m: float = 1.0,
                       dim: int = 2) -> np.ndarray:
    """Zero-sum Gaussian velocities (n, dim) from ``seed``, scaled so that their kinetic energy is
    exactly ``kinetic`` (> 0): the random start of every scene."""
    rng = np.random.default_rng(seed)
    v = rng.standard_normal((n, dim))
    v -= v.mean(axis=0)
    v *= math.sqrt(kinetic / (0.5 * m * np.sum(v * v)))
    return v


class ReducedScene:
    """What every scene shares (a base for frozen dataclasses with the fields ``h``, ``side``,
    ``m``, ``D``, ``rho0``): Lucy's kernel, N = side^2, pyspam's one system of reduced units."""

    @property
    def kernel(self) -> Lucy:
        return Lucy(self.h)

    @property
    def eos(self) -> IsomorphicIdealGas:
        """The paper's gas P = (D^2/2m) rho^2, the equation of state of the pair potential."""
        return IsomorphicIdealGas(D=self.D, m=self.m)

    @property
    def n(self) -> int:
        return self.side ** getattr(self, "dim", 2)

    def _check_units(self) -> None:
        if self.m != 1.0 or self.D != 1.0 or self.rho0 != 1.0:
            raise ParameterError("m, D, rho0", "1 (pyspam's reduced units)",
                                 (self.m, self.D, self.rho0))


@dataclass(frozen=True)
class FreeExpansion(ReducedScene):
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
    energy : float, optional
        Total energy per particle, E/N, in m c0^2 (SPAM self terms included); default m u(rho0),
        the energy of the gas at rest at rho0 (rho0 D^2/2 for the paper's gas, Sec. III). Larger
        values make a hot gas (interpenetrating collisions).
    cell : {"square", "hex"}
        The periodic cell. ``"hex"`` (paper Sec. IV: "hexagonal periodic boundaries"): a 60-degree
        rhombic cell, whose images form a hexagonal lattice, of side s = 2 L a with the gas on a
        triangular lattice of spacing a = sqrt(2/sqrt(3)) (density rho0) filling the central
        rhombus of side L a: N = L^2, the same fourfold expansion.
    eos_name : {"ideal", "polytrope", "isothermal"}
        The equation of state (:func:`pyspam.eos.make_eos`, sound speed c0 = 1 at rho0):
        ``"ideal"`` (default) is the paper's gas P = (D^2/2m) rho^2, the only one whose SPAM forces
        are a pair potential; any other runs in LAMMPS as an embedded-atom system.
    gamma : float, optional
        The exponent of ``eos_name="polytrope"`` (> 1).
    shape : {"block", "slab", "ball"}
        ``"block"`` (default): the L x L (x L) block of the paper. ``"slab"``: a layer L thick
        along x and ``width`` lattice spacings across (periodic in y and z), at rest or with its
        halves moving apart (``u0``), in a box 2L long: two rarefaction fans into vacuum (with
        u0 > 0 also the double rarefaction from its middle) with an exact solution
        (:mod:`pyspam.exact`) until ``exact_valid_until``; the default ``t_end`` is that time.
        ``"ball"``: the exact expanding ball of the ideal gas (gamma = 1 + 2/d) at rest, central
        density rho0: the block's lattice points inside its inscribed ball, moved radially to the
        density rho0 (1 - r^2/R0^2)^(d/2), in the block's (2L)^d box, exact until its edge comes
        within h of the box's; its tau = 2 (2 R0)/c0, L its diameter.
    width : int, optional
        The slab's periodic width in lattice spacings (default the smallest above 2h).
    u0 : float, optional
        The slab's halves move apart at -u0 (x < 0) and +u0 (x > 0), in c0 (>= 0, default 0: at
        rest; a particle on the middle plane, odd L, stays at rest): the double rarefaction, its
        middle state at c* = c0 - (gamma - 1) u0 / 2, empty from u0 = 2 c0/(gamma - 1) on. The
        slab only.
    dim : {2, 3}
        Dimension. In 3D (the paper's Sec. IV end: "the three-dimensional analogue"): an L^3
        simple cubic lattice in the middle of a periodic (2L)^3 box, N = L^3, Lucy's 3D kernel;
        ``eos_name="ideal"`` is then the monatomic ideal gas P = K rho^(5/3), which runs in
        LAMMPS as an embedded-atom system. The square cell only.

    Examples
    --------
    >>> from pyspam import FreeExpansion
    >>> scene = FreeExpansion(side=16)
    >>> scene.n, scene.tau, scene.steps, scene.frames
    (256, 32.0, 1280, 41)
    >>> FreeExpansion(side=16, h=-1.0)
    Traceback (most recent call last):
    ...
    pyspam.errors.ParameterError: h must be a finite number > 0, got -1.0
    """

    side: int = 64
    h: float = 6.0
    dt: float = 0.05
    t_end: float | None = None
    frames: int = 41
    seed: int = 1
    grid: float | None = 1.0
    energy: float | None = None
    cell: str = "square"
    eos_name: str = "ideal"
    gamma: float | None = None
    dim: int = 2
    shape: str = "block"
    width: int | None = None
    u0: float | None = None
    m: float = 1.0
    D: float = 1.0
    rho0: float = 1.0

    def __post_init__(self):
        set_ = lambda k, val: object.__setattr__(self, k, val)  # noqa: E731 (frozen dataclass)
        if self.dim not in (1, 2, 3) or isinstance(self.dim, bool):
            raise ParameterError("dim", "1, 2 or 3", self.dim)
        if self.dim == 1 and self.shape != "slab":
            raise ParameterError("dim", "2 or 3 unless the scene is the slab (1D is a slab)",
                                 self.dim)
        set_("side", check_int("side", self.side, 1, MAX_SIDE_3D if self.dim == 3 else MAX_SIDE))
        if self.cell not in CELLS:
            raise ParameterError("cell", f"one of {', '.join(CELLS)}", self.cell)
        if self.dim == 3 and self.cell != "square":
            raise ParameterError("cell", "square in 3D (a cube)", self.cell)
        if self.shape not in SHAPES:
            raise ParameterError("scene", f"one of {', '.join(SHAPES)}", self.shape)
        if self.shape == "slab":
            if self.cell != "square":
                raise ParameterError("cell", "square for the slab", self.cell)
            least = math.floor(2.0 * float(self.h)) + 1
            set_("width", least if self.width is None else
                 check_int("width", self.width, least, MAX_SIDE))
            set_("u0", 0.0 if self.u0 is None else check_nonnegative("u0", self.u0))
        elif self.width is not None:
            raise ParameterError("width", "left out unless the scene is the slab", self.width)
        elif self.u0 is not None:
            raise ParameterError("u0", "left out unless the scene is the slab", self.u0)
        if self.shape == "ball" and self.cell != "square":
            raise ParameterError("cell", "square for the ball", self.cell)
        for name in ("h", "dt"):
            set_(name, check_positive(name.replace("_", "-"), getattr(self, name)))
        self._check_units()
        eos = self.eos  # validates eos_name and gamma
        if self.shape == "ball" and eos.ideal_gas_dim != self.dim:
            raise ParameterError("eos", f"ideal for the ball (its exact solution needs gamma = "
                                 f"1 + 2/d = {1 + 2 / self.dim:g})", self.eos_name)
        if self.shape == "ball" and not self.exact_valid_until > 0:
            least = math.floor(self.h / (1.0 - self.ball_r0 / self.side)) + 1
            raise ParameterError("side", f"larger for the ball at h = {self.h:g} (its edge R0 = "
                                 f"{self.ball_r0:.3g} must be more than h inside the box's half "
                                 f"side; about {least} or more)", self.side)
        if self.t_end is None:  # the slab: as long as its exact solution holds
            set_("t_end", 2.0 if self.shape == "block" else self.exact_valid_until / self.tau)
        set_("t_end", check_positive("t-end", self.t_end))
        if self.shape != "block":  # its energy is its initial state's own
            if self.energy is not None:
                raise ParameterError("energy", f"left out for the {self.shape} (its initial "
                                     "state sets it)", self.energy)
            set_("energy", self.initial_energy() / self.n)
        elif self.energy is None:  # the gas at rest at rho0
            set_("energy", self.m * float(eos.energy_per_mass(self.rho0)))
        else:
            set_("energy", check_finite("energy", self.energy))
        set_("frames", check_int("frames", self.frames, 2))
        set_("seed", check_int("seed", self.seed, 0))
        if self.cell_side <= 2 * self.h:
            least = math.floor(self.h / self.spacing) + 1
            raise ParameterError(
                "side", f"larger than h = {self.h:g}" + ("" if self.cell == "square" else
                f" / {self.spacing:.4f} (at least {least})") + " (the periodic cell must be wider "
                "than 2h, or particles meet their own images)", self.side)
        if self.grid is not None:
            g = check_positive("grid", self.grid)
            if g > self.cell_side:
                raise ParameterError("grid", f"a spacing in (0, {self.cell_side:g}] (the cell side) "
                                     "or off", self.grid)
            set_("grid", g)
        if self.dump_every < 1:
            raise ParameterError("frames", f"at most {self.total_steps_requested + 1} for "
                                 f"t-end = {self.t_end:g} tau at dt = {self.dt:g}", self.frames)

    @property
    def eos(self) -> EquationOfState:
        """The equation of state (:func:`pyspam.eos.make_eos`), sound speed 1 at rho0."""
        return make_eos(self.eos_name, dim=self.dim, gamma=self.gamma, rho0=self.rho0, m=self.m,
                        D=self.D)

    @property
    def kernel(self) -> Lucy:
        return Lucy(self.h, self.dim)

    @property
    def pair_potential(self) -> bool:
        """Whether the SPAM forces are a pair potential (the paper's gas): LAMMPS then runs a pair
        table, otherwise an embedded-atom table."""
        return isinstance(self.eos, IsomorphicIdealGas)

    @property
    def c0(self) -> float:
        """Sound speed at rho0, c0 = sqrt(dP/drho) (D sqrt(rho0/m) = 1 for the paper's gas)."""
        return float(self.eos.sound_speed(self.rho0))

    @property
    def spacing(self) -> float:
        """Initial lattice spacing: 1 (square), sqrt(2/sqrt(3)) (triangular), density rho0."""
        return 1.0 if self.cell == "square" else math.sqrt(2.0 / math.sqrt(3.0))

    @property
    def exact_valid_until(self) -> float:
        """The slab's exact solution holds until this time (:func:`pyspam.exact.slab_valid_until`);
        NaN for the block."""
        if self.shape == "block":
            return math.nan
        if self.shape == "ball":  # R(t) + h reaches the half box: R^2 = R0^2 + d c0^2 t^2
            gap = self.side - self.h
            return math.sqrt(max(gap * gap - self.ball_r0**2, 0.0) / self.dim) / self.c0
        from .exact import slab_valid_until

        return slab_valid_until(float(self.side), float(self.eos.gamma), self.c0, self.u0)

    @property
    def exact_compared_until(self) -> float:
        """The frames compared with the exact solution: those up to its window's end (an exact
        scene's frame interval is never rounded up past t_end, by default the window's end)."""
        return self.exact_valid_until * (1.0 + 1e-9)

    @property
    def ball_r0(self) -> float:
        """The ball's initial radius: N m = rho0 R0^d int_ball (1 - s^2)^(d/2)."""
        from .exact import BALL_INTEGRAL

        return (self.n * self.m / (self.rho0 * BALL_INTEGRAL[self.dim])) ** (1.0 / self.dim)

    def _ball_points(self) -> np.ndarray:
        """The block's lattice points strictly inside its inscribed ball (radius L/2)."""
        g = np.arange(self.side) - (self.side - 1) / 2.0
        grids = np.meshgrid(*([g] * self.dim), indexing="ij")
        x = np.column_stack([q.ravel() for q in grids])
        return x[np.sum(x * x, axis=1) < (self.side / 2.0) ** 2]

    @property
    def cell_side(self) -> float:
        """Side of the periodic cell: 2L (square), 2 L a (hexagonal)."""
        return 2.0 * self.side * self.spacing

    @property
    def tilt(self) -> float:
        """xy tilt of the cell: 0 (square), half its side (hexagonal)."""
        return 0.0 if self.cell == "square" else self.cell_side / 2.0

    @property
    def tau(self) -> float:
        """Sound-traversal time tau = 2L/c0: the cell side over c0 (L the block's side or the
        slab's thickness; 2 L a for the hexagonal cell); for the ball L is its diameter 2 R0
        (issue 15), tau = 4 R0 / c0, about 2.83 side/c0 in 2D and 3.0 side/c0 in 3D."""
        if self.shape == "ball":
            return 4.0 * self.ball_r0 / self.c0
        return self.cell_side / self.c0

    @property
    def total_steps_requested(self) -> int:
        return int(round(self.t_end * self.tau / self.dt))

    @property
    def dump_every(self) -> int:
        """Steps between frames: t_end spread over ``frames - 1`` equal intervals, rounded."""
        steps = self.t_end * self.tau / self.dt / (self.frames - 1)
        if self.shape != "block" and round(steps) > steps * (1.0 + 1e-12):
            # an exact scene: never past t_end (by default the solution's window) by rounding up
            return int(math.floor(steps))
        return int(round(steps))

    @property
    def steps(self) -> int:
        return self.dump_every * (self.frames - 1)

    @property
    def box_extent(self) -> np.ndarray:
        """``(lx, ly)``: the square's sides, or the hexagonal cell's base and height."""
        s = self.cell_side
        if self.shape == "slab":
            return np.array([s] + [float(self.width)] * (self.dim - 1))
        if self.cell == "square":
            return np.full(self.dim, s)
        return np.array([s, s * math.sqrt(3) / 2])

    @property
    def box_lo(self) -> np.ndarray:
        """Lower corner (LAMMPS's origin), placing the cell's centre at 0."""
        ext = self.box_extent
        lo = -ext / 2.0
        lo[0] = -(ext[0] + self.tilt) / 2.0
        return lo

    @property
    def box_hi(self) -> np.ndarray:
        return self.box_lo + self.box_extent

    def lattice(self) -> np.ndarray:
        """Initial positions (N, 2), centred on the origin: a square lattice of spacing 1, or a
        triangular one of spacing a in a rhombus (lattice vectors a (1, 0), a (1/2, sqrt(3)/2))."""
        if self.shape == "ball":
            from .exact import ball_lattice

            return ball_lattice(self._ball_points(), self.dim, self.ball_r0)
        if self.shape == "slab":
            axes = [np.arange(self.side) - (self.side - 1) / 2.0]
            axes += [np.arange(self.width) + 0.5 - self.width / 2.0] * (self.dim - 1)
            grids = np.meshgrid(*axes, indexing="ij")
            return np.column_stack([g.ravel() for g in grids])
        if self.dim == 3:
            g = np.arange(self.side) - (self.side - 1) / 2.0
            gx, gy, gz = np.meshgrid(g, g, g, indexing="ij")
            return np.column_stack([gx.ravel(), gy.ravel(), gz.ravel()])
        grid = square_lattice(self.side, 1.0, -(self.side - 1) / 2.0)
        if self.cell == "square":
            return grid
        a = self.spacing
        gx, gy = grid[:, 0], grid[:, 1]
        return np.column_stack([a * (gx + gy / 2), a * math.sqrt(3) / 2 * gy])

    @property
    def n(self) -> int:
        """N: L^d for the block, L W^(d-1) for the slab."""
        if self.shape == "slab":
            return self.side * self.width ** (self.dim - 1)
        if self.shape == "ball":
            return len(self._ball_points())
        return self.side**self.dim

    def initial_internal_energy(self) -> float:
        """The SPAM internal energy of the initial lattice, self terms included."""
        x = self.lattice()
        if self._density_in_numpy:
            # the compiled sums' bits in numpy: a scene is built in the pipeline's own process,
            # which would otherwise import numba for it (0.4-1.3 s, issue 17)
            from .density_sum import lattice_density

            rho = lattice_density(x - self.box_lo, self.box_extent, self.kernel, self.m)
        else:
            from .fields import particle_fields  # numba's: imported where needed (issue 17)

            rho = particle_fields(x - self.box_lo, np.zeros_like(x), self.box_extent,
                                  self.kernel, self.m, self.tilt)["rho"]
        return self.eos.internal_energy(rho, self.m)

    def _exact_velocities(self, x) -> np.ndarray:
        """An exact scene's initial velocities: at rest, or the slab's halves at -+u0 along x."""
        v = np.zeros_like(x)
        if self.shape == "slab" and self.u0 > 0.0:
            v[:, 0] = np.sign(x[:, 0]) * self.u0
        return v

    def initial_energy(self) -> float:
        """An exact scene's total SPAM energy: its lattice's internal energy plus the kinetic
        energy of its halves moving apart (the slab with u0 > 0)."""
        v = self._exact_velocities(self.lattice())
        return self.initial_internal_energy() + 0.5 * self.m * float(np.sum(v * v))

    @property
    def state_in_numpy(self) -> bool:
        """Whether :meth:`initial_state` needs numpy only (the slab and the ball; a 2D block in a
        rectangular box up to :data:`pyspam.density_sum.NUMPY_MAX_N` particles, whose densities
        :func:`pyspam.density_sum.lattice_density` gives with the compiled sums' bits); otherwise
        it loads numba's sums (the hexagonal cell, larger blocks) or scipy's pairs (3D)."""
        return self.shape != "block" or self._density_in_numpy

    @property
    def _density_in_numpy(self) -> bool:
        """Whether the lattice's densities come from :func:`pyspam.density_sum.lattice_density`
        (a 2D rectangular box, N up to :data:`pyspam.density_sum.NUMPY_MAX_N`)."""
        from .density_sum import NUMPY_MAX_N

        return self.dim == 2 and not self.tilt and self.n <= NUMPY_MAX_N

    def initial_state(self) -> InitialState:
        """Lattice positions and random velocities with total SPAM energy exactly N * energy (the
        slab and the ball: their own velocities, :meth:`_exact_velocities`)."""
        x = self.lattice()
        if self.shape != "block":
            return InitialState(x=x, v=self._exact_velocities(x), box_lo=self.box_lo,
                                box_hi=self.box_hi)
        if self.state_in_numpy:  # the compiled sums' bits without importing numba (issue 17)
            from .density_sum import lattice_density

            rho = lattice_density(x - self.box_lo, self.box_extent, self.kernel, self.m)
        else:
            from .fields import particle_fields  # numba's: imported where needed

            rho = particle_fields(x - self.box_lo, np.zeros_like(x), self.box_extent,
                                  self.kernel, self.m, self.tilt)["rho"]
        e_internal = self.eos.internal_energy(rho, self.m)
        k_target = self.n * self.energy - e_internal
        if k_target <= 0.0:
            raise ParameterError("energy", f"above the lattice's internal energy per particle, "
                                 f"{e_internal / self.n:.6g}, for side {self.side}", self.energy)
        v = thermal_velocities(self.n, self.seed, k_target, self.m, self.dim)
        return InitialState(x=x, v=v, box_lo=self.box_lo, box_hi=self.box_hi, tilt=self.tilt)

    def arguments(self) -> dict:
        """The constructor arguments (enough to rebuild the scene: :meth:`from_arguments`)."""
        args = {k: getattr(self, k) for k in ("side", "h", "dt", "t_end", "frames", "seed",
                                              "grid", "energy", "cell", "eos_name", "gamma",
                                              "dim", "shape", "width")}
        if self.shape != "block":
            args["energy"] = None  # the lattice's own, made again
        if self.shape == "slab":
            args["u0"] = self.u0
        return args

    @classmethod
    def from_arguments(cls, args: dict) -> "FreeExpansion":
        return cls(**args)

    def parameters(self) -> dict:
        """Every parameter and derived number, for the results file's attributes."""
        return {"scene": "free_expansion", "dim": self.dim, "shape": self.shape,
                "width": "none" if self.width is None else self.width,
                **({"u0": self.u0} if self.shape == "slab" else {}),
                "exact_valid_until": self.exact_valid_until, "cell": self.cell,
                "box_tilt": self.tilt, "cell_side": self.cell_side, "side": self.side, "N": self.n, "h": self.h,
                "dt": self.dt, "t_end_tau": self.t_end, "t_end": self.steps * self.dt,
                "frames": self.frames, "seed": self.seed, "energy_per_particle": self.energy,
                "eos": self.eos_name, "eos_law": self.eos.describe(),
                "eos_gamma": float(getattr(self.eos, "gamma", math.nan)),
                "grid_spacing": "off" if self.grid is None else self.grid,
                "m": self.m, "D": self.D, "rho0": self.rho0, "c0": self.c0, "tau": self.tau,
                "steps": self.steps, "dump_every": self.dump_every}

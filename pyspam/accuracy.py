"""Benchmark layer: error against run time (work-precision) for every way pyspam runs the free
expansion (issue 4, "Error against run time").

Every method in :data:`METHODS` integrates one free-expansion initial state (paper Secs. III-IV)
over a geometric sweep of time steps; each run is compared with a tight reference (numpy RK4 at a
time step well below the smallest of the sweep, checked by halving it). For each (method, dt):

.. math::

    \\text{position\\_error} = \\max_i \\bigl|x_i(t_p) - x_i^{\\rm ref}(t_p)\\bigr|_{\\rm min.\\,image},
    \\qquad
    \\text{energy\\_error} = \\max_k \\bigl|E(t_k)/E(0) - 1\\bigr|,

    \\text{entropy\\_error} = \\max_k \\bigl|S_{\\rm Lag}(t_k) - S_{\\rm Lag}^{\\rm ref}(t_k)\\bigr|,

with :math:`t_p` (``position_time``) short against the Lyapunov time (the largest Lyapunov
exponent of this expansion is about 0.08 per time unit), :math:`t_k` the frames of the whole run
(to ``t_end_tau`` sound-traversal times, every ``frame_interval`` or every step if dt is longer),
and E and S_Lag from :func:`pyspam.analysis.frame_quantities`, the same exact formula for every
method (so a table's own error counts against it). ``wall_s`` is the minimum over repeats of the
seconds spent integrating; LAMMPS's start-up is reported apart (``setup_s``). A run that fails
(a LAMMPS error, non-finite values, an energy error above ``energy_threshold``) is a row whose
``status`` says how; it never stops the study.

Data flow: scene -> engines (:func:`pyspam.lammps_engine.sample_trajectory`,
:func:`pyspam.numpy_engine.sample_trajectory`) -> per-frame analysis -> ``accuracy.csv``,
``orders.csv``, ``recommendations.csv``, ``machine.txt``, ``accuracy.png``.

:mod:`pyspam.accuracy_report` holds the outputs, the study's pipeline (:func:`run_accuracy
<pyspam.accuracy_report.run_accuracy>`) and ``pyspam bench accuracy [--quick] --out DIR``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np

from .errors import LammpsError, ParameterError
from .space import Box
from .kernels import Lucy, check_positive
from .scenes import FreeExpansion, check_int

#: method names (an interface): engine, integrator, force form
METHODS = (
    "lammps-verlet-table-linear-20000",
    "lammps-verlet-table-linear-2000",
    "lammps-verlet-table-spline-20000",
    "lammps-verlet-lepton",
    "numpy-verlet",
    "numpy-rk4",
)
#: pyspam's default way to run (``pyspam expand``): the baseline of the cost ratios
DEFAULT_METHOD = "lammps-verlet-table-linear-20000"
DEFAULT_DT = 0.05
#: geometric sweep 0.4 / 2^k: 0.00625 ... 12.8, past the stability limit of Verlet with h = 6
DT_SWEEP = tuple(0.4 * 2.0**k for k in range(-6, 6))
QUICK_DTS = (0.025, 0.05, 0.1, 0.2, 0.4, 1.6, 6.4, 12.8)
#: entropy accuracies the recommendations are made for
TARGETS = (1e-2, 1e-4, 1e-6)
#: columns of accuracy.csv (an interface)
COLUMNS = ("method", "dt", "steps", "frames", "wall_s", "setup_s", "position_error",
           "energy_error", "entropy_error", "status", "N", "repeats", "position_error_end")
ORDER_COLUMNS = ("method", "order", "fit_dt_min", "fit_dt_max", "fit_points", "order_energy",
                 "order_entropy", "order_end")
CSV_FILE, ORDERS_FILE, PLOT_FILE = "accuracy.csv", "orders.csv", "accuracy.png"
MACHINE_FILE, RECOMMENDATIONS_FILE = "machine.txt", "recommendations.csv"
OUTPUTS = (CSV_FILE, ORDERS_FILE, PLOT_FILE, MACHINE_FILE, RECOMMENDATIONS_FILE)

_TABLE_METHOD = re.compile(r"lammps-verlet-table-(linear|spline)-([0-9]+)\Z")


# --------------------------------------------------------------------------------------------------
# configuration


@dataclass(frozen=True)
class AccuracyConfig:
    """What the study runs. :func:`full_config` and :func:`quick_config` are the two presets.

    Parameters
    ----------
    side : int
        Lattice side L of the free expansion (N = L^2, box 2L x 2L, L > h).
    h : float
        Lucy kernel range.
    seed : int
        Seed of the initial random velocities.
    t_end_tau : float
        Run length in sound-traversal times tau = 2L/c0.
    dts : tuple of float
        Time steps. Each must divide ``frame_interval`` (an integer number of steps per frame) or
        be an integer multiple of it (then every step is a frame); e.g. ``0.4 / 2**k``.
    methods : tuple of str
        Method names, from :data:`METHODS` (or any ``lammps-verlet-table-<linear|spline>-<n>``).
    repeats : int
        Timed runs per (method, dt), at least; ``wall_s`` is their minimum. A failed run is not
        repeated.
    min_timed_s, max_repeats : float, int
        Short runs are repeated further, until their timed seconds add up to ``min_timed_s`` or
        ``max_repeats`` runs were made (the minimum of many short runs is less noisy).
    frame_interval : float
        Time between the frames at which energies and S_Lag are compared.
    position_time : float
        Time of the position comparison, a multiple of ``frame_interval``; rows whose dt does not
        divide it have no position error.
    reference_factor : int
        The reference runs at ``min(dts) / reference_factor`` and, as its check, at half that;
        the finer of the two is the reference.
    energy_threshold : float
        A run whose energy error exceeds it has failed.
    asymptotic_dt_max : float
        Largest dt used in the fits of the convergence orders.
    """

    side: int = 16
    h: float = 6.0
    seed: int = 1
    t_end_tau: float = 2.0
    dts: tuple = DT_SWEEP
    methods: tuple = METHODS
    repeats: int = 3
    min_timed_s: float = 1.0
    max_repeats: int = 10
    frame_interval: float = 1.6
    position_time: float = 3.2
    reference_factor: int = 4
    energy_threshold: float = 0.1
    asymptotic_dt_max: float = 0.2

    def __post_init__(self):
        set_ = lambda k, val: object.__setattr__(self, k, val)  # noqa: E731 (frozen dataclass)
        set_("repeats", check_int("repeats", self.repeats, 1))
        set_("max_repeats", check_int("max_repeats", self.max_repeats, self.repeats))
        if not self.min_timed_s >= 0.0:
            raise ParameterError("min_timed_s", "a number >= 0", self.min_timed_s)
        set_("reference_factor", check_int("reference_factor", self.reference_factor, 1))
        for name in ("t_end_tau", "frame_interval", "position_time", "energy_threshold",
                     "asymptotic_dt_max"):
            set_(name, check_positive(name, getattr(self, name)))
        dts = tuple(sorted(check_positive("dt", d) for d in self.dts))
        if not dts:
            raise ParameterError("dts", "at least one time step", self.dts)
        set_("dts", dts)
        methods = tuple(self.methods)
        for m in methods:
            method_spec(m, Lucy(self.h))
        if not methods:
            raise ParameterError("methods", f"some of {', '.join(METHODS)}", self.methods)
        set_("methods", methods)
        self.scene()  # validates side, h, seed
        if not _is_multiple(self.position_time, self.frame_interval):
            raise ParameterError("position_time", f"a multiple of frame_interval = "
                                 f"{self.frame_interval:g}", self.position_time)
        if self.position_time > self.t_end:
            raise ParameterError("position_time", f"at most the run length {self.t_end:g}",
                                 self.position_time)
        if dts[-1] > self.t_end:
            raise ParameterError("dt", f"at most the run length {self.t_end:g} (one step at "
                                 "least)", dts[-1])
        for dt in dts + (self.reference_dt, self.reference_dt / 2):
            if not (_is_multiple(self.frame_interval, dt) or _is_multiple(dt, self.frame_interval)):
                raise ParameterError("dt", f"a divisor or a multiple of frame_interval = "
                                     f"{self.frame_interval:g}", dt)

    def scene(self) -> FreeExpansion:
        return FreeExpansion(side=self.side, h=self.h, seed=self.seed, t_end=self.t_end_tau,
                             grid=None)

    @property
    def t_end(self) -> float:
        """Run length in time units: ``t_end_tau`` x tau."""
        return self.t_end_tau * self.scene().tau

    @property
    def reference_dt(self) -> float:
        """The coarser reference time step, ``min(dts) / reference_factor``."""
        return self.dts[0] / self.reference_factor

    def sampling(self, dt: float) -> tuple[int, int, float]:
        """``(every, samples, interval)``: steps between frames, frames (t = 0 included), and the
        time between frames, for a run at ``dt``."""
        if dt <= self.frame_interval * (1 + 1e-12):
            every, interval = int(round(self.frame_interval / dt)), self.frame_interval
        else:
            every, interval = 1, dt
        samples = int(math.floor(self.t_end / interval + 1e-9)) + 1
        return every, samples, interval


def _is_multiple(a: float, b: float) -> bool:
    """Is ``a`` an integer multiple (>= 1) of ``b``, to round-off?"""
    q = a / b
    return q >= 1 - 1e-9 and abs(q - round(q)) < 1e-9


def full_config() -> AccuracyConfig:
    """The full study: side 16 (N = 256), dt = 0.4/2^k from 0.00625 to 12.8, 3 repeats (short
    runs up to 10, until 1 s of timed runs)."""
    return AccuracyConfig()


def quick_config() -> AccuracyConfig:
    """The ``--quick`` study: side 12 (N = 144), 8 time steps, 1 repeat (well under two minutes)."""
    return AccuracyConfig(side=12, dts=QUICK_DTS, repeats=1, min_timed_s=0.0, max_repeats=1)


# --------------------------------------------------------------------------------------------------
# methods


@dataclass(frozen=True)
class MethodSpec:
    """How a method runs: ``engine`` ``"lammps"`` (with ``pair``, a TableSpec or LeptonSpec) or
    ``"numpy"`` (with ``integrator``)."""

    name: str
    engine: str
    integrator: str
    pair: object = None


def method_spec(name: str, kernel: Lucy) -> MethodSpec:
    """The :class:`MethodSpec` of a method name, for ``kernel``; ParameterError if unknown."""
    from .pair_spec import LeptonSpec, TableSpec

    if name == "lammps-verlet-lepton":
        return MethodSpec(name, "lammps", "verlet", LeptonSpec(kernel))
    if name in ("numpy-verlet", "numpy-rk4"):
        return MethodSpec(name, "numpy", name.split("-")[1])
    m = _TABLE_METHOD.match(name) if isinstance(name, str) else None
    if m:
        return MethodSpec(name, "lammps", "verlet", TableSpec(kernel, style=m[1], n=int(m[2])))
    raise ParameterError("method", f"one of {', '.join(METHODS)} (or "
                         "lammps-verlet-table-<linear|spline>-<points>)", name)


def run_method(spec: MethodSpec, state, kernel: Lucy, dt: float, every: int, samples: int,
               work_dir) -> tuple[np.ndarray, np.ndarray, dict]:
    """One run: ``(X, V, timing)``, X of shape (samples, N, 2) relative to the box's lower corner
    (LAMMPS's are wrapped, numpy's continuous: compare by minimum image), ``timing`` with ``run``
    (integration seconds) and, for LAMMPS, ``setup``."""
    timing: dict = {}
    if spec.engine == "lammps":
        from .lammps_engine import sample_trajectory

        X, V = sample_trajectory(work_dir, state.x, state.v, state.box_lo, state.box_hi,
                                 spec.pair, dt=dt, every=every, samples=samples, timing=timing)
        return X - state.box_lo, V, timing
    from .numpy_engine import sample_trajectory

    with np.errstate(all="ignore"):
        X, V = sample_trajectory(state.x - state.box_lo, state.v, state.box, kernel, dt=dt,
                                 every=every, samples=samples, integrator=spec.integrator,
                                 timing=timing)
    return X, V, timing


def _short(exc: BaseException) -> str:
    """A one-line, short reason from an exception (LAMMPS's own message, without file/line)."""
    msg = " ".join(str(exc).split())
    if isinstance(exc, LammpsError):
        msg = re.sub(r"^LAMMPS error:\s*", "", msg)
        msg = re.sub(r"^ERROR(\s+on proc \d+)?:\s*", "", msg)
        msg = re.sub(r"\s*\([^()]*\.(cpp|h):\d+\)", "", msg)
        msg = re.sub(r"\s*For more information see \S+", "", msg)
        msg = f"lammps: {msg}"
    else:
        msg = f"{type(exc).__name__}: {msg}"
    return msg if len(msg) <= 90 else msg[:87] + "..."


# --------------------------------------------------------------------------------------------------
# errors


def _min_image(dx, box):
    return Box(box).minimum_image(dx)


def max_distance(Xa, Xb, box) -> float:
    """Largest minimum-image distance between the rows of ``Xa`` and ``Xb`` (both (N, 2))."""
    d = _min_image(np.asarray(Xa) - np.asarray(Xb), box)
    return float(np.max(np.sqrt(np.sum(d * d, axis=-1))))


def series(X, V, box, kernel: Lucy) -> dict:
    """``E_total`` and ``S_lag`` per frame (arrays of shape (samples,)) by
    :func:`pyspam.analysis.frame_quantities`."""
    from .analysis import frame_quantities

    E, S = [], []
    for x, v in zip(X, V):
        q = frame_quantities(x, v, box, kernel, grid_spacing=None)
        E.append(q["E_total"])
        S.append(q["S_lag"])
    return {"E_total": np.array(E), "S_lag": np.array(S)}


@dataclass
class Reference:
    """The reference trajectory (numpy RK4 at ``dt``) on the frame grid, its S_Lag series and its
    error estimate from the run at twice its time step."""

    dt: float
    X: np.ndarray
    S_lag: np.ndarray
    E_total: np.ndarray
    position_index: int
    estimate: dict = field(default_factory=dict)
    wall_s: dict = field(default_factory=dict)


def make_reference(config: AccuracyConfig, state, kernel: Lucy, progress=print) -> Reference:
    """numpy RK4 at ``config.reference_dt`` and at half of it; the finer is the reference, the
    difference of the two is its error estimate (an upper bound for the finer run: the truncation
    error of RK4 falls by 2^p >= 8 per halving)."""
    spec = method_spec("numpy-rk4", kernel)
    runs = []
    for dt in (config.reference_dt, config.reference_dt / 2):
        every, samples, _ = config.sampling(dt)
        progress(f"reference: numpy-rk4 dt = {dt:g} ({every * (samples - 1)} steps) ...")
        X, V, timing = run_method(spec, state, kernel, dt, every, samples, None)
        if not (np.all(np.isfinite(X)) and np.all(np.isfinite(V))):
            raise RuntimeError(f"the reference run (numpy RK4, dt = {dt:g}) is not finite")
        runs.append((dt, X, series(X, V, state.box, kernel), timing["run"]))
    (dt1, X1, s1, w1), (dt2, X2, s2, w2) = runs
    k = int(round(config.position_time / config.frame_interval))
    est = {
        "position_error": max_distance(X1[k], X2[k], state.box),
        "entropy_error": float(np.max(np.abs(s1["S_lag"] - s2["S_lag"]))),
        "energy_error": float(np.max(np.abs(s2["E_total"] / s2["E_total"][0] - 1.0))),
        "energy_error_coarse": float(np.max(np.abs(s1["E_total"] / s1["E_total"][0] - 1.0))),
        "position_error_end": max_distance(X1[-1], X2[-1], state.box),
    }
    return Reference(dt=dt2, X=X2, S_lag=s2["S_lag"], E_total=s2["E_total"], position_index=k,
                     estimate=est, wall_s={dt1: w1, dt2: w2})


def measure(spec: MethodSpec, dt: float, config: AccuracyConfig, state, kernel: Lucy,
            ref: Reference, work_dir) -> dict:
    """One row of ``accuracy.csv``: run ``spec`` at ``dt`` ``config.repeats`` times (or more, see
    :class:`AccuracyConfig`), errors against ``ref``, minimum wall time. Never raises for a failed run: ``status`` says how it
    failed (and errors that could still be measured are kept)."""
    every, samples, interval = config.sampling(dt)
    row = {"method": spec.name, "dt": dt, "steps": every * (samples - 1), "frames": samples,
           "wall_s": math.nan, "setup_s": math.nan, "position_error": math.nan,
           "energy_error": math.nan, "entropy_error": math.nan, "status": "ok",
           "N": len(state.x), "repeats": 0, "position_error_end": math.nan}
    walls, setups, X = [], [], None
    while len(walls) < config.repeats or (sum(walls) < config.min_timed_s
                                          and len(walls) < config.max_repeats):
        try:
            Xr, Vr, timing = run_method(spec, state, kernel, dt, every, samples, work_dir)
        except Exception as exc:  # a failed run is a result, never an abort
            row["status"] = _short(exc)
            break
        walls.append(timing["run"])
        if "setup" in timing:
            setups.append(timing["setup"])
        if X is None:
            X, V = Xr, Vr
        if not (np.all(np.isfinite(Xr)) and np.all(np.isfinite(Vr))):
            bad = int(np.argmax([not (np.all(np.isfinite(a)) and np.all(np.isfinite(b)))
                                 for a, b in zip(Xr, Vr)]))
            row["status"] = f"non-finite values by t = {bad * interval:g}"
            break
    row["repeats"] = len(walls)
    if walls:
        row["wall_s"] = min(walls)
    if setups:
        row["setup_s"] = min(setups)
    if X is None or row["status"] != "ok":
        return row
    stride = int(round(interval / config.frame_interval))  # reference frames per frame of this run
    k = ref.position_index
    if k % stride == 0 and k // stride < len(X):
        row["position_error"] = max_distance(X[k // stride], ref.X[k], state.box)
    row["position_error_end"] = max_distance(X[-1], ref.X[(len(X) - 1) * stride], state.box)
    try:
        s = series(X, V, state.box, kernel)
    except Exception as exc:  # e.g. a state the analysis refuses
        row["status"] = f"analysis failed: {_short(exc)}"
        return row
    row["energy_error"] = float(np.max(np.abs(s["E_total"] / s["E_total"][0] - 1.0)))
    row["entropy_error"] = float(np.max(np.abs(s["S_lag"] - ref.S_lag[::stride][:len(X)])))
    if not math.isfinite(row["energy_error"]):
        row["status"] = "non-finite energy"
    elif row["energy_error"] > config.energy_threshold:
        row["status"] = f"energy error {row['energy_error']:.2g} > {config.energy_threshold:g}"
    return row


# --------------------------------------------------------------------------------------------------
# orders and recommendations


def _slope(dts, errs) -> float:
    return float(np.polyfit(np.log(dts), np.log(errs), 1)[0])


def asymptotic_points(rows, key: str, dt_max: float, floor: float):
    """``(dts, errs)`` of the ok rows in the asymptotic range of ``key``: dt <= ``dt_max``,
    error > 10 ``floor`` (the reference's own error) and above round-off, and with the
    smallest-dt points dropped while they sit on a plateau (a local slope below 3/4 of the fitted
    one: a table's error floor, or round-off)."""
    pts = sorted((r["dt"], r[key]) for r in rows
                 if r["status"] == "ok" and r["dt"] <= dt_max * (1 + 1e-9)
                 and math.isfinite(r[key]) and r[key] > max(10.0 * floor, 1e-13))
    while len(pts) >= 3:
        (d0, e0), (d1, e1) = pts[0], pts[1]
        p = _slope(*zip(*pts))
        if math.log(e1 / e0) / math.log(d1 / d0) < 0.75 * p:
            pts = pts[1:]
        else:
            break
    return [p[0] for p in pts], [p[1] for p in pts]


def fit_orders(rows, methods, ref: Reference, dt_max: float) -> list[dict]:
    """Convergence order per method: slope of log error against log dt over the asymptotic range
    (:func:`asymptotic_points`) of the position error at ``position_time`` (``order``), and
    likewise for energy, entropy and the position error at the end of the run (``order_end``: if
    the order holds even there, the errors are still in the linear regime, and the position time,
    shorter, is safely inside the Lyapunov time)."""
    out = []
    for m in methods:
        mine = [r for r in rows if r["method"] == m]
        rec = {"method": m}
        for key, col in (("position_error", "order"), ("energy_error", "order_energy"),
                         ("entropy_error", "order_entropy"), ("position_error_end", "order_end")):
            floor = ref.estimate.get(key, 0.0)
            dts, errs = asymptotic_points(mine, key, dt_max, floor)
            rec[col] = _slope(dts, errs) if len(dts) >= 2 else math.nan
            if key == "position_error":
                rec["fit_dt_min"] = min(dts) if dts else math.nan
                rec["fit_dt_max"] = max(dts) if dts else math.nan
                rec["fit_points"] = len(dts)
        out.append(rec)
    return out


def recommendations(rows, targets=TARGETS, key: str = "entropy_error",
                    baseline: tuple = (DEFAULT_METHOD, DEFAULT_DT)) -> list[dict]:
    """For each target accuracy of ``key``, per method the cheapest ok row that meets it, and the
    overall cheapest; costs also as ratios to the ``baseline`` row (pyspam's default run).

    Returns a list of dicts with ``target``, ``method``, ``dt``, ``error``, ``wall_s``,
    ``ratio_to_default`` and ``best`` (True for the cheapest method at that target).
    """
    base = [r for r in rows if r["method"] == baseline[0] and abs(r["dt"] - baseline[1]) < 1e-12]
    base_wall = base[0]["wall_s"] if base else math.nan
    out = []
    for target in targets:
        picks = []
        for m in dict.fromkeys(r["method"] for r in rows):
            ok = [r for r in rows if r["method"] == m and r["status"] == "ok"
                  and math.isfinite(r[key]) and r[key] <= target and math.isfinite(r["wall_s"])]
            if ok:
                r = min(ok, key=lambda r: r["wall_s"])
                picks.append({"target": target, "method": m, "dt": r["dt"], "error": r[key],
                              "wall_s": r["wall_s"], "ratio_to_default": r["wall_s"] / base_wall,
                              "best": False})
        if picks:
            min(picks, key=lambda p: p["wall_s"])["best"] = True
        out += sorted(picks, key=lambda p: p["wall_s"])
    return out


# --------------------------------------------------------------------------------------------------
# outputs

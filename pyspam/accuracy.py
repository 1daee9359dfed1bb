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

:func:`run_accuracy` is the study; :func:`add_accuracy_parser` and :func:`accuracy_main` wire it to
``pyspam bench accuracy [--quick] --out DIR``.
"""

from __future__ import annotations

import csv
import dataclasses
import datetime
import math
import os
import platform
import re
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import LammpsError, OutputExistsError, ParameterError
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


def _fmt(value) -> str:
    if isinstance(value, float):
        return "nan" if math.isnan(value) else f"{value:.6g}"
    return str(value)


def _write_csv(path: Path, columns, rows) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(columns)
        for r in rows:
            w.writerow([_fmt(r[c]) for c in columns])
    os.replace(tmp, path)


def read_csv(path) -> list[dict]:
    """Rows of an ``accuracy.csv`` (or ``orders.csv``) with numbers as floats or ints."""
    def conv(v):
        for f in (int, float):
            try:
                return f(v)
            except ValueError:
                pass
        return v

    with open(path, newline="") as fh:
        return [{k: conv(v) for k, v in r.items()} for r in csv.DictReader(fh)]


def machine_info() -> dict:
    """Machine and versions: :func:`pyspam.runs.versions` plus platform facts."""
    from .runs import versions

    info = {"hostname": platform.node(), "machine": platform.machine(),
            "processor": platform.processor() or "unknown", "cpu_count": os.cpu_count(),
            "platform": platform.platform(), "python": sys.version.split()[0],
            "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "unset")}
    try:
        with open("/proc/cpuinfo") as fh:
            names = [ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name")]
        if names:
            info["cpu_model"] = names[0]
    except OSError:
        pass
    if hasattr(os, "getloadavg"):
        info["load_average_at_start"] = " ".join(f"{x:.2f}" for x in os.getloadavg())
    info.update(versions())
    return info


def _write_machine(path: Path, info: dict, config: AccuracyConfig, ref: Reference,
                   command: str, wall_total: float) -> None:
    lines = [f"# pyspam accuracy study, {datetime.datetime.now().isoformat(timespec='seconds')}",
             f"command: {command}", ""]
    lines += ["[machine and versions]"] + [f"{k}: {v}" for k, v in info.items()] + [""]
    lines += ["[study]"]
    for f in dataclasses.fields(config):
        v = getattr(config, f.name)
        if f.name == "dts":
            v = " ".join(f"{d:g}" for d in v)
        elif f.name == "methods":
            v = " ".join(v)
        lines.append(f"{f.name}: {v}")
    scene = config.scene()
    lines += [f"N: {scene.n}", f"tau: {scene.tau:g}", f"t_end: {config.t_end:g}",
              f"lyapunov_exponent_times_position_time: {0.08 * config.position_time:.2g} "
              "(exponent about 0.08 measured by pyspam validate)", ""]
    lines += ["[reference]", f"method: numpy-rk4 at dt = {ref.dt:g}, checked against "
              f"dt = {2 * ref.dt:g}"]
    lines += [f"estimate_{k}: {v:.3g}" for k, v in ref.estimate.items()]
    lines += [f"wall_s_dt_{dt:g}: {w:.3g}" for dt, w in ref.wall_s.items()]
    lines += ["", f"wall_total_s: {wall_total:.1f}", ""]
    path.write_text("\n".join(lines))


def plot_work_precision(rows, path, title: str = "", position_time: float | None = None) -> Path:
    """Three panels (entropy, position, energy error) of log error against log wall time, one line
    per method over its ok rows (ordered by dt; failed rows are not drawn)."""
    from .plots import save_figure  # selects the Agg backend first

    import matplotlib.pyplot as plt

    path = Path(path)
    keys = (("entropy_error", r"max $|S_{\rm Lag} - S_{\rm Lag}^{\rm ref}|$"),
            ("position_error", r"max$_i |x_i - x_i^{\rm ref}|$ at $t = $"
             + ("$t_p$" if position_time is None else f"{position_time:g}")),
            ("energy_error", r"max $|E(t)/E(0) - 1|$"))
    methods = list(dict.fromkeys(r["method"] for r in rows))
    markers = "osD^vx*+"
    fig, axes = plt.subplots(1, 3, figsize=(12, 4.2), dpi=80)
    for ax, (key, label) in zip(axes, keys):
        for n, m in enumerate(methods):
            pts = sorted((r["dt"], r["wall_s"], r[key]) for r in rows if r["method"] == m
                         and r["status"] == "ok" and math.isfinite(r["wall_s"])
                         and math.isfinite(r[key]) and r[key] > 0)
            if not pts:
                continue
            _, w, e = zip(*pts)
            ax.loglog(w, e, marker=markers[n % len(markers)], ms=4, lw=1, label=m)
            if m == DEFAULT_METHOD and key == "entropy_error":
                for d, wi, ei in pts:
                    ax.annotate(f"{d:g}", (wi, ei), fontsize=6, xytext=(3, 3),
                                textcoords="offset points")
        ax.set_xlabel("wall time (s, minimum of repeats)")
        ax.set_ylabel(label)
        ax.grid(True, which="major", lw=0.3)
    axes[0].legend(fontsize=7, frameon=False)
    axes[0].set_title("labels: dt of " + DEFAULT_METHOD, fontsize=7)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path)


def format_rows(rows) -> str:
    lines = [f"{'method':<34} {'dt':>8} {'wall_s':>8} {'setup_s':>7} {'position':>9} "
             f"{'energy':>9} {'S_lag':>9}  status"]
    for r in rows:
        lines.append(f"{r['method']:<34} {r['dt']:8.5g} {r['wall_s']:8.3g} {r['setup_s']:7.2g} "
                     f"{r['position_error']:9.2e} {r['energy_error']:9.2e} "
                     f"{r['entropy_error']:9.2e}  {r['status']}")
    return "\n".join(lines)


def format_summary(result: dict) -> str:
    """The orders, the reference's error estimate and the recommendations as text."""
    ref = result["reference"]
    lines = [f"reference: numpy-rk4 dt = {ref['dt']:g}; error estimate from halving: position "
             f"{ref['estimate']['position_error']:.2g}, S_lag {ref['estimate']['entropy_error']:.2g}"
             f"; own energy error {ref['estimate']['energy_error']:.2g}", "",
             f"{'method':<34} {'order':>6} {'fit dt range':>17} {'energy':>7} {'S_lag':>7}"]
    for o in result["orders"]:
        lines.append(f"{o['method']:<34} {o['order']:6.2f} {o['fit_dt_min']:8.4g}-"
                     f"{o['fit_dt_max']:<8.4g} {o['order_energy']:7.2f} {o['order_entropy']:7.2f}")
    lines += ["", f"cheapest way to a target S_lag error (ratio: wall time / "
              f"{DEFAULT_METHOD} at dt {DEFAULT_DT:g}):"]
    for p in result["recommendations"]:
        if p["best"]:
            lines.append(f"  {p['target']:g}: {p['method']} dt {p['dt']:g} (error {p['error']:.2g},"
                         f" {p['wall_s']:.3g} s, ratio {p['ratio_to_default']:.2g})")
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------------
# the study


def run_accuracy(out, quick: bool = False, progress=print, *, config: AccuracyConfig | None = None,
                 force: bool = False, command: str = "") -> dict:
    """Run the work-precision study and write its outputs into ``out``.

    Parameters
    ----------
    out : path
        Output directory (created); refused if it already holds a study, unless ``force``.
    quick : bool
        Use :func:`quick_config` instead of :func:`full_config` (ignored if ``config`` is given).
    progress : callable
        Called with one line of text per run.
    config : AccuracyConfig, optional
        An explicit configuration (tests use a tiny one).
    force : bool
        Overwrite the outputs of a previous study.
    command : str
        The command line, recorded in ``machine.txt``.

    Returns
    -------
    dict
        ``rows`` (one dict per (method, dt), the columns of :data:`COLUMNS`), ``orders``
        (:func:`fit_orders`), ``reference`` (``dt``, ``estimate``, ``wall_s``),
        ``recommendations`` (:func:`recommendations`), ``config``, ``machine``, ``files`` (name ->
        path) and ``wall_total`` (seconds).
    """
    t0 = time.perf_counter()
    config = config or (quick_config() if quick else full_config())
    progress = progress or (lambda msg: None)
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OutputExistsError(f"out: {str(out)!r} exists and is not a directory")
    found = [f for f in OUTPUTS if (out / f).exists()]
    if found and not force:
        raise OutputExistsError(f"out: {str(out)!r} already holds a study ({', '.join(found)}); "
                                "use --force to overwrite it or choose another --out")
    out.mkdir(parents=True, exist_ok=True)
    info = machine_info()
    scene = config.scene()
    kernel, state = scene.kernel, scene.initial_state()
    progress(f"accuracy study: N = {scene.n}, h = {scene.h:g}, t_end = {config.t_end:g} "
             f"({config.t_end_tau:g} tau), {len(config.methods)} methods x {len(config.dts)} dts, "
             f"{config.repeats} repeat(s)")
    ref = make_reference(config, state, kernel, progress)
    progress(f"reference error estimate: position {ref.estimate['position_error']:.2g}, "
             f"S_lag {ref.estimate['entropy_error']:.2g}")
    rows = []
    total = len(config.methods) * len(config.dts)
    with tempfile.TemporaryDirectory(prefix="pyspam-accuracy-") as tmp:
        for mname in config.methods:
            spec = method_spec(mname, kernel)
            for dt in config.dts:
                work = Path(tmp) / f"{mname}-{dt:g}"
                row = measure(spec, dt, config, state, kernel, ref, work)
                rows.append(row)
                progress(f"[{len(rows):3d}/{total}] {mname} dt = {dt:g}: {row['status']}, wall "
                         f"{row['wall_s']:.3g} s, position {row['position_error']:.2g}, energy "
                         f"{row['energy_error']:.2g}, S_lag {row['entropy_error']:.2g}")
    orders = fit_orders(rows, config.methods, ref, config.asymptotic_dt_max)
    recs = recommendations(rows)
    files = {"csv": out / CSV_FILE, "orders": out / ORDERS_FILE, "png": out / PLOT_FILE,
             "machine": out / MACHINE_FILE, "recommendations": out / RECOMMENDATIONS_FILE}
    _write_csv(files["csv"], COLUMNS, rows)
    _write_csv(files["orders"], ORDER_COLUMNS, orders)
    _write_csv(files["recommendations"], ("target", "method", "dt", "error", "wall_s",
                                          "ratio_to_default", "best"), recs)
    plot_work_precision(rows, files["png"], f"free expansion, N = {scene.n}, h = {scene.h:g}, "
                        f"to t = {config.t_end:g} ({config.t_end_tau:g} tau); reference numpy-rk4 "
                        f"dt = {ref.dt:g}", config.position_time)
    wall_total = time.perf_counter() - t0
    _write_machine(files["machine"], info, config, ref, command or "pyspam.accuracy.run_accuracy",
                   wall_total)
    return {"rows": rows, "orders": orders, "recommendations": recs,
            "reference": {"dt": ref.dt, "estimate": ref.estimate, "wall_s": ref.wall_s},
            "config": config, "machine": info, "files": files, "wall_total": wall_total}


# --------------------------------------------------------------------------------------------------
# command line wiring (``pyspam bench accuracy``; the parser lives in cli.py)


def add_accuracy_parser(subparsers):
    """Add the ``accuracy`` command to an argparse ``subparsers`` object (e.g. of ``pyspam
    bench``); returns the new parser. Its arguments are ``--quick``, ``--out DIR``, ``--force``."""
    p = subparsers.add_parser(
        "accuracy", help="error against run time of every method, over a dt sweep",
        description="Work-precision study of the free expansion: every method (LAMMPS tables and "
        "lepton, numpy Verlet and RK4) over a geometric dt sweep against a tight RK4 reference; "
        "writes accuracy.csv, orders.csv, recommendations.csv, machine.txt and accuracy.png.")
    p.add_argument("--quick", action="store_true",
                   help="small system, few time steps, one repeat (under two minutes)")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument("--force", action="store_true", help="overwrite a previous study in DIR")
    p.set_defaults(bench_main=accuracy_main)
    return p


def accuracy_main(args, command_line: str | None = None) -> int:
    """Run the study for parsed ``args`` (``quick``, ``out``, ``force``); progress on stderr, the
    table and summary on stdout. ``command_line`` is recorded in ``machine.txt`` (default: built
    from ``sys.argv``). Returns 0, or 1 if the reference's error estimate is not below every
    method's error (the study could not resolve them). PyspamErrors propagate (the command line
    turns them into one line and an exit status)."""
    import shlex

    if command_line is None:
        command_line = shlex.join(["pyspam", *sys.argv[1:]])
    result = run_accuracy(args.out, quick=bool(getattr(args, "quick", False)),
                          progress=lambda msg: print(msg, file=sys.stderr, flush=True),
                          force=bool(getattr(args, "force", False)), command=command_line)
    print(format_rows(result["rows"]))
    print()
    print(format_summary(result))
    print(f"\nwrote {', '.join(str(p) for p in result['files'].values())} "
          f"({result['wall_total']:.0f} s)")
    return 0 if reference_resolves(result) else 1


def reference_resolves(result: dict) -> bool:
    """Is the reference's error estimate below the smallest measured error of every method, for
    position and S_Lag?"""
    est = result["reference"]["estimate"]
    for key in ("position_error", "entropy_error"):
        errs = [r[key] for r in result["rows"] if r["status"] == "ok" and math.isfinite(r[key])]
        if errs and not est[key] < min(errs):
            return False
    return True

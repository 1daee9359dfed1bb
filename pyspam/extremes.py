"""Stiff and extreme cases, each run for real and judged by its behaviour (issue: numerical
stability). ``pyspam bench stability --out DIR`` runs them all at full size and writes a report
table; the tests run each one small.

Each case returns :class:`Outcome` rows: what was run, what happened, the figure that says it (an
energy error, a pair count, or the step at which a run stopped), and whether the behaviour is the
one pyspam promises (a clean result, or a clean one-line stop).
"""

from __future__ import annotations

import csv
import json
import math
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from . import numpy_engine as ne
from .analysis import frame_quantities, particle_pairs, wrap
from .eos import IsomorphicIdealGas
from .errors import InstabilityError, LammpsError, PyspamError
from .kernels import Lucy
from .lammps_engine import run_free_expansion, sample_trajectory
from .scenes import FreeExpansion
from .stability import stable_dt
from .pair_spec import LeptonSpec, TableSpec
from .space import Box
from .scenes import square_lattice


@dataclass
class Outcome:
    """One run of a case: what was run, what happened, the figure it is judged by (an energy
    error, a distance), the case's own verdict, and further figures by name (``detail``)."""

    case: str
    run: str
    happened: str
    figure: float
    ok: bool
    detail: dict = field(default_factory=dict)


def lattice(side: int, spacing: float = 1.0) -> np.ndarray:
    """A square lattice filling a periodic box of side ``side * spacing`` (lower corner 0)."""
    return square_lattice(side, spacing, 0.5)


def _energy_drift(X, V, box, kernel) -> float:
    E = np.array([frame_quantities(x, v, box, kernel, grid_spacing=None)["E_total"]
                  for x, v in zip(X, V)])
    return float(np.max(np.abs(E / E[0] - 1.0)))


def _scene_run(workdir: Path, scene: FreeExpansion, pair=None):
    """A LAMMPS free expansion through the guarded engine; returns (status text, energy drift)."""
    st = scene.initial_state()
    pair = pair or TableSpec(scene.kernel)
    try:
        md = run_free_expansion(workdir, st.x, st.v, st.box_lo, st.box_hi, pair=pair, dt=scene.dt,
                                dump_every=scene.dump_every, frames=scene.frames)
    except InstabilityError as exc:
        return f"stopped: {exc}", float(exc.step), exc
    except LammpsError as exc:
        return f"LAMMPS stopped: {exc}", math.nan, exc
    return "ran", float(np.max(np.abs(md.energy_error))), None


def case_dt_limit(workdir: Path, quick: bool) -> list[Outcome]:
    """dt up to and past the stability limit: below it the run is clean, past it the run stops with
    a message naming the step and suggesting a dt (never an unexplained abort)."""
    side = 12 if quick else 16
    dts = (0.05, 1.6, 6.4) if quick else (0.05, 0.2, 0.8, 1.6, 3.2, 6.4, 12.8)
    rows = []
    est = stable_dt(6.0, 1.0, math.sqrt(2.0))
    for dt in dts:
        frames = max(2, min(9, int(1.0 * 2 * side / dt) + 1))
        scene = FreeExpansion(side=side, dt=dt, t_end=1.0, frames=frames)
        text, drift, exc = _scene_run(workdir / f"dt-{dt:g}", scene)
        if exc is None:
            ok = drift < 1e-2 and dt <= 2 * est
            happened = f"ran, energy error {drift:.1e}"
        else:
            ok = dt > est / 2 and "try --dt" in str(exc) and "\n" not in str(exc)
            happened = text
        rows.append(Outcome("1 dt past the stability limit", f"side {side}, dt {dt:g} "
                            f"(estimate {est:.2f})", happened, drift, ok,
                            {"dt": dt, "estimate": est, "stopped": exc is not None}))
    return rows


def case_stiff(workdir: Path, quick: bool) -> list[Outcome]:
    """A short kernel (h = 1.5, about 3 neighbours) and strong compression (rho = 4 rho0)."""
    rows = []
    side = 12 if quick else 24
    # with h = 1.5 the lattice sum of w exceeds 1 (0.505 per particle at side 24): E/N = 0.6
    scene = FreeExpansion(side=side, h=1.5, energy=0.6, t_end=0.5 if quick else 2.0, frames=5)
    text, drift, exc = _scene_run(workdir / "short-kernel", scene)
    rows.append(Outcome("2 stiff: short kernel", f"h = 1.5, E/N = 0.6, side {side}, dt 0.05 (estimate "
                        f"{stable_dt(1.5, 1.0, math.sqrt(2.0)):.2f})",
                        text if exc else f"ran, energy error {drift:.1e}", drift,
                        exc is None and drift < 1e-3))
    # compression: a lattice at spacing 1/2 (rho = 4) filling the box, small random velocities
    n_side = 32 if quick else 48
    x = lattice(n_side, 0.5)
    box = np.full(2, n_side * 0.5)
    v = np.random.default_rng(2).normal(0, 0.05, x.shape)
    v -= v.mean(axis=0)
    k = Lucy(6.0)
    steps, every = (200, 50) if quick else (2000, 200)
    for name, dt in (("dt 0.05", 0.05), ("dt 0.5", 0.5)):
        X, V = sample_trajectory(workdir / f"compressed-{dt:g}", x, v, [0, 0], box, TableSpec(k),
                                 dt=dt, every=every, samples=steps // every + 1)
        drift = _energy_drift(X, V, box, k)
        X2, V2 = ne.sample_trajectory(x, v, box, k, dt=dt, every=every, samples=steps // every + 1)
        drift_np = _energy_drift(X2, V2, box, k)
        rows.append(Outcome("2 stiff: compressed rho = 4", f"N = {len(x)}, h = 6, {name}, "
                            f"{steps} steps (estimate {stable_dt(6.0, 4.0, 0.2):.2f})",
                            f"ran, energy error {drift:.1e} (LAMMPS), {drift_np:.1e} (numpy)",
                            max(drift, drift_np), max(drift, drift_np) < 1e-3))
    return rows


def _min_pair_distance(x, box, r=1.0) -> float:
    _, _, _, d = particle_pairs(wrap(x, box), box, r)
    return float(d.min()) if d.size else r


def case_hot_gas(workdir: Path, quick: bool) -> list[Outcome]:
    """A hot gas (E/N = 20, 40 times the paper's): interpenetrating collisions. The table covers
    r down to 1e-6 and the run must finish cleanly; the closest approach is recorded."""
    side = 12 if quick else 24
    scene = FreeExpansion(side=side, energy=20.0)
    st = scene.initial_state()
    rows = []
    for dt in (0.05, 0.01):
        steps = int(round((0.25 if quick else 1.0) * scene.tau / dt))
        every = max(1, steps // 40)
        t = {}
        X, V = sample_trajectory(workdir / f"hot-{dt:g}", st.x, st.v, st.box_lo, st.box_hi,
                                 TableSpec(scene.kernel), dt=dt, every=every,
                                 samples=steps // every + 1, timing=t)
        drift = _energy_drift(X - st.box_lo, V, st.box, scene.kernel)
        dmin = min(_min_pair_distance(x - st.box_lo, st.box) for x in X)
        rows.append(Outcome("3 hot gas", f"E/N = 20, side {side}, dt {dt:g}, {steps} steps",
                            f"ran, energy error {drift:.1e}, closest pair seen {dmin:.2e} "
                            f"(table's first point 1e-06)", drift, drift < 1e-2))
    return rows


def case_coincident(workdir: Path, quick: bool) -> list[Outcome]:
    """Exactly coincident particles at t = 0: the numpy engine is exact (zero pair force at r = 0);
    LAMMPS (table: below its first point; Lepton: (dE/dr)/r = NaN) refuses with a clear message."""
    x = lattice(14)
    x[1] = x[0]
    box = np.full(2, 14.0)
    v = np.zeros_like(x)
    v[0], v[1] = (0.3, 0.0), (-0.3, 0.1)
    k = Lucy(6.0)
    a, _ = ne.spam_accelerations(x, box, k, IsomorphicIdealGas())
    X, V = ne.sample_trajectory(x, v, box, k, dt=0.05, every=50, samples=5)
    drift = _energy_drift(X, V, box, k)
    sep = float(np.hypot(*(X[-1][0] - X[-1][1])))
    rows = [Outcome("4 coincident particles", "numpy engine, 200 steps",
                    f"forces finite, energy error {drift:.1e}, pair separated to {sep:.2f}",
                    drift, bool(np.all(np.isfinite(a)) and drift < 1e-5 and sep > 1.0))]
    for pair in (TableSpec(k), LeptonSpec(k)):
        try:
            sample_trajectory(workdir / f"coincident-{pair.name}", x, v, [0, 0], box, pair,
                              dt=0.05, every=10, samples=2)
            rows.append(Outcome("4 coincident particles", f"LAMMPS {pair.pair_style}",
                                "ran (unexpected)", math.nan, False))
        except PyspamError as exc:
            rows.append(Outcome("4 coincident particles", f"LAMMPS {pair.pair_style}",
                                f"refused: {exc}", math.nan,
                                "engine numpy" in str(exc) and "\n" not in str(exc)))
    return rows


def case_tiny(workdir: Path, quick: bool) -> list[Outcome]:
    """Tiny systems: a handful of particles in a box barely wider than 2h, both engines."""
    rows = []
    from .runs import expand

    for side, h in ((7, 6.0), (7, 6.9), (4, 3.5)):
        scene = FreeExpansion(side=side, h=h, t_end=1.0, frames=11)
        for engine in ("lammps", "numpy"):
            rep = expand(scene, workdir / f"tiny-{side}-{h:g}-{engine}", engine=engine)
            s = rep.series
            finite = all(np.all(np.isfinite(s[k])) for k in ("S_lab", "S_lag", "S_grid", "E_total"))
            drift = float(np.max(np.abs(s["E_total_md"] / s["E_total_md"][0] - 1)))
            rows.append(Outcome("5 tiny system", f"N = {scene.n}, box {2 * side} vs 2h = "
                                f"{2 * h:g}, {engine}", f"ran, energy error {drift:.1e}, "
                                "entropies finite" if finite else "non-finite entropies",
                                drift, finite and drift < 1e-4))
    return rows


def case_cold_dense(workdir: Path, quick: bool) -> list[Outcome]:
    """A cold dense lattice held a long time: Lucy's kernel allows pairing (clumping). Count very
    close pairs (r < 0.25) over time; nothing may break."""
    side = 16 if quick else 24
    x = lattice(side)
    box = np.full(2, float(side))
    v = np.random.default_rng(4).normal(0, 0.01, x.shape)
    v -= v.mean(axis=0)
    k = Lucy(6.0)
    steps, every = (4000, 400) if quick else (40000, 1000)
    X, V = sample_trajectory(workdir / "cold-dense", x, v, [0, 0], box, TableSpec(k), dt=0.05,
                             every=every, samples=steps // every + 1)
    drift = _energy_drift(X, V, box, k)
    close = []
    for xx in X:
        _, _, _, d = particle_pairs(wrap(xx, box), box, 0.25)
        close.append(int(d.size))
    return [Outcome("6 cold dense lattice, long", f"N = {len(x)}, kT ~ 1e-4, {steps} steps "
                    f"(t = {steps * 0.05:g})", f"ran, energy error {drift:.1e}, close pairs "
                    f"(r < 0.25) over time: {close[0]} .. max {max(close)} .. last {close[-1]}",
                    drift, drift < 1e-4, {"close_pairs_max": max(close)})]


def case_boundary_crossing(workdir: Path, quick: bool) -> list[Outcome]:
    """Fast periodic-boundary crossings (hot gas): no atoms lost, no neighbour-list misses. The
    default list (checked every step, skin 1) against one rebuilt every step agrees to round-off;
    a deliberately stale list (rebuilt every 20 steps, skin 0.1) does not, which shows the
    comparison can see a miss."""
    scene = FreeExpansion(side=12 if quick else 16, energy=20.0)
    st = scene.initial_state()
    k = scene.kernel
    steps = 100 if quick else 400
    runs = {}
    for name, kw in (("default", {}), ("every step", {"neigh_check": False}),
                     ("stale", {"skin": 0.1, "neigh_every": 20, "neigh_check": False})):
        X, _ = sample_trajectory(workdir / f"crossing-{name.replace(' ', '-')}", st.x, st.v,
                                 st.box_lo, st.box_hi, TableSpec(k), dt=0.05, every=steps,
                                 samples=2, **kw)
        runs[name] = X[-1]

    def diff(a, b):
        return float(np.max(np.abs(Box(st.box).minimum_image(a - b))))

    # boundary crossings per atom: distance travelled (rms speed x time) over the box side
    crossed = float(np.sqrt(np.mean(np.sum(st.v**2, axis=1))) * steps * 0.05 / st.box[0])
    d_ok, d_bad = diff(runs["default"], runs["every step"]), diff(runs["stale"], runs["every step"])
    return [Outcome("7 fast boundary crossings", f"E/N = 20, N = {scene.n}, {steps} steps",
                    f"all {scene.n} atoms kept; default vs rebuilt-every-step {d_ok:.1e}; "
                    f"stale list {d_bad:.1e}; each atom crossed the box about {crossed:.1f} times",
                    d_ok, d_ok < 1e-9 and d_bad > 1e-6, {"stale": d_bad, "crossings": crossed})]


def case_long_run(workdir: Path, quick: bool) -> list[Outcome]:
    """A long run, 20 tau: the energy drift stays bounded, and is reported."""
    side = 8 if quick else 16
    scene = FreeExpansion(side=side, t_end=20.0, frames=41)
    t0 = time.perf_counter()
    text, drift, exc = _scene_run(workdir / "long", scene)
    return [Outcome("8 long run", f"side {side}, 20 tau = {scene.steps} steps, dt 0.05",
                    (text if exc else f"ran, energy error {drift:.1e}") +
                    f" ({time.perf_counter() - t0:.0f} s)", drift, exc is None and drift < 1e-4)]


CASES = (case_dt_limit, case_stiff, case_hot_gas, case_coincident, case_tiny, case_cold_dense,
         case_boundary_crossing, case_long_run)


def _plain(value):
    """A JSON-ready copy of a detail (numpy scalars and arrays as Python numbers and lists)."""
    return value.tolist() if hasattr(value, "tolist") else str(value)


def read_stability(path) -> dict[str, list[Outcome]]:
    """The rows of a ``stability.json`` (:func:`run_stability`), by case function name."""
    data = json.loads(Path(path).read_text())
    return {name: [Outcome(**row) for row in rows] for name, rows in data["cases"].items()}


def run_stability(out=None, quick: bool = False, progress=print) -> list[Outcome]:
    """Run every case; write ``stability.csv``, ``stability.md`` and ``stability.json`` (every
    row with its details, by case function name: :func:`read_stability`) into ``out`` if
    given."""
    rows, by_case = [], {}
    with tempfile.TemporaryDirectory() as tmp:
        for case in CASES:
            progress(f"{case.__name__} ...")
            by_case[case.__name__] = case(Path(tmp) / case.__name__, quick)
            rows += by_case[case.__name__]
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        cases = {name: [asdict(r) for r in case_rows] for name, case_rows in by_case.items()}
        (out / "stability.json").write_text(
            json.dumps({"quick": quick, "cases": cases}, indent=1, default=_plain) + "\n")
        with open(out / "stability.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["case", "run", "what happened", "figure", "behaviour"])
            for r in rows:
                w.writerow([r.case, r.run, r.happened, f"{r.figure:.3g}", "ok" if r.ok else "WRONG"])
        (out / "stability.md").write_text(format_markdown(rows))
    return rows


def format_markdown(rows) -> str:
    lines = ["| case | run | what happened | figure | behaviour |", "|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r.case} | {r.run} | {r.happened.replace('|', '/')} | {r.figure:.3g} | "
                     f"{'ok' if r.ok else 'WRONG'} |")
    return "\n".join(lines) + "\n"

"""Paper Sec. IV: the hexagonal periodic cell gives nearly the same histories as the square one.

The hexagonal cell is the library's (``pyspam.scenes.FreeExpansion(cell="hex")``, ``pyspam expand
--cell hex``: a 60-degree rhombic cell, tau = its side over c0). If the installed library does not
accept ``cell="hex"`` this script prints one line and exits with status 0, writing nothing.

The same expansion (h = 6, dt = 0.05, to 2 tau, 81 frames) in the square cell and in the hexagonal
cell at the same lattice side L, for N = 4096 and 16384 (the square runs are Fig. 3's, reused with
--reuse), and the numbers that compare them: Delta S_lag / ln 4, Delta S_lab / ln 4, t50, t90 of
each, and the largest difference of the rises S(t) - S(0) over t/tau (the hexagonal histories
interpolated onto the square run's frames), in units of ln 4.

Outputs in --out: hex_vs_square.png, hex_vs_square.md, hex.json.

    python analysis/hex_vs_square.py [--reuse]      # N = 4096 and 16384, about 4 min (hex runs)
    python analysis/hex_vs_square.py --quick        # N = 256, seconds
"""

from __future__ import annotations

import dataclasses
import sys
import time

import numpy as np

import common
from common import LN4


def hex_available() -> tuple[bool, str]:
    """Whether FreeExpansion accepts cell="hex", and why not if it does not."""
    from pyspam.scenes import FreeExpansion

    if "cell" not in {f.name for f in dataclasses.fields(FreeExpansion)}:
        return False, "pyspam.scenes.FreeExpansion has no 'cell' parameter yet"
    try:
        FreeExpansion(side=16, cell="hex")
    except Exception as exc:  # the library refuses it: report its own message
        return False, f"FreeExpansion(cell='hex') is refused: {' '.join(str(exc).split())}"
    return True, ""


def scene_for(side: int, cell: str):
    from pyspam.scenes import FreeExpansion

    kw = {} if cell == "square" else {"cell": cell}
    return FreeExpansion(side=side, h=6.0, dt=0.05, t_end=2.0, frames=81, seed=1, grid=1.0, **kw)


def compare(sq, hx) -> dict:
    t = sq.series["t_over_tau"]
    out = {"N_square": sq.scene.n, "N_hex": hx.scene.n}
    for name, run in (("square", sq), ("hex", hx)):
        r = common.rise(run.series, "S_lag")
        out[name] = {"dS_lag_ln4": r["rise_ln4"], "t50": r["t50"], "t90": r["t90"],
                     "dS_lab_ln4": common.rise(run.series, "S_lab")["rise_ln4"],
                     "wall_total_s": float(run.attrs["wall_total"])}
    for key in ("S_lag", "S_lab"):
        a = sq.series[key] - sq.series[key][0]
        b = np.interp(t, hx.series["t_over_tau"], hx.series[key] - hx.series[key][0])
        out[f"max_diff_{key}_ln4"] = float(np.max(np.abs(a - b)) / LN4)
    return out


def plot(pairs, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(pairs), figsize=(5.2 * len(pairs), 3.6), dpi=90, squeeze=False)
    for ax, (sq, hx) in zip(axes[0], pairs):
        for run, style, lab in ((sq, "-", "square"), (hx, "--", "hexagonal")):
            s = run.series
            for key, c in (("S_lab", "C3"), ("S_lag", "C0")):
                ax.plot(s["t_over_tau"], (s[key] - s[key][0]) / LN4, style, color=c,
                        label=f"{key}, {lab} (N = {run.scene.n})")
        ax.axhline(1.0, color="0.6", ls="--", lw=0.7)
        ax.set_xlabel(r"$t/\tau$")
        ax.set_ylabel(r"$[S(t) - S(0)]/\ln 4$")
        ax.set_title(f"L = {sq.scene.side}", fontsize=10)
        ax.legend(frameon=False, fontsize=7, loc="lower right")
    fig.tight_layout()
    return common.save_figure(fig, path)


def main(argv=None):
    p = common.parser(__doc__.split("\n\n")[0])
    args = common.parse_args(p, argv)
    ok, why = hex_available()
    if not ok:
        print(f"hex_vs_square: skipped: {why} (the hexagonal cell is pending in the library)")
        return 0
    t0 = time.perf_counter()
    sides = (16,) if args.quick else (64, 128)
    print(f"hex_vs_square: L = {', '.join(map(str, sides))}")
    pairs, results = [], []
    for side in sides:
        sq = common.get_run(scene_for(side, "square"), args.runs, args.reuse, args.verbose)
        hx = common.get_run(scene_for(side, "hex"), args.runs, args.reuse, args.verbose)
        pairs.append((sq, hx))
        results.append({"side": side, **compare(sq, hx)})
    png = plot(pairs, args.out / "hex_vs_square.png")
    lines = ["# Hexagonal against square periodic cell", "",
             "h = 6, dt = 0.05, seed 1, to 2 tau (tau = the cell side over c0). Rises per particle in "
             "units of ln 4, final = mean over t >= 1.5 tau.", "",
             "| L | cell | N | Delta S_lag / ln 4 | Delta S_lab / ln 4 | t50/tau | t90/tau | wall (s) |",
             "|---|---|---|---|---|---|---|---|"]
    for res in results:
        for name in ("square", "hex"):
            r = res[name]
            lines.append(f"| {res['side']} | {name} | {res['N_' + name]} | {r['dS_lag_ln4']:.3f} | "
                         f"{r['dS_lab_ln4']:.3f} | {r['t50']:.3f} | {r['t90']:.3f} | "
                         f"{r['wall_total_s']:.0f} |")
    lines.append("")
    for res in results:
        lines.append(f"L = {res['side']}: largest difference of the rises over the run: S_lag "
                     f"{res['max_diff_S_lag_ln4']:.3f} ln 4, S_lab {res['max_diff_S_lab_ln4']:.3f} ln 4.")
    lines.append("")
    md = args.out / "hex_vs_square.md"
    md.parent.mkdir(parents=True, exist_ok=True)
    md.write_text("\n".join(lines))
    common.write_json(args.out / "hex.json", {"script": "hex_vs_square.py", "quick": args.quick,
                                              "command": common.command_line(), "pairs": results,
                                              "wall_script_s": time.perf_counter() - t0})
    print("\n".join(lines))
    print(f"wrote {png}, {md}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

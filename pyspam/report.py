"""Report layer: the short text a run prints, its series as a table and its errors next to its
run times (one line)."""

from __future__ import annotations

import math

import numpy as np


def summary_table(series: dict, rows: int = 11, n: int = 1) -> str:
    """A short text table of t/tau, S_lab, S_lag, S_grid and energy_error (about ``rows`` rows);
    for a gas without those entropies, its energies per particle (``n`` particles) instead."""
    count = len(series["t_over_tau"])
    idx = sorted(set(np.linspace(0, count - 1, min(rows, count)).round().astype(int).tolist()))
    if all(math.isnan(s) for s in series["S_lag"]):
        lines = [f"{'t/tau':>8} {'E_int/N':>10} {'K_com/N':>10} {'K_dir/N':>10} "
                 f"{'energy_error':>13}"]
        for k in idx:
            k_com = series["K_comoving"][k]
            lines.append(f"{series['t_over_tau'][k]:8.3f} {series['E_internal'][k] / n:10.5f} "
                         f"{k_com / n:10.5f} {(series['K_lab'][k] - k_com) / n:10.5f} "
                         f"{series['energy_error'][k]:13.3e}")
        return "\n".join(lines)
    lines = [f"{'t/tau':>8} {'S_lab':>10} {'S_lag':>10} {'S_grid':>10} {'energy_error':>13}"]
    for k in idx:
        lines.append(f"{series['t_over_tau'][k]:8.3f} {series['S_lab'][k]:10.5f} "
                     f"{series['S_lag'][k]:10.5f} {series['S_grid'][k]:10.5f} "
                     f"{series['energy_error'][k]:13.3e}")
    return "\n".join(lines)


def error_report(attrs: dict) -> str:
    """One line: the run's errors next to its run times."""
    parts = [f"energy error {attrs['energy_error_max']:.1e} (analysis of the float32 dump)"]
    if "md_energy_error_max" in attrs:
        parts.append(f"{attrs['md_energy_error_max']:.1e} ({attrs.get('engine', 'engine')} float64)")
    if attrs.get("pair_style", "").startswith(("table", "eam")):
        parts.append(f"table error {attrs['table_force_error']:.1e} force, "
                     f"{attrs['table_energy_error']:.1e} energy")
    elif "pair_style" in attrs:
        parts.append(f"forces exact ({attrs['pair_style']})")
    if "exact_rho_error_max" in attrs:
        what = {"slab": "double rarefaction" if attrs.get("u0", 0.0) > 0 else "rarefaction"
                }.get(attrs.get("shape"), "ball")
        parts.append(f"exact {what}: density {attrs['exact_rho_error_max']:.2g} rho0, "
                     f"velocity {attrs['exact_u_error_max']:.2g} c0 (particle means)"
                     + (f", <r^2> {attrs['exact_r2_error_max']:.2g}"
                        if "exact_r2_error_max" in attrs else "")
                     + (f", middle {attrs['exact_rho_centre_error_max']:.2g} rho0"
                        if "exact_rho_centre_error_max" in attrs else "")
                     + (f"; {attrs['exact_frames_beyond_window']} frames past its window not "
                        "compared" if attrs.get("exact_frames_beyond_window") else ""))
    if "reversal_error" in attrs:
        parts.append(f"reversal {attrs['reversal_error']:.1e} over {attrs['reversal_steps']} steps")
    times = []
    if "wall_md" in attrs:
        times.append(f"MD {attrs['wall_md']:.1f} s")
    if attrs.get("analysis_beside_md"):  # what is left of it once the MD is done
        times.append(f"analysis after the MD {attrs['wall_analysis']:.1f} s (it ran beside it)")
    else:
        times.append(f"analysis {attrs['wall_analysis']:.1f} s")
    if "wall_total" in attrs:
        times.append(f"total {attrs['wall_total']:.1f} s")
    # "method: error: ..." read like a failure; the method, then its errors, then its times
    method = f"{attrs['method']} | " if "method" in attrs else ""
    return method + "; ".join(parts) + " | run time: " + ", ".join(times)

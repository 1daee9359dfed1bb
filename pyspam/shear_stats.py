"""Analysis layer, shear: block averages of a run's samples, eta, and the comparison with Table I.

The samples are means over ``sample_every`` steps of :data:`pyspam.shear.QUANTITIES`; averages are
over the last half of the run (the paper's window), errors from block means (:func:`stat_error`).
"""

from __future__ import annotations

import math

import numpy as np

from .shear import QUANTITIES, Shear, enskog_eta, table_i_row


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

"""Report layer: figures from a results series (matplotlib, Agg backend, written atomically)."""

from __future__ import annotations

import math
import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
import numpy as np  # noqa: E402


def plot_entropy(series: dict, path, title: str = "", n: int = 1, dim: int = 2) -> Path:
    """S_lab, S_lag and S_grid (per particle, units of k) against t/tau, as the paper's Fig. 3;
    for a gas without those entropies (NaN series), its internal, comoving and directed kinetic
    energies per particle (``n`` particles) instead."""
    path = Path(path)
    # a bare Figure (not pyplot's) with fixed margins: tight_layout would draw it twice, and this
    # figure is drawn at the end of every run (part of the pipeline's overhead, issue 7)
    fig = Figure(figsize=(6, 4), dpi=100)
    ax = fig.subplots()
    fig.subplots_adjust(left=0.14, right=0.97, bottom=0.13, top=0.92)
    t = series["t_over_tau"]
    if all(math.isnan(s) for s in series["S_lag"]):  # no entropy for this gas: its energies
        e_int, k_lab, k_com = (np.asarray(series[k]) / n for k in
                               ("E_internal", "K_lab", "K_comoving"))
        ax.plot(t, e_int, "-", label="internal")
        ax.plot(t, k_com, "-", label="comoving kinetic")
        ax.plot(t, k_lab - k_com, "-", label="directed kinetic")
        ax.set_xlabel(r"$t/\tau$  ($\tau = 2L/c_0$)")
        ax.set_ylabel("energy per particle / m c0^2")
        ax.set_title(title, fontsize=9)
        ax.legend(frameon=False, title="not the ideal gas: no entropy", title_fontsize=8)
        return save_figure(fig, path)
    ax.plot(t, series["S_lab"], "-", label=r"$S_{\rm lab}$")
    ax.plot(t, series["S_lag"], "-", label=r"$S_{\rm Lag}$")
    if not all(math.isnan(s) for s in series["S_grid"]):
        ax.plot(t, series["S_grid"], "o", ms=3, label=r"$S_{\rm grid}$")
    s0 = series["S_lag"][0]
    grow = 2**dim  # the gas expands into a cell 2^d times its volume
    ax.axhline(s0 + math.log(grow), color="0.6", lw=0.8, ls="--",
               label=rf"$S_{{\rm Lag}}(0) + \ln {grow}$")
    ax.set_xlabel(r"$t/\tau$  ($\tau = 2L/c_0$)")
    ax.set_ylabel("entropy per particle / k")
    ax.set_title(title)
    ax.legend(frameon=False)
    return save_figure(fig, path)


def save_figure(fig, path) -> Path:
    """Save ``fig`` as a PNG under a temporary name, rename it to ``path`` and close it."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp.png")
    fig.savefig(tmp)
    plt.close(fig)
    os.replace(tmp, path)
    return path

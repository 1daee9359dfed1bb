"""Report layer: figures from a results series (matplotlib, Agg backend, written atomically)."""

from __future__ import annotations

import math
import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402


def plot_entropy(series: dict, path, title: str = "") -> Path:
    """S_lab, S_lag and S_grid (per particle, units of k) against t/tau, as the paper's Fig. 3."""
    path = Path(path)
    # a bare Figure (not pyplot's) with fixed margins: tight_layout would draw it twice, and this
    # figure is drawn at the end of every run (part of the pipeline's overhead, issue 7)
    fig = Figure(figsize=(6, 4), dpi=100)
    ax = fig.subplots()
    fig.subplots_adjust(left=0.14, right=0.97, bottom=0.13, top=0.92)
    t = series["t_over_tau"]
    ax.plot(t, series["S_lab"], "-", label=r"$S_{\rm lab}$")
    ax.plot(t, series["S_lag"], "-", label=r"$S_{\rm Lag}$")
    if not all(math.isnan(s) for s in series["S_grid"]):
        ax.plot(t, series["S_grid"], "o", ms=3, label=r"$S_{\rm grid}$")
    s0 = series["S_lag"][0]
    ax.axhline(s0 + math.log(4.0), color="0.6", lw=0.8, ls="--", label=r"$S_{\rm Lag}(0) + \ln 4$")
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

"""Report layer: figures from a results series (matplotlib, Agg backend, written atomically)."""

from __future__ import annotations

import math
import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
import numpy as np  # noqa: E402


def plot_entropy(series: dict, path, title: str = "", n: int = 1, dim: int = 2) -> Path:
    """S_lab, S_lag and S_grid (per particle, units of k) against t/tau, as the paper's Fig. 3;
    for a gas without those entropies (NaN series), its internal, comoving and directed kinetic
    energies per particle (``n`` particles) instead."""
    figure = EntropyFigure.for_series(series, dim)
    try:
        return figure.draw(series, path, title, n)
    finally:
        figure.close()


def _all_nan(values) -> bool:
    return all(math.isnan(s) for s in values)


class EntropyFigure:
    """:func:`plot_entropy`'s figure, built before its data is known and drawn with it later.

    A figure drawn a second time reuses its renderer and what that renderer has cached: the
    parsed mathtext of the labels and legend and the sizes of texts drawn before. Fresh, the
    figure costs 0.20-0.30 s to draw here even after an earlier figure (mathtext 0.09 s of it:
    its cache belongs to the renderer); the concurrent analysis (:mod:`pyspam.analysis_worker`)
    therefore builds the run's figure and draws it once on stand-in data while the MD runs, so
    that the draw after the MD, which the run waits for, finds those caches warm. The pixels are
    those of a fresh figure of the same series (tested).

    ``entropies``: the series has the ideal gas's entropies (else its energies are drawn);
    ``grid``: it has S_grid; ``dim``: the dimension (the expanded cell is 2^dim times the gas's).
    """

    def __init__(self, entropies: bool, grid: bool, dim: int):
        # a bare Figure (not pyplot's) with fixed margins: tight_layout would draw it twice, and
        # this figure is drawn at the end of every run (part of the pipeline's overhead, issue 7)
        self.kind = (bool(entropies), bool(grid) and bool(entropies), int(dim))
        fig = self.fig = Figure(figsize=(6, 4), dpi=100)
        FigureCanvasAgg(fig)  # its own canvas: savefig would make a new one, renderer and all
        ax = self.ax = fig.subplots()
        fig.subplots_adjust(left=0.14, right=0.97, bottom=0.13, top=0.89)  # two title lines
        ax.set_xlabel(r"$t/\tau$  ($\tau = 2L/c_0$)")
        if not entropies:  # no entropy for this gas: its energies
            self.lines = {key: ax.plot([], [], "-", label=label)[0] for key, label in
                          (("internal", "internal"), ("comoving", "comoving kinetic"),
                           ("directed", "directed kinetic"))}
            ax.set_ylabel("energy per particle / m c0^2")
            ax.legend(frameon=False, title="not the ideal gas: no entropy", title_fontsize=8)
            return
        self.lines = {"S_lab": ax.plot([], [], "-", label=r"$S_{\rm lab}$")[0],
                      "S_lag": ax.plot([], [], "-", label=r"$S_{\rm Lag}$")[0]}
        if grid:
            self.lines["S_grid"] = ax.plot([], [], "o", ms=3, label=r"$S_{\rm grid}$")[0]
        grow = 2**dim  # the gas expands into a cell 2^d times its volume
        self.grown = ax.axhline(0.0, color="0.6", lw=0.8, ls="--",
                                label=rf"$S_{{\rm Lag}}(0) + \ln {grow}$")
        self.grow = grow
        ax.set_ylabel("entropy per particle / k")
        ax.legend(frameon=False)

    @classmethod
    def kind_of(cls, series: dict, dim: int) -> tuple:
        """The ``(entropies, grid, dim)`` a series is drawn with."""
        entropies = not _all_nan(series["S_lag"])
        return (entropies, entropies and not _all_nan(series["S_grid"]), int(dim))

    @classmethod
    def for_series(cls, series: dict, dim: int) -> "EntropyFigure":
        return cls(*cls.kind_of(series, dim))

    def draw(self, series: dict, path, title: str = "", n: int = 1) -> Path:
        """Draw ``series`` (``n`` particles) and save the figure as a PNG at ``path``; the
        figure stays open, to be drawn again."""
        if self.kind_of(series, self.kind[2]) != self.kind:
            raise ValueError(f"this figure draws series of kind {self.kind} (entropies, grid, "
                             f"dim), not {self.kind_of(series, self.kind[2])}")
        ax = self.ax
        t = series["t_over_tau"]
        if not self.kind[0]:
            e_int, k_lab, k_com = (np.asarray(series[k]) / n for k in
                                   ("E_internal", "K_lab", "K_comoving"))
            for key, y in (("internal", e_int), ("comoving", k_com), ("directed", k_lab - k_com)):
                self.lines[key].set_data(t, y)
            ax.set_title(title, fontsize=9)
        else:
            for key, line in self.lines.items():
                line.set_data(t, series[key])
            y = series["S_lag"][0] + math.log(self.grow)
            self.grown.set_ydata([y, y])
            ax.set_title(title, fontsize=10)
        ax.relim()
        ax.autoscale_view()
        return save_figure(self.fig, path, close=False)

    def close(self) -> None:
        plt.close(self.fig)


def save_figure(fig, path, close: bool = True) -> Path:
    """Save ``fig`` as a PNG under a temporary name, rename it to ``path`` and close it (unless
    ``close`` is false). A failure leaves no temporary file behind."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp.png")
    try:
        fig.savefig(tmp)
        if close:
            plt.close(fig)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path

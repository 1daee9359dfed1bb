"""The run's figure (pyspam.plots): a figure built before its data and drawn again later gives
the same PNG as one drawn fresh, for every kind of series, and refuses a series of another kind."""

import numpy as np
import pytest

from pyspam.plots import EntropyFigure, plot_entropy


def _series(entropies: bool, grid: bool, frames: int = 21, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 2.0, frames)
    nan = np.full(frames, np.nan)
    s = -0.5 + np.cumsum(rng.uniform(0.0, 0.1, frames))
    return {"t_over_tau": t, "S_lab": s + 0.05 if entropies else nan,
            "S_lag": s if entropies else nan, "S_grid": s + 0.1 if entropies and grid else nan,
            "E_internal": 3000.0 - 100 * t, "K_lab": 1000.0 + 100 * t,
            "K_comoving": 900.0 + 50 * t}


@pytest.mark.parametrize("entropies,grid,dim", [(True, True, 2), (True, False, 2),
                                                (False, False, 2), (True, True, 3)])
def test_a_figure_drawn_again_is_the_fresh_figure(tmp_path, entropies, grid, dim):
    series = _series(entropies, grid)
    fresh = plot_entropy(series, tmp_path / "fresh.png", "a title", n=4096, dim=dim)
    figure = EntropyFigure(entropies, grid, dim)
    try:
        # stand-in data first, of another range and length, as the analysis process does
        figure.draw(_series(entropies, grid, frames=41, seed=1), tmp_path / "first.png", "x")
        again = figure.draw(series, tmp_path / "again.png", "a title", n=4096)
    finally:
        figure.close()
    assert again.read_bytes() == fresh.read_bytes()
    assert again.read_bytes() != (tmp_path / "first.png").read_bytes()


def test_a_figure_refuses_another_kind_of_series(tmp_path):
    figure = EntropyFigure(True, True, 2)
    try:
        with pytest.raises(ValueError, match="kind"):
            figure.draw(_series(False, False), tmp_path / "f.png")
        with pytest.raises(ValueError, match="kind"):
            figure.draw(_series(True, False), tmp_path / "f.png")
    finally:
        figure.close()
    assert not (tmp_path / "f.png").exists()
    assert EntropyFigure.kind_of(_series(True, True), 3) == (True, True, 3)
    assert EntropyFigure.kind_of(_series(False, True), 2) == (False, False, 2)


@pytest.mark.parametrize("entropies,grid", [(True, True), (False, False)])
def test_a_long_title_stays_inside_the_figure(tmp_path, entropies, grid):
    """A run's title as pyspam.runs makes it, with a long method name: every line of it inside
    the figure (on one line, the default run's title ran past the right edge)."""
    title = "free expansion, N = 1048576, h = 12.5\nlammps-verlet-table-spline-1000000"
    figure = EntropyFigure(entropies, grid, 2)
    try:
        figure.draw(_series(entropies, grid), tmp_path / "f.png", title, n=4096)
        renderer = figure.fig.canvas.get_renderer()
        box = figure.ax.title.get_window_extent(renderer)
        inside = figure.fig.bbox
        assert inside.x0 <= box.x0 and box.x1 <= inside.x1, (box, inside)
        assert inside.y0 <= box.y0 and box.y1 <= inside.y1, (box, inside)
        assert figure.ax.get_window_extent(renderer).y1 <= box.y0  # above the axes
    finally:
        figure.close()

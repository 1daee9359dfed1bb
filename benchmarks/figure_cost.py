"""Benchmark (issue 17): the run's figure drawn fresh (``plot_entropy``) against the figure the
analysis process prepares while the MD runs and draws after it (``EntropyFigure`` built and
drawn once on stand-in data, then drawn with the series), on the series of a run's results.h5;
``--rounds`` rounds, each a new prepared figure, seconds per draw.

Usage::

    python benchmarks/figure_cost.py RUN_DIR/results.h5 [--rounds 4]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("results")
    p.add_argument("--rounds", type=int, default=4)
    args = p.parse_args(argv)
    from pyspam.analysis_serve import _draw, _prepared_figure, figure_kind
    from pyspam.kernels import Lucy
    from pyspam.plots import plot_entropy
    from pyspam.results import read_results

    attrs, series = read_results(args.results)

    kind = figure_kind({"kernel": Lucy(float(attrs["h"])), "grid": float(attrs["grid_spacing"]),
                        "m": 1.0, "eos": None})  # the run's start message, as far as it matters
    fresh, again = [], []
    with tempfile.TemporaryDirectory(prefix="pyspam-figure-") as tmp:
        plot_entropy(series, Path(tmp) / "first.png", "first", n=int(attrs["N"]))  # fonts
        for _ in range(args.rounds):
            figure = _prepared_figure(kind, {})  # a new one each round
            t0 = time.perf_counter()
            _draw(figure, series, Path(tmp) / "again.png", "a title", int(attrs["N"]), 2)
            t1 = time.perf_counter()
            plot_entropy(series, Path(tmp) / "fresh.png", "a title", n=int(attrs["N"]))
            t2 = time.perf_counter()
            again.append(t1 - t0)
            fresh.append(t2 - t1)
            figure.close()
        same = (Path(tmp) / "again.png").read_bytes() == (Path(tmp) / "fresh.png").read_bytes()
    print(f"fresh figure {statistics.median(fresh):.3f} s ({min(fresh):.3f}-{max(fresh):.3f}), "
          f"prepared figure drawn again {statistics.median(again):.3f} s ({min(again):.3f}-"
          f"{max(again):.3f}); same PNG bytes: {same}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

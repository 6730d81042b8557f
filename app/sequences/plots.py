"""Draw a result's chart spec with matplotlib (the CLI's PNGs); the browser draws the same spec with uPlot."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .base import ChartSpec


def save_chart_png(chart: ChartSpec, series: dict[str, list], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.0, 4.5), dpi=100)
    try:
        x = np.asarray(series[chart.x], dtype=float)
        labels = chart.y_labels or chart.y
        for name, label in zip(chart.y, labels):
            y = np.asarray(series[name], dtype=float)
            if chart.kind == "scatter":
                ax.scatter(x, y, s=9, label=label)
            else:
                ax.plot(x, y, linewidth=1.0, label=label)
        ax.set_title(chart.title, fontsize=10)
        ax.set_xlabel(chart.x_label)
        ax.set_ylabel(chart.y_label)
        if chart.y_scale == "log":
            ax.set_yscale("log")
        if chart.equal_axes:
            ax.set_aspect("equal", adjustable="datalim")
        ax.ticklabel_format(axis="both", style="sci", scilimits=(-3, 4), useOffset=False) \
            if chart.y_scale == "linear" else None
        ax.grid(True, linewidth=0.3)
        if len(chart.y) > 1 or chart.y_labels:
            ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(path)
    finally:
        plt.close(fig)

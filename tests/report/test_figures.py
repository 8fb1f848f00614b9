"""The figures' layout: the legend below the axes never covers an axis label."""

from __future__ import annotations

import numpy as np
import pytest

from slipbench.closedloop.controllers import registry
from slipbench.report import figures


@pytest.mark.parametrize(("rows", "ncol"), [(3, 3), (2, 4), (2, 7)])
def test_the_figure_legend_sits_below_the_lowest_axis_label(rows, ncol):
    """errors.png (3 stacked axes, the legend in 3 columns) drew its controllers' legend
    over ``t [s]``: the bottom margin must grow by what the legend's rows need."""
    plt = figures.pyplot()
    fig, axes = plt.subplots(rows, 1, figsize=(7, 7.5), sharex=True)
    fig.subplots_adjust(left=0.12, right=0.98, bottom=0.11, top=0.95)
    t = np.linspace(0.0, 60.0, 50)
    for k, name in enumerate(registry.names()):
        for ax in axes:
            ax.plot(t, np.sin(t + k), label=name)
    axes[-1].set_xlabel("t [s]")
    legend = figures._figure_legend(fig, axes[0], ncol=ncol)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    to_fig = fig.transFigure.inverted()
    top = legend.get_window_extent(renderer).transformed(to_fig).y1
    label = axes[-1].xaxis.label.get_window_extent(renderer).transformed(to_fig)
    ticks = axes[-1].get_tightbbox(renderer).transformed(to_fig)
    plt.close(fig)
    assert top < label.y0, (top, label.y0)
    assert top < ticks.y0, (top, ticks.y0)
    assert top > 0.0

"""Figures and animations of closed-loop runs.

Every ``plot_*`` function takes a :class:`~omnifault.sim.result.SimResult` (or a list of them)
and an optional ``ax``, draws, and returns the axes; nothing here opens a window.
:func:`save_figures` and :func:`animate` render off-screen with Agg and leave no figure open.
"""

from omnifault.viz.animation import FrameRenderer, animate, frame_indices
from omnifault.viz.plots import (
    FORMATS,
    plot_comparison,
    plot_mode_probabilities,
    plot_tracking,
    plot_trajectory,
    plot_wheel_speed_comparison,
    plot_wheel_speeds,
    save_comparison,
    save_figures,
)

__all__ = [
    "FORMATS",
    "FrameRenderer",
    "animate",
    "frame_indices",
    "plot_comparison",
    "plot_mode_probabilities",
    "plot_tracking",
    "plot_trajectory",
    "plot_wheel_speed_comparison",
    "plot_wheel_speeds",
    "save_comparison",
    "save_figures",
]

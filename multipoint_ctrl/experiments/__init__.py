"""The experiments: the paper's scenarios and beyond, their scenario constants and their results.

``scenarios``: every scenario constant (``PAPER_Q_C``, ``FIG2_Q``, the Panda's pipe, ...);
``cases``: Fig. 2 (under-constrained, over-constrained, singular) on the seven-link arm;
``paper`` and ``reproduce``: the obstacle experiment (Fig. 3-5); ``obstacle_scene`` and
``panda_demo``: obstacle-driven virtual end-points.
"""

from .cases import Fig2Case, fig2_cases, fig2_points, format_fig2_table
from .scenarios import FIG2_Q

__all__ = ["FIG2_Q", "Fig2Case", "fig2_cases", "fig2_points", "format_fig2_table"]

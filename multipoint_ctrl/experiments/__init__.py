"""Scenarios of the paper and beyond, returning plain result arrays.

``cases``: Fig. 2 (under-constrained, over-constrained, singular) on the seven-link arm.
"""

from .cases import FIG2_Q, Fig2Case, fig2_cases, fig2_points, format_fig2_table

__all__ = ["FIG2_Q", "Fig2Case", "fig2_cases", "fig2_points", "format_fig2_table"]

"""The paper's experiments: Fig. 2's three cases and the obstacle experiment of Fig. 3-5, end to end.

``cases``: Fig. 2 (under-constrained, over-constrained, singular) on the seven-link arm;
``experiment``: the obstacle experiment on the six-link arm and its statics check; ``reproduce``:
both, written to a folder with figures, a summary and a report page; ``claims`` and ``summaries``:
the paper's claims next to what was measured, as text.
"""

from ..scenarios import FIG2_Q
from .cases import Fig2Case, fig2_cases, fig2_points, format_fig2_table

__all__ = ["FIG2_Q", "Fig2Case", "fig2_cases", "fig2_points", "format_fig2_table"]

"""Fig. 2 of the paper: the three cases of virtual arms on the seven-link planar arm.

(a) one virtual point on link 4: J is 6 x 7 of rank 6, under-constrained, ``J C_j J^T = C*`` exactly;
(b) five virtual points (links 2-6): J is 18 x 7 of rank 7, over-constrained, least squares;
(c) one virtual point on link 6: J is 6 x 7 but of rank 4 (only joint 7 lies between the points),
    singular, least squares.

Every point controls the planar rows (x, y, phi) in world axes with ``C*_i = diag(0.05, 0.01, 0.01)``
[m/N, m/N, rad/(N m)]; points on links sit at the middle of the link.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ...core.points import CompliancePoint
from ...kinematics import robots
from ...kinematics.multipoint import MultiPointCompliance
from ..scenarios import FIG2_COMPLIANCE, FIG2_LAYOUTS, FIG2_NULL_COMPLIANCE, FIG2_Q

__all__ = ["FIG2_Q", "FIG2_COMPLIANCE", "FIG2_LAYOUTS", "Fig2Case", "fig2_points", "fig2_cases", "format_fig2_table"]

_MIDDLE = (0.1, 0.0, 0.0)  # the middle of a 0.2 m link, in its frame [m]


@dataclass(frozen=True)
class Fig2Case:
    """One row of the Fig. 2 table."""

    label: str
    virtual_links: tuple[int, ...]
    rows: int
    joints: int
    rank: int
    case: str
    cost: float
    error_max: float  # max |J C_j J^T - C*|
    error_fro: float  # ||J C_j J^T - C*||_F

    def as_dict(self) -> dict[str, Any]:
        """The row as a plain dict (for JSON)."""
        return asdict(self)


def fig2_points(label: str, compliance: ArrayLike = FIG2_COMPLIANCE) -> list[CompliancePoint]:
    """The end-point and the virtual points of a case of Fig. 2.

    Args:
        label: the case, "a", "b" or "c".
        compliance: ``C*_i`` of every point, in world axes [m/N, m/N, rad/(N m)].

    Returns:
        The end-point "end" on "tip", then "v1", "v2", ... at the middle of the case's links.

    Raises:
        KeyError: an unknown label.
    """
    if label not in FIG2_LAYOUTS:
        raise KeyError(f"label: expected one of {sorted(FIG2_LAYOUTS)}, got {label!r}")
    C = np.asarray(compliance, dtype=float)
    pts = [CompliancePoint("end", "tip", axes="planar", compliance=C)]
    pts += [
        CompliancePoint(f"v{k}", f"link{link}", offset=np.array(_MIDDLE), axes="planar", compliance=C)
        for k, link in enumerate(FIG2_LAYOUTS[label], start=1)
    ]
    return pts


def fig2_cases(q: ArrayLike = FIG2_Q, null_compliance: float = FIG2_NULL_COMPLIANCE) -> list[Fig2Case]:
    """Solve the three cases of Fig. 2 and report rows, rank, case, cost and error.

    Args:
        q: the configuration of the seven-link arm [rad].
        null_compliance: the null-space compliance of the solutions [rad/(N m)].

    Returns:
        One :class:`Fig2Case` per case, in the order (a), (b), (c).
    """
    robot = robots.load("planar_7link")
    out = []
    for label, links in FIG2_LAYOUTS.items():
        mp = MultiPointCompliance(robot, fig2_points(label), null_compliance=null_compliance)
        J = mp.jacobian(q)
        sol = mp.solve(q)
        err = J @ sol.C_joint @ J.T - mp.C_des
        out.append(
            Fig2Case(
                label,
                links,
                J.shape[0],
                J.shape[1],
                sol.rank,
                sol.case.value,
                sol.cost,
                float(np.max(np.abs(err))),
                float(np.linalg.norm(err)),
            )
        )
    return out


def format_fig2_table(cases: list[Fig2Case]) -> str:
    """The Fig. 2 table as text: one line per case under a header.

    Args:
        cases: the rows, as :func:`fig2_cases` gives them.

    Returns:
        The table (no trailing newline).
    """
    head = (
        f"{'case':<5} {'virtual points on links':<24} {'J':>7} {'rank':>4} {'solution':<17} {'cost G':>10} "
        f"{'max|JCJ^T-C*|':>14}"
    )
    lines = [head, "-" * len(head)]
    for c in cases:
        links = ", ".join(map(str, c.virtual_links))
        lines.append(
            f"({c.label})  {links:<24} {f'{c.rows}x{c.joints}':>7} {c.rank:>4} {c.case:<17} "
            f"{c.cost:>10.3e} {c.error_max:>14.3e}"
        )
    return "\n".join(lines)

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

import numpy as np

from ..core.points import CompliancePoint
from ..kinematics import robots
from ..kinematics.multipoint import MultiPointCompliance
from .scenarios import FIG2_COMPLIANCE, FIG2_LAYOUTS, FIG2_NULL_COMPLIANCE, FIG2_Q

__all__ = ["FIG2_Q", "FIG2_COMPLIANCE", "Fig2Case", "fig2_points", "fig2_cases", "format_fig2_table"]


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

    def as_dict(self) -> dict:
        return asdict(self)


def fig2_points(label: str, compliance=FIG2_COMPLIANCE) -> list[CompliancePoint]:
    """The end-point and the virtual points of case ``label`` ("a", "b" or "c")."""
    if label not in FIG2_LAYOUTS:
        raise KeyError(f"label: expected one of {sorted(FIG2_LAYOUTS)}, got {label!r}")
    pts = [CompliancePoint("end", "tip", axes="planar", compliance=compliance)]
    pts += [
        CompliancePoint(f"v{k}", f"link{link}", offset=(0.1, 0.0, 0.0), axes="planar", compliance=compliance)
        for k, link in enumerate(FIG2_LAYOUTS[label], start=1)
    ]
    return pts


def fig2_cases(q=FIG2_Q, null_compliance=FIG2_NULL_COMPLIANCE) -> list[Fig2Case]:
    """Solve the three cases of Fig. 2 at ``q`` and report rows, rank, case, cost and error."""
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
    head = f"{'case':<5} {'virtual points on links':<24} {'J':>7} {'rank':>4} {'solution':<17} {'cost G':>10} {'max|JCJ^T-C*|':>14}"
    lines = [head, "-" * len(head)]
    for c in cases:
        links = ", ".join(map(str, c.virtual_links))
        lines.append(
            f"({c.label})  {links:<24} {f'{c.rows}x{c.joints}':>7} {c.rank:>4} {c.case:<17} "
            f"{c.cost:>10.3e} {c.error_max:>14.3e}"
        )
    return "\n".join(lines)

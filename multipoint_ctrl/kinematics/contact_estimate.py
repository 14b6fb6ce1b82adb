"""ContactEstimate: what a contact localizer says, a point on a link or why it cannot give one.

:class:`ContactStatus` names the cases; :class:`ContactEstimate` carries the point, the force, the
fit's residual and how far other points fit as well. Made by
:class:`~multipoint_ctrl.kinematics.contact_localizer.ContactLocalizer`.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

__all__ = ["ContactEstimate", "ContactStatus"]


class ContactStatus(enum.StrEnum):
    """What a :class:`ContactEstimate` could say."""

    LOCATED = "located"  #: one point, within ``tolerance``
    NO_CONTACT = "no_contact"  #: tau_ext is within the noise
    UNOBSERVABLE = "unobservable"  #: the best link has too few joints before it
    AMBIGUOUS = "ambiguous"  #: points farther apart than ``tolerance`` fit as well
    INCONSISTENT = "inconsistent"  #: no single pushing force at a surface point explains tau_ext
    FAULT = "fault"  #: a non-finite input


@dataclass(frozen=True, eq=False)
class ContactEstimate:
    """One localisation: where the contact is, or why it cannot be said.

    Attributes:
        status: a :class:`ContactStatus`.
        frame: the link (body frame name); set where ``status`` is "located", "ambiguous" with
            every fitting point on one link, or "unobservable".
        p_W: the contact point on the link's surface, world [m]; "located" only.
        p_LP: the same point in the link's frame [m] (a compliance point's offset); "located" only.
        normal_W: the surface's outward unit normal there, world; "located" only.
        normal_L: the same normal in the link's frame; "located" only.
        force_W: the force on the link, world [N]; "located" only.
        residual: ``|tau_ext - J_P^T f|`` at the best point [N m] (``inf`` when nothing was fitted).
        chi2: the same, weighted by the noise: ``sum (residual_i / sigma_i)^2`` [-].
        spread: how far from the best point another point fits within the noise margin [m].
        message: what the status means here, in words.
        sample: the best sample's index into the localizer's ``points_J`` (-1: none), for a warm
            start (``locate(..., near=estimate)``).
        centre: the sample whose neighbourhood the warm-started search judged this estimate in (-1:
            a full search's); a warm start from this estimate keeps that neighbourhood while its
            point stays near the centre. Carried here, not in the localizer, so that the sensors
            sharing one localizer do not steer each other's searches.
    """

    status: ContactStatus
    frame: str | None = None
    p_W: np.ndarray | None = None
    p_LP: np.ndarray | None = None
    normal_W: np.ndarray | None = None
    normal_L: np.ndarray | None = None
    force_W: np.ndarray | None = None
    residual: float = float("inf")
    chi2: float = float("inf")
    spread: float = float("inf")
    message: str = ""
    sample: int = -1
    centre: int = -1

    @property
    def located(self) -> bool:
        """True where ``status`` is "located"."""
        return self.status is ContactStatus.LOCATED

    def __repr__(self) -> str:
        where = "" if self.p_W is None else f", p_W=({', '.join(f'{x:.4f}' for x in self.p_W)})"
        force = "" if self.force_W is None else f", |f|={np.linalg.norm(self.force_W):.3g} N"
        return (
            f"ContactEstimate({self.status.value}, frame={self.frame!r}{where}{force}, "
            f"residual={self.residual:.3g} N m, spread={self.spread:.3g} m)"
        )

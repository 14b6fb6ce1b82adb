"""ContactPoints: a point source that puts a compliance point where a contact was located on the links.

Each tick the caller hands the bound source the localizer's latest
:class:`~multipoint_ctrl.kinematics.contact_estimate.ContactEstimate`
(:meth:`ContactPointSource.observe`); :meth:`ContactPointSource.active_points` then gives, at any
``q``, the rows of one translational point at the located spot, on its link, in the contact's own
frame: task axis y along the surface's outward normal, x and z tangent
(:func:`~multipoint_ctrl.kinematics.obstacles.normal_task_frame`), compliance
``diag(c_t, c_n, c_t)`` [m/N] (e.g. soft along the normal, stiff across it).

Hysteresis: a contact is declared after ``contact_ticks`` consecutive located estimates whose
force is at least ``contact_force`` ("pressing"); it is released after ``release_ticks``
consecutive estimates that are not located (no contact, ambiguous, ...) or whose force is below
``release_force``. A located estimate with a force in between keeps the state, and so does one
that does not locate the contact where the point standing still fits the torques
(:meth:`ContactPointSource.observe`'s ``standing_force``, which the sensor checks). The point
fades in over ``fade_ticks`` after contact and out over as many after release (``alpha`` of
:mod:`~multipoint_ctrl.core.blend`), so that the stiffness it adds changes gradually; a controller
with an energy tank pays for those changes like any other gain change. While in contact the point
jumps to a located estimate on its link where it no longer fits the torques as well as it does,
and otherwise drifts towards it (``follow_ticks``: a held contact's estimates scatter within the
noise, and the point follows their running mean), and moves to another link after
``contact_ticks`` consecutive pressing estimates there.

Sensing: the fields ``observer_gain``, ``torque_noise``, ``collision_urdf``, ``links`` and
``spacing`` say how a controller that drives the arm senses the contact: a
:class:`~multipoint_ctrl.kinematics.contact_sensing.ContactSensor` built from them runs the
momentum observer and the localizer in each control tick and calls :meth:`ContactPointSource.observe`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..core import validate as V
from ..errors import InputError
from .contact_estimate import ContactEstimate
from .obstacles import normal_task_frame
from .robot_model import RobotModel
from .sources import BoundPointSource, PointSource

__all__ = ["ContactPoints", "ContactPointSource", "ContactPointRows", "CONTACT_STATES"]

#: :attr:`ContactPointSource.state`: no point; a point fading in or held; a point fading out.
CONTACT_STATES = ("free", "contact", "releasing")


def _count(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or int(value) < 1:
        raise InputError(f"{name}: expected a positive integer [ticks], got {value!r}")
    return int(value)


@dataclass(frozen=True)
class ContactPoints(PointSource):
    """A compliance point at the located contact (module docstring).

    Args:
        normal_compliance: ``c_n`` [m/N], along the surface normal.
        tangent_compliance: ``c_t`` [m/N], along the two tangents.
        weight: the point's rows' weight in eq. (11).
        contact_force: [N] a located estimate with at least this force counts towards contact.
        release_force: [N] (< ``contact_force``) an estimate below it, or not located, counts towards release.
        contact_ticks: consecutive counting estimates that declare a contact.
        release_ticks: consecutive counting estimates that release it.
        fade_ticks: estimates over which the point fades in after contact and out after release.
        follow_ticks: a located estimate on the point's link that the standing point still fits
            (``ContactPointSource.observe``'s ``standing_force``) moves it ``1 / follow_ticks`` of
            the way there: the point follows the running mean of the located points (a held
            contact's scatter by 1-2 cm within the noise) rather than each of them.
        reference: the preferred direction of the task z axis (``normal_task_frame``).
        name: the point's name (``"<name>:<link>"``) and the source's.
        observer_gain: ``K_O`` [1/s] of the momentum observer a controller runs for this source.
        torque_noise: ``sigma`` [N m] of the localizer: the standard deviation of the noise on the
            observer's residual (about ``s sqrt(T K_O / 2)`` for white noise ``s`` on the measured
            joint torque at period ``T``).
        collision_urdf: the URDF of the links' collision geometry the localizer samples (default
            the arm's own URDF; for the Panda, example-robot-data's ``panda_collision.urdf``).
        links: the candidate links (default every moving link with collision geometry).
        spacing: the localizer's surface sample spacing [m].
        search_interval: ticks from a full search of the localizer that did not locate the contact
            to the next one (1: every tick). A full search costs 0.4-1.7 ms on a 7-DOF arm (numpy's
            fit: 1-3 ms), about a 1 kHz tick: a contact that stays unlocated (on a link torques
            cannot place it on, or ambiguous) would run one every tick. In between, the sensor
            runs the cheap checks and the warm-started search alone and otherwise holds the last
            full search's estimate. Default 2: one tick in two at most, at no cost to the contact
            scene's detection delays (5 delays them: docs/contact.md).
        evidence_window: how many consecutive full searches that did not locate the contact are
            judged together (:class:`~multipoint_ctrl.kinematics.contact_evidence.SearchEvidence`:
            one point, a force per search, the residual's correlation counted); 1: each alone.
            Default 16 (32 ms at 1 kHz with ``search_interval`` 2): a contact ambiguous in one
            residual is placed once the searches together tell its point from the others.
        search_budget: at most this many surface samples fitted per tick by a full search, which
            then spreads over ``ceil(samples / search_budget)`` ticks (its answer is the residual's
            of the tick it began at; the last estimate is held meanwhile). None (default): the
            whole search in one tick (0.3-1 ms on a 7-DOF arm with the compiled fit). A real-time
            loop beside the law (libfranka's 1 kHz) wants the tick bounded: bench_contact's
            ``budget`` section gives the tick's cost per budget.
    """

    normal_compliance: float = 0.01
    tangent_compliance: float = 0.001
    weight: float = 1.0
    contact_force: float = 5.0
    release_force: float = 2.0
    contact_ticks: int = 3
    release_ticks: int = 20
    fade_ticks: int = 50
    follow_ticks: int = 50
    reference: Sequence[float] = (0.0, 0.0, 1.0)
    name: str = "contact"
    observer_gain: float = 250.0
    torque_noise: float = 0.1
    collision_urdf: str | None = None
    links: tuple[str, ...] | None = None
    spacing: float = 0.01
    search_interval: int = 2
    evidence_window: int = 16
    search_budget: int | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        for attr in (
            "normal_compliance",
            "tangent_compliance",
            "weight",
            "contact_force",
            "release_force",
            "observer_gain",
            "torque_noise",
            "spacing",
        ):
            set_(self, attr, V.positive_scalar(getattr(self, attr), attr))
        if not self.release_force < self.contact_force:
            raise InputError(
                f"release_force: expected a force below contact_force = {self.contact_force:g} N (the "
                f"hysteresis band), got {self.release_force:g} N"
            )
        for attr in (
            "contact_ticks",
            "release_ticks",
            "fade_ticks",
            "follow_ticks",
            "search_interval",
            "evidence_window",
        ):
            set_(self, attr, _count(getattr(self, attr), attr))
        budget = self.search_budget
        if budget is not None:
            if isinstance(budget, bool) or not isinstance(budget, int | np.integer) or int(budget) < 1:
                raise InputError(
                    f"search_budget: expected None or a positive number of samples per tick, got {budget!r}"
                )
            set_(self, "search_budget", int(budget))
        ref = V.vector(self.reference, "reference", 3)
        if not np.linalg.norm(ref) > 0:
            raise InputError("reference: expected a non-zero 3-vector, got [0, 0, 0]")
        set_(self, "reference", tuple(float(x) for x in ref))
        if not isinstance(self.name, str) or not self.name:
            raise InputError(f"name: expected a non-empty string, got {self.name!r}")
        if self.collision_urdf is not None:
            if not isinstance(self.collision_urdf, str | os.PathLike):
                raise InputError(f"collision_urdf: expected None or a path, got {type(self.collision_urdf).__name__}")
            set_(self, "collision_urdf", os.fspath(self.collision_urdf))
        if self.links is not None:
            if isinstance(self.links, str) or not all(isinstance(x, str) for x in self.links) or not self.links:
                raise InputError(f"links: expected None or a non-empty sequence of link names, got {self.links!r}")
            set_(self, "links", tuple(self.links))

    def bind(self, robot: RobotModel) -> ContactPointSource:
        """The source on ``robot`` (``MultiPointCompliance`` calls this)."""
        return ContactPointSource(self, robot)


@dataclass(frozen=True, eq=False)
class ContactPointRows:
    """The contact point at one configuration (a :class:`~multipoint_ctrl.core.blend.FadingRows`).

    Attributes:
        name: ``"<source name>:<link>"``.
        alpha: fade factor in (0, 1].
        frame: the link.
        p_LP: the point on the link's frame [m].
        p_WP: the point in the world at this ``q`` [m].
        R_WT: the task frame (y along the outward normal) at this ``q``.
        jacobian: its 3 rows of ``J`` (3 x m), task frame.
        compliance: its block of ``C*`` (3 x 3) [m/N].
        weight: its diagonal of ``W`` (3,).
    """

    name: str
    alpha: float
    frame: str
    p_LP: np.ndarray
    p_WP: np.ndarray
    R_WT: np.ndarray
    jacobian: np.ndarray = field(repr=False)
    compliance: np.ndarray = field(repr=False)
    weight: np.ndarray = field(repr=False)


class ContactPointSource(BoundPointSource):
    """A :class:`ContactPoints` bound to an arm: its contact state, fed by :meth:`observe`.

    Attributes:
        spec: the :class:`ContactPoints`.
        state: one of :data:`CONTACT_STATES`.
        alpha: the point's fade factor, 0 where there is no point.
        frame, p_LP, normal_L: where the point is: its link, its offset [m] and outward normal in
            the link's frame (None where there is none).
    """

    def __init__(self, spec: ContactPoints, robot: RobotModel) -> None:
        if not isinstance(spec, ContactPoints):
            raise InputError(f"spec: expected ContactPoints, got {type(spec).__name__}")
        if not isinstance(robot, RobotModel):
            raise InputError(f"robot: expected a RobotModel, got {type(robot).__name__}")
        self.spec = spec
        self.name = spec.name
        self.robot = robot.copy()  # its own forward kinematics
        self._reference = np.asarray(spec.reference, dtype=float) / np.linalg.norm(spec.reference)
        self._compliance = np.diag([spec.tangent_compliance, spec.normal_compliance, spec.tangent_compliance])
        self._weight = np.full(3, spec.weight)
        self.reset()

    def reset(self) -> None:
        """Forget the contact: state "free", no point."""
        self.state = "free"
        self.alpha = 0.0
        self.frame: str | None = None
        self.p_LP: np.ndarray | None = None
        self.normal_L: np.ndarray | None = None
        self._fid = -1
        self._run = 0  # consecutive estimates counting towards the next transition
        self._other = 0  # consecutive pressing estimates on another link than the point's

    def observe(self, estimate: ContactEstimate, standing_force: float | None = None) -> None:
        """Take one tick's estimate: the hysteresis, the fade, and the point's place.

        Args:
            estimate: the tick's estimate.
            standing_force: the force [N] with which a pushing force at the point standing now
                fits the torques as well as ``estimate``'s best point does; None where it does not
                (or nobody checked). A point that still fits is not moved to a located estimate's
                point on its link but ``1 / follow_ticks`` of the way there: the located points of
                a held contact scatter over the well-fitting set (a centimetre or two) from tick to
                tick, and a point that jumped to each would change the gains, and the arm's
                equilibrium, with each. Where ``estimate`` does not locate the contact
                ("ambiguous", "unobservable") a point that still fits is not released either: the
                torques no longer single it out, but they do not rule it out, and a point released
                while its contact is still pressed fades the compliance out under load. Its force
                below ``release_force`` then counts towards release, as a located estimate's does.

        Raises:
            InputError: ``estimate`` is not a ContactEstimate, or names a link the robot lacks;
                ``standing_force`` not None or a finite non-negative number.
        """
        if not isinstance(estimate, ContactEstimate):
            raise InputError(f"estimate: expected a ContactEstimate, got {type(estimate).__name__}")
        if standing_force is not None and not (
            isinstance(standing_force, int | float | np.floating)
            and math.isfinite(standing_force)
            and standing_force >= 0.0
        ):
            raise InputError(f"standing_force: expected None or a finite force >= 0 [N], got {standing_force!r}")
        spec = self.spec
        force = math.inf if estimate.force_W is None else float(np.linalg.norm(estimate.force_W))
        pressing = estimate.located and force >= spec.contact_force
        if estimate.located or standing_force is None:
            weak = not estimate.located or force < spec.release_force
        else:
            weak = float(standing_force) < spec.release_force
        step = 1.0 / spec.fade_ticks
        if self.state == "contact":
            self._run = self._run + 1 if weak else 0
            self._other = self._other + 1 if pressing and estimate.frame != self.frame else 0
            if self._run >= spec.release_ticks:
                self.state, self._run = "releasing", 0
            elif estimate.located and not weak and (estimate.frame == self.frame or self._other >= spec.contact_ticks):
                # follow the contact on its link where the point standing no longer fits, or to another after a while
                if estimate.frame != self.frame or standing_force is None:
                    self._place(estimate)
                else:  # it still fits: it drifts towards the located points, their running mean
                    self._drift(estimate)
                self._other = 0
            if self.state == "contact":
                self.alpha = min(1.0, self.alpha + step)
        elif self.state == "releasing":
            self.alpha = max(0.0, self.alpha - step)
            if self.alpha <= 0.0:
                self.reset()
            elif pressing:  # pressed again while fading out
                self._run += 1
                if self._run >= spec.contact_ticks:
                    self.state, self._run = "contact", 0
                    self._place(estimate)
            else:
                self._run = 0
        else:
            self._run = self._run + 1 if pressing else 0
            if self._run >= spec.contact_ticks:
                self.state, self._run = "contact", 0
                self._place(estimate)
                self.alpha = step

    def _place(self, estimate: ContactEstimate) -> None:
        assert estimate.frame is not None and estimate.p_LP is not None and estimate.normal_L is not None
        self._fid = self.robot.frame_id(estimate.frame, "estimate.frame")
        self.frame = estimate.frame
        self.p_LP = np.array(estimate.p_LP, dtype=float)
        self.normal_L = np.asarray(estimate.normal_L, dtype=float) / np.linalg.norm(estimate.normal_L)

    def _drift(self, estimate: ContactEstimate) -> None:
        """The point a ``1 / follow_ticks`` share of the way to ``estimate``'s (on the same link)."""
        assert self.p_LP is not None and self.normal_L is not None
        assert estimate.p_LP is not None and estimate.normal_L is not None
        k = 1.0 / self.spec.follow_ticks
        self.p_LP = self.p_LP + k * (np.asarray(estimate.p_LP, dtype=float) - self.p_LP)
        n = self.normal_L + k * (np.asarray(estimate.normal_L, dtype=float) - self.normal_L)
        self.normal_L = n / np.linalg.norm(n)

    def active_points(self, q: np.ndarray) -> list[ContactPointRows]:
        """The contact point at ``q`` (validated) while ``alpha > 0``; none otherwise."""
        if self.alpha <= 0.0 or self.p_LP is None or self.normal_L is None or self.frame is None:
            return []
        robot = self.robot
        robot.update(q)
        R_WL, p_WL = robot.frame_pose(self._fid)
        p_WP = p_WL + R_WL @ self.p_LP
        R_WT = normal_task_frame(R_WL @ self.normal_L, self._reference)
        rows = R_WT.T @ robot.point_jacobian(self._fid, p_WP)[:3]
        name = f"{self.name}:{self.frame}"
        return [
            ContactPointRows(
                name, self.alpha, self.frame, self.p_LP.copy(), p_WP, R_WT, rows, self._compliance, self._weight
            )
        ]

    def __repr__(self) -> str:
        where = "" if self.p_LP is None else f", frame={self.frame!r}, p_LP={np.round(self.p_LP, 4).tolist()}"
        return f"ContactPointSource({self.name!r}, state={self.state!r}, alpha={self.alpha:.3g}{where})"

"""ContactSensor: the momentum observer and the contact localizer of one control tick, feeding ContactPoints.

A controller whose :class:`~multipoint_ctrl.kinematics.multipoint.MultiPointCompliance` holds a
:class:`~multipoint_ctrl.kinematics.contact_points.ContactPoints` source makes one
:class:`ContactSensor` per such source (:func:`contact_sensors`) and calls :meth:`ContactSensor.tick`
once per control tick, before the law, with the measured ``q``, ``v`` and the joint torque that acted
over the tick that ends (the measured joint torque, or the command held over it). The sensor

1. updates the :class:`~multipoint_ctrl.kinematics.momentum_observer.MomentumObserver` (its
   residual ``r`` estimates the external joint torque),
2. locates the contact from ``(q, r)`` with the
   :class:`~multipoint_ctrl.kinematics.contact_localizer.ContactLocalizer`, warm-started at the last
   located estimate; a full search that does not locate it is followed by
   ``search_interval - 1`` ticks without one (the cheap checks and the warm-started search alone,
   :meth:`~multipoint_ctrl.kinematics.contact_localizer.ContactLocalizer.track`; else its estimate
   held), so that a contact that stays unlocated costs a full search every few ticks, not every tick;
   consecutive full searches that do not locate it are judged together (``evidence_window`` of them,
   :class:`~multipoint_ctrl.kinematics.contact_evidence.SearchEvidence`; meanwhile the full search
   runs every ``search_interval`` ticks and its answer is held in between) until the warm-started
   search places the contact from one residual, or the contact is gone or inconsistent,
3. hands the estimate to the source (:meth:`~multipoint_ctrl.kinematics.contact_points.ContactPointSource.observe`),
   whose hysteresis and fade decide whether a compliance point stands at the contact; while a
   point stands, with whether it still fits the torques as well as the estimate's best
   (:meth:`~multipoint_ctrl.kinematics.contact_localizer.ContactLocalizer.standing_force`, on a
   located estimate on its link, or an "ambiguous" or "unobservable" one): a point that still
   fits drifts towards the located points rather than jumping to each, and is not released.

The law then solves its gains at the measured ``q`` with that point among the others; an energy
tank pays for every change the point makes to them (the controllers refuse a contact source
without one). The localizer is built once per arm and setting and shared (:func:`shared_localizer`):
its surface samples cost some 0.2 s to make.

State: the observer's integral and the source's contact state live in these Python objects, not in
a framework's context: one sensor serves one loop.
"""

from __future__ import annotations

from collections import Counter
from typing import Any

import numpy as np

from ..core import validate as V
from ..errors import InputError
from .contact_estimate import ContactEstimate, ContactStatus
from .contact_evidence import evidence_for
from .contact_localizer import ContactLocalizer, PendingSearch
from .contact_points import ContactPoints, ContactPointSource
from .momentum_observer import MomentumObserver
from .robot_model import RobotModel

__all__ = ["ContactSensor", "contact_sensors", "shared_localizer", "require_tank"]

_LOCALIZERS: dict[tuple[Any, ...], ContactLocalizer] = {}
#: Statuses after which the searches' pool is emptied (the contact gone, or not one point force).
_UNPOOLED = frozenset({ContactStatus.NO_CONTACT, ContactStatus.FAULT, ContactStatus.INCONSISTENT})
#: Statuses that do not locate the contact but leave the point standing where it still fits the torques.
_HOLDABLE = frozenset({ContactStatus.AMBIGUOUS, ContactStatus.UNOBSERVABLE})
#: One residual's answers that end a full search spread over ticks (the contact found, or gone, or a bad reading).
_SETTLED = frozenset({ContactStatus.LOCATED, ContactStatus.NO_CONTACT, ContactStatus.FAULT})


def shared_localizer(robot: RobotModel, spec: ContactPoints) -> ContactLocalizer:
    """The localizer of ``spec``'s sensing fields on ``robot``, built once per arm and setting."""
    key = (
        str(robot.urdf_path),
        tuple(robot.model.names),
        spec.collision_urdf,
        spec.links,
        spec.spacing,
        spec.torque_noise,
    )
    loc = _LOCALIZERS.get(key)
    if loc is None:
        loc = ContactLocalizer(
            robot,
            spec.links,
            collision_urdf=spec.collision_urdf,
            spacing=spec.spacing,
            torque_noise=spec.torque_noise,
        )
        if len(_LOCALIZERS) >= 8:
            _LOCALIZERS.clear()
        _LOCALIZERS[key] = loc
    return loc


class ContactSensor:
    """Observer + localizer + hysteresis for one :class:`ContactPointSource`, one control tick at a time.

    Args:
        source: the bound contact source (one of ``MultiPointCompliance.point_sources``).
        period: the control period ``T`` [s] (the observer's sampling period).
        localizer: a localizer to use (default :func:`shared_localizer` of the source's spec).

    Attributes:
        source: the source.
        observer: its :class:`MomentumObserver` (gain ``source.spec.observer_gain``).
        localizer: its :class:`ContactLocalizer`.
        estimate: the last tick's :class:`ContactEstimate` (status "no_contact" before the first).
        statuses: how many ticks gave each status.
    """

    def __init__(self, source: ContactPointSource, period: float, localizer: ContactLocalizer | None = None) -> None:
        if not isinstance(source, ContactPointSource):
            raise InputError(f"source: expected a ContactPointSource, got {type(source).__name__}")
        self.source = source
        self.period = V.positive_scalar(period, "period")
        spec = source.spec
        self.observer = MomentumObserver(source.robot, spec.observer_gain, period=self.period)
        if localizer is None:
            localizer = shared_localizer(source.robot, spec)
        elif not isinstance(localizer, ContactLocalizer):
            raise InputError(f"localizer: expected a ContactLocalizer or None, got {type(localizer).__name__}")
        self.localizer = localizer
        # searches a full search's ticks plus the wait apart: the residual's correlation between them
        lag = localizer.search_calls(spec.search_budget) + spec.search_interval - 1
        self.evidence = evidence_for(spec.observer_gain, self.period, lag, spec.evidence_window)
        self.reset()

    def reset(self) -> None:
        """Forget everything: the observer's readings, the contact, the counts."""
        self.observer.reset()
        self.source.reset()
        self.estimate = ContactEstimate(ContactStatus.NO_CONTACT, message="no reading yet")
        self._near: ContactEstimate | None = None
        self._wait = 0  # ticks before the next full search may run
        self._held = self.estimate  # the last full search's estimate where it did not locate
        self._pending: PendingSearch | None = None  # a full search spread over ticks (search_budget)
        if self.evidence is not None:
            self.evidence.reset()
        self.statuses: Counter[str] = Counter()

    def _searched(self, est: ContactEstimate) -> ContactEstimate:
        """``est``, a full search's answer: where it did not locate (or was pooled), the next waits its interval."""
        self._pending = None
        if not est.located or self._pooling():
            self._wait, self._held = self.source.spec.search_interval - 1, est
        return est

    def _pooling(self) -> bool:
        """Whether the last full searches are being judged together (more than one pooled)."""
        return self.evidence is not None and self.evidence.count > 1

    @property
    def residual(self) -> np.ndarray:
        """The observer's estimate of the external joint torque [N m] (a copy)."""
        return self.observer.residual

    def tick(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> ContactEstimate:
        """One tick: observe, locate, hand the estimate to the source; the estimate.

        Args:
            q: measured joint angles [rad] (nv).
            v: measured joint velocities [rad/s] (nv).
            tau: the joint torque that acted over the tick that ends now [N m] (nv): the measured
                joint torque, or the command held over it, gravity included where the arm's
                motors supplied it.

        A non-finite reading gives a "fault" estimate (the source counts it towards release); it
        never raises for one.
        """
        r = self.observer.update(q, v, tau)
        loc = self.localizer
        spec = self.source.spec
        if self.observer.fault is not None and not self.observer.started:
            est = ContactEstimate(ContactStatus.FAULT, message=self.observer.fault)
            self._pending = None
        elif self._pending is not None:  # a full search spread over ticks: this tick's share of it
            cheap = loc.track(q, r, near=None if self._pooling() else self._near)
            if cheap is not None and cheap.status in _SETTLED:  # found by one residual, or gone: drop the search
                est, self._pending = cheap, None
                if cheap.located and self.evidence is not None:
                    self.evidence.reset()
            else:
                decided = loc.advance(self._pending, spec.search_budget, self.evidence)
                est = self.estimate if decided is None else self._searched(decided)
        elif self._wait > 0:  # no full search yet: the cheap path, else the last full search's answer
            self._wait -= 1
            cheap = loc.track(q, r, near=self._near)
            if cheap is not None and (cheap.located or cheap.status is ContactStatus.NO_CONTACT):
                est, self._wait = cheap, 0  # found by one residual, or gone: the next full search may run at once
                if self.evidence is not None:
                    self.evidence.reset()
            else:  # (one residual's "ambiguous" does not undo what the pooled searches decided)
                est = self._held if cheap is None or self._pooling() else cheap
        else:
            # while searches are pooled, the full search judges (the warm-started one sees one residual);
            # where the warm start finds its neighbourhood "ambiguous", so does it: one residual cannot
            # decide there, the searches judged together may
            near = None if self._pooling() else self._near
            if spec.search_budget is None:
                full = loc.searches["full"]
                est = loc.locate(q, r, near=near, evidence=self.evidence)
                if loc.searches["full"] == full and near is not None and est.status is ContactStatus.AMBIGUOUS:
                    est = loc.locate(q, r, evidence=self.evidence)
                if loc.searches["full"] > full:
                    est = self._searched(est)
            else:
                start = loc.begin_search(q, r, near=near)
                if near is not None and isinstance(start, ContactEstimate) and start.status is ContactStatus.AMBIGUOUS:
                    start = loc.begin_search(q, r)
                if isinstance(start, ContactEstimate):
                    est = start
                else:
                    decided = loc.advance(start, spec.search_budget, self.evidence)
                    if decided is None:
                        self._pending, est = start, self.estimate
                    else:
                        est = self._searched(decided)
        if est.located:
            self._near = est
        elif est.status is ContactStatus.NO_CONTACT:
            self._near = None
        if self.evidence is not None and est.status in _UNPOOLED:
            self.evidence.reset()  # gone, or not one point force: later searches start afresh
        self.estimate = est
        self.statuses[est.status.value] += 1
        src = self.source
        standing = None
        if src.state == "contact" and src.frame is not None and (est.status in _HOLDABLE or est.frame == src.frame):
            assert src.p_LP is not None and src.normal_L is not None
            standing = loc.standing_force(q, r, est, src.frame, src.p_LP, src.normal_L)
        src.observe(est, standing)
        return est

    def __repr__(self) -> str:
        return f"ContactSensor({self.source!r}, {self.observer!r})"


def contact_sensors(mp: Any, period: float | None) -> list[ContactSensor]:
    """A sensor for each :class:`ContactPointSource` of ``mp`` (a MultiPointCompliance); none without.

    Raises:
        InputError: ``mp`` has a contact source and ``period`` is None (the observer needs a sampled loop).
    """
    sources = [s for s in getattr(mp, "point_sources", ()) if isinstance(s, ContactPointSource)]
    if not sources:
        return []
    if period is None:
        raise InputError(
            "period: expected a control period [s] with ContactPoints among the points (the momentum "
            "observer runs once per tick of a sampled loop), got None"
        )
    return [ContactSensor(s, period) for s in sources]


def require_tank(config: Any) -> None:
    """Check that a controller with contact points pays their gain changes from an energy tank.

    Raises:
        InputError: ``config.gains`` is not "measured" (the point is placed at the measured
            configuration) or ``config.energy_tank`` is None.
    """
    if config.gains != "measured":
        raise InputError(
            "gains: expected 'measured' with ContactPoints among the points (the located point's gains are "
            f"solved at the measured configuration, paid by the energy tank), got {config.gains!r}"
        )
    if config.energy_tank is None:
        raise InputError(
            "energy_tank: expected an energy tank with ContactPoints among the points (the point's gains "
            "change only through the tank, so the loop stays passive as it appears, moves and goes), got None"
        )

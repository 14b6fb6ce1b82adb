"""ContactLocalizer: where on the links' surface one contact force acts, from the external joint torque.

A single contact force ``f`` [N] at a point ``P`` of a link gives the external joint torque
``tau_ext = J_P(q)^T f`` (``J_P``: the 3 x n translational Jacobian of P, zero for the joints after
the link). Given ``tau_ext`` (e.g. the :class:`~multipoint_ctrl.kinematics.momentum_observer.
MomentumObserver`'s residual) the localizer searches the surface samples of the links'
collision geometry (:mod:`~multipoint_ctrl.kinematics.link_surface`): for each sample P it solves
the weighted least-squares problem

    min_f  chi2(P, f) = (tau_ext - J_P^T f)^T W (tau_ext - J_P^T f),   W = diag(1 / sigma^2)

(sigma: the torque noise), keeps ``f`` in the friction cone around the inward normal (a contact
pushes, it does not pull: an ``f`` outside is projected onto the cone), and keeps the sample of
least ``chi2``. Written in the frame of the link's parent joint, where the samples are fixed, the
fit is 3 x 3 normal equations per sample whose coefficients a call forms once per joint
(:mod:`~multipoint_ctrl.kinematics.point_force_fit`).

What torques can tell: a force at a surface point has 5 unknowns (3 of force, 2 on the surface).
A link with fewer than 5 independent joints before it (rank of its Jacobian) leaves a family of
points that fit exactly: the estimate says "unobservable" and gives no point. With 5, the fit has
isolated solutions, possibly several; with 6 or more, the force's line of action is fixed and the
cone picks where it enters the surface. A normal force on a round link centred on a joint's axis
passes through that axis and gives that joint no torque, so it fits the link before as well.
Wherever points farther apart than ``tolerance`` fit as well (within the noise and the sample
grid's error), the estimate says "ambiguous" and gives no point either. Where the grid's error
outweighs the noise (a large force: half a spacing of lever arm is worth ``|f| h / 2`` of torque,
at an impact's 800 N 40 times the noise), the full search refines the best samples on their
tangent plane before it judges (``ContactLocalizer._refined``). Given a pool of earlier full
searches of the same contact (:class:`~multipoint_ctrl.kinematics.contact_evidence.SearchEvidence`),
the full search judges their fits together: one point, a force per search.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
import pinocchio as pin
from scipy.spatial import cKDTree
from scipy.stats import chi2 as chi2_dist

from ..core import validate as V
from ..errors import InputError, ShapeError
from .contact_estimate import ContactEstimate, ContactStatus
from .contact_evidence import SearchEvidence
from .link_surface import LinkSurfaces, sample_link_surfaces
from .point_force_fit import PointForceFit, monomials
from .robot_model import RobotModel

__all__ = ["ContactLocalizer", "ContactEstimate", "ContactStatus", "PendingSearch", "FALSE_ALARM"]

_F64 = np.dtype(np.float64)

#: Probability that noise alone trips detection (or the inconsistency test) in one call.
FALSE_ALARM = 1e-6
#: The warm-started search's coarse ring keeps one sample per cube of twice the spacing; a dropped
#: sample lies within about this many spacings of a kept one, added to the kept one's distance.
SLACK = 0.5
#: [m] the warm-started search keeps its neighbourhood while the point stays this close to its
#: centre; with ``tolerance`` 5 cm, a ``track_radius`` of at least (0.05 + STICKY) / 0.8 keeps a
#: located contact's well-fitting points off the neighbourhood's edge.
STICKY = 0.015
#: Where the sample grid's error outweighs the noise (a large force, an impact's), the best samples
#: are refined on a REFINE x REFINE grid of their tangent plane, one spacing wide: the grid's error
#: there is ``(REFINE - 1)^2`` times smaller.
REFINE = 5
#: How many of the best samples are refined first, for a bound on the refined best.
REFINE_BATCH = 32


@dataclass(eq=False)
class PendingSearch:
    """A full search begun at one ``q`` and ``tau_ext`` (:meth:`ContactLocalizer.begin_search`), its fits so far."""

    owner: ContactLocalizer
    q: np.ndarray  #: the configuration vector (Pinocchio's) the search's Jacobians are at
    ta: np.ndarray
    tau_s: np.ndarray
    tau_w: float
    terms: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]]
    chi: np.ndarray
    f: np.ndarray
    after_chi: dict[int, float] = field(default_factory=dict)
    next: int = 0  #: the next item of the localizer's work list
    offset: int = 0  #: the samples of that item already fitted
    done: bool = False


class ContactLocalizer:
    """Locate one contact on the links from ``(q, tau_ext)``: a least-squares search on surface samples.

    Args:
        robot: the arm (its Pinocchio model is copied; the localizer has its own data).
        links: the candidate links (body frame names); default every moving link with collision geometry.
        collision_urdf: the URDF of the collision geometry (default ``robot.urdf_path``; for the
            Panda, example-robot-data's ``panda_collision.urdf``, what Drake's contact sees).
        spacing: surface sample spacing [m] (see :func:`~multipoint_ctrl.kinematics.link_surface.
            sample_link_surfaces`); the localisation error has a floor of about half of it.
        torque_noise: ``sigma`` [N m], scalar or per joint: the standard deviation of the noise on
            ``tau_ext``. It weighs the fit and sets the detection, ambiguity and consistency tests.
        friction: ``mu``: the force lies in the cone ``|f_t| <= mu f_n`` around the inward normal.
        tolerance: the largest spread [m] of well-fitting points still called "located".
        margin: the noise's share of how much larger (in chi2) than the best a point's fit may be
            and still fit as well (default 9.21: chi-square with 2 degrees of freedom, the surface's
            two, at 99 %); the sample grid's error adds to it (``_band``).
        track_radius: the neighbourhood [m] a warm-started :meth:`locate` searches around ``near``.

    Cost: the full search is two small products and some 40 array operations over every sample
    (Panda, 1 cm: 15 758 samples), about 1 ms, with the refinement at an impact's force 2-6 ms;
    the warm-started search is the same over the ~100-200 samples of the neighbourhood, where the
    40 calls' overhead (~1 us each) is most of its ~70 us.
    """

    def __init__(
        self,
        robot: RobotModel,
        links: Sequence[str] | None = None,
        *,
        collision_urdf: str | os.PathLike[str] | None = None,
        spacing: float = 0.01,
        torque_noise: npt.ArrayLike = 0.2,
        friction: float = 1.0,
        tolerance: float = 0.05,
        margin: float = 9.21,
        track_radius: float = 0.085,
    ) -> None:
        if not isinstance(robot, RobotModel):
            raise InputError(f"robot: expected a RobotModel, got {type(robot).__name__}")
        self.robot = robot
        self._model = pin.Model(robot.model)
        self._data = self._model.createData()
        n = robot.nv
        sigma = V.as_float_array(torque_noise, "torque_noise")
        sigma = np.full(n, float(sigma)) if sigma.ndim == 0 else sigma
        if sigma.shape != (n,):
            raise ShapeError("torque_noise", f"() or ({n},)", sigma.shape)
        if not (np.all(np.isfinite(sigma)) and np.all(sigma > 0)):
            raise InputError(f"torque_noise: expected positive finite values [N m], got {sigma.tolist()}")
        self.torque_noise = sigma
        self._sqrt_w = 1.0 / sigma
        self.friction = V.positive_scalar(friction, "friction")
        self.tolerance = V.positive_scalar(tolerance, "tolerance")
        self.margin = V.positive_scalar(margin, "margin")
        self.track_radius = V.positive_scalar(track_radius, "track_radius")
        surfaces = sample_link_surfaces(robot, collision_urdf=collision_urdf, links=links, spacing=spacing)
        if surfaces.size == 0:
            raise InputError("links: expected links with collision geometry, got none")
        self.surfaces: LinkSurfaces = surfaces
        self.links = surfaces.links
        # samples grouped by parent joint (contiguous ranges), in the surfaces' order within a joint
        joint_of = np.array(surfaces.link_joint)[surfaces.link_of]
        order = np.argsort(joint_of, kind="stable")
        #: The samples in the localizer's order (``ContactEstimate.sample`` indexes these), joint frames [m].
        self.points_J = surfaces.points_J[order]
        self.normals_J = surfaces.normals_J[order]
        self.link_of = surfaces.link_of[order]
        self._joint_of = joint_of[order]
        for arr in (self.points_J, self.normals_J, self.link_of):
            arr.setflags(write=False)
        # each sample in its link's frame (a compliance point's offset on that frame)
        X_JL = [self._model.frames[f].placement.inverse().homogeneous for f in surfaces.link_frame]
        self._points_L = np.array(
            [X_JL[li][:3, :3] @ p + X_JL[li][:3, 3] for p, li in zip(self.points_J, self.link_of, strict=True)]
        )
        self._normals_L = np.array([X_JL[li][:3, :3] @ n for n, li in zip(self.normals_J, self.link_of, strict=True)])
        self._joints = sorted({int(j) for j in surfaces.link_joint})
        bounds = np.searchsorted(self._joint_of, [*self._joints, self._joints[-1] + 1])
        self._ranges = {j: (int(bounds[k]), int(bounds[k + 1])) for k, j in enumerate(self._joints)}
        self._w = self._sqrt_w**2
        self._pf = PointForceFit(self.points_J, self.normals_J, self._w, self.friction)
        self._mT, self._monoT, self._nT = self._pf.mT, self._pf.monoT, self._pf.nT
        self._grid_term = (surfaces.spacing / 2.0) ** 2 * float(np.max(self._sqrt_w) ** 2)
        self._detect = float(chi2_dist.isf(FALSE_ALARM, n))
        # the residual of a point force at a given point has n - 3 degrees of freedom (fewer at the best)
        self._consistent = float(chi2_dist.isf(FALSE_ALARM, max(n - 3, 1)))
        # neighbourhoods per joint: the links on one joint (link 7, the hand, the fingers) are one body
        self._members = {j: np.arange(*self._ranges[j]) for j in self._joints}
        self._trees = {j: cKDTree(self.points_J[slice(*self._ranges[j])]) for j in self._joints}
        self._near_cache: dict[int, tuple[np.ndarray, ...]] = {}
        self._rank = self._generic_ranks()
        #: How many calls of :meth:`locate` ran the full search and how many the warm-started one alone.
        self.searches = {"full": 0, "tracked": 0}
        # joints with at most 2 joints up to them: G is singular there; chi is the torque of the joints after
        self._after: dict[int, np.ndarray] = {}
        pin.computeJointJacobians(self._model, self._data, self.robot.configuration(self.robot.neutral()))
        for j in self._joints:
            upstream = np.any(pin.getJointJacobian(self._model, self._data, j, pin.LOCAL) != 0.0, axis=0)
            if upstream.sum() <= 2:
                self._after[j] = np.flatnonzero(~upstream)
        self._observable = np.array([self._rank[int(j)] >= 5 for j in self._joint_of], dtype=bool)
        self._q_last = self.robot.configuration(self.robot.neutral())  # the configuration of the last call
        self._jac_q: np.ndarray | None = None  # the configuration the data's Jacobians are at (None: unknown)
        self._jac_version = 0  # counts the Jacobians' computations (the joint terms' cache key)
        self._terms_key: tuple[Any, ...] | None = None
        self._terms: tuple[np.ndarray, np.ndarray, np.ndarray] = (np.zeros(0), np.zeros(0), np.zeros(0))
        #: The full search's fits as (joint, first sample, end) runs, in order (``advance`` goes through them).
        self._work: list[tuple[int, int, int]] = [(j, *self._ranges[j]) for j in self._joints if j not in self._after]
        # per-sample lookups of the per-tick path as Python objects (a numpy scalar's arithmetic is slow)
        self._joint_list: list[int] = self._joint_of.tolist()
        self._link_list: list[int] = self.link_of.tolist()
        self._points_list: list[list[float]] = self.points_J.tolist()
        self._shape = (n,)
        # each sample's tangent plane (t1, t2) in its joint's frame, and each link's placement on its joint
        a = np.eye(3)[np.argmin(np.abs(self.normals_J), axis=1)]
        t1 = np.cross(self.normals_J, a)
        t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
        self._tangents = np.stack([t1, np.cross(self.normals_J, t1)], axis=1)  # (N, 2, 3)
        self._X_LJ = [(X[:3, :3], X[:3, 3]) for X in X_JL]
        k = np.linspace(-0.5, 0.5, REFINE) * surfaces.spacing
        self._offsets = np.array([(u, v) for u in k for v in k])  # (REFINE^2, 2) [m]
        self._refine_ratio = 1.0 / (REFINE - 1) ** 2

    def _jacobians(self, q_conf: np.ndarray) -> None:
        """The joints' Jacobians and placements at configuration vector ``q_conf``, unless the data has them."""
        if self._jac_q is None or not np.array_equal(self._jac_q, q_conf):
            pin.computeJointJacobians(self._model, self._data, q_conf)
            self._jac_q = q_conf.copy()
            self._jac_version += 1

    def _generic_ranks(self, trials: int = 5) -> dict[int, int]:
        """Rank of each candidate joint's 6 x n Jacobian: the largest over seeded random configurations."""
        rng = np.random.default_rng(0)
        lo, hi = self.robot.q_lower, self.robot.q_upper
        lo, hi = np.where(np.isfinite(lo), lo, -np.pi), np.where(np.isfinite(hi), hi, np.pi)
        ranks = dict.fromkeys(self._joints, 0)
        for _ in range(trials):
            pin.computeJointJacobians(self._model, self._data, self.robot.configuration(rng.uniform(lo, hi)))
            for j in self._joints:
                J = pin.getJointJacobian(self._model, self._data, j, pin.LOCAL)
                ranks[j] = max(ranks[j], int(np.linalg.matrix_rank(J, tol=1e-9)))
        return ranks

    @property
    def size(self) -> int:
        """Number of surface samples."""
        return int(self.points_J.shape[0])

    def world_points(self, q: npt.ArrayLike) -> np.ndarray:
        """Every sample's position in the world at ``q`` [m] (N x 3, the order of ``points_J``)."""
        qa = self.robot.check_q(q)
        pin.forwardKinematics(self._model, self._data, self.robot.configuration(qa))
        self._jac_q = None  # the placements moved, the Jacobians did not
        return self._world(np.arange(self.size))

    def observable(self, link: str) -> bool:
        """Whether a contact on ``link`` can be located at all: 5 or more independent joints before it."""
        li = self.links.index(link) if link in self.links else -1
        if li < 0:
            raise InputError(f"link: expected one of the candidate links {list(self.links)}, got {link!r}")
        return self._rank[self.surfaces.link_joint[li]] >= 5

    # ------------------------------------------------------------------ the search
    def _joint_terms(self, joint: int, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One joint's ``LOCAL`` Jacobian at the data's q and the fit's coefficients for ``tau``.

        The last call's are kept: a tick's warm-started search and its check of the point standing
        (:meth:`standing_force`) ask for the same joint and residual.
        """
        key = (joint, self._jac_version, tau.tobytes())
        if self._terms_key == key:
            return self._terms
        J = pin.getJointJacobian(self._model, self._data, joint, pin.LOCAL)
        coef, h = self._pf.coefficients(J, tau)
        self._terms_key, self._terms = key, (J, coef, h)
        return J, coef, h

    def _grid_scale(self, f: np.ndarray) -> float:
        """How much the sample grid widens chi2's noise: ``1 + (|f| h / 2)^2 max(1 / sigma^2)``.

        The true point lies up to about half a spacing ``h`` from a sample; there, the force's lever
        arm is off by that much and each joint's torque by up to ``|f| h / 2``: a model error that
        adds to the noise.
        """
        return 1.0 + float(f @ f) * self._grid_term

    def _band(self, scale: float) -> float:
        """How much larger than the best a sample's chi2 may be and still fit as well: ``(sqrt(m) + sqrt(g))^2``.

        ``m``: :attr:`margin`, the noise's share; ``g = scale - 1``: the most the sample grid adds to
        chi2 at the sample nearest the true point (:meth:`_grid_scale`). That sample's chi2 is
        ``|n + d|^2`` for noise ``n`` and a grid error ``|d|^2 <= g``: against the best's, at most
        ``m`` from the noise, ``g`` from the grid error and ``2 sqrt(m g)`` from the two together (the
        noise along ``d``, within ``sqrt(m)`` standard deviations). The grid error is a bounded
        offset, not noise: scaling the noise's margin by ``scale`` would count it ``m`` times, and
        at the forces of an impact (``g`` ~ 50) would call points fitting 5 times worse "as well".
        """
        g = max(scale - 1.0, 0.0)
        return (math.sqrt(self.margin) + math.sqrt(g)) ** 2

    def locate(
        self,
        q: npt.ArrayLike,
        tau_ext: npt.ArrayLike,
        near: ContactEstimate | None = None,
        evidence: SearchEvidence | None = None,
    ) -> ContactEstimate:
        """The contact at configuration ``q`` [rad] that explains ``tau_ext`` [N m].

        Args:
            q: joint angles (``nv``).
            tau_ext: the external joint torque (``nv``), e.g. the momentum observer's residual.
            near: a previous "located" estimate: search only the samples on its joint (its link
                and the links fixed to it) within ``track_radius`` of it (the per-tick path), by the
                same criterion. Where the well-fitting points reach the neighbourhood's edge or no
                point fits consistently, the full search runs; a local answer of "ambiguous" stands
                (keep passing the last located estimate).
            evidence: a pool of earlier full searches of the same contact
                (:class:`~multipoint_ctrl.kinematics.contact_evidence.SearchEvidence`): the full
                search adds its fit to it and judges the pooled one (one point, a force per
                search), except at an impact's force, where the refined search judges alone and
                the pool is emptied. The caller empties it when the contact may have moved.

        Returns:
            A :class:`ContactEstimate`; a non-finite input gives status "fault", never NaN.

        Raises:
            ShapeError: ``q`` or ``tau_ext`` of the wrong shape.
        """
        est, qa, ta, tau_s, tau_w = self._cheap(q, tau_ext, near)
        if est is not None:
            return est
        return self._full(ta, tau_s, tau_w, evidence)

    def track(
        self, q: npt.ArrayLike, tau_ext: npt.ArrayLike, near: ContactEstimate | None = None
    ) -> ContactEstimate | None:
        """:meth:`locate` without the full search: None where only the full search could decide.

        The estimate where ``tau_ext`` is within the noise (or not finite) or where the warm-started
        search around ``near`` decides; None otherwise. A control tick that cannot afford the full
        search (1-3 ms on a 7-DOF arm) on every tick calls this between full searches.

        Raises:
            ShapeError: ``q`` or ``tau_ext`` of the wrong shape.
        """
        return self._cheap(q, tau_ext, near)[0]

    def _cheap(
        self, q: npt.ArrayLike, tau_ext: npt.ArrayLike, near: ContactEstimate | None
    ) -> tuple[ContactEstimate | None, np.ndarray, np.ndarray, np.ndarray, float]:
        """The checks and the warm-started search of :meth:`locate`: ``(estimate or None, q, tau, W^1/2 tau, chi2_0)``.

        Where it gives no estimate, the Jacobians at ``q`` are computed for the full search.
        """
        qa, ta = self._vector(q, "q"), self._vector(tau_ext, "tau_ext")
        if not _finite(qa, ta):
            fault = ContactEstimate(ContactStatus.FAULT, message="q or tau_ext has NaN or infinite entries")
            return fault, qa, ta, ta, 0.0
        tau_s = self._sqrt_w * ta
        tau_w = float(tau_s @ tau_s)
        if tau_w <= self._detect:
            quiet = ContactEstimate(
                ContactStatus.NO_CONTACT,
                chi2=tau_w,
                residual=float(np.sqrt(ta @ ta)),
                message=f"tau_ext within the noise (chi2 {tau_w:.3g} <= {self._detect:.3g})",
            )
            return quiet, qa, ta, tau_s, tau_w
        self._q_last = self.robot.configuration(qa)
        self._jacobians(self._q_last)
        if near is not None and near.located and near.force_W is not None and 0 <= near.sample < self.size:
            est = self._track(near, ta, tau_s, tau_w)
            if est is not None:
                self.searches["tracked"] += 1
                return est, qa, ta, tau_s, tau_w
        return None, qa, ta, tau_s, tau_w

    def standing_force(
        self,
        q: npt.ArrayLike,
        tau_ext: npt.ArrayLike,
        estimate: ContactEstimate,
        frame: str,
        p_LP: npt.ArrayLike,
        normal_L: npt.ArrayLike,
    ) -> float | None:
        """The force [N] of a pushing force at one given point, where it fits as well as ``estimate``'s best; else None.

        The point: ``p_LP`` [m] on link ``frame``, in the link's frame, with outward normal
        ``normal_L`` (a compliance point standing there, e.g.
        :class:`~multipoint_ctrl.kinematics.contact_points.ContactPointSource`'s). Its fit is the
        search's (the force in the friction cone, ``chi2`` weighted by the noise) at that exact
        point, at ``q`` [rad] for ``tau_ext`` [N m]; it fits as well where its ``chi2`` is within
        the band of ``estimate.chi2`` (``estimate``: this residual's, e.g. "ambiguous" or
        "unobservable": the point's fit against the best's, as the search judges its samples).
        None where it does not, where ``estimate`` has no finite fit, where ``q`` or ``tau_ext``
        is not finite, and where ``frame`` is a link torques cannot place a contact on.

        Raises:
            ShapeError: ``q``, ``tau_ext``, ``p_LP`` or ``normal_L`` of the wrong shape.
            InputError: ``frame`` is not among the candidate :attr:`links`.
        """
        qa, ta = self._vector(q, "q"), self._vector(tau_ext, "tau_ext")
        p = V.vector(p_LP, "p_LP", 3)
        n = V.vector(normal_L, "normal_L", 3)
        if frame not in self.links:
            raise InputError(f"frame: expected one of the candidate links {list(self.links)}, got {frame!r}")
        if not math.isfinite(estimate.chi2):
            return None
        li = self.links.index(frame)
        joint = self.surfaces.link_joint[li]
        if self._rank[joint] < 5 or joint in self._after or not np.linalg.norm(n) > 0.0:
            return None
        if not _finite(qa, ta):
            return None
        R_LJ, t_LJ = self._X_LJ[li]  # the link's frame from its joint's: p_L = R_LJ p_J + t_LJ
        p_J = R_LJ.T @ (p - t_LJ)
        n_J = R_LJ.T @ (n / np.linalg.norm(n))
        tau_s = self._sqrt_w * ta
        self._jacobians(self.robot.configuration(qa))
        _, coef, h = self._joint_terms(joint, ta)
        monoT, mT = monomials(p_J[None, :])
        chi, f = self._pf.fit(monoT, mT, np.ascontiguousarray(n_J[:, None]), coef, h, float(tau_s @ tau_s))
        f_s = f[:, 0]
        if float(chi[0]) <= estimate.chi2 + self._band(self._grid_scale(f_s)):
            return float(np.linalg.norm(f_s))
        return None

    def begin_search(
        self, q: npt.ArrayLike, tau_ext: npt.ArrayLike, near: ContactEstimate | None = None
    ) -> ContactEstimate | PendingSearch:
        """:meth:`locate`'s checks and warm-started search; where they cannot decide, a full search to run.

        Returns the estimate where ``tau_ext`` is within the noise (or not finite) or where the
        warm-started search around ``near`` decides; otherwise a :class:`PendingSearch` at this
        ``q`` and ``tau_ext``, which :meth:`advance` runs over one or several calls (a control tick
        that cannot afford the whole search, 0.3-1 ms on a 7-DOF arm, spreads it).

        Raises:
            ShapeError: ``q`` or ``tau_ext`` of the wrong shape.
        """
        est, _, ta, tau_s, tau_w = self._cheap(q, tau_ext, near)
        if est is not None:
            return est
        return self._begin(self._q_last, ta, tau_s, tau_w)

    def advance(
        self, search: PendingSearch, budget: int | None = None, evidence: SearchEvidence | None = None
    ) -> ContactEstimate | None:
        """Fit the next samples of ``search`` (at most ``budget``; None: all); its estimate once all are fitted.

        The estimate is :meth:`locate`'s for the search's ``q`` and ``tau_ext`` (``evidence`` as
        there), whatever the calls in between: they may search at other configurations. None while
        samples are left.

        Raises:
            InputError: ``budget`` not a positive integer; ``search`` finished or not this localizer's.
        """
        if search.owner is not self or search.done:
            raise InputError("search: expected an unfinished search begun by this localizer (begin_search)")
        if budget is not None and (isinstance(budget, bool) or not isinstance(budget, int) or budget < 1):
            raise InputError(f"budget: expected None or a positive number of samples, got {budget!r}")
        if not self._fit(search, self.size if budget is None else budget):
            return None
        # the world quantities at the search's configuration (the calls in between may have moved the data)
        self._jacobians(search.q)
        return self._decide(search, evidence)

    def _full(
        self, ta: np.ndarray, tau_s: np.ndarray, tau_w: float, evidence: SearchEvidence | None = None
    ) -> ContactEstimate:
        """The full search over every sample (the Jacobians at the call's ``q`` computed), pooled with ``evidence``."""
        search = self._begin(self._q_last, ta, tau_s, tau_w)
        self._fit(search, self.size)
        return self._decide(search, evidence)

    def _fit(self, search: PendingSearch, budget: int) -> bool:
        """Fit up to ``budget`` more samples of ``search``; whether all are fitted."""
        left = budget
        while search.next < len(self._work) and left > 0:
            j, a, b = self._work[search.next]
            a += search.offset
            if b - a > left:  # part of this joint's run now, the rest next time
                b = a + left
                search.offset += left
            else:
                search.next, search.offset = search.next + 1, 0
            left -= b - a
            t = search.terms[j]
            c, x = self._pf.fit(self._monoT[:, a:b], self._mT[:, a:b], self._nT[:, a:b], t[1], t[2], search.tau_w)
            search.chi[a:b] = c
            search.f[:, a:b] = x
        search.done = search.next >= len(self._work)
        return search.done

    def _begin(self, q_conf: np.ndarray, ta: np.ndarray, tau_s: np.ndarray, tau_w: float) -> PendingSearch:
        """A full search at the Jacobians computed for ``q_conf`` (a configuration vector): every joint's terms."""
        self.searches["full"] += 1
        search = PendingSearch(
            self,
            q_conf,
            ta,
            tau_s,
            tau_w,
            {j: self._joint_terms(j, ta) for j in self._joints},
            np.empty(self.size),
            np.zeros((3, self.size)),
        )
        # at most 2 joints before: any torque on them fits, the others' is the residual
        for j, after in self._after.items():
            a, b = self._ranges[j]
            search.after_chi[j] = float(tau_s[after] @ tau_s[after])
            search.chi[a:b] = search.after_chi[j]
        return search

    def search_calls(self, budget: int | None) -> int:
        """How many :meth:`advance` calls of at most ``budget`` samples one full search takes."""
        fitted = sum(b - a for _, a, b in self._work)
        return 1 if budget is None else max(1, -(-fitted // int(budget)))

    def _decide(self, search: PendingSearch, evidence: SearchEvidence | None) -> ContactEstimate:
        """The full search's answer from its fits (the Jacobians at its ``q`` computed), pooled with ``evidence``."""
        chi, f, terms, ta, tau_w = search.chi, search.f, search.terms, search.ta, search.tau_w
        best = int(np.argmin(chi))
        f_best = f[:, best]
        scale = self._grid_scale(f_best)
        if scale - 1.0 > self.margin and self._observable[best]:  # the grid's error outweighs the noise's: refine
            if evidence is not None:
                evidence.reset()
            return self._refined(chi, f, terms, ta, tau_w, search.after_chi)
        pooled = 1
        judged, band = chi, self._band(scale)
        if evidence is not None:
            judged, pooled = evidence.add(chi)
            if pooled > 1:  # the point that fits the searches together; this search's force there
                best = int(np.argmin(judged))
                f_best = f[:, best]
                scale = self._grid_scale(f_best)
                band = self._band(scale)  # the grid's error at one search's worth (contact_evidence)
        good = np.flatnonzero(judged <= judged[best] + band)
        spread = self._spread(good, best)
        names = self._names(self.link_of[good])
        hidden = good[~self._observable[good]]  # well-fitting samples on links torques cannot place a contact on
        unobservable = int(hidden[np.argmin(judged[hidden])]) if hidden.size else None
        J = terms[int(self._joint_of[best])][0]
        return self._estimate(best, float(chi[best]), f_best, spread, names, ta, J, scale, unobservable, pooled=pooled)

    def _refine(
        self,
        idx: np.ndarray,
        terms: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]],
        tau_w: float,
        after_chi: dict[int, float],
        offsets: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Samples ``idx`` refined on their tangent plane: each one's least chi2, its force and point (joint frame).

        Every sample ``s`` is replaced by the best of the points ``p_s + u t1 + v t2`` for ``(u, v)``
        in ``offsets`` (within half a spacing; the sample's normal kept: on the links' round shapes
        of a few cm radius the plane is within 0.2 mm of the surface over that patch).
        """
        k = len(offsets)
        chi_out = np.empty(len(idx))
        f_out = np.empty((3, len(idx)))
        p_out = np.empty((len(idx), 3))
        joints = self._joint_of[idx]
        for j in np.unique(joints).tolist():
            sel = np.flatnonzero(joints == j)
            s = idx[sel]
            if j in after_chi:  # chi does not depend on the point there
                chi_out[sel] = after_chi[j]
                f_out[:, sel] = 0.0
                p_out[sel] = self.points_J[s]
                continue
            t = self._tangents[s]  # (S, 2, 3)
            pts = self.points_J[s][:, None, :] + offsets[:, :1] * t[:, None, 0] + offsets[:, 1:] * t[:, None, 1]
            pts = pts.reshape(-1, 3)  # (S k, 3): sample by sample
            monoT, mT = monomials(pts)
            nT = np.repeat(self.normals_J[s].T, k, axis=1)
            chi, f = self._pf.fit(monoT, mT, nT, terms[j][1], terms[j][2], tau_w)
            chi = chi.reshape(len(s), k)
            arg = chi.argmin(axis=1)
            flat = np.arange(len(s)) * k + arg
            chi_out[sel] = chi[np.arange(len(s)), arg]
            f_out[:, sel] = f[:, flat]
            p_out[sel] = pts[flat]
        return chi_out, f_out, p_out

    def _refined(
        self,
        chi: np.ndarray,
        f: np.ndarray,
        terms: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]],
        tau: np.ndarray,
        tau_w: float,
        after_chi: dict[int, float],
    ) -> ContactEstimate:
        """The full search's answer where the sample grid's error outweighs the noise: refined samples.

        Called where the best sample lies on a link torques can place a contact on (elsewhere the
        answer is "unobservable" whatever the grid). A point within half a spacing of sample ``s``
        has ``sqrt(chi2) >= sqrt(chi2_s) - sqrt(g)``, ``g`` the grid's error at the force
        (:meth:`_grid_scale`, at the refined best's force, as the band counts it). So: the
        :data:`REFINE_BATCH` best samples are refined finely (a ``REFINE x REFINE`` patch) for an
        upper bound of the best; every sample whose bound reaches the best's band is refined
        coarsely (3 x 3: the grid's error 4 times smaller), and those whose bound still reaches it,
        finely. The well-fitting set, its spread and the estimate are judged among the refined
        points, with the fine patch's error (``(REFINE - 1)^2`` times smaller) in the band.
        """
        h = self.surfaces.spacing
        coarse = np.array([(u, v) for u in (-0.5 * h, 0.0, 0.5 * h) for v in (-0.5 * h, 0.0, 0.5 * h)])
        top = np.argpartition(chi, REFINE_BATCH)[:REFINE_BATCH] if chi.size > REFINE_BATCH else np.arange(chi.size)
        chi_t, f_t, p_t = self._refine(top, terms, tau_w, after_chi, self._offsets)
        k = int(chi_t.argmin())
        f_b = f_t[:, k]
        band = self._band(1.0 + (self._grid_scale(f_b) - 1.0) * self._refine_ratio)
        limit = math.sqrt(float(chi_t[k]) + band)

        g = float(f_b @ f_b) * self._grid_term

        def bound(chi_s: np.ndarray, share: float) -> np.ndarray:
            return np.sqrt(chi_s) - math.sqrt(g * share) <= limit  # may fit as well as the best

        mask = np.ones(chi.size, dtype=bool)
        mask[top] = False
        rest = np.flatnonzero(mask)
        rest = rest[bound(chi[rest], 1.0)]
        idx, chi_r, f_r, p_r = [top], [chi_t], [f_t], [p_t]
        if rest.size:
            chi_c, _, _ = self._refine(rest, terms, tau_w, after_chi, coarse)
            rest = rest[bound(chi_c, 0.25)]
        if rest.size:
            c, x, p = self._refine(rest, terms, tau_w, after_chi, self._offsets)
            idx, chi_r, f_r, p_r = idx + [rest], chi_r + [c], f_r + [x], p_r + [p]
        ids, chis, forces, pts = np.concatenate(idx), np.concatenate(chi_r), np.hstack(f_r), np.vstack(p_r)
        k = int(chis.argmin())
        scale = 1.0 + (self._grid_scale(forces[:, k]) - 1.0) * self._refine_ratio
        good = np.flatnonzero(chis <= chis[k] + self._band(scale))
        p_W = self._world_points(ids[good], pts[good])
        spread = float(np.sqrt(np.max(np.sum((p_W - self._world_points(ids[[k]], pts[[k]])) ** 2, axis=1))))
        names = self._names(self.link_of[ids[good]])
        hidden = good[~self._observable[ids[good]]]
        unobservable = int(ids[hidden[np.argmin(chis[hidden])]]) if hidden.size else None
        best = int(ids[k])
        J = terms[self._joint_list[best]][0]
        return self._estimate(best, float(chis[k]), forces[:, k], spread, names, tau, J, scale, unobservable, pts[k])

    def _world_points(self, idx: np.ndarray, p_J: np.ndarray) -> np.ndarray:
        """World positions [m] of points ``p_J`` given in the frames of samples ``idx``' joints."""
        out = np.empty((len(idx), 3))
        oMi = self._data.oMi
        joints = self._joint_of[idx]
        for j in np.unique(joints):
            sel = joints == j
            X = oMi[int(j)]
            out[sel] = p_J[sel] @ X.rotation.T + X.translation
        return out

    def _vector(self, value: npt.ArrayLike, name: str) -> np.ndarray:
        """``value`` as a float vector of ``nv`` entries (a float64 array of that shape as it is)."""
        if type(value) is np.ndarray and value.dtype == _F64 and value.shape == self._shape:
            return value
        arr = V.as_float_array(value, name)
        if arr.shape != self._shape:
            raise ShapeError(name, f"({self._shape[0]},)", arr.shape)
        return arr

    def _names(self, link_of: np.ndarray) -> list[str]:
        """The names of the links in ``link_of`` (indices into :attr:`links`), sorted, each once."""
        present = np.flatnonzero(np.bincount(link_of, minlength=len(self.links)))
        return sorted(self.links[li] for li in present.tolist())

    def _spread(self, idx: np.ndarray, best: int) -> float:
        """The largest distance [m] from sample ``best`` to samples ``idx`` (ascending), at the last q.

        Measured in each joint's frame, where the samples are fixed: ``|X p - p_b| = |p - X^-1 p_b|``.
        """
        oMi = self._data.oMi
        X = oMi[self._joint_list[best]]
        p_b = X.rotation @ self.points_J[best] + X.translation
        lo = np.searchsorted(idx, [self._ranges[j][0] for j in self._joints])
        hi = np.searchsorted(idx, [self._ranges[j][1] for j in self._joints])
        d2 = 0.0
        for j, a, b in zip(self._joints, lo.tolist(), hi.tolist(), strict=True):
            if b > a:
                X = oMi[j]
                c = X.rotation.T @ (p_b - X.translation)
                d = self.points_J[idx[a:b]] - c
                d2 = max(d2, float(np.einsum("ij,ij->i", d, d).max()))
        return math.sqrt(d2)

    def _world(self, idx: np.ndarray) -> np.ndarray:
        """World positions [m] of samples ``idx`` (kinematics at the last q)."""
        out = np.empty((len(idx), 3))
        oMi = self._data.oMi
        joints = self._joint_of[idx]
        for j in np.unique(joints).tolist():
            sel = joints == j
            X = oMi[j]
            out[sel] = self.points_J[idx[sel]] @ X.rotation.T + X.translation
        return out

    def _track(self, near: ContactEstimate, tau: np.ndarray, tau_s: np.ndarray, tau_w: float) -> ContactEstimate | None:
        """The warm-started search around ``near``; None where the full search must run.

        The neighbourhood is centred on ``near``'s point, or kept from ``near``'s own warm start
        (``near.centre``) while that point stays within :data:`STICKY` of its centre (switching
        costs a neighbourhood's build, some 0.5 ms, where it is not cached). The
        search gives way where it cannot decide: no consistent fit, or well-fitting points within
        ``tolerance`` of the best that reach the neighbourhood's edge (more may fit beyond). Its
        answer stands otherwise, "located" or "ambiguous" (already wider than ``tolerance`` inside
        the neighbourhood; then ``near`` stays the caller's last located estimate).
        """
        centre, s = near.centre, near.sample
        joint = self._joint_list[s]
        pts = self._points_list
        if not 0 <= centre < self.size or self._joint_list[centre] != joint or _dist2(pts[centre], pts[s]) > STICKY**2:
            centre = s  # else keep the neighbourhood built: the point has not moved far
        idx, monoT, mT, nT, dist, from_centre = self._neighbourhood(centre)
        J, coef, h = self._joint_terms(joint, tau)
        chi, f = self._pf.fit(monoT, mT, nT, coef, h, tau_w)
        k = int(chi.argmin())
        chi_k = float(chi[k])
        f_k = f[:, k]
        scale = self._grid_scale(f_k)
        if chi_k > (self._consistent + self.margin) * scale or scale - 1.0 > self.margin:
            return None  # no consistent fit, or the grid's error outweighs the noise's: the refined full search
        good = chi <= chi_k + self._band(scale)
        spread = float(dist[k][good].max())
        if spread <= self.tolerance and float(from_centre[good].max()) > 0.8 * self.track_radius:
            return None  # the well-fitting set reaches the neighbourhood's edge: more may fit beyond
        best = int(idx[k])
        if spread > self.tolerance:  # "ambiguous": name the links the well-fitting points lie on
            names = self._names(self.link_of[idx[good]])
        else:
            names = [self.links[self._link_list[best]]]
        return self._estimate(best, chi_k, f_k, spread, names, tau, J, scale, centre=centre)

    def _neighbourhood(self, sample: int) -> tuple[np.ndarray, ...]:
        """Samples on ``sample``'s joint within ``track_radius`` of it (cached, up to 1024 neighbourhoods).

        The joint's, not the link's: links fixed to one joint (link 7 and the hand) are one body, and
        a contact near where they meet may be either's.

        All of them within 0.4 of the radius; beyond, one per cube of twice the spacing, each counted
        :data:`SLACK` spacings farther than it is when the well-fitting set's spread is measured
        (for the dropped samples near it). Returns the indices, the rows of their
        monomials and normals, their distances [m] (row ``k``: from sample ``k`` to each, plus that
        slack) and their distances from ``sample``.
        """
        out = self._near_cache.get(sample)
        if out is None:
            j = int(self._joint_of[sample])
            centre = self.points_J[sample]
            ids = self._members[j][np.asarray(self._trees[j].query_ball_point(centre, self.track_radius), dtype=int)]
            h = self.surfaces.spacing
            inner = np.linalg.norm(self.points_J[ids] - centre, axis=1) <= 0.4 * self.track_radius
            ring = ids[~inner]
            _, first = np.unique(np.floor(self.points_J[ring] / (2.0 * h)).astype(np.int64), axis=0, return_index=True)
            idx = np.concatenate([ids[inner], ring[np.sort(first)]])
            slack = np.concatenate([np.zeros(int(inner.sum())), np.full(len(first), SLACK * h)])
            p = self.points_J[idx]
            dist = np.linalg.norm(p[:, None] - p[None], axis=2) + slack
            if len(self._near_cache) >= 1024:
                self._near_cache.clear()
            out = (
                idx,
                self._monoT[:, idx],
                self._mT[:, idx],
                self._nT[:, idx],
                dist,
                np.linalg.norm(p - centre, axis=1),
            )
            self._near_cache[sample] = out
        return out

    def _estimate(
        self,
        s: int,
        fit: float,
        f_J: np.ndarray,
        spread: float,
        names: list[str],
        tau: np.ndarray,
        J: np.ndarray,
        scale: float,
        unobservable: int | None = None,
        p_J: np.ndarray | None = None,
        pooled: int = 1,
        centre: int = -1,
    ) -> ContactEstimate:
        """The estimate of best sample ``s`` (force ``f_J`` in its joint frame), judged by rank, fit and spread.

        ``unobservable``: the best well-fitting sample on a link with fewer than 5 independent
        joints before it, if any: then the contact may be there, and cannot be placed. ``p_J``: the
        point in the joint's frame where it is not the sample's (a refined point near it). ``pooled``:
        how many full searches the spread was judged over (``SearchEvidence``); ``fit`` is this call's.
        ``centre``: the warm-started search's neighbourhood centre (-1: a full search).
        """
        link = self.links[self._link_list[s]]
        joint = self._joint_list[s]
        x, y, z = self._points_list[s] if p_J is None else p_J.tolist()
        u, v, w = f_J.tolist()
        e = tau - np.array([u, v, w, y * w - z * v, z * u - x * w, x * v - y * u]) @ J  # tau - J^T (f; p x f)
        common: dict[str, Any] = {
            "residual": math.sqrt(float(e @ e)),
            "chi2": fit,
            "spread": spread,
            "sample": s,
            "centre": centre,
        }
        if unobservable is None and self._rank[joint] < 5:
            unobservable = s
        if unobservable is not None:
            hidden = self.links[int(self.link_of[unobservable])]
            rank = self._rank[int(self._joint_of[unobservable])]
            others = [name for name in names if name != hidden]
            return ContactEstimate(
                ContactStatus.UNOBSERVABLE,
                frame=hidden,
                message=(
                    f"{hidden} has {rank} independent joints before it: a force at a surface point has 5 "
                    "unknowns, so a family of points fits; torques alone cannot place it"
                    + (f" (points on {others} fit as well)" if others else "")
                ),
                **common,
            )
        if fit > (self._consistent + self.margin) * scale:
            return ContactEstimate(
                ContactStatus.INCONSISTENT,
                message=(
                    f"no pushing force at one surface point fits (chi2 {fit:.3g}): several contacts, a "
                    "moment, a contact off the modelled surface, or noise above torque_noise"
                ),
                **common,
            )
        if spread > self.tolerance:
            return ContactEstimate(
                ContactStatus.AMBIGUOUS,
                frame=link if len(names) == 1 else None,
                message=f"points {spread:.3g} m apart on {names} fit within the noise"
                + (f" (over {pooled} searches)" if pooled > 1 else ""),
                **common,
            )
        X_WJ = self._data.oMi[joint]
        R = X_WJ.rotation
        if p_J is None:
            p_J, p_LP = self.points_J[s], self._points_L[s].copy()
        else:
            R_LJ, t_LJ = self._X_LJ[self._link_list[s]]
            p_LP = R_LJ @ p_J + t_LJ
        return ContactEstimate(
            ContactStatus.LOCATED,
            frame=link,
            p_W=R @ p_J + X_WJ.translation,
            p_LP=p_LP,
            normal_W=R @ self.normals_J[s],
            normal_L=self._normals_L[s].copy(),
            force_W=R @ f_J,
            message="located",
            **common,
        )

    def __repr__(self) -> str:
        return (
            f"ContactLocalizer({self.robot.name!r}, links={list(self.links)}, samples={self.size}, "
            f"spacing={self.surfaces.spacing:g} m)"
        )


def _finite(*arrays: np.ndarray) -> bool:
    """Whether every entry of the small vectors ``arrays`` is finite (a sum of Python floats, one call each)."""
    return all(math.isfinite(sum(a.tolist())) for a in arrays)


def _dist2(a: Sequence[float], b: Sequence[float]) -> float:
    """Squared distance of two 3-vectors given as Python floats."""
    return (a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 + (a[2] - b[2]) ** 2

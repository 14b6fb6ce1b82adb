"""Compliance at a measured contact, in the closed loop: an arm presses a link into a plate in Drake.

Each trial: the arm (the Panda from example-robot-data's ``panda_collision.urdf``: spheres and
cylinders) at a random configuration near its ready pose; a point drawn on the collision surface of
a random link among 3..7, 5 cm clear of the other links; a 4 x 5 x 5 cm plate registered in Drake
``GAP`` beyond that point, its face normal to the surface there. Drake's discrete plant (1 ms, point
contact, friction 0.5, the arm's self-collisions filtered out) is driven by the
:class:`~multipoint_ctrl.drake.controller.MultiPointComplianceController` at 1 kHz (zero-order hold,
gains at the measured ``q``, an energy tank, the continuous solver over ``SINGULAR_BAND``), with two
sets of points:

The arms (:data:`CONTACT_ARMS`): the Panda, and Drake's KUKA iiwa 14 with primitive collision
geometry of our own (``urdf/iiwa14_cylinder_collision.urdf``: a cylinder and a sphere per link).

* ``multi-point``: the end-point (spatial: ``END_COMPLIANCE``, ``END_ROTATION_COMPLIANCE``) and
  :class:`~multipoint_ctrl.kinematics.contact_points.ContactPoints` (normal ``NORMAL_COMPLIANCE``,
  tangents ``TANGENT_COMPLIANCE``): the controller's momentum observer and localizer run on the
  measured joint torque in each tick, and a compliance point appears where the contact is located;
* ``end-point only``: the end-point alone (Salisbury's active stiffness), the baseline.

The desired state moves (over ``RAMP`` s, then held for the arm's ``hold``, and on while the arm
still moves: ``rest_speed``, up to ``SETTLE_MAX`` more) so that the chosen point would go ``PUSH``
along its outward normal, into the plate, while the end-point's desired position stays (where that
takes a joint more than ``MAX_DQ``, the point's rows and the end-point's being near singular, the
point alone is moved, and the end-point's desired position with it: ``set_point_end_fixed``). The
measured joint torque is what the controller applied plus white Gaussian noise of
``SENSOR_NOISE`` per tick (Drake's ``RandomSource``), the level of a real arm's joint torque
sensors (an assumption, see docs/contact.md).

Scored against Drake's ``ContactResults`` at the end (trials where the plate touches the chosen
link alone): the status of the last estimate per link, the localization error of what was located
(the force-weighted mean of Drake's contact points), the detection delay (``detect_delay_ms``:
first tick with 1 N of true force on the link pressed to the first estimate that says a contact, located or not: the
collision detection of the observers' literature), the localization delay (``delay_ms``: to the
first located estimate; also from the first tick with 5 N, ContactPoints' default
``contact_force``, counted 0 where it was located before), the normal contact force against what the compliance
asked at the located point (``n . J_P(q) (q_d - q) / c_n``: the point's displacement the law's
spring answers; both averaged over the last ``TAIL`` ticks), with the normal compliance the law's
gains realise there against the asked (``realised_normal_compliance``: what eq. (11) could meet
beside the end-point's rows) and the share of the force the damping carries while the arm still
moves (``damping_share``), and the end-point's displacement from its desired position, against the
end-point-only controller's in the same trial. Where the compliance point stood at the end (located
then or not), its distance from Drake's contact (``point_error_m``); how often it was released
while the link was pressed (``point_releases``) and jumped (``point_jumps``); Drake's slip speed
(``tail_slip_max``: over :data:`SLIDING` the contact slides, friction at its limit) and contact
point pairs (``contact_pairs``), by which the force figure is also given over the contacts at one
point that do not slide (``force_single_*``).

``run_contact_scene(config)`` gives the rows and the summary; ``contact_scene(out_dir, config)``
writes ``contact.json`` and a report page.
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ...control.config import ControllerConfig
from ...core.continuous import ContinuousSolver
from ...core.points import CompliancePoint
from ...errors import InputError
from ...kinematics import robots
from ...kinematics.contact_points import ContactPoints
from ...kinematics.link_surface import LinkSurfaces, sample_link_surfaces
from ...kinematics.multipoint import MultiPointCompliance
from ...kinematics.robot_model import RobotModel

__all__ = [
    "ContactSceneConfig",
    "ContactArm",
    "CONTACT_ARMS",
    "contact_arm",
    "run_trial",
    "run_one",
    "damping_share",
    "realised_normal_compliance",
    "run_contact_scene",
    "summarise",
    "contact_scene",
]

T = 1e-3
GAP = 0.005  #: [m] the plate's face beyond the chosen point at the start
PUSH = 0.025  #: [m] how far the desired state would take the point along its normal
RAMP = 0.1  #: [s] the desired state's move
TAIL = 100  #: ticks at the end over which the normal forces are averaged
SENSOR_NOISE = 0.3  #: [N m] white noise per tick on the measured joint torque
OBSERVER_GAIN = 250.0  #: [1/s]
END_COMPLIANCE = 0.002  #: [m/N] the end-point's translational compliance
#: [rad/(N m)] and its rotational one. Soft, but not absent: with the end-point's translation alone
#: the wrist has almost no stiffness (a point on link 6 and an end-point on joint 7's axis hardly
#: move with joint 6), the damping carries the contact's load while the wrist creeps, and the arm
#: does not come to rest within the hold.
END_ROTATION_COMPLIANCE = 0.5
NORMAL_COMPLIANCE = 0.001  #: [m/N] the contact point's, along the normal
TANGENT_COMPLIANCE = 0.0005  #: [m/N] and across it
#: The contact point's weight in eq. (11), against the end-point's 1. The contact's 3 rows and the
#: end-point's 6 are 9 rows over 7 joints: eq. (11) meets them in the weighted least-squares sense,
#: and the weights say whose compliance is met. A point on the hand's link (or on link 6 of an arm
#: whose end-point lies on joint 7's axis) and the end-point are on one rigid body (rank 5 of 6 rows);
#: a point on link 5 leaves joints 6-7 to the end-point alone. With 10, a link-5 contact's normal
#: compliance came out 0.67 of the asked (the Panda's trial 67); with 100, within 0.5 % on every
#: located contact of the scene (``realised_normal_compliance``), the end-point's gains hardly changed.
CONTACT_WEIGHT = 100.0
TANK = 2.0  #: [J] the energy tank's capacity
#: The band of singular values of ``W J`` [m/rad] over which the continuous solver
#: (:class:`~multipoint_ctrl.core.continuous.ContinuousSolver`) takes a direction from the points'
#: compliance to the self-motion's. A contact near the wrist and the end-point's 6 rows leave ``J``
#: (9 x 7) nearly singular (the iiwa's trial 18: 0.022 against 1.9): there eq. (11)'s exact answer
#: puts some 25 rad/(N m) of compliance (0.04 N m/rad of stiffness), a direction of the arm that
#: creeps for minutes under the joints' damping while the contact is held. With the band the
#: direction takes the self-motion's compliance and the point's is met by the other directions.
SINGULAR_BAND = (0.05, 0.15)
MAX_DQ = 0.25  #: [rad] the desired state's largest move
#: [m/s] Drake's slip speed at the contact over which a trial's contact slides (``sliding``): friction
#: then holds the tangential force at its limit, whatever the compliance asks across the normal.
SLIDING = 1e-3
#: [s] the hold goes on, 100 ms at a time, while the joint speed exceeded the arm's ``rest_speed``
#: over the last 100 ms, up to this much more: the compliance's force is a statics figure, measured
#: at rest where the arm comes to rest within it.
SETTLE_MAX = 1.5
CONTROLLERS = ("multi-point", "end-point only")


@dataclass(frozen=True)
class ContactArm:
    """An arm of the scene: how to load it with its collision geometry, its links 3..7 and its gains.

    ``null_compliance`` [rad/(N m)] (the self-motion's), ``damping`` [N m s/rad] (``B_j``'s
    diagonal) and ``hold`` [s] (how long the desired state is held after its move) suit the arm's
    inertia: the iiwa's reflected rotor inertia (3.4 kg m^2 on joints 1-4) asks for stiffer, more
    damped joints and a longer hold than the Panda's. ``rest_speed`` [rad/s]: the joint speed (the
    norm of ``v``) under which the arm counts as at rest, above its jitter there (the Panda's light
    wrist some 0.05 rad/s under the 1 kHz law, the iiwa's 0.003-0.01).
    """

    name: str
    collision_urdf: Path
    end_frame: str
    links: tuple[str, ...]
    q_home: tuple[float, ...]
    null_compliance: float
    damping: tuple[float, ...]
    hold: float
    rest_speed: float

    def load(self) -> RobotModel:
        """The arm from its collision URDF (the geometry Drake's contact and the localizer see)."""
        arm = robots.ARMS[self.name]
        return RobotModel.from_urdf(
            self.collision_urdf, [robots.example_robot_data_root()], name=self.name, joints=arm.joints
        )


CONTACT_ARMS: dict[str, ContactArm] = {
    "panda": ContactArm(
        "panda",
        robots.urdf_path("panda").with_name("panda_collision.urdf"),
        "panda_hand_tcp",
        tuple(f"panda_link{k}" for k in range(3, 8)),
        robots.ARMS["panda"].q_home,
        0.01,
        (10.0, 10.0, 10.0, 10.0, 3.0, 3.0, 1.0),
        0.3,
        0.06,
    ),
    # Drake's iiwa 14 with cylinders and spheres of our own as collision geometry (the bundled URDF has none)
    "iiwa14": ContactArm(
        "iiwa14",
        robots.urdf_dir() / "iiwa14_cylinder_collision.urdf",
        "iiwa_link_ee",
        tuple(f"iiwa_link_{k}" for k in range(3, 8)),
        robots.ARMS["iiwa14"].q_home,
        0.002,
        (60.0, 60.0, 60.0, 60.0, 20.0, 20.0, 10.0),
        0.5,
        0.02,
    ),
}


def contact_arm(name: str) -> ContactArm:
    """The arm ``name`` of :data:`CONTACT_ARMS`."""
    if name not in CONTACT_ARMS:
        raise InputError(f"arms: expected names among {sorted(CONTACT_ARMS)}, got {name!r}")
    return CONTACT_ARMS[name]


@dataclass(frozen=True)
class ContactSceneConfig:
    """The scene's settings.

    Args:
        trials: random contacts per arm.
        seed: the random generator's seed (points, configurations, sensor noise).
        arms: the arms (:data:`CONTACT_ARMS`).
        sensor_noise: [N m] the measured joint torque's white noise per tick.
        baseline: also run the end-point-only controller in each trial.
        singular_band: the continuous solver's band (:data:`SINGULAR_BAND`) for both controllers
            and the figures, or None: the exact solver (eq. 7-16).
        settle: hold on while the arm still moves (its ``rest_speed``, up to :data:`SETTLE_MAX`).
    """

    trials: int = 75
    seed: int = 1
    arms: tuple[str, ...] = ("panda", "iiwa14")
    sensor_noise: float = SENSOR_NOISE
    baseline: bool = True
    singular_band: tuple[float, float] | None = SINGULAR_BAND
    settle: bool = True

    def __post_init__(self) -> None:
        if isinstance(self.trials, bool) or not isinstance(self.trials, int) or self.trials < 1:
            raise InputError(f"trials: expected a positive integer, got {self.trials!r}")
        for a in self.arms:
            contact_arm(a)
        if not self.sensor_noise >= 0:
            raise InputError(f"sensor_noise: expected a non-negative torque [N m], got {self.sensor_noise!r}")
        if self.singular_band is not None:
            try:
                band = ContinuousSolver(self.singular_band).band
            except InputError as exc:
                raise InputError(f"singular_band: {exc}") from None
            object.__setattr__(self, "singular_band", band)


def _clear_point(
    robot: RobotModel, truth: LinkSurfaces, rng: np.random.Generator, q0: np.ndarray, li: int, clearance: float = 0.05
) -> tuple[np.ndarray, np.ndarray] | None:
    """A surface point of link ``li`` at ``q0``, ``clearance`` [m] from every other link's samples, or None."""
    robot.update(q0)
    oMi = robot.data.oMi
    others = []
    for k in range(len(truth.links)):
        if k != li:
            X = oMi[truth.link_joint[k]]
            others.append(truth.points_J[truth.of_link(truth.links[k])] @ X.rotation.T + X.translation)
    # (links 0-2 are not checked: a plate that ends up touching them leaves the trial out, counted)
    other_pts = np.concatenate(others) if others else np.zeros((0, 3))
    X = oMi[truth.link_joint[li]]
    for i in rng.permutation(truth.of_link(truth.links[li]))[:200]:
        p_W = X.act(truth.points_J[i])
        if other_pts.size == 0 or np.min(np.linalg.norm(other_pts - p_W, axis=1)) >= clearance:
            return p_W, X.rotation @ truth.normals_J[i]
    return None


def _residual_noise(sensor_noise: float) -> float:
    """The observer's residual noise [N m] for white noise ``sensor_noise`` per tick (floored at 0.01 N m)."""
    return max(0.01, float(sensor_noise * np.sqrt(T * OBSERVER_GAIN / (2.0 + T * OBSERVER_GAIN))))


def _solver(band: tuple[float, float] | None) -> ContinuousSolver | None:
    return None if band is None else ContinuousSolver(band)


def _points(arm: ContactArm, controller: str, robot: RobotModel, config: ContactSceneConfig) -> MultiPointCompliance:
    end = CompliancePoint(
        "end", frame=arm.end_frame, axes="spatial", compliance=[END_COMPLIANCE] * 3 + [END_ROTATION_COMPLIANCE] * 3
    )
    points: list[Any] = [end]
    if controller == "multi-point":
        points.append(
            ContactPoints(
                normal_compliance=NORMAL_COMPLIANCE,
                tangent_compliance=TANGENT_COMPLIANCE,
                weight=CONTACT_WEIGHT,
                observer_gain=OBSERVER_GAIN,
                torque_noise=_residual_noise(config.sensor_noise),
                collision_urdf=str(arm.collision_urdf),
            )
        )
    return MultiPointCompliance(
        robot, points, null_compliance=arm.null_compliance, solver=_solver(config.singular_band)
    )


def controller_config(arm: ContactArm) -> ControllerConfig:
    """The controllers' options: 1 kHz, gains at the measured q, an energy tank, gravity compensated."""
    return ControllerConfig(
        gains="measured", damping=arm.damping, period=T, energy_tank=TANK, gravity_compensation=True
    )


def _press(
    arm: ContactArm,
    robot: RobotModel,
    controller: str,
    q0: np.ndarray,
    dq: np.ndarray,
    p_W: np.ndarray,
    n_W: np.ndarray,
    config: ContactSceneConfig,
    seed: int,
    link: str,
    hold: float | None = None,
) -> dict[str, Any]:
    """One run of ``controller``: held for the arm's ``hold`` and on to rest (``config.settle``), or for ``hold``."""
    from ...drake.contact_press import press_into_plate

    return press_into_plate(
        _points(arm, controller, robot, config),
        controller_config(arm),
        arm.end_frame,
        q0,
        dq,
        p_W,
        n_W,
        noise=config.sensor_noise,
        seed=seed,
        normal_compliance=NORMAL_COMPLIANCE,
        ramp=RAMP,
        hold=arm.hold if hold is None else hold,
        tail=TAIL,
        gap=GAP,
        link=link,
        settle_speed=arm.rest_speed if config.settle and hold is None else None,
        settle_max=SETTLE_MAX,
    )


def _standing(
    arm: ContactArm,
    robot: RobotModel,
    q: np.ndarray,
    point: tuple[str, np.ndarray, np.ndarray],
    weight: float,
    band: tuple[float, float] | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(K_j, J_P, n_W)`` at ``q`` with the contact point standing at ``point``, as a fixed compliance point.

    ``point``: ``(frame, p_LP, normal_L)``; ``weight``: the contact point's rows' weight; ``band``:
    the continuous solver's (None: the exact solver). ``K_j`` is
    the law's joint stiffness there (the end-point's rows and the contact's), ``J_P`` the point's
    translational Jacobian (3 x nv), ``n_W`` its outward normal in the world.
    """
    from ...kinematics.contact_points import normal_task_frame

    frame, p_LP, normal_L = point
    robot.update(q)
    fid = robot.frame_id(frame)
    R_WL, p_WL = robot.frame_pose(fid)
    n_W = R_WL @ normal_L
    contact = CompliancePoint(
        "contact",
        frame=frame,
        offset=p_LP,
        axes="translation",
        compliance=[TANGENT_COMPLIANCE, NORMAL_COMPLIANCE, TANGENT_COMPLIANCE],
        weight=weight,
        task_frame=normal_task_frame(n_W, ContactPoints().reference),
    )
    end = CompliancePoint(
        "end", frame=arm.end_frame, axes="spatial", compliance=[END_COMPLIANCE] * 3 + [END_ROTATION_COMPLIANCE] * 3
    )
    K, reason = MultiPointCompliance(
        robot, [end, contact], null_compliance=arm.null_compliance, solver=_solver(band)
    ).stiffness(q)
    if K is None:
        raise InputError(f"q, point: expected a joint stiffness with the contact point standing, got none: {reason}")
    J_P = robot.point_jacobian(fid, p_WL + R_WL @ p_LP)[:3]
    return K, J_P, n_W


def damping_share(
    arm: ContactArm,
    robot: RobotModel,
    q: np.ndarray,
    v: np.ndarray,
    point: tuple[str, np.ndarray, np.ndarray],
    band: tuple[float, float] | None = SINGULAR_BAND,
) -> float:
    """The normal force [N] the law's damping takes at the contact point: ``-n . J_P C_j B_j v / c_n``.

    Near rest, ``K_j (q - q_d) + B_j v = J^T f`` (the contact's generalized force), so the point's
    displacement ``J_P (q - q_d) = J_P C_j J^T f - J_P C_j B_j v``: what the compliance asks,
    ``n . J_P (q_d - q) / c_n``, misses the force the damping carries while the arm still moves.
    ``C_j`` is the law's at ``q`` with the point standing at ``point`` (``(frame, p_LP, normal_L)``),
    as a fixed compliance point, solved with ``band`` (None: the exact solver); ``v``: the joint
    velocity [rad/s] over the same span.
    """
    K, J_P, n_W = _standing(arm, robot, q, point, CONTACT_WEIGHT, band)
    return -float(n_W @ J_P @ np.linalg.solve(K, np.asarray(arm.damping) * v)) / NORMAL_COMPLIANCE


def realised_normal_compliance(
    arm: ContactArm,
    robot: RobotModel,
    q: np.ndarray,
    point: tuple[str, np.ndarray, np.ndarray],
    weight: float | None = None,
    band: tuple[float, float] | None = SINGULAR_BAND,
) -> float:
    """The normal compliance the law's gains give at the contact point, over the asked: ``n . J_P C_j J_P^T n / c_n``.

    1 where eq. (11) meets the contact's rows; the end-point's rows share the joints, so it is met
    as closely as the weights ask (``weight``: the contact point's, default :data:`CONTACT_WEIGHT`;
    ``band``: the continuous solver's, None: the exact solver).
    The force the compliance asks at the point, ``n . J_P (q_d - q) / c_n``, is the one the loop
    gives at rest only where this is 1.
    """
    K, J_P, n_W = _standing(arm, robot, q, point, CONTACT_WEIGHT if weight is None else weight, band)
    return float(n_W @ J_P @ np.linalg.solve(K, J_P.T @ n_W)) / NORMAL_COMPLIANCE


def _bounded(dq: np.ndarray) -> np.ndarray:
    """``dq`` scaled down to at most :data:`MAX_DQ` on any joint."""
    return dq * min(1.0, MAX_DQ / float(np.max(np.abs(dq))))


def _draw(
    arm: ContactArm, robot: RobotModel, truth: LinkSurfaces, rng: np.random.Generator
) -> tuple[np.ndarray, str, int, tuple[np.ndarray, np.ndarray] | None]:
    """A trial's random draws: the start, the link, the diagram's seed and the surface point (None: none clear)."""
    q0 = np.array(arm.q_home) + rng.uniform(-0.3, 0.3, robot.nv)
    q0 = np.clip(q0, robot.q_lower + 0.05, robot.q_upper - 0.05)
    li = int(rng.integers(len(truth.links)))
    seed = int(rng.integers(2**31))
    return q0, truth.links[li], seed, _clear_point(robot, truth, rng, q0, li)


def run_trial(
    arm: ContactArm, robot: RobotModel, truth: LinkSurfaces, rng: np.random.Generator, config: ContactSceneConfig
) -> dict[str, Any]:
    """One random contact: the multi-point run (and the baseline's), scored (module docstring)."""
    q0, link, seed, found = _draw(arm, robot, truth, rng)
    if found is None:
        return {"link": link, "kept": False, "why": "no surface point 5 cm clear of the other links"}
    p_W, n_W = found
    J_P = robot.point_jacobian(robot.frame_id(link), p_W)[:3]
    robot.update(q0)
    _, p_e = robot.frame_pose(robot.frame_id(arm.end_frame))
    J_E = robot.point_jacobian(robot.frame_id(arm.end_frame), p_e)[:3]
    # the point along its normal into the plate, the end-point's desired position unchanged; where
    # that takes more than MAX_DQ (the two points' rows near singular), the point alone
    dq = _bounded(np.linalg.pinv(np.vstack([J_P, J_E])) @ np.concatenate([PUSH * n_W, np.zeros(3)]))
    end_fixed = float(n_W @ J_P @ dq) >= 0.8 * PUSH
    if not end_fixed:
        dq = _bounded(np.linalg.pinv(J_P) @ (PUSH * n_W))
    # how far the desired state takes the point along its normal, and the end-point (linearised)
    row: dict[str, Any] = {
        "link": link,
        "kept": False,
        "set_point_push_m": round(float(n_W @ J_P @ dq), 4),
        "set_point_end_move_m": round(float(np.linalg.norm(J_E @ dq)), 4),
        "set_point_end_fixed": end_fixed,
    }
    multi = _press(arm, robot, "multi-point", q0, dq, p_W, n_W, config, seed, link)
    if multi["overlap"]:
        row["why"] = "the plate overlaps the arm at the start"
        return row
    if multi["bodies"] != [link]:
        row["why"] = f"contacts on {multi['bodies']} at the end"
        return row
    f_arm, p_true = multi["force_W"], multi["p_contact_W"]
    row.update(
        kept=True,
        force_N=round(float(np.linalg.norm(f_arm)), 2),
        contact_pairs=multi["contact_pairs"],
        status=multi["status"],
        located_link=multi["located_link"],
        point_state=multi["point_state"],
        statuses=multi["statuses"],
        point_releases=multi["point_releases"],
        point_jumps=multi["point_jumps"],
        tail_slip_max=round(multi["tail_slip_max"], 5),
        end_displacement_m=round(multi["end_displacement_m"], 5),
        tank_J=round(multi["tank_J"], 4),
    )
    first = multi["first_force_tick"]
    if first is not None and multi["detected_at"] is not None:
        row["detect_delay_ms"] = (multi["detected_at"] - first) * T * 1e3
    if first is not None and multi["located_at"] is not None:
        row["delay_ms"] = (multi["located_at"] - first) * T * 1e3
    if first is not None and multi["appeared_at"] is not None:
        row["point_delay_ms"] = (multi["appeared_at"] - first) * T * 1e3
    pressing = multi["press_force_tick"]
    if pressing is not None and multi["located_at"] is not None:
        row["delay_5N_ms"] = max(0, multi["located_at"] - pressing) * T * 1e3
    if "p_located_W" in multi:
        row["error_m"] = round(float(np.linalg.norm(multi["p_located_W"] - p_true)), 4)
        row["p_true_W"] = np.round(p_true, 4).tolist()
        row["p_located_W"] = np.round(multi["p_located_W"], 4).tolist()
    if multi.get("point") is not None and multi["point_state"] == "contact":  # the compliance point standing
        frame, p_LP, _ = multi["point"]
        robot.update(multi["q_end"])
        R_WL, p_WL = robot.frame_pose(robot.frame_id(frame))
        p_point = p_WL + R_WL @ p_LP
        row["point_error_m"] = round(float(np.linalg.norm(p_point - p_true)), 4)
        row["p_point_W"] = np.round(p_point, 4).tolist()
        row["p_true_W"] = np.round(p_true, 4).tolist()
    row["tail_speed_max"] = round(multi["tail_speed_max"], 4)
    row["settle_s"] = round(multi["settle_s"], 3)
    if "asked_normal_force_N" in multi:
        measured, asked = multi["normal_force_N"], multi["asked_normal_force_N"]
        row["normal_force_N"] = round(measured, 3)
        row["asked_normal_force_N"] = round(asked, 3)
        row["force_ratio"] = round(measured / asked, 4) if asked > 0 else None
        if multi.get("point") is not None:
            frame, p_LP, normal_L = multi["point"]
            row["q_end"] = np.round(multi["q_end"], 6).tolist()
            row["point_L"] = {
                "frame": frame,
                "p_LP": np.round(p_LP, 6).tolist(),
                "normal_L": np.round(normal_L, 6).tolist(),
            }
            row["realised_normal_compliance"] = round(
                realised_normal_compliance(arm, robot, multi["q_end"], multi["point"], band=config.singular_band), 4
            )
            damped = damping_share(
                arm, robot, multi["q_end"], multi["v_tail_mean"], multi["point"], config.singular_band
            )
            row["damping_normal_force_N"] = round(damped, 3)
            total = asked + damped
            row["force_ratio_with_damping"] = round(measured / total, 4) if total > 0 else None
    if config.baseline:
        # held as long as the multi-point run was: the end-points compared at the same time
        base = _press(arm, robot, "end-point only", q0, dq, p_W, n_W, config, seed, link, arm.hold + multi["settle_s"])
        row["baseline_end_displacement_m"] = round(base["end_displacement_m"], 5)
        row["baseline_bodies"] = base.get("bodies")
    return row


def _pct(values: Sequence[float], q: float) -> float | None:
    return round(float(np.percentile(values, q)), 4) if len(values) else None


def summarise(rows: Sequence[dict[str, Any]], links: Sequence[str]) -> dict[str, Any]:
    """The figures of one arm's trials (module docstring)."""
    kept = [r for r in rows if r["kept"]]
    located = [r for r in kept if r["status"] == "located"]
    errors = [r["error_m"] for r in located]
    standing = [r["point_error_m"] for r in kept if "point_error_m" in r]
    delays = [r["delay_ms"] for r in located if "delay_ms" in r]
    detect = [r["detect_delay_ms"] for r in kept if "detect_delay_ms" in r]
    delays_5 = [r["delay_5N_ms"] for r in located if "delay_5N_ms" in r]
    scored = [r for r in kept if r.get("force_ratio") is not None and r["point_state"] == "contact"]
    ratios = [r["force_ratio"] for r in scored]
    # one point pair, not sliding: the contact the one-force model and the compliance's statics describe
    single = [r for r in scored if r.get("contact_pairs", 1) == 1 and r.get("tail_slip_max", 0.0) <= SLIDING]
    damped = [
        r["force_ratio_with_damping"]
        for r in kept
        if r.get("force_ratio") is not None and r["point_state"] == "contact" and r.get("force_ratio_with_damping")
    ]
    realised = [
        r["realised_normal_compliance"]
        for r in kept
        if r.get("force_ratio") is not None and r["point_state"] == "contact" and "realised_normal_compliance" in r
    ]
    by_link: dict[str, dict[str, int]] = {}
    for link in links:
        mine = [r for r in kept if r["link"] == link]
        by_link[link] = {s: sum(r["status"] == s for r in mine) for s in sorted({r["status"] for r in mine})}
    # the end-point's motion where a contact point stood at the end (elsewhere both controllers are the same)
    with_base = [r for r in kept if "baseline_end_displacement_m" in r and r["point_state"] == "contact"]
    return {
        "trials": len(rows),
        "kept": len(kept),
        "left_out": {r["why"]: sum(x.get("why") == r["why"] for x in rows) for r in rows if not r["kept"]},
        "located": len(located),
        "located_share": round(len(located) / max(len(kept), 1), 3),
        # trials whose plate touched the link at more than one point at the end (a force and a moment)
        "several_points": sum(r.get("contact_pairs", 1) > 1 for r in kept),
        "several_points_located": sum(r.get("contact_pairs", 1) > 1 for r in located),
        "error_median_m": _pct(errors, 50),
        "error_p90_m": _pct(errors, 90),
        # where the compliance point stood at the end (located then or not), against Drake's contact
        "point_stood": len(standing),
        "point_error_median_m": _pct(standing, 50),
        "point_error_p90_m": _pct(standing, 90),
        "point_error_max_m": max(standing) if standing else None,
        "point_releases": sum(r.get("point_releases", 0) for r in kept),
        "point_jumps": sum(r.get("point_jumps", 0) for r in kept),
        "sliding": sum(r.get("tail_slip_max", 0.0) > SLIDING for r in kept),
        "detected": len(detect),
        "detect_delay_median_ms": _pct(detect, 50),
        "detect_delay_p90_ms": _pct(detect, 90),
        "detect_delay_max_ms": max(detect) if detect else None,
        "delay_median_ms": _pct(delays, 50),
        "delay_p90_ms": _pct(delays, 90),
        "delay_max_ms": max(delays) if delays else None,
        "delay_5N_median_ms": _pct(delays_5, 50),
        "delay_5N_p90_ms": _pct(delays_5, 90),
        "force_ratio_median": _pct(ratios, 50),
        "force_within_15pct": sum(abs(x - 1.0) <= 0.15 for x in ratios),
        "force_scored": len(ratios),
        "force_ratio_with_damping_median": _pct(damped, 50),
        "force_with_damping_within_15pct": sum(abs(x - 1.0) <= 0.15 for x in damped),
        "force_single_scored": len(single),
        "force_single_within_15pct": sum(abs(r["force_ratio"] - 1.0) <= 0.15 for r in single),
        "force_single_with_damping_within_15pct": sum(
            abs((r.get("force_ratio_with_damping") or 0.0) - 1.0) <= 0.15 for r in single
        ),
        "realised_normal_compliance_min": round(min(realised), 4) if realised else None,
        "realised_normal_compliance_max": round(max(realised), 4) if realised else None,
        "end_scored": len(with_base),
        "end_displacement_median_m": _pct([r["end_displacement_m"] for r in with_base], 50),
        "baseline_end_displacement_median_m": _pct([r["baseline_end_displacement_m"] for r in with_base], 50),
        "statuses_by_link": by_link,
    }


def _arm_setup(
    config: ContactSceneConfig, name: str
) -> tuple[ContactArm, RobotModel, LinkSurfaces, np.random.Generator]:
    arm = contact_arm(name)
    robot = arm.load()
    truth = sample_link_surfaces(
        robot, collision_urdf=arm.collision_urdf, links=list(arm.links), seed=config.seed + 100, thin=False
    )
    return arm, robot, truth, np.random.default_rng(config.seed)


def run_one(config: ContactSceneConfig, arm: str, index: int) -> dict[str, Any]:
    """Trial ``index`` (from 0) of ``arm`` in the scene of ``config``, alone: the row it gives there."""
    spec, robot, truth, rng = _arm_setup(config, arm)
    for _ in range(index):
        _draw(spec, robot, truth, rng)
    return run_trial(spec, robot, truth, rng, config)


def run_contact_scene(config: ContactSceneConfig | None = None) -> dict[str, Any]:
    """Every arm's trials: ``{"settings", "arms": {name: {"summary", "rows"}}, "seconds"}``."""
    config = ContactSceneConfig() if config is None else config
    t0 = time.perf_counter()
    out: dict[str, Any] = {"settings": _settings(config), "arms": {}}
    for name in config.arms:
        arm, robot, truth, rng = _arm_setup(config, name)
        rows = [run_trial(arm, robot, truth, rng, config) for _ in range(config.trials)]
        out["arms"][name] = {"summary": summarise(rows, arm.links), "rows": rows}
    out["seconds"] = round(time.perf_counter() - t0, 1)
    return out


def _settings(config: ContactSceneConfig) -> dict[str, Any]:
    return {
        **asdict(config),
        "period_s": T,
        "gap_m": GAP,
        "push_m": PUSH,
        "observer_gain_per_s": OBSERVER_GAIN,
        "residual_noise_Nm": round(
            float(config.sensor_noise * np.sqrt(T * OBSERVER_GAIN / (2 + T * OBSERVER_GAIN))), 4
        ),
        "end_compliance_m_per_N": END_COMPLIANCE,
        "end_rotation_compliance_rad_per_Nm": END_ROTATION_COMPLIANCE,
        "normal_compliance_m_per_N": NORMAL_COMPLIANCE,
        "tangent_compliance_m_per_N": TANGENT_COMPLIANCE,
        "contact_weight": CONTACT_WEIGHT,
        "arms_settings": {
            a: {
                "null_compliance": contact_arm(a).null_compliance,
                "damping": contact_arm(a).damping,
                "hold_s": contact_arm(a).hold,
                "rest_speed_rad_per_s": contact_arm(a).rest_speed,
            }
            for a in config.arms
        },
        "tank_J": TANK,
        "settle_max_s": SETTLE_MAX,
        "contact_model": "Drake point contact, discrete plant (1 ms), friction 0.5, self-collisions filtered",
    }


def _plain(value: Any) -> Any:
    """``value`` with numpy arrays and scalars as lists and floats (for JSON)."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    return value


def contact_scene(out_dir: str | Path, config: ContactSceneConfig | None = None, command: str = "") -> dict[str, Any]:
    """Run the scene and write ``contact.json``, two figures and ``report.html`` into ``out_dir``.

    Returns:
        ``{what: path}`` of the files written, and ``"results"``: the result itself.
    """
    from ..output import staged_output
    from ..report.contact import contact_figures, contact_report

    result = _plain(run_contact_scene(config))
    with staged_output(out_dir, command) as stage:
        path = stage / "contact.json"
        path.write_text(json.dumps({"command": command, **result}, indent=1) + "\n")
        figures = contact_figures(stage, result)
        contact_report(stage, result, {"json": path, **figures}, command)
    out = Path(out_dir)
    return {
        "json": out / "contact.json",
        **{k: out / p.name for k, p in figures.items()},
        "report": out / "report.html",
        "results": result,
    }

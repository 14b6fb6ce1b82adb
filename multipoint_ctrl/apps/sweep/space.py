"""The scenario space of the sweeps: small frozen, seeded scenarios and what a worker builds from them.

A :class:`Scenario` holds everything a run needs as plain numbers: the arm, the equilibrium
``q_c`` (sampled in the joint limits, with ``cond(J)`` recorded), the compliance points (link,
offset, rows, desired compliance, weight, task frame), the obstacles placed at a gap around the
first virtual point, the disturbance (point, direction, magnitude, pulse or step), the damping and
the controller settings (gains, period). Scenario ``i`` of a space is drawn from
``numpy.random.default_rng([seed, i])`` alone, so it does not depend on how many are drawn, and a
worker rebuilds it from the record without any random numbers (:func:`build`).

Spaces (:data:`SPACES`):

- ``"paper"``: the paper's six-link arm; scenario 0 is the paper's own setup (Fig. 3-5);
- ``"panda"``: the Panda, gravity compensated, a sphere near a virtual point;
- ``"arms"``: the arms of :data:`ARMS_SPACE` in turn: every arm of
  :data:`multipoint_ctrl.kinematics.robots.ARMS`. The TIAGo arm's light wrist links make its closed
  loop stiff: the default explicit integrator (RK3) takes 35 s for 0.1 s simulated at b = 9, so its
  scenarios run on the integrator of :data:`STIFF_ARMS` (Radau3, implicit: 0.8-2.7 s a run of two
  3 s loops) with the continuous controller (sampled at 1 kHz, no integrator got past 10 ms of
  simulated time in 15 s).

The obstacles are placed around the first virtual point at ``q_c``; where they overlap another
link at rest, ``q_c`` and the points are drawn again (up to :data:`ATTEMPTS` times), and so are
the layouts that are singular at ``q_c`` in a share :data:`FULL_RANK_SHARE` of the scenarios.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np

from ...errors import InputError
from ...kinematics import robots
from ...kinematics.multipoint import MultiPointCompliance, active_stiffness
from ...kinematics.obstacles import ObstacleScene, normal_task_frame
from ...kinematics.robot_model import RobotModel
from ..scenarios import (
    PAPER_COMPLIANCE_END,
    PAPER_COMPLIANCE_V1,
    PAPER_FORCE,
    PAPER_OBSTACLE_CLEARANCE,
    PAPER_OBSTACLE_SIZE,
    PAPER_Q_C,
    PAPER_V1_FRAME,
    PAPER_V1_OFFSET,
    link3_rotation,
)
from .records import DEFAULT_DURATION, ObstacleSpec, PointSpec, Scenario, as_matrix3, as_tuple

__all__ = [
    "SPACES",
    "ARMS_SPACE",
    "STIFF_ARMS",
    "ATTEMPTS",
    "FULL_RANK_SHARE",
    "PLANAR_ARMS",
    "PointSpec",
    "ObstacleSpec",
    "Scenario",
    "Built",
    "sample_scenario",
    "sample_scenarios",
    "build",
    "arm_links",
]

SPACES = ("paper", "panda", "arms")
#: the arms of the "arms" space
ARMS_SPACE = tuple(robots.ARMS)
#: the arms whose closed loops are stiff, and the integrator their scenarios run on (continuous controller)
STIFF_ARMS = {"tiago_arm": "radau3"}
#: draws of ``q_c`` and the points before a scenario whose obstacles overlap the arm at rest is kept
ATTEMPTS = 20
#: the share of scenarios drawn again until the stacked Jacobian has full rank at ``q_c``; the
#: others keep the point layout drawn first, singular or not
FULL_RANK_SHARE = 0.8
#: the arms whose points control planar rows (x, y, rotation about z)
PLANAR_ARMS = ("planar_6link", "planar_7link")
#: the pulse: on from 0.1 s for 0.1 s (as in ``reproduce``); the step is held from 0.1 s [s]
T_ON, PULSE_DURATION = 0.1, 0.1


@dataclass(eq=False)
class Built:
    """What a run needs, built from a :class:`Scenario`: the two controllers and the obstacle scene."""

    robot: RobotModel
    multi_point: MultiPointCompliance
    baseline: MultiPointCompliance
    scene: ObstacleScene
    moving_links: tuple[str, ...]


@cache
def _robot(arm: str) -> RobotModel:
    return robots.load(arm)


def arm_links(robot: RobotModel, end_frame: str) -> list[str]:
    """The body frame that each of the arm's joints moves, in chain order, then ``end_frame``.

    Args:
        robot: the arm.
        end_frame: the end-effector's frame (``robots.ARMS[name].end_frame``).

    Returns:
        ``m + 1`` frame names: the child link of joint 1 .. m, and the end frame.
    """
    model = robot.model
    out = []
    for j in range(1, model.njoints):
        body = next(f.name for f in model.frames if f.parentJoint == j and f.type.name == "BODY")
        out.append(body)
    return [*out, end_frame]


def _segments(robot: RobotModel, q: np.ndarray, end_frame: str) -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]:
    """(link, R_WL, p_WL, p_W of the next link's origin) for every link with a segment longer than 5 cm."""
    robot.update(q)
    names = arm_links(robot, end_frame)
    poses = [robot.frame_pose(robot.frame_id(n)) for n in names]
    out = []
    for k in range(len(names) - 1):
        (R, p), (_, p_next) = poses[k], poses[k + 1]
        if np.linalg.norm(p_next - p) > 0.05:
            out.append((names[k], R, p, p_next))
    return out


def _loguniform(rng: np.random.Generator, lo: float, hi: float, size: int | None = None) -> Any:
    return np.exp(rng.uniform(np.log(lo), np.log(hi), size))


def _sample_q(rng: np.random.Generator, robot: RobotModel, q_home: np.ndarray) -> np.ndarray:
    """Half near the home pose (0.4 rad spread), half uniform in the limits (infinite ones cut at +-pi)."""
    lo = np.maximum(robot.q_lower, -np.pi)
    hi = np.minimum(robot.q_upper, np.pi)
    if rng.uniform() < 0.5:
        return np.clip(q_home + rng.normal(0.0, 0.4, q_home.size), lo, hi)
    return rng.uniform(lo, hi)


def _cond(mp: MultiPointCompliance, q: np.ndarray) -> float:
    s = np.linalg.svd(mp.jacobian(q), compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 1e-12 * s[0] else float("inf")


def _paper_scenario(seed: int) -> Scenario:
    robot = _robot("planar_6link")
    q = np.array(PAPER_Q_C)
    R = link3_rotation(q)
    end = PointSpec("end", "tip", (0.0, 0.0, 0.0), "planar", as_tuple(PAPER_COMPLIANCE_END))
    v1 = PointSpec(
        "v1", PAPER_V1_FRAME, as_tuple(PAPER_V1_OFFSET), "planar", as_tuple(PAPER_COMPLIANCE_V1), R_WT=as_matrix3(R)
    )
    obstacles = _planar_boxes(robot, q, v1, PAPER_OBSTACLE_CLEARANCE, PAPER_OBSTACLE_SIZE)
    force = np.array(PAPER_FORCE)
    mp = MultiPointCompliance(robot, [end.point(), v1.point()], null_compliance=0.1)
    return Scenario(
        f"paper-s{seed}-{0:06d}", "paper", seed, 0, "planar_6link", as_tuple(q), _cond(mp, q), (end, v1), 0.1,
        PAPER_OBSTACLE_CLEARANCE, obstacles, "end", as_tuple(force / np.linalg.norm(force)),
        float(np.linalg.norm(force)), "pulse", 1.0, "desired", None, False,
    )  # fmt: skip


def _planar_boxes(robot: RobotModel, q: np.ndarray, v1: PointSpec, gap: float, size: Any) -> tuple[ObstacleSpec, ...]:
    """Two boxes aligned with v1's link, one on each side, ``gap`` from v1 to each near face."""
    robot.update(q)
    R_WL, p_WL = robot.frame_pose(robot.frame_id(v1.frame))
    p_WV = p_WL + R_WL @ np.array(v1.offset)
    y = R_WL[:, 1]
    s = np.asarray(size, dtype=float)
    off = gap + s[1] / 2
    return (
        ObstacleSpec("obstacle_left", "box", as_tuple(s), as_matrix3(R_WL), as_tuple(p_WV + off * y)),
        ObstacleSpec("obstacle_right", "box", as_tuple(s), as_matrix3(R_WL), as_tuple(p_WV - off * y)),
    )


def _moving_clearance(scene: ObstacleScene, q: np.ndarray) -> float:
    model = scene.robot.model
    return min(
        (c.distance for c in scene.closest_points(q) if model.frames[model.getFrameId(c.link)].parentJoint > 0),
        default=float("inf"),
    )


def _draw_geometry(
    rng: np.random.Generator, arm: str
) -> tuple[np.ndarray, PointSpec, list[PointSpec], float, tuple[ObstacleSpec, ...]]:
    """``q_c``, the end-point, the virtual points, the gap and the obstacles of one draw."""
    robot = _robot(arm)
    spec = robots.ARMS[arm]
    planar = arm in PLANAR_ARMS
    q = _sample_q(rng, robot, np.array(spec.q_home))
    segs = _segments(robot, q, spec.end_frame)
    if len(segs) < 2:
        raise InputError(f"arm: expected at least two links longer than 5 cm, got {len(segs)} for {arm!r}")
    # the end-point, then one or two virtual points on distinct links, each on a link moved by at
    # least as many joints as the point has rows
    if planar:
        end = PointSpec("end", spec.end_frame, (0.0,) * 3, "planar", as_tuple(_loguniform(rng, 0.005, 0.05, 3)))
    else:
        axes = "spatial" if rng.uniform() < 0.5 else "translation"
        c = _loguniform(rng, 0.001, 0.01, 3)
        if axes == "spatial":
            c = np.concatenate([c, _loguniform(rng, 0.01, 0.1, 3)])
        end = PointSpec("end", spec.end_frame, (0.0,) * 3, axes, as_tuple(c))
    n_virtual = 1 if rng.uniform() < 0.7 else 2
    model = robot.model
    behind = [model.frames[model.getFrameId(seg[0])].parentJoint for seg in segs]
    virtual: list[PointSpec] = []
    normal = np.zeros(3)
    used: set[int] = set()
    for k in range(1, n_virtual + 1):
        wide = rng.uniform() < 0.6
        rows: str | tuple[int, ...] = ("planar" if planar else "translation") if wide else (1,)
        n_rows = 3 if wide else 1
        candidates = [i for i in range(len(segs)) if behind[i] >= n_rows and i not in used]
        if not candidates:
            break
        li = int(rng.choice(candidates))
        used.add(li)
        name, R_WL, p_WL, p_next = segs[li]
        t = rng.uniform(0.25, 0.75)
        p_WV = p_WL + t * (p_next - p_WL)
        axis = (p_next - p_WL) / np.linalg.norm(p_next - p_WL)
        if planar:
            R_WT = R_WL  # x along the link, y across it, towards the obstacles
            c = [_loguniform(rng, 0.01, 0.05), _loguniform(rng, 0.001, 0.01), _loguniform(rng, 0.005, 0.05)]
        else:
            d = rng.normal(size=3)
            d -= (d @ axis) * axis
            normal_k = d / np.linalg.norm(d)
            R_WT = normal_task_frame(normal_k, reference=axis)  # y along the normal, z along the link
            c = [_loguniform(rng, 0.002, 0.02), _loguniform(rng, 0.0005, 0.005), _loguniform(rng, 0.002, 0.02)]
            if k == 1:
                normal = normal_k
        c = c if wide else [c[1]]
        weight = float(_loguniform(rng, 0.1, 10.0))
        offset = R_WL.T @ (p_WV - p_WL)
        virtual.append(PointSpec(f"v{k}", name, as_tuple(offset), rows, as_tuple(c), weight, as_matrix3(R_WT)))
    gap = float(rng.uniform(0.03, 0.12))
    if planar:
        obstacles = _planar_boxes(robot, q, virtual[0], gap, (0.1, 0.1, 0.1))
    else:
        robot.update(q)
        R_WL, p_WL = robot.frame_pose(robot.frame_id(virtual[0].frame))
        p_WV = p_WL + R_WL @ np.array(virtual[0].offset)
        r = float(rng.uniform(0.03, 0.08))
        obstacles = (
            ObstacleSpec("obstacle", "sphere", (r,), as_matrix3(np.eye(3)), as_tuple(p_WV + (gap + r) * normal)),
        )
    return q, end, virtual, gap, obstacles


def sample_scenario(space: str, seed: int, index: int, *, duration: float | None = None) -> Scenario:
    """Scenario ``index`` of ``space``, drawn from ``default_rng([seed, index])``.

    Args:
        space: one of :data:`SPACES`.
        seed: the sweep's seed (a non-negative integer).
        index: the scenario's number (non-negative).
        duration: simulated time [s] (default :data:`DEFAULT_DURATION`).

    Returns:
        The scenario; ``sample_scenario("paper", s, 0)`` is the paper's own setup.

    Raises:
        InputError: an unknown space, or a negative seed or index.
    """
    if space not in SPACES:
        raise InputError(f"space: expected one of {', '.join(SPACES)}, got {space!r}")
    if int(seed) < 0 or int(index) < 0:
        raise InputError(f"seed, index: expected non-negative integers, got {seed!r}, {index!r}")
    seed, index = int(seed), int(index)
    dur = DEFAULT_DURATION if duration is None else float(duration)
    if space == "paper" and index == 0:
        sc = _paper_scenario(seed)
        return Scenario(**{**asdict_shallow(sc), "duration": dur})
    rng = np.random.default_rng([seed, index])
    arms = {"paper": ["planar_6link"], "panda": ["panda"], "arms": list(ARMS_SPACE)}[space]
    arm = arms[index % len(arms)]
    robot = _robot(arm)
    planar = arm in PLANAR_ARMS
    full_rank = rng.uniform() < FULL_RANK_SHARE
    for _ in range(ATTEMPTS):
        q, end, virtual, gap, obstacles = _draw_geometry(rng, arm)
        mp = MultiPointCompliance(robot, [p.point() for p in (end, *virtual)])
        if full_rank and not np.isfinite(_cond(mp, q)):
            continue
        if _moving_clearance(ObstacleScene(robot, [o.obstacle() for o in obstacles]), q) > 0.0:
            break
    null = float(_loguniform(rng, 0.02, 0.5))
    mp = MultiPointCompliance(robot, [p.point() for p in (end, *virtual)], null_compliance=null)
    at_end = rng.uniform() < 0.8
    if planar:
        a = rng.uniform(0, 2 * np.pi)
        direction = np.array([np.cos(a), np.sin(a), 0.0])
        magnitude = float(_loguniform(rng, 1.0, 30.0))
        damping = float(_loguniform(rng, 0.3, 3.0))
    else:
        d = rng.normal(size=3)
        direction = d / np.linalg.norm(d)
        magnitude = float(_loguniform(rng, 2.0, 30.0))
        damping = float(_loguniform(rng, 1.0, 10.0))
    return Scenario(
        id=f"{space}-s{seed}-{index:06d}",
        space=space,
        seed=seed,
        index=index,
        arm=arm,
        q_c=as_tuple(q),
        cond_J=_cond(mp, q),
        points=(end, *virtual),
        null_compliance=null,
        gap=gap,
        obstacles=obstacles,
        disturbance_point="end" if at_end else "v1",
        force_direction=as_tuple(direction),
        force_magnitude=magnitude,
        profile="pulse" if rng.uniform() < 0.5 else "step",
        damping=damping,
        gains=str(rng.choice(["desired", "measured", "fixed"], p=[0.5, 0.3, 0.2])),
        period=None if rng.uniform() < 0.8 or arm in STIFF_ARMS else 1e-3,
        gravity_compensation=not planar,
        duration=dur,
        integrator=STIFF_ARMS.get(arm, "runge_kutta3"),
    )


def asdict_shallow(sc: Scenario) -> dict[str, Any]:
    """The scenario's fields, not copied (its points and obstacles stay records)."""
    return {k: getattr(sc, k) for k in sc.__dataclass_fields__}


def sample_scenarios(
    space: str, n: int, seed: int = 0, *, start: int = 0, duration: float | None = None
) -> list[Scenario]:
    """Scenarios ``start .. start + n - 1`` of ``space`` (see :func:`sample_scenario`).

    Args:
        space: one of :data:`SPACES`.
        n: how many (positive).
        seed: the sweep's seed.
        start: the first index.
        duration: simulated time of each run [s] (default :data:`DEFAULT_DURATION`).

    Returns:
        The scenarios, in index order; the first ``k`` of ``n`` are those of a sweep of ``k``.
    """
    if int(n) < 1:
        raise InputError(f"n: expected a positive number of scenarios, got {n!r}")
    return [sample_scenario(space, seed, i, duration=duration) for i in range(start, start + int(n))]


def build(sc: Scenario) -> Built:
    """The controllers and the obstacle scene of a scenario (no random numbers: the same on any worker).

    Args:
        sc: the scenario.

    Returns:
        Multi-point control (every point), its active-stiffness baseline (the end-point alone, the
        same null-space compliance) and the :class:`ObstacleScene` of the arm and the obstacles.
    """
    robot = _robot(sc.arm)
    mp = MultiPointCompliance(robot, [p.point() for p in sc.points], null_compliance=sc.null_compliance)
    baseline = active_stiffness(mp, null_compliance=sc.null_compliance)
    scene = ObstacleScene(robot, [o.obstacle() for o in sc.obstacles])
    model = scene.robot.model
    moving = tuple(ln for ln in scene.links if model.frames[model.getFrameId(ln)].parentJoint > 0)
    return Built(robot, mp, baseline, scene, moving)

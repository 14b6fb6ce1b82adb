"""The FR3 node (``multipoint-ctrl franka``) through pylibfranka against franka-sim, the robot's checks on.

franka-sim serves a MuJoCo FR3 behind Franka's network protocol with its communication-constraint
and motion-limit checks enforced, so a command above 1000 N m/s or 20 lost cycles stop the motion
as the robot does. Every assertion is on simulated time (the sim slows down under load).

The push run (one node run, several tests): the arm starts at the ready pose, the points file's
equilibrium 0.03 rad away on joints 1 and 4 (the node must ramp to it, 0.999 N m a tick at most),
then 20 N sideways on the hand's TCP, released, and the return. The sim's joints have Coulomb
friction (the MJCF's ``frictionloss``: 1.137 N m on joints 1-4, 0.763, 0.44, 0.248 on 5-7), so at
rest the spring balances the push only to within it: the tolerances below are that friction.
"""

from __future__ import annotations

import signal
import subprocess
import time

import numpy as np
import pytest
from franka_sim_harness import TORQUE_STEP, FrankaSim, node_command

import multipoint_ctrl as mpc
from multipoint_ctrl.apps.nodes.points_file import load_points_file
from multipoint_ctrl.kinematics import robots

#: The MJCF's Coulomb friction per joint [N m] (urdf/fr3/fr3.xml: frictionloss) and viscous damping [N m s/rad]
FRICTION = np.array([1.137, 1.137, 1.137, 1.137, 0.763, 0.44, 0.248])
JOINT_DAMPING = 0.21
OFFSET = np.array([0.03, 0.0, 0.0, 0.03, 0.0, 0.0, 0.0])
FORCE = np.array([0.0, 20.0, 0.0])
PUSH_AT, PUSH_FOR, RUN = 2.0, 2.0, 6.5  # [s] of simulated time
#: How many physics steps (1 ms) a command may lag the state it was computed from (measured on 2 cores:
#: 3.4 on average, with a jitter of about 1.5)
LAG = 10

POINTS = """
robot = "fr3"
q_equilibrium = {q_c}
null_compliance = 0.1
damping = 2.0
{extra}

[[points]]
name = "hand"
frame = "fr3_hand_tcp"
axes = "spatial"
compliance = [0.002, 0.002, 0.002, 0.05, 0.05, 0.05]
task_frame = "world"

[[points]]
name = "elbow"
frame = "fr3_link4"
axes = ["y"]
compliance = [0.001]
task_frame = "world"
"""


def points_file(path, q_c, extra: str = ""):
    path.write_text(POINTS.format(q_c=list(map(float, q_c)), extra=extra))
    return path


def start_node(path, *args: str) -> subprocess.Popen:
    cmd = node_command("--robot-ip", "127.0.0.1", "--points", str(path), *args)
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def read_until(proc: subprocess.Popen, text: str, timeout: float = 60.0) -> list[str]:
    """The node's lines up to the first that holds ``text``."""
    lines, deadline = [], time.monotonic() + timeout
    assert proc.stdout is not None
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line.rstrip())
        if text in line:
            return lines
    pytest.fail(f"the node never said {text!r}:\n" + "\n".join(lines))


@pytest.fixture(scope="module")
def push_run(sim_python, tmp_path_factory):
    """The push run: the node's output and exit status, the physics log, the push's window."""
    tmp = tmp_path_factory.mktemp("push")
    q0 = robots.FR3_Q_READY
    q_c = q0 + OFFSET
    path = points_file(tmp / "fr3.toml", q_c)
    sim = FrankaSim(sim_python, tmp, embedded=True, q0=q0)
    try:
        node = start_node(path, "--duration", str(RUN))
        lines = read_until(node, "controller:")
        t_on, t_off = sim.push(np.r_[FORCE], after=PUSH_AT, duration=PUSH_FOR)
        out, _ = node.communicate(timeout=120)
        lines += out.splitlines()
    finally:
        log = sim.stop()
    assert log is not None
    return {
        "status": node.returncode,
        "lines": lines,
        "log": log,
        "t_on": t_on,
        "t_off": t_off,
        "q_c": q_c,
        "path": path,
    }


def window(log, t0: float, t1: float) -> np.ndarray:
    return (log["t"] >= t0) & (log["t"] < t1)


def test_the_run_ends_cleanly_without_a_reflex(push_run):
    assert push_run["status"] == 0, "\n".join(push_run["lines"])
    text = "\n".join(push_run["lines"])
    assert "motion finished (duration)" in text and "robot stopped" not in text
    assert sum(line.startswith("t ") for line in push_run["lines"]) >= 4  # a line a second


def test_never_more_than_one_newton_metre_per_tick(push_run):
    """Every torque command the robot received, against the one before (the first against 0)."""
    log = push_run["log"]
    tau = np.vstack([np.zeros(7), log["command_tau"]])
    steps = np.abs(np.diff(tau, axis=0))
    assert len(log["command_tau"]) > 0.9 * RUN * 1000
    assert steps.max() <= TORQUE_STEP + 1e-5, steps.max()  # (the wire's float32 rounding)
    assert steps.max() > 0.99  # the ramp to q_c did press the limit


def spring(q_c):
    mp = load_points_file_mp()
    return mp, mp.solve(q_c).K_joint


def load_points_file_mp():
    return mpc.MultiPointCompliance(
        robots.load("fr3"),
        [
            mpc.CompliancePoint("hand", "fr3_hand_tcp", axes="spatial", compliance=[0.002] * 3 + [0.05] * 3),
            mpc.CompliancePoint("elbow", "fr3_link4", axes=[1], compliance=[0.001]),
        ],
        null_compliance=0.1,
    )


def inertial(log, w) -> np.ndarray:
    """The largest |M ddq| per joint [N m] over a window (ddq differenced over 20 ms, the FR3's model)."""
    q, dq = log["q"][w], log["dq"][w]
    ddq = (dq[20:] - dq[:-20]) / (log["t"][w][20:] - log["t"][w][:-20])[:, None]
    robot = robots.load("fr3")
    return np.max([np.abs(robot.mass_matrix(qk) @ a) for qk, a in zip(q[20::50], ddq[::50], strict=True)], axis=0)


def test_the_file_is_the_one_the_node_read(push_run):
    pf = load_points_file(push_run["path"])
    np.testing.assert_array_equal(pf.q_equilibrium, push_run["q_c"])
    K_file = pf.compliance().solve(push_run["q_c"]).K_joint
    np.testing.assert_allclose(K_file, spring(push_run["q_c"])[1], rtol=1e-12, atol=1e-9)


def test_it_holds_the_equilibrium_before_the_push(push_run):
    """At rest before the push the spring holds q_c to within what friction can hold: |K (q - q_c)| <= f."""
    log, q_c = push_run["log"], push_run["q_c"]
    _, K = spring(q_c)
    w = window(log, push_run["t_on"] - 0.3, push_run["t_on"])
    assert w.sum() > 250 and log["torque_mode"][w].all()
    residual = np.abs(K @ (log["q"][w] - q_c).T).max(axis=1)
    slack = np.abs(2.0 * log["dq"][w]).max(axis=0) + inertial(log, w)  # damping and inertia while it settles
    assert (residual <= FRICTION + slack + 0.01).all(), (residual, slack)
    assert np.abs(log["q"][w][0] - robots.FR3_Q_READY).max() > 0.02  # it did move off the start pose


def test_a_push_on_the_hand_is_answered_with_the_compliance_asked(push_run):
    """Settled under 20 N: the torque is the law's, it balances J^T F to within friction, and the hand
    moves C* F (40 mm sideways) to within what friction can hold (J C_j f, from the model)."""
    log, q_c = push_run["log"], push_run["q_c"]
    mp, K = spring(q_c)
    settled = window(log, push_run["t_off"] - 0.3, push_run["t_off"])
    rest = window(log, push_run["t_on"] - 0.3, push_run["t_on"])
    assert log["push"][settled].all() and not log["push"][rest].any()
    q, dq, tau = log["q"][settled], log["dq"][settled], log["tau"][settled]
    assert np.abs(dq).max() < 0.02
    # the law: tau = -K (q - q_c) - B dq (B = 2 I) of a state at most LAG steps old (the loop's delay)
    all_law = -(K @ (log["q"] - q_c).T).T - 2.0 * log["dq"]
    k = np.flatnonzero(settled)
    recent = np.stack([all_law[k - d] for d in range(LAG + 1)])
    lo, hi = recent.min(axis=0), recent.max(axis=0)
    assert ((tau >= lo - 1e-4) & (tau <= hi + 1e-4)).all(), np.abs(tau - all_law[k]).max(axis=0)
    # statics: tau + J^T F - D dq + friction = 0
    robot, tcp = mp.robot, mp.robot.frame_id("fr3_hand_tcp")
    worst = np.zeros(7)
    for qk, dqk, tk in zip(q[::50], dq[::50], tau[::50], strict=True):
        robot.update(qk)
        JT_F = robot.frame_jacobian(tcp)[:3].T @ FORCE
        worst = np.maximum(worst, np.abs(tk + JT_F - JOINT_DAMPING * dqk))
    slack = inertial(log, settled)
    assert (worst <= FRICTION + slack + 0.01).all(), (worst, slack)
    # the hand: C* F from the rest before the push
    robot.update(log["q"][rest].mean(axis=0))
    p_rest = robot.frame_pose(tcp)[1]
    robot.update(q.mean(axis=0))
    moved = robot.frame_pose(tcp)[1] - p_rest
    sol = mp.solve(q_c)
    J = mp.jacobian(q_c)
    bound = np.abs(J[:3] @ sol.C_joint) @ (2 * FRICTION)  # the friction at rest and under the push
    expected = 0.002 * FORCE
    assert np.abs(moved - expected).max() <= bound.max(), (moved, bound)
    assert moved[1] > 0.5 * expected[1] and bound[1] < 0.5 * expected[1], (moved, bound)


def test_it_returns_to_rest_after_the_push(push_run):
    log, q_c = push_run["log"], push_run["q_c"]
    _, K = spring(q_c)
    end = log["t"][log["torque_mode"]].max()
    w = window(log, end - 0.3, end)
    assert end - push_run["t_off"] > 2.0
    residual = np.abs(K @ (log["q"][w] - q_c).T).max(axis=1)
    slack = np.abs(2.0 * log["dq"][w]).max(axis=0) + inertial(log, w)
    assert (residual <= FRICTION + slack + 0.01).all(), (residual, slack)


def test_a_step_with_the_limit_off_is_a_reflex_named_with_exit_3(franka_sim, tmp_path):
    """torque_rate_limit far above the robot's ([controller] table): the first tick's step to K (q - q_c)
    trips the robot; with --recover the node clears the error before it exits."""
    sim = franka_sim()
    q_c = np.array([0.0, 0.0, 0.0, -1.57, 0.0, 1.57, 0.785]) + 0.05  # franka-sim's start pose, off by 0.05 rad
    path = points_file(tmp_path / "step.toml", q_c)
    path.write_text(
        path.read_text().replace("\n[[points]]", "\n[controller]\ntorque_rate_limit = 1e6\n\n[[points]]", 1)
    )
    node = start_node(path, "--duration", "3", "--recover")
    out, _ = node.communicate(timeout=60)
    assert node.returncode == 3, out
    assert "above the robot's 1000 N m/s" in out
    assert "reflex" in out and "controller_torque_discontinuity" in out, out
    assert "automatic_error_recovery: done" in out, out
    assert sim.proc.poll() is None


def test_a_stalled_tick_is_the_communication_error(franka_sim, tmp_path):
    """The node stopped (SIGSTOP) for 100 ms: more than 20 lost cycles, the robot stops the motion."""
    franka_sim()
    path = points_file(tmp_path / "hold.toml", [0.0, 0.0, 0.0, -1.57, 0.0, 1.57, 0.785])
    node = start_node(path, "--duration", "20")
    read_until(node, "t   1.00 s")
    node.send_signal(signal.SIGSTOP)
    time.sleep(0.1)
    node.send_signal(signal.SIGCONT)
    out, _ = node.communicate(timeout=60)
    assert node.returncode == 3, out
    assert "communication error" in out and "communication_constraints_violation" in out, out


def test_ctrl_c_finishes_the_motion(franka_sim, tmp_path):
    import pylibfranka

    franka_sim()
    path = points_file(tmp_path / "hold.toml", [0.0, 0.0, 0.0, -1.57, 0.0, 1.57, 0.785])
    node = start_node(path)
    read_until(node, "t   1.00 s")
    node.send_signal(signal.SIGINT)
    out, _ = node.communicate(timeout=60)
    assert node.returncode == 0, out
    assert "motion finished (Ctrl-C)" in out, out
    state = pylibfranka.Robot("127.0.0.1", pylibfranka.RealtimeConfig.kIgnore).read_once()
    assert state.robot_mode == pylibfranka.RobotMode.Idle
    assert not bool(state.last_motion_errors), str(state.last_motion_errors)

"""The FR3 node: the compliance tick inside libfranka's 1 kHz torque loop, through Franka's pylibfranka.

The only module of multipoint_ctrl that imports ``pylibfranka`` (the ``[franka]`` extra). Each tick
it reads ``q``, ``dq`` and ``tau_J_d`` from ``readOnce()``, runs :class:`~.tick.FrankaTick` and
writes the torque with ``writeOnce``. It

- connects with ``RealtimeConfig.kIgnore`` (no real-time kernel asked for) and waits for the robot
  to be ready (``robot_mode`` Idle); a robot in reflex is recovered
  (``automatic_error_recovery``) only when asked (``recover=True``);
- stops on a reflex or a communication error (``ControlException``, ``NetworkException``; also a
  refused ``CommandException``), names the error the robot reports and returns
  :data:`EXIT_ROBOT_ERROR`;
- on Ctrl-C (SIGINT) or at the end of ``duration`` (robot time) sends its last torque with
  ``motion_finished``, which hands the arm back to the robot's own controller, and returns 0;
- says one line a second.
"""

from __future__ import annotations

import gc
import math
import signal
import time
from collections.abc import Callable
from types import FrameType
from typing import Any

import numpy as np
import pylibfranka as franka

from ..control.config import ControllerConfig
from ..errors import InputError
from ..kinematics.multipoint import MultiPointCompliance
from .tick import MAX_TORQUE_RATE, FrankaTick, external_torque_of

__all__ = ["run_fr3", "EXIT_ROBOT_ERROR", "MAX_START_OFFSET", "READY_TIMEOUT"]

#: The exit status on a reflex or a communication error.
EXIT_ROBOT_ERROR = 3
#: How far [rad] a given equilibrium may be from the arm's pose at start.
MAX_START_OFFSET = 0.1
#: How long [s] the node waits for the robot to be ready (robot_mode Idle).
READY_TIMEOUT = 10.0


def _errors(errors: Any) -> str:
    """The robot's active error flags, by name (``franka::Errors``)."""
    text = str(errors).strip()
    return text if text and text != "[]" else "none"


def _wait_ready(robot: franka.Robot, recover: bool, say: Callable[[str], None]) -> franka.RobotState | int:
    """The robot's state once it is Idle, or the exit status when it does not become so."""
    deadline = time.monotonic() + READY_TIMEOUT
    told = None
    while True:
        state = robot.read_once()
        mode = state.robot_mode
        if mode == franka.RobotMode.Idle:
            return state
        if mode == franka.RobotMode.Reflex:
            errors = _errors(state.last_motion_errors) + " / " + _errors(state.current_errors)
            if not recover:
                say(
                    f"the robot is in reflex mode ({errors}): not commanding it; run with --recover to clear "
                    "the error (automatic_error_recovery)"
                )
                return EXIT_ROBOT_ERROR
            say(f"the robot is in reflex mode ({errors}): automatic_error_recovery")
            robot.automatic_error_recovery()
            continue
        if told != mode:
            say(
                f"waiting up to {READY_TIMEOUT:.0f} s for the robot to be ready (robot_mode {mode.name}, expected Idle)"
            )
            told = mode
        if time.monotonic() > deadline:
            say(f"the robot did not become ready: robot_mode {mode.name} after {READY_TIMEOUT:.0f} s, expected Idle")
            return EXIT_ROBOT_ERROR
        time.sleep(0.05)


def run_fr3(
    robot_ip: str,
    mp: MultiPointCompliance,
    *,
    q_equilibrium: Any = None,
    config: ControllerConfig | None = None,
    duration: float | None = None,
    recover: bool = False,
    say: Callable[[str], None] = print,
) -> int:
    """Run the compliance controller on an FR3 until Ctrl-C, ``duration`` [s of robot time] or a robot error.

    Args:
        robot_ip: the robot's (or franka-sim's) address.
        mp: the arm (``robots.load("fr3")``) with its compliance points.
        q_equilibrium: ``q_c`` [rad]; None: the arm's pose at start.
        config: the controller options (:func:`~.tick.fr3_config`); None: the FR3's defaults.
        duration: stop after this much robot time [s]; None: until Ctrl-C.
        recover: clear a reflex (``automatic_error_recovery``) found at start or raised while running.
        say: where the node's lines go.

    Returns:
        0 after Ctrl-C or ``duration`` (the motion finished), :data:`EXIT_ROBOT_ERROR` on a reflex,
        a communication error or a robot that does not become ready.

    Raises:
        InputError: options the FR3 cannot run (gravity compensation, another period, ``load="port"``:
            the node has no wrench source), an equilibrium far from the arm's pose.
    """
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise InputError(f"duration: expected a positive number of seconds, got {duration!r}")
    if config is not None and config.load == "port":
        raise InputError(
            "config.load: expected None or 'estimated' on the FR3 node (it has no wrench source: 'estimated' reads "
            "the robot's tau_ext_hat_filtered; for a sensor of your own call FrankaTick with the wrenches), got 'port'"
        )
    say(f"connecting to the robot at {robot_ip} (libfranka {franka.__version__}, torque control, 1 kHz)")
    try:
        robot = franka.Robot(robot_ip, franka.RealtimeConfig.kIgnore)
    except franka.NetworkException as exc:
        say(f"could not connect to {robot_ip}: {exc}")
        return EXIT_ROBOT_ERROR
    ready = _wait_ready(robot, recover, say)
    if isinstance(ready, int):
        return ready
    q_now = np.array(ready.q, dtype=float)
    if q_equilibrium is None:
        q_c = q_now
        say("equilibrium: the arm's pose at start")
    else:
        q_c = np.asarray(q_equilibrium, dtype=float)
        off = float(np.abs(q_c - q_now).max()) if q_c.shape == q_now.shape else math.inf
        if off > MAX_START_OFFSET:
            raise InputError(
                f"q_equilibrium: expected within {MAX_START_OFFSET} rad of the arm's pose at start, got "
                f"{off:.3f} rad away (move the arm there first, or leave q_equilibrium out to hold the pose)"
            )
    tick = FrankaTick(mp, q_c, config)
    estimated = tick.config.load == "estimated"
    rate = tick.law.torque_rate_limit
    if rate is not None and np.any(rate > MAX_TORQUE_RATE):
        say(
            f"warning: torque_rate_limit {rate.tolist()} N m/s is above the robot's {MAX_TORQUE_RATE:g} N m/s: "
            "a step of more than 1 N m in a tick stops the robot (controller_torque_discontinuity)"
        )
    say(f"controller: {tick.config!r}; K_j solved at q_c = {np.round(q_c, 4).tolist()} rad")

    stop = {"asked": False}

    def on_sigint(signum: int, frame: FrameType | None) -> None:
        stop["asked"] = True

    previous = signal.signal(signal.SIGINT, on_sigint)
    gc.collect()
    gc.freeze()  # what exists now is never scanned again: the collector's passes in the loop stay short
    cost = np.zeros(1100)  # the compute time of each tick of the current second [s]
    n_cost = 0
    t_robot, next_line, ticks = 0.0, 1.0, 0
    reason = "duration"
    try:
        ctrl = robot.start_torque_control()
        while True:
            state, period = ctrl.readOnce()
            t_robot += period.to_sec()
            t0 = time.perf_counter()
            ext = external_torque_of(state.tau_ext_hat_filtered) if estimated else None
            tau = tick(state.q, state.dq, state.tau_J_d, ext, state.tau_J)
            command = franka.Torques(tau.tolist())
            finish = stop["asked"] or (duration is not None and t_robot >= duration)
            if finish:
                command.motion_finished = True
            ctrl.writeOnce(command)
            if n_cost < cost.size:
                cost[n_cost] = time.perf_counter() - t0
                n_cost += 1
            ticks += 1
            if finish:
                reason = "Ctrl-C" if stop["asked"] else "duration"
                break
            if t_robot >= next_line:
                c = cost[:n_cost] * 1e6
                counts = tick.counts
                say(
                    f"t {t_robot:6.2f} s  |q - q_c| {np.abs(np.array(state.q) - q_c).max():.4f} rad  "
                    f"|tau| {np.abs(tau).max():6.2f} N m  tank {tick.tank_level:.3f} J  "
                    f"tick {np.median(c):.0f}/{c.max():.0f} us (median/max)  "
                    f"success {state.control_command_success_rate:.3f}  "
                    f"limits {counts['saturation_count']}/{counts['rate_saturation_count']}  "
                    f"faults {counts['fault_count']}"
                )
                n_cost, next_line = 0, next_line + 1.0
    except (franka.ControlException, franka.NetworkException, franka.CommandException) as exc:
        if isinstance(exc, franka.NetworkException) or "communication_constraints_violation" in str(exc):
            kind = "communication error"
        elif isinstance(exc, franka.ControlException):
            kind = "reflex"
        else:
            kind = "command refused"
        detail = ""
        try:
            after = robot.read_once()
            detail = f"; robot errors: {_errors(after.last_motion_errors)}"
        except Exception as read_exc:  # the connection may be gone
            detail = f"; robot state unreadable: {read_exc}"
        say(f"robot stopped the motion after {t_robot:.3f} s ({ticks} ticks), {kind}: {exc}{detail}")
        if recover:
            try:
                robot.automatic_error_recovery()
                say("automatic_error_recovery: done")
            except Exception as rec_exc:
                say(f"automatic_error_recovery failed: {rec_exc}")
        return EXIT_ROBOT_ERROR
    finally:
        gc.unfreeze()
        signal.signal(signal.SIGINT, previous)
    say(f"motion finished ({reason}) after {t_robot:.3f} s of robot time, {ticks} ticks; counts {tick.counts}")
    return 0

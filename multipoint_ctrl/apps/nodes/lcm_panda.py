"""``multipoint-ctrl lcm panda``: the LCM node on a real Panda, or against the simulated station in-process.

:func:`run_panda_node` waits for drake-franka-driver's first status, takes the equilibrium (the
points file's, or the pose the arm is in), and answers each status with a torque command until
Ctrl-C, the end of ``duration`` or the loss of status, printing a line each second.
:func:`run_simulated` runs the same node against :func:`~multipoint_ctrl.drake.lcm_station.simulated_panda_station`
on ``memq://`` (hold, a push on the first point, then the station stops publishing) and reports
what the messages show.
"""

from __future__ import annotations

import gc
import math
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ...errors import InputError, MultipointCtrlError
from ...kinematics.robots import PANDA_Q_READY
from .lines import SecondLines
from .points_file import PointsFile

__all__ = [
    "run_panda_node",
    "run_simulated",
    "point_position",
    "status_line",
    "MAX_START_OFFSET",
    "FIRST_STATUS_TIMEOUT",
    "LOW_PASS_FREQ",
]

#: The largest joint offset [rad] between the file's equilibrium and the arm's pose at start.
MAX_START_OFFSET = 0.1
#: How long the node waits for the driver's first status [s].
FIRST_STATUS_TIMEOUT = 5.0
#: drake-franka-driver's ``--low_pass_freq`` default [Hz] (``drake.lcm.DRIVER_LOW_PASS_FREQ``; this
#: module imports pydrake only when it runs).
LOW_PASS_FREQ = 30.0


def _filter_words(low_pass_freq: float) -> str:
    if low_pass_freq >= 1000.0:
        return f"driver's --low_pass_freq {low_pass_freq:g} Hz: no filter"
    return f"driver's --low_pass_freq {low_pass_freq:g} Hz: libfranka filters each torque against the last"


def point_position(pf: PointsFile, mp: Any, q: np.ndarray, k: int = 0) -> np.ndarray:
    """The world position [m] of the file's ``k``-th point at ``q``."""
    point = pf.points[k]
    robot = mp.robot
    with mp.lock:
        robot.update(q)
        R, p = robot.frame_pose(robot.frame_id(point.frame))
        out: np.ndarray = np.asarray(p) + np.asarray(R) @ point.offset
    return out


_ROBOT_MODES = {0: "kOther", 1: "kIdle", 2: "kMove", 3: "kGuiding", 4: "kReflex", 5: "kUserStopped"}


def status_line(
    t: float,
    link: dict[str, float],
    status: dict[str, float],
    tau: np.ndarray,
    rates: tuple[float, float],
    unapplied: float = 0.0,
) -> str:
    """The node's line of each second: time [s], statuses and commands per second, torque, events.

    ``unapplied`` is the statuses of the last second whose ``joint_torque_desired`` is none of the
    node's commands as the driver applies them: the line says so where any is.
    """
    mode = _ROBOT_MODES.get(int(link["robot_mode"]), str(int(link["robot_mode"])))
    if link["commanding"]:
        state = "commanding"
    elif link["status_seen"] and mode != "kMove":
        state = f"NOT commanding: robot_mode {mode} (kIdle: a driver in status_only)"
    else:
        state = "NOT commanding"
    line = (
        f"t {t:7.1f} s | status {rates[0]:5.0f}/s | commands {rates[1]:5.0f}/s | max |tau| {np.abs(tau).max():5.2f} N m"
        f" | rate-limited {int(status['rate_saturation_count'])} | faults {int(status['fault_count'])} | {state}"
    )
    if unapplied > 0:
        line += (
            f" | {int(unapplied)} statuses show NO command of ours applied (expired: clocks or --expire_sec; or the "
            "driver's --low_pass_freq is not the node's)"
        )
    return line


def run_panda_node(
    pf: PointsFile,
    *,
    lcm_url: str | None = None,
    status_channel: str = "PANDA_STATUS",
    command_channel: str = "PANDA_COMMAND",
    duration: float | None = None,
    low_pass_freq: float = LOW_PASS_FREQ,
    say: Callable[[str], None] = print,
) -> int:
    """Run the node on the robot's bus until Ctrl-C, ``duration`` [s] or the loss of status.

    ``low_pass_freq`` [Hz] is the driver's ``--low_pass_freq`` (the same value: the node checks the
    loop with that filter, and recognises its commands in ``joint_torque_desired`` through it).

    Returns:
        0 when stopped by Ctrl-C or at the end of ``duration``, 3 when status stopped arriving.

    Raises:
        InputError: no status arrives, or the file's equilibrium is far from the arm's pose.
    """
    from ...drake.lcm import (
        DRIVER_EXPIRE_SEC,
        PandaLcmNode,
        lcm_controller_diagram,
        make_lcm,
        node_controller,
        wait_for_status,
    )

    config = pf.controller_config(node_controller(low_pass_freq=low_pass_freq))
    mp = pf.compliance()
    lcm = make_lcm(lcm_url)
    say(f"LCM {lcm.get_lcm_url() or 'default URL'}: status on {status_channel}, commands on {command_channel}, 1 kHz")
    say(_filter_words(low_pass_freq))
    say(f"waiting up to {FIRST_STATUS_TIMEOUT:.0f} s for drake-franka-driver's first status (torque mode)")
    first = wait_for_status(lcm, status_channel, FIRST_STATUS_TIMEOUT)
    if first is None:
        raise InputError(
            f"{status_channel}: expected lcmt_panda_status within {FIRST_STATUS_TIMEOUT:.0f} s, got none "
            "(is drake-franka-driver running with --control_mode=torque, on this LCM URL?)"
        )
    q_now = np.array(first.joint_position, dtype=float)
    if pf.q_equilibrium is None:
        q_c = q_now
        say("equilibrium: the arm's pose at start")
    else:
        q_c = pf.q_equilibrium
        off = float(np.abs(q_c - q_now).max())
        if off > MAX_START_OFFSET:
            raise InputError(
                f"q_equilibrium: expected within {MAX_START_OFFSET} rad of the arm's pose at start, got "
                f"{off:.3f} rad away (move the arm there first, or leave q_equilibrium out to hold the pose)"
            )
    diagram = lcm_controller_diagram(
        mp,
        q_c,
        lcm,
        status_channel=status_channel,
        command_channel=command_channel,
        low_pass_freq=low_pass_freq,
        controller=config,
    )
    node = PandaLcmNode(diagram, lcm, status_channel)
    gc.collect()
    gc.freeze()  # what exists now is never scanned again: the collector's passes in the loop stay short
    t0 = time.monotonic()
    next_line, last = t0 + 1.0, (0.0, 0.0, 0.0)
    code = 0
    try:
        while duration is None or time.monotonic() - t0 < duration:
            node.wait(1e-3)
            now = time.monotonic()
            if now >= next_line:
                link, status = node.link_status(), node.status()
                counts = (link["status_count"], link["command_count"], link["unapplied_count"])
                rates = (counts[0] - last[0], counts[1] - last[1])
                say(status_line(now - t0, link, status, node.torque(), rates, counts[2] - last[2]))
                last, next_line = counts, next_line + 1.0
            if node.link_status()["status_stopped"]:
                say(
                    f"no status for {DRIVER_EXPIRE_SEC:g} s at t = {now - t0:.3f} s: stopped commanding. "
                    "drake-franka-driver's control loop has most likely ended (it exits on an exception: a reflex, "
                    "an invalid command, a communication error; see its log); a driver still running applies "
                    "its last command until it is --expire_sec old, then holds with gravity and damping"
                )
                code = 3
                break
    except KeyboardInterrupt:
        say("Ctrl-C: stopped commanding")
    finally:
        gc.unfreeze()
    link = node.link_status()
    say(f"{int(link['command_count'])} commands answered {int(link['status_count'])} statuses")
    return code


def run_simulated(
    pf: PointsFile,
    *,
    duration: float = 3.0,
    push: Sequence[float] = (10.0, 0.0, 0.0),
    low_pass_freq: float = LOW_PASS_FREQ,
    say: Callable[[str], None] = print,
) -> dict[str, Any]:
    """The node against the simulated station on ``memq://``: hold, push the first point, then lose status.

    The arm starts at the equilibrium (the file's, or the ready pose). From ``duration / 3`` a
    force ``push`` [N] (world axes) acts on the file's first point; at ``duration - 0.2`` s the station
    stops publishing. ``low_pass_freq`` [Hz] is the driver's ``--low_pass_freq``, the node's and
    the station's. Returns the figures it prints.
    """
    from ...drake import Disturbance, Step
    from ...drake.lcm import PandaLcmNode, lcm_controller_diagram, make_lcm, node_controller
    from ...drake.lcm_station import run_with_station, simulated_panda_station

    if not math.isfinite(duration) or duration < 1.0:
        raise InputError(f"duration: expected at least 1 s for --simulated, got {duration!r}")
    config = pf.controller_config(node_controller(low_pass_freq=low_pass_freq))
    mp = pf.compliance()
    q_c = PANDA_Q_READY.copy() if pf.q_equilibrium is None else pf.q_equilibrium
    lcm = make_lcm("memq://")
    t_push, t_stop = duration / 3.0, duration - 0.2
    first = pf.points[0]
    disturbance = Disturbance(first.frame, offset=first.offset, force=np.asarray(push, float), profile=Step(t_push))
    say(f"in-process bus memq://: status on PANDA_STATUS, commands on PANDA_COMMAND, 1 kHz, {duration:g} s simulated")
    say(f"push {list(push)} N on {first.name!r} from {t_push:.2f} s; the station stops publishing at {t_stop:.2f} s")
    say(_filter_words(low_pass_freq))
    diagram = lcm_controller_diagram(mp, q_c, lcm, low_pass_freq=low_pass_freq, controller=config)
    node = PandaLcmNode(diagram, lcm)
    station = simulated_panda_station(lcm, mp.robot, q0=q_c, disturbance=disturbance, low_pass_freq=low_pass_freq)
    p0 = point_position(pf, mp, q_c)
    lines = SecondLines(
        lambda q: f"{first.name} moved {np.linalg.norm(point_position(pf, mp, q) - p0) * 1e3:6.2f} mm", say
    )
    t0 = time.perf_counter()
    try:
        run = run_with_station(node, station, duration, status_stops_at=t_stop, on_tick=lines)
    except KeyboardInterrupt:
        link = node.link_status()
        say(
            f"Ctrl-C at t = {lines.t:.3f} s simulated ({time.perf_counter() - t0:.1f} s wall time): "
            f"{int(link['command_count'])} commands answered {int(link['status_count'])} statuses"
        )
        raise
    wall = time.perf_counter() - t0
    tau = np.array([c[2] for c in run.commands])
    disp = np.array([np.linalg.norm(point_position(pf, mp, q) - p0) for q in run.q])
    hold = run.t < t_push
    answered = [c[1] for c in run.commands] == run.status_utimes[: len(run.commands)]
    out: dict[str, Any] = {
        "low_pass_freq": float(low_pass_freq),
        "statuses": len(run.status_utimes),
        "commands": len(run.commands),
        "commands_answer_their_status": bool(answered),
        "commands_refused_by_driver_checks": sum(1 for p in run.problems if p),
        "max_torque_step_Nm": float(np.abs(np.diff(tau, axis=0)).max()) if len(tau) > 1 else 0.0,
        "hold_max_joint_offset_rad": float(np.abs(run.q[hold] - q_c).max()),
        "hold_max_point_drift_mm": float(disp[hold].max() * 1e3),
        "push_point_displacement_mm": float(disp[-1] * 1e3),
        "status_stopped_flagged": bool(run.link_status["status_stopped"]),
        "commands_seen_applied": int(run.link_status["applied_count"]),
        "commands_seen_unapplied": int(run.link_status["unapplied_count"]),
        "stopped_after_ms": None if run.stopped_at is None else (run.stopped_at - run.t[-1]) * 1e3,
        "wall_s": wall,
    }
    say(
        f"{out['commands']} commands for {out['statuses']} statuses, each answering its status's utime: "
        f"{out['commands_answer_their_status']}; refused by the driver's checks: "
        f"{out['commands_refused_by_driver_checks']}"
    )
    say(
        f"statuses showing a command of ours applied: {out['commands_seen_applied']}, showing none: "
        f"{out['commands_seen_unapplied']}"
    )
    say(f"largest torque step between commands {out['max_torque_step_Nm']:.3f} N m (limit 1 N m per tick)")
    say(
        f"hold: joints within {out['hold_max_joint_offset_rad'] * 1e3:.4f} mrad, {first.name} within "
        f"{out['hold_max_point_drift_mm']:.3f} mm; push: {first.name} moved {out['push_point_displacement_mm']:.2f} mm"
    )
    if out["stopped_after_ms"] is None:
        raise MultipointCtrlError("the node kept commanding after the station stopped publishing")
    say(
        f"last status at {run.t[-1]:.3f} s: the node stopped commanding {out['stopped_after_ms']:.0f} ms later and "
        f"flagged status_stopped = {int(out['status_stopped_flagged'])}  ({wall:.1f} s wall time)"
    )
    return out

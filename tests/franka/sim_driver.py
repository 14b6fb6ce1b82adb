"""franka-sim's FR3 server embedded in this process, so that a test can push on the hand and log the physics.

Run with franka-sim's own Python (its venv), ``FR3_MJCF`` naming the model: serves the FR3 on
127.0.0.1:1337 as ``run-franka-sim-server --no-gripper --enforce-comm-constraints
--enforce-motion-limits`` does (the same ``FrankaSimServer``, the robot's checks on), and wraps the
physics loop's per-step control so that every MuJoCo step (1 ms of simulated time):

- applies the scheduled push: a force [N] in world axes at a point of the hand, given in ``fr3_link7``'s
  frame (``--point``); MuJoCo applies ``data.xfrc_applied`` at the body's centre of mass, so the
  force goes with the torque ``(p - com) x F`` that puts it at that point;
- logs the simulated time, the arm's q, dq, the joint torque applied (``qfrc_applied``: the
  client's command in torque mode) and whether the arm is in torque mode;

and logs every torque command the server dispatches (``commands``: its arrival in simulated time and
the torque), as the robot's torque-rate check sees them.

Commands, one JSON object a line on stdin, each answered with one JSON line on stdout:
``{"cmd": "push", "force": [fx, fy, fz], "after": s, "duration": s}`` schedules a push ``after``
seconds of simulated time from now (answer: its start and end in simulated time);
``{"cmd": "time"}`` the simulated time; ``{"cmd": "stop"}`` (or end of input, or SIGTERM) writes
the log (``--log``, .npz) and stops the server.
"""

import argparse
import json
import signal
import sys
import threading

import numpy as np
from franka_sim import FrankaSimServer, mujoco_franka_sim
from franka_sim.control_modes import ControlMode

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--log", required=True, help="the .npz the physics log is written to")
parser.add_argument("--point", type=float, nargs=3, required=True, help="where the push acts, in fr3_link7 [m]")
parser.add_argument("--q0", type=float, nargs=7, default=None, help="the arm's pose at start [rad]")
args = parser.parse_args()
if args.q0 is not None:  # the sim's start pose (and its position hold's target), in place
    mujoco_franka_sim.ARM_INITIAL_Q[:] = args.q0

server = FrankaSimServer(
    host="127.0.0.1", enable_gripper=False, enforce_comm_constraints=True, enforce_motion_limits=True
)
sim = server.physics_sim
push = {"t_on": np.inf, "t_off": -np.inf, "force": np.zeros(3)}
log: dict[str, list] = {"t": [], "q": [], "dq": [], "tau": [], "push": [], "torque_mode": []}
commands: dict[str, list] = {"command_t": [], "command_tau": []}
apply_control = sim._apply_control
dispatch = server._dispatch_control_command
point = np.array(args.point)


def step_control() -> None:
    """The sim's own control step, then the push and one row of the log."""
    apply_control()
    data, ee = sim.data, sim.ee_body_id
    t = float(data.time)
    if push["t_on"] <= t < push["t_off"]:
        force = push["force"]
        p = data.xpos[ee] + data.xmat[ee].reshape(3, 3) @ point
        data.xfrc_applied[ee, :3] = force
        data.xfrc_applied[ee, 3:] = np.cross(p - data.xipos[ee], force)
        on = 1.0
    else:
        data.xfrc_applied[ee] = 0.0
        on = 0.0
    log["t"].append(t)
    log["q"].append(data.qpos[sim.arm_qpos_adr].copy())
    log["dq"].append(data.qvel[sim.arm_dofs_idx].copy())
    log["tau"].append(data.qfrc_applied[sim.arm_dofs_idx].copy())
    log["push"].append(on)
    log["torque_mode"].append(sim.control_mode is ControlMode.TORQUE)


def received(command, **kwargs) -> None:
    """The server's dispatch of one command to the physics, its torque logged."""
    if "tau_J_d" in command:
        commands["command_t"].append(float(sim.data.time))
        commands["command_tau"].append(np.array(command["tau_J_d"], dtype=float))
    dispatch(command, **kwargs)


sim._apply_control = step_control
server._dispatch_control_command = received
done = threading.Event()


def finish(*_: object) -> None:
    if done.is_set():
        return
    done.set()
    server.stop()
    n = min(len(v) for v in log.values())
    c = min(len(v) for v in commands.values())
    np.savez(
        args.log,
        **{k: np.array(v[:n]) for k, v in log.items()},
        command_t=np.array(commands["command_t"][:c]),
        command_tau=np.array(commands["command_tau"][:c]).reshape(c, 7),
    )
    print(json.dumps({"stopped": True, "steps": n}), flush=True)


signal.signal(signal.SIGTERM, lambda *_: (finish(), sys.exit(0)))
threading.Thread(target=server.start, daemon=True, name="franka-sim").start()
for line in sys.stdin:
    request = json.loads(line)
    if request["cmd"] == "push":
        now = float(sim.data.time) if sim.data is not None else 0.0
        push["force"] = np.array(request["force"], dtype=float)
        push["t_off"] = now + request["after"] + request["duration"]
        push["t_on"] = now + request["after"]
        print(json.dumps({"t_on": push["t_on"], "t_off": push["t_off"]}), flush=True)
    elif request["cmd"] == "time":
        print(json.dumps({"time": float(sim.data.time) if sim.data is not None else None}), flush=True)
    elif request["cmd"] == "stop":
        break
finish()

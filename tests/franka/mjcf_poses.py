"""Body poses of franka-sim's FR3 model at given configurations (MuJoCo forward kinematics).

Run with franka-sim's own Python (its venv): reads ``{"mjcf": path, "q": [[7 angles], ...]}`` as JSON
on stdin and prints ``{"bodies": [...], "poses": [[{"R": 3x3, "p": 3}, ...], ...]}``. The model is
compiled by franka-sim's own ``build_model``, as the server compiles it.
"""

import json
import sys

import mujoco
from franka_sim.mujoco_franka_sim import build_model

request = json.load(sys.stdin)
model, prefix = build_model(model_path=request["mjcf"])
data = mujoco.MjData(model)
joints = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"{prefix}joint{i}") for i in range(1, 8)]
adr = model.jnt_qposadr[joints]
bodies = [f"{prefix}link{i}" for i in range(8)] + ["hand"]
ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in bodies]
if min(ids) < 0:
    raise SystemExit(f"bodies: expected {bodies} in {request['mjcf']}, got ids {ids}")
out = []
for q in request["q"]:
    data.qpos[:] = 0.0
    data.qpos[adr] = q
    mujoco.mj_kinematics(model, data)
    out.append([{"R": data.xmat[i].reshape(3, 3).tolist(), "p": data.xpos[i].tolist()} for i in ids])
json.dump({"bodies": bodies, "prefix": prefix, "poses": out}, sys.stdout)

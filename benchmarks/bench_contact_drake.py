#!/usr/bin/env python
"""Contact localisation on real contacts in Drake, scored against Drake's ContactResults.

For each trial: the Panda (example-robot-data's ``panda_collision.urdf``, Drake's discrete plant at
1 ms, point contact, self-collisions filtered out) at a random configuration near its ready pose; a
point drawn on the collision surface of a random link among 3..7, 5 cm clear of the other links'
surfaces; a 5 x 5 x 4 cm plate placed
5 mm off that point, its face normal to the surface there. PD + gravity (1 kHz, zero-order hold)
moves the set-point so that the point would go 3 cm into the plate (over 0.1 s, then held for
0.2 s). The measured joint torque is the applied one plus white noise (``SENSOR_NOISE`` per tick);
the momentum observer (250 /s) runs on it, and the localizer (``torque_noise`` the residual's
noise, a third of the sensor's) every tick from the first contact on, warm-started.

Scored: trials where the plate touches the chosen link alone (others are counted and left out);
the share located at the end, the error of the located point against Drake's contact point (the
force-weighted mean where the link's shapes touch at several points), the detection delay (from
the first tick with 1 N of contact force to the first located estimate), the force error.

Usage::

    python benchmarks/bench_contact_drake.py             # 60 trials
    python benchmarks/bench_contact_drake.py --trials 10

Writes ``benchmarks/results/bench_contact_drake.json`` (``--out`` elsewhere) and prints a summary.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from multipoint_ctrl import RobotModel
from multipoint_ctrl.drake.contact_press import arm_and_plate
from multipoint_ctrl.kinematics import robots
from multipoint_ctrl.kinematics.contact_localizer import ContactLocalizer
from multipoint_ctrl.kinematics.link_surface import sample_link_surfaces
from multipoint_ctrl.kinematics.momentum_observer import MomentumObserver

HERE = Path(__file__).resolve().parent
T = 1e-3
GAIN = 250.0
SENSOR_NOISE = 0.3  # [N m] per tick, on the measured joint torque
RESIDUAL_NOISE = SENSOR_NOISE * np.sqrt(T * GAIN / (2.0 + T * GAIN))  # white noise through the observer
KP = np.full(7, 100.0)
KD = np.array([10.0, 10.0, 10.0, 10.0, 3.0, 3.0, 1.0])
PUSH = 0.03  # [m] how far the set-point would take the point into the plate
MAX_DQ = 0.25  # [rad] the set-point's largest move
URDF = robots.urdf_path("panda").with_name("panda_collision.urdf")


def clear_point(robot, loc, truth, rng, q0, li, clearance=0.05):
    """A point of link ``li``'s surface at ``q0`` at least ``clearance`` [m] from every other link's
    surface samples (the Panda's collision shapes overlap near the joints), or None."""
    others = loc.world_points(q0)[loc.link_of != loc.links.index(truth.links[li])]
    robot.update(q0)
    oMi = robot.data.oMi
    X = oMi[truth.link_joint[li]]
    for i in rng.permutation(truth.of_link(truth.links[li]))[:200]:
        p_W = X.act(truth.points_J[i])
        if np.min(np.linalg.norm(others - p_W, axis=1)) >= clearance:
            return p_W, X.rotation @ truth.normals_J[i]
    return None


def trial(robot, loc, truth, rng) -> dict:
    q0 = np.array(robots.ARMS["panda"].q_home) + rng.uniform(-0.3, 0.3, 7)
    li = int(rng.integers(len(truth.links)))
    link = truth.links[li]
    found = clear_point(robot, loc, truth, rng, q0, li)
    if found is None:
        return {"link": link, "kept": False, "why": "no surface point 5 cm clear of the other links"}
    p_W, n_W = found
    builder = DiagramBuilder()
    plant, _, arm = arm_and_plate(builder, robot, p_W, n_W, time_step=T)
    diagram = builder.Build()
    root = diagram.CreateDefaultContext()
    ctx = plant.GetMyMutableContextFromRoot(root)
    plant.SetPositions(ctx, q0)
    if plant.get_contact_results_output_port().Eval(ctx).num_point_pair_contacts():
        return {"link": link, "kept": False, "why": "the plate overlaps the arm at the start"}
    J_P = robot.point_jacobian(robot.frame_id(link), p_W)[:3]
    dq = np.linalg.pinv(J_P) @ (PUSH * n_W)  # the point outwards, into the plate
    dq *= min(1.0, MAX_DQ / np.linalg.norm(dq))  # near a singular J_P: a bounded push
    sim = Simulator(diagram, root)
    obs = MomentumObserver(robot, GAIN, period=T)
    u = np.zeros(7)
    first, located_at, near, est = None, None, None, None
    results_port = plant.get_contact_results_output_port()
    for k in range(300):
        q, v = plant.GetPositions(ctx), plant.GetVelocities(ctx)
        r = obs.update(q, v, u + rng.normal(0.0, SENSOR_NOISE, 7))
        now = results_port.Eval(ctx)
        pressing = sum(
            np.linalg.norm(now.point_pair_contact_info(c).contact_force()) for c in range(now.num_point_pair_contacts())
        )
        if pressing >= 1.0 and first is None:  # N: the contact's first tick of a real force
            first = k
        if first is not None:
            est = loc.locate(q, r, near=near)
            if est.located:
                near = est
                if located_at is None:
                    located_at = k
        q_set = q0 + dq * min(1.0, k * T / 0.1)
        u = -plant.CalcGravityGeneralizedForces(ctx) + KP * (q_set - q) - KD * v
        plant.get_actuation_input_port().FixValue(ctx, u)
        sim.AdvanceTo((k + 1) * T)
    results = results_port.Eval(ctx)
    bodies = set()
    for c in range(results.num_point_pair_contacts()):
        info = results.point_pair_contact_info(c)
        for b in (info.bodyA_index(), info.bodyB_index()):
            if plant.get_body(b).model_instance() == arm:
                bodies.add(plant.get_body(b).name())
    if bodies != {link}:
        return {"link": link, "kept": False, "why": f"contacts on {sorted(bodies)} at the end"}
    forces, points = [], []  # the link's shapes may touch the plate at more than one point
    for c in range(results.num_point_pair_contacts()):
        info = results.point_pair_contact_info(c)
        b_is_arm = plant.get_body(info.bodyB_index()).model_instance() == arm
        forces.append(info.contact_force() if b_is_arm else -info.contact_force())
        points.append(info.contact_point())
    f_arm = np.sum(forces, axis=0)
    weights = np.linalg.norm(forces, axis=1)
    p_contact = np.average(points, axis=0, weights=weights) if weights.sum() > 0 else points[0]
    final = loc.locate(plant.GetPositions(ctx), obs.residual, near=near)
    out = {
        "link": link,
        "kept": True,
        "force_N": round(float(np.linalg.norm(f_arm)), 2),
        "contacts": results.num_point_pair_contacts(),
        "status": final.status.value,
        "located_link": final.frame,
        "delay_ms": None if located_at is None or first is None else located_at - first,
    }
    if final.located:
        out["error_m"] = round(float(np.linalg.norm(final.p_W - p_contact)), 4)
        out["force_error"] = round(float(np.linalg.norm(final.force_W - f_arm) / np.linalg.norm(f_arm)), 3)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=60)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--out", type=Path, default=HERE / "results" / "bench_contact_drake.json")
    args = parser.parse_args()
    robot = RobotModel.from_urdf(
        URDF, [robots.example_robot_data_root()], name="panda", joints=robots.ARMS["panda"].joints
    )
    links = [f"panda_link{k}" for k in range(3, 8)]
    truth = sample_link_surfaces(robot, collision_urdf=URDF, links=links, seed=args.seed + 100, thin=False)
    loc = ContactLocalizer(robot, collision_urdf=URDF, torque_noise=RESIDUAL_NOISE)
    rng = np.random.default_rng(args.seed)
    t0 = time.perf_counter()
    rows = [trial(robot, loc, truth, rng) for _ in range(args.trials)]
    kept = [r for r in rows if r["kept"]]
    located = [r for r in kept if r["status"] == "located"]
    errors = np.array([r["error_m"] for r in located])
    delays = np.array([r["delay_ms"] for r in located if r["delay_ms"] is not None])
    by_link = {}
    for k in range(3, 8):
        mine = [r for r in kept if r["link"] == f"panda_link{k}"]
        by_link[str(k)] = {s: sum(r["status"] == s for r in mine) for s in sorted({r["status"] for r in mine})}
    summary = {
        "trials": len(rows),
        "kept": len(kept),
        "located": len(located),
        "located_share": round(len(located) / max(len(kept), 1), 3),
        "error_median_m": round(float(np.median(errors)), 4) if len(errors) else None,
        "error_p90_m": round(float(np.percentile(errors, 90)), 4) if len(errors) else None,
        "delay_median_ms": float(np.median(delays)) if len(delays) else None,
        "delay_p90_ms": float(np.percentile(delays, 90)) if len(delays) else None,
        "force_error_median": round(float(np.median([r["force_error"] for r in located])), 3) if located else None,
        "statuses_by_link": by_link,
    }
    result = {
        "benchmark": "bench_contact_drake",
        "command": f"python benchmarks/bench_contact_drake.py --trials {args.trials} --seed {args.seed}",
        "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "settings": {
            "sensor_noise_Nm": SENSOR_NOISE,
            "residual_noise_Nm": round(float(RESIDUAL_NOISE), 4),
            "observer_gain_per_s": GAIN,
            "push_m": PUSH,
            "contact_model": "Drake point contact (discrete plant, 1 ms), friction 0.5",
        },
        "summary": summary,
        "seconds": round(time.perf_counter() - t0, 1),
        "rows": rows,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps(summary, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()

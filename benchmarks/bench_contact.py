#!/usr/bin/env python
"""Per-tick cost of contact estimation: the momentum observer's update and the contact localizer.

For each 7-DOF arm (the Panda with example-robot-data's ``panda_collision.urdf``, the xArm7 with
its meshes' hulls): a contact force of ~30 N held at a point of link 7 or 6 that the localizer
locates, the arm moving slowly (``q = q_home + 0.05 sin(2 pi 0.5 t)`` rad on every joint), and
``tau_ext = J_P(q)^T f + N(0, 0.2^2)`` N m at 1 kHz. A tick is ``MomentumObserver.update(q, v,
tau)`` (gain 250 /s) and ``ContactLocalizer.locate(q, tau_ext, near=last located estimate)``:
the warm-started search around the last point, the full search where that cannot decide. Timed per
tick with ``time.perf_counter_ns`` (wall) and ``time.thread_time_ns`` (this thread's CPU: the wall
time less what other processes took); the inputs are made before each timed call. Twice: with
``gc.freeze()`` after set-up and the collector on, and with ``gc.disable()`` during the loop. The full search
(the detection tick) is timed on its own over seeded random contacts on links 3..7.

A contact the localizer cannot locate follows: a 30 N push held on the Panda's link 3 (fewer than
5 joints before it), the sensor's tick (``ContactSensor.tick``) timed for ``search_interval`` 1, 2
and 5: what a full search on every tick would cost a 1 kHz loop. Then the sensor's tick on a held,
located contact (links 7 and 5, 0.3 N m of noise on the measured torque), where the ticks whose
warm-started search is "ambiguous" run the pooled full search.

The impact's ticks follow: the iiwa's impact recorded in ``tests/kinematics/iiwa14_impact.npz``
(the contact scene's trial 21, up to 800 N), its 10 ticks replayed through the localizer of the scene
(``torque_noise`` 0.1 N m), where the sample grid's error outweighs the noise and the best samples
are refined (the full search's path).

An accuracy sweep follows: the localizer's full search over seeded contacts on links 3..7 (the
tests' set-up: 20-40 N within a 0.3 friction cone) at torque noise 0.05-0.5 N m.

Usage::

    python benchmarks/bench_contact.py            # 20,000 ticks per arm
    python benchmarks/bench_contact.py --quick    # 2,000

Writes ``benchmarks/results/bench_contact.json`` (``--out`` elsewhere) and prints a summary.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

import multipoint_ctrl
from multipoint_ctrl.kinematics import point_force_fit, robots
from multipoint_ctrl.kinematics.contact_localizer import ContactLocalizer
from multipoint_ctrl.kinematics.link_surface import sample_link_surfaces
from multipoint_ctrl.kinematics.momentum_observer import MomentumObserver

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
PERIOD = 1e-3  # [s]
TARGET_P99_US = 200.0  # observer + localizer, p99
SIGMA = 0.2  # [N m] noise on tau_ext
GAIN = 250.0  # [1/s]
GC_MODES = ("frozen", "disabled")
NOISE_LEVELS = (0.05, 0.1, 0.2, 0.3, 0.5)  # [N m], the accuracy sweep
ARMS = {
    "panda": (robots.urdf_path("panda").with_name("panda_collision.urdf"), "panda_link"),
    "xarm7": (None, "link"),
}


def machine_info() -> dict:
    """Platform, CPU, versions and the git commit: what the figures depend on."""
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next((line.split(":", 1)[1].strip() for line in f if line.startswith("model name")), None)
    except OSError:
        cpu = None
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=HERE, capture_output=True, text=True, timeout=10)
        commit = head.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        commit = None
    return {
        "platform": platform.platform(),
        "cpu_model": cpu,
        "cpu_count": os.cpu_count(),
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "pinocchio": pin.__version__,
        "multipoint_ctrl": multipoint_ctrl.__version__,
        "package_path": str(Path(multipoint_ctrl.__file__).parent),
        "env": {k: os.environ.get(k) for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")},
        "git_head": commit,
    }


def stats(ns: list[int]) -> dict:
    a = np.asarray(ns, dtype=float) / 1e3
    return {
        "p50_us": round(float(np.percentile(a, 50)), 1),
        "p99_us": round(float(np.percentile(a, 99)), 1),
        "p999_us": round(float(np.percentile(a, 99.9)), 1),
        "max_us": round(float(a.max()), 1),
        "mean_us": round(float(a.mean()), 1),
    }


def located_contact(robot, loc, collision_urdf, prefix, rng):
    """A point of link 7 (or 6) and a force there that the localizer locates at ``q_home``."""
    q = np.array(robots.ARMS[robot.name].q_home)
    for link in (f"{prefix}7", f"{prefix}6"):
        surf = sample_link_surfaces(robot, collision_urdf=collision_urdf, links=[link], seed=3, thin=False)
        fid, joint = robot.frame_id(link), surf.link_joint[0]
        for _ in range(200):
            i = int(rng.integers(surf.size))
            robot.update(q)
            X = robot.data.oMi[joint]
            p_W, n_W = X.act(surf.points_J[i]), X.rotation @ surf.normals_J[i]
            t = np.cross(n_W, rng.normal(size=3))
            f_W = -30.0 * n_W + 8.0 * t / np.linalg.norm(t)
            est = loc.locate(q, robot.point_jacobian(fid, p_W)[:3].T @ f_W)
            if est.located:
                p_JP = surf.points_J[i]
                return link, fid, joint, p_JP, f_W, est
    raise RuntimeError(f"{robot.name}: no located contact found")


def timed_loop(obs, loc, inputs, est, gc_mode: str) -> dict:
    """The ticks on fresh observer state, timed; ``gc_mode``: "frozen" (``gc.freeze()`` after set-up,
    the collector on) or "disabled" (``gc.disable()`` during the loop, as a real-time loop may)."""
    obs.reset()
    loc.searches.update(full=0, tracked=0)
    gc.collect()
    gc.freeze()
    if gc_mode == "disabled":
        gc.disable()
    wall, cpu, wall_obs, wall_loc = [], [], [], []
    status: dict[str, int] = {}
    errors = []
    near = est
    pc, tt = time.perf_counter_ns, time.thread_time_ns
    try:
        for q, v, u, tau, p_W in inputs:
            w0, c0 = pc(), tt()
            obs.update(q, v, u)
            w1 = pc()
            e = loc.locate(q, tau, near=near)
            w2, c2 = pc(), tt()
            wall.append(w2 - w0)
            cpu.append(c2 - c0)
            wall_obs.append(w1 - w0)
            wall_loc.append(w2 - w1)
            status[e.status.value] = status.get(e.status.value, 0) + 1
            if e.located:
                near = e
                errors.append(float(np.linalg.norm(e.p_W - p_W)))
    finally:
        gc.enable()
        gc.unfreeze()
    total = stats(wall)
    return {
        "tick_wall": total,
        "tick_thread_cpu": stats(cpu),
        "observer_wall": stats(wall_obs),
        "localizer_wall": stats(wall_loc),
        "searches": dict(loc.searches),
        "statuses": status,
        "tracking_error_m": {
            "median": round(float(np.median(errors)), 4) if errors else None,
            "p90": round(float(np.percentile(errors, 90)), 4) if errors else None,
        },
        "meets_target": total["p99_us"] <= TARGET_P99_US,
    }


def run_arm(name: str, ticks: int) -> dict:
    collision_urdf, prefix = ARMS[name]
    robot = robots.load(name)
    t0 = time.perf_counter()
    loc = ContactLocalizer(robot, collision_urdf=collision_urdf, torque_noise=SIGMA)
    build_s = time.perf_counter() - t0
    obs = MomentumObserver(robot, GAIN, period=PERIOD)
    rng = np.random.default_rng(7)
    link, fid, joint, p_JP, f_W, est = located_contact(robot, loc, collision_urdf, prefix, rng)
    q_home = np.array(robots.ARMS[name].q_home)
    inputs = []
    for k in range(ticks):
        s = 0.05 * np.sin(2 * np.pi * 0.5 * k * PERIOD)
        q = q_home + s
        v = np.full(robot.nv, 0.05 * np.pi * np.cos(2 * np.pi * 0.5 * k * PERIOD))
        robot.update(q)
        p_W = robot.data.oMi[joint].act(p_JP)
        tau_ext = robot.point_jacobian(fid, p_W)[:3].T @ f_W + rng.normal(0.0, SIGMA, robot.nv)
        inputs.append((q, v, robot.gravity(q) + rng.normal(0.0, 0.1, robot.nv), tau_ext, p_W))
    for q, v, u, tau, _ in inputs[:200]:  # warm-up
        obs.update(q, v, u)
        loc.locate(q, tau, near=est)
    runs = {mode: timed_loop(obs, loc, inputs, est, mode) for mode in GC_MODES}
    # the full search alone (a detection tick): seeded contacts on links 3..7
    full = []
    truth = sample_link_surfaces(
        robot, collision_urdf=collision_urdf, links=[f"{prefix}{k}" for k in range(3, 8)], seed=5, thin=False
    )
    for _ in range(300):
        q = q_home + rng.uniform(-0.4, 0.4, robot.nv)
        i = int(rng.integers(truth.size))
        li = int(truth.link_of[i])
        robot.update(q)
        X = robot.data.oMi[truth.link_joint[li]]
        p_W = X.act(truth.points_J[i])
        f = -25.0 * (X.rotation @ truth.normals_J[i])
        tau = robot.point_jacobian(robot.frame_id(truth.links[li]), p_W)[:3].T @ f + rng.normal(0, SIGMA, robot.nv)
        w0 = time.perf_counter_ns()
        loc.locate(q, tau)
        full.append(time.perf_counter_ns() - w0)
    return {
        "contact": {
            "link": link,
            "force_N": round(float(np.linalg.norm(f_W)), 2),
            "p_link_joint_frame_m": p_JP.tolist(),
        },
        "samples": loc.size,
        "build_s": round(build_s, 3),
        "full_search_wall": stats(full),
        "gc": runs,
    }


def synthetic_contact(robot, truth, q_home, rng, sigma):
    """A random configuration near home, a point of ``truth``'s surface samples, a 20-40 N force
    within a 0.3 friction cone around the inward normal: ``(q, tau_ext, p_W, link)``."""
    q = q_home + rng.uniform(-0.4, 0.4, robot.nv)
    i = int(rng.integers(truth.size))
    li = int(truth.link_of[i])
    robot.update(q)
    X = robot.data.oMi[truth.link_joint[li]]
    p_W, n_W = X.act(truth.points_J[i]), X.rotation @ truth.normals_J[i]
    e = np.cross(n_W, rng.normal(size=3))
    tilt = np.arctan(0.3) * np.sqrt(rng.uniform())
    f = rng.uniform(20.0, 40.0) * (-np.cos(tilt) * n_W + np.sin(tilt) * e / np.linalg.norm(e))
    J_P = robot.point_jacobian(robot.frame_id(truth.links[li]), p_W)[:3]
    return q, J_P.T @ f + rng.normal(0.0, sigma, robot.nv), p_W, truth.links[li]


def accuracy(name: str, contacts: int, noise: tuple[float, ...]) -> dict:
    """Localisation over seeded contacts on links 3..7 at each torque noise level (the tests' set-up)."""
    collision_urdf, prefix = ARMS[name]
    robot = robots.load(name)
    links = [f"{prefix}{k}" for k in range(3, 8)]
    truth = sample_link_surfaces(robot, collision_urdf=collision_urdf, links=links, seed=12, thin=False)
    q_home = np.array(robots.ARMS[name].q_home)
    out = {}
    for sigma in noise:
        loc = ContactLocalizer(robot, collision_urdf=collision_urdf, torque_noise=sigma)
        rng = np.random.default_rng(11)
        errors, by_link = [], {k: {} for k in range(3, 8)}
        for _ in range(contacts):
            q, tau, p_W, link = synthetic_contact(robot, truth, q_home, rng, sigma)
            est = loc.locate(q, tau)
            counts = by_link[int(link.removeprefix(prefix))]
            counts[est.status.value] = counts.get(est.status.value, 0) + 1
            if est.located:
                errors.append(float(np.linalg.norm(est.p_W - p_W)))
        distal = sum(sum(by_link[k].values()) for k in (5, 6, 7))
        located = sum(by_link[k].get("located", 0) for k in (5, 6, 7))
        out[f"{sigma:g}"] = {
            "located": len(errors),
            "located_share_links_5_7": round(located / max(distal, 1), 3),
            "error_median_m": round(float(np.median(errors)), 4) if errors else None,
            "error_p90_m": round(float(np.percentile(errors, 90)), 4) if errors else None,
            "error_max_m": round(float(np.max(errors)), 4) if errors else None,
            "statuses_by_link": {str(k): v for k, v in by_link.items()},
        }
    return out


def impact(repeats: int) -> dict:
    """The localizer's cost over the recorded iiwa impact's ticks (warm-started as a sensor would)."""
    from multipoint_ctrl.kinematics.robot_model import RobotModel

    urdf = robots.urdf_dir() / "iiwa14_cylinder_collision.urdf"
    robot = RobotModel.from_urdf(
        urdf, [robots.example_robot_data_root()], name="iiwa14", joints=robots.ARMS["iiwa14"].joints
    )
    loc = ContactLocalizer(robot, collision_urdf=urdf, torque_noise=0.3 * np.sqrt(0.25 / 2.25))
    data = np.load(HERE.parent / "tests" / "kinematics" / "iiwa14_impact.npz")
    wall, status = [], {}
    for _ in range(repeats):
        near = None
        for q, tau in zip(data["q"][1:], data["tau_ext"][1:], strict=True):
            w0 = time.perf_counter_ns()
            e = loc.locate(q, tau, near=near)
            wall.append(time.perf_counter_ns() - w0)
            status[e.status.value] = status.get(e.status.value, 0) + 1
            near = e if e.located else near
    return {"ticks": len(wall), "localizer_wall": stats(wall), "statuses": status, "searches": dict(loc.searches)}


def unlocated(ticks: int) -> dict:
    """The sensor's cost while a contact it cannot locate lasts: a 30 N push on the Panda's link 3.

    Link 3 has fewer than 5 independent joints before it: every full search says "unobservable".
    ``ContactSensor.tick`` (observer + localizer) per tick, for ``search_interval`` 1, 2 and 5, and
    with 2 and a ``search_budget`` of 2000 and 4000 samples a tick (each full search spread over ticks).
    """
    from multipoint_ctrl import CompliancePoint, MultiPointCompliance
    from multipoint_ctrl.kinematics.contact_points import ContactPoints
    from multipoint_ctrl.kinematics.contact_sensing import ContactSensor, contact_sensors
    from multipoint_ctrl.kinematics.robot_model import RobotModel

    collision_urdf, _ = ARMS["panda"]
    robot = RobotModel.from_urdf(
        collision_urdf, [robots.example_robot_data_root()], name="panda", joints=robots.ARMS["panda"].joints
    )
    end = CompliancePoint("end", frame="panda_hand_tcp", axes="translation", compliance=[0.002] * 3)
    q = np.array(robots.ARMS["panda"].q_home)
    out = {}
    for interval, budget in ((1, None), (2, None), (5, None), (2, 4000), (2, 2000)):
        spec = ContactPoints(
            torque_noise=0.1, collision_urdf=str(collision_urdf), search_interval=interval, search_budget=budget
        )
        mp = MultiPointCompliance(robot, [end, spec], null_compliance=0.01)
        (sensor,) = contact_sensors(mp, PERIOD)
        assert isinstance(sensor, ContactSensor)
        loc = sensor.localizer
        robot.update(q)
        fid = robot.frame_id("panda_link3")
        k = int(np.flatnonzero(loc.link_of == loc.links.index("panda_link3"))[10])
        X = robot.data.oMi[robot.model.frames[fid].parentJoint]
        p_W = loc.world_points(q)[k]
        tau_ext = robot.point_jacobian(fid, p_W)[:3].T @ (-30.0 * (X.rotation @ loc.normals_J[k]))
        u, v = robot.gravity(q) - tau_ext, np.zeros(robot.nv)
        for _ in range(100):  # the observer's residual up to the push (within 5 % after some 12 ms)
            sensor.tick(q, v, u)
        full0 = loc.searches["full"]
        wall = []
        for _ in range(ticks):
            w0 = time.perf_counter_ns()
            sensor.tick(q, v, u)
            wall.append(time.perf_counter_ns() - w0)
        out[str(interval) if budget is None else f"{interval}, search_budget {budget}"] = {
            "tick_wall": stats(wall),
            "full_searches": loc.searches["full"] - full0,
            "statuses": dict(sensor.statuses),
        }
    return {"ticks": ticks, "link": "panda_link3", "force_N": 30.0, "by_search_interval": out}


def held(ticks: int) -> dict:
    """The sensor's cost on a held contact at rest: 30 N on the Panda's link 7, 15 N on link 5 (a quarter across).

    ``ContactSensor.tick`` (observer + localizer + the sensor's choice of search) on the measured
    torque ``g(q) - J_P^T f`` plus white noise of 0.3 N m per tick, once located: where the
    warm-started search finds its neighbourhood "ambiguous" the sensor runs the full search, pooled
    (every ``search_interval`` ticks), so that such ticks cost a full search, or a budget's share of one.
    """
    from multipoint_ctrl import CompliancePoint, MultiPointCompliance
    from multipoint_ctrl.kinematics.contact_points import ContactPoints
    from multipoint_ctrl.kinematics.contact_sensing import contact_sensors
    from multipoint_ctrl.kinematics.robot_model import RobotModel

    collision_urdf, _ = ARMS["panda"]
    robot = RobotModel.from_urdf(
        collision_urdf, [robots.example_robot_data_root()], name="panda", joints=robots.ARMS["panda"].joints
    )
    end = CompliancePoint("end", frame="panda_hand_tcp", axes="spatial", compliance=[0.002] * 3 + [0.5] * 3)
    q = np.array(robots.ARMS["panda"].q_home)
    v = np.zeros(robot.nv)
    out = {}
    for link, force in (("panda_link7", 30.0), ("panda_link5", 15.0)):
        rng = np.random.default_rng(5)
        for budget in (None, 2000):
            spec = ContactPoints(torque_noise=0.1, collision_urdf=str(collision_urdf), search_budget=budget)
            mp = MultiPointCompliance(robot, [end, spec], null_compliance=0.01)
            (sensor,) = contact_sensors(mp, PERIOD)
            loc = sensor.localizer
            robot.update(q)
            fid = robot.frame_id(link)
            X = robot.data.oMi[robot.model.frames[fid].parentJoint]
            members = np.flatnonzero(loc.link_of == loc.links.index(link))
            for k in rng.permutation(members)[:300]:  # a point whose noise-free torque the full search locates
                p_W, n_W = loc.world_points(q)[k], X.rotation @ loc.normals_J[k]
                t = np.cross(n_W, rng.normal(size=3))
                f_W = -force * n_W + 0.25 * force * t / np.linalg.norm(t)
                tau_ext = robot.point_jacobian(fid, p_W)[:3].T @ f_W
                if loc.locate(q, tau_ext).located:
                    break
            else:
                raise RuntimeError(f"{link}: no located contact found")
            u = robot.gravity(q) - tau_ext
            noise = rng.normal(0.0, 0.3, (ticks + 200, robot.nv))
            for i in range(200):  # the residual up to the force, the contact located and held
                sensor.tick(q, v, u + noise[i])
            full0, statuses0 = loc.searches["full"], dict(sensor.statuses)
            wall = []
            for i in range(200, ticks + 200):
                w0 = time.perf_counter_ns()
                sensor.tick(q, v, u + noise[i])
                wall.append(time.perf_counter_ns() - w0)
            statuses = {k: n - statuses0.get(k, 0) for k, n in sensor.statuses.items() if n - statuses0.get(k, 0)}
            out[f"{link}, {force:g} N" + ("" if budget is None else f", search_budget {budget}")] = {
                "tick_wall": stats(wall),
                "full_searches": loc.searches["full"] - full0,
                "statuses": statuses,
            }
    return {"ticks": ticks, "sensor_noise_Nm": 0.3, "by_contact": out}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="2,000 ticks per arm")
    parser.add_argument("--out", type=Path, default=RESULTS / "bench_contact.json")
    parser.add_argument("--no-accuracy", action="store_true", help="skip the accuracy sweep over noise levels")
    args = parser.parse_args()
    ticks = 2000 if args.quick else 20000
    result = {
        "benchmark": "bench_contact",
        "command": "python benchmarks/bench_contact.py" + (" --quick" if args.quick else ""),
        "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "machine": machine_info(),
        "settings": {
            "ticks_per_arm": ticks,
            "period_s": PERIOD,
            "observer_gain_per_s": GAIN,
            "torque_noise_Nm": SIGMA,
            "spacing_m": 0.01,
            "target_p99_us": TARGET_P99_US,
            # the fit compiled by numba (the fast extra) or numpy's (MULTIPOINT_CTRL_JIT=0, or no numba)
            "compiled_fit": point_force_fit.jit(),
        },
        "load_average_before": list(os.getloadavg()),
        "arms": {name: run_arm(name, ticks) for name in ARMS},
        "impact": impact(20 if args.quick else 100),
        "unlocated": unlocated(500 if args.quick else 3000),
        "held": held(500 if args.quick else 3000),
        "load_average_after": list(os.getloadavg()),
    }
    if not args.no_accuracy:
        contacts = 150 if args.quick else 600
        result["accuracy"] = {
            "contacts_per_level": contacts,
            "force_N": [20.0, 40.0],
            "friction_cone_true": 0.3,
            "arms": {name: accuracy(name, contacts, NOISE_LEVELS) for name in ARMS},
        }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    print(
        "load average (1, 5, 15 min) before/after the timed runs: "
        f"{result['load_average_before']} / {result['load_average_after']} on {os.cpu_count()} CPUs"
    )
    for name, r in result["arms"].items():
        fs = r["full_search_wall"]
        print(
            f"{name} ({r['samples']} samples, contact on {r['contact']['link']}): full search p50/p99 "
            f"{fs['p50_us'] / 1e3:.2f}/{fs['p99_us'] / 1e3:.2f} ms"
        )
        for mode, g in r["gc"].items():
            t, c, o, lz = (g[k] for k in ("tick_wall", "tick_thread_cpu", "observer_wall", "localizer_wall"))
            print(
                f"  gc {mode}: tick p50/p99/p99.9 {t['p50_us']}/{t['p99_us']}/{t['p999_us']} us wall, "
                f"{c['p50_us']}/{c['p99_us']} us thread CPU (observer {o['p50_us']}/{o['p99_us']}, localizer "
                f"{lz['p50_us']}/{lz['p99_us']}); searches {g['searches']}; statuses {g['statuses']}; "
                f"p99 <= {TARGET_P99_US:.0f} us: {'met' if g['meets_target'] else 'NOT met'}"
            )
    im = result["impact"]["localizer_wall"]
    print(
        f"iiwa impact (refined full search): localizer p50/p99 {im['p50_us'] / 1e3:.2f}/{im['p99_us'] / 1e3:.2f} ms "
        f"over {result['impact']['ticks']} ticks; statuses {result['impact']['statuses']}"
    )
    sensor_runs = [
        (f"unlocated contact (panda_link3), search_interval {k}", r, result["unlocated"]["ticks"])
        for k, r in result["unlocated"]["by_search_interval"].items()
    ] + [(f"held contact ({k})", r, result["held"]["ticks"]) for k, r in result["held"]["by_contact"].items()]
    for label, r, n in sensor_runs:
        w = r["tick_wall"]
        print(
            f"{label}: tick p50/p99/max/mean {w['p50_us']:.0f}/{w['p99_us']:.0f}/{w['max_us']:.0f}/{w['mean_us']:.0f}"
            f" us, {r['full_searches']} full searches in {n} ticks; statuses {r['statuses']}"
        )
    for name, levels in result.get("accuracy", {}).get("arms", {}).items():
        for sigma, a in levels.items():
            med, p90 = a["error_median_m"], a["error_p90_m"]
            errs = "-" if med is None else f"{100 * med:.2f}/{100 * p90:.2f} cm"
            print(
                f"{name} noise {sigma} N m: {a['located']} located, median/p90 {errs}, "
                f"{a['located_share_links_5_7']:.0%} of contacts on links 5..7 located"
            )
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()

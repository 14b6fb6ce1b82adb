#!/usr/bin/env python
"""Controller benchmark: the Drake LeafSystem against Drake's C++ JointStiffnessController.

Measured side by side in one run (absolute times on a shared 2-core machine are noise; the ratios
are the result):

* output cost: ``Eval`` of the ``actuation`` port after a new ``estimated_state`` (two states
  alternate, so nothing is served from a cache), for :class:`MultiPointComplianceController` in the
  paper's configuration: ``gains="desired"`` at a fixed set-point (the default: ``K_j(q_c)``),
  ``"measured"`` (Jacobian, solve, ``K_j(q)`` at every state), ``"fixed"`` and variants, against
  Drake's ``JointStiffnessController`` on the same plant (its gravity term included, as always in
  Drake). The cost of writing the new state into the context (the same for both) is measured on
  its own and subtracted: the ratios compare the output calculations alone;
* sampled-mode tick: the periodic discrete update of ``period=1e-3`` (the law, its memory in the
  Context), plain and with the energy tank and the torque and rate limits;
* closed loop: a 2 s run of the paper's experiment (six-link arm, continuous plant, RK3, the 20 N
  pulse at the end-point, 5 ms logging), the same diagram with the multi-point controller
  (``"desired"`` and ``"measured"``, ``B_j = 1.0 I``) and with ``JointStiffnessController`` and
  fixed gains (``kp = diag K_j(q_c)``, ``kd = 1.0``); real-time factors and integrator steps;
* the same for the Franka Panda (hand, spatial, and a virtual point at the elbow, translation:
  9 x 7, over-constrained; gravity compensation on, as Drake's controller always has it).
* bare closed loop (the six-link arm): the plant and the controller alone, 2 s from 0.05 rad off
  ``q_c`` on every joint, no logging, no disturbance, the default ``ControllerConfig()``, against
  ``JointStiffnessController`` on the same plant (``kp = diag K_j(q_c)``, the same damping): the
  controller's own cost in a simulation, which logging and a pulse dilute above. Runs alternate;
  the ratio is the median over pairs.

Timing: ``time.perf_counter`` around loops of many calls; every function of a comparison runs once
per batch, in an order rotated from batch to batch, and the result is the median over batches (the
ratios are medians of the per-batch ratios). Closed-loop runs alternate between the two diagrams.
The environment is left as it is (no thread settings: every matrix here is far below OpenBLAS's
threading threshold); the load average is recorded.

Usage::

    python benchmarks/bench_controller.py           # full run
    python benchmarks/bench_controller.py --quick   # a short run

Writes ``benchmarks/out/bench_controller.json`` (git-ignored; ``--out`` elsewhere);
``--update-results`` writes the tracked ``benchmarks/results/bench_controller.json`` instead.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import bench_solver as BS  # noqa: E402  (machine info and the batch timer, shared)
import pydrake  # noqa: E402
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant  # noqa: E402
from pydrake.systems.analysis import Simulator  # noqa: E402
from pydrake.systems.controllers import JointStiffnessController  # noqa: E402
from pydrake.systems.framework import DiagramBuilder  # noqa: E402
from pydrake.systems.primitives import ConstantVectorSource, VectorLogSink  # noqa: E402

import multipoint_ctrl as mpc  # noqa: E402
from multipoint_ctrl import ControllerConfig  # noqa: E402
from multipoint_ctrl.apps.paper.experiment import paper_controllers  # noqa: E402
from multipoint_ctrl.apps.scenarios import PAPER_FORCE, PAPER_Q_C  # noqa: E402
from multipoint_ctrl.drake import Disturbance, MultiPointComplianceController, Pulse  # noqa: E402
from multipoint_ctrl.drake.disturbance import DisturbanceSource  # noqa: E402
from multipoint_ctrl.drake.plant import add_arm_plant  # noqa: E402
from multipoint_ctrl.drake.simulation import build_diagram  # noqa: E402
from multipoint_ctrl.kinematics import robots  # noqa: E402

RESULTS = HERE / "results"
OUT = HERE / "out"

#: Targets: the output calculation and the closed loop against JointStiffnessController.
TARGET_OUTPUT_DESIRED = 1.2  # output calc, gains="desired" at a fixed set-point / JSC's
TARGET_OUTPUT_MEASURED = 2.5  # output calc, gains="measured" / JSC's
TARGET_SIM_SPEED = 0.9  # closed-loop speed, gains="desired" / JSC's (with logging and a pulse, and bare)
TARGET_TANK_LIMITS = 1.2  # sampled tick with the tank and both limits / the plain tick
PERIOD = 1e-3  # [s], the sampled mode's tick

DAMPING = 1.0  # B_j = b I [N m s/rad], the paper experiment's reference damping
DURATION = 2.0  # [s]
BARE_OFFSET = 0.05  # [rad], every joint: the bare loop's start off q_c
SAMPLE_DT = 5e-3  # [s]


# ---------------------------------------------------------------------------------------------
# the arms


def paper_arm() -> dict:
    mp, _ = paper_controllers()
    dist = Disturbance("tip", (0.0, 0.0, 0.0), force=PAPER_FORCE, profile=Pulse(0.1, 0.1))
    return {
        "label": "paper six-link arm (6 x 6, square)",
        "mp": mp,
        "q_c": np.array(PAPER_Q_C),
        "disturbance": dist,
        "gravity": False,
    }


def panda_arm() -> dict:
    robot = robots.load("panda")
    hand = mpc.CompliancePoint("hand", "panda_hand", axes="spatial", compliance=[0.002] * 3 + [0.02] * 3)
    elbow = mpc.CompliancePoint("elbow", "panda_link4", axes="translation", compliance=[0.005] * 3)
    mp = mpc.MultiPointCompliance(robot, [hand, elbow], null_compliance=0.1)
    dist = Disturbance("panda_hand", (0.0, 0.0, 0.0), force=(10.0, 0.0, 0.0), profile=Pulse(0.1, 0.1))
    return {
        "label": "Franka Panda (hand spatial + elbow translation: 9 x 7, over-constrained)",
        "mp": mp,
        "q_c": robots.PANDA_Q_READY.copy(),
        "disturbance": dist,
        "gravity": True,
    }


def arm_plant(robot) -> MultibodyPlant:
    plant = MultibodyPlant(0.0)
    add_arm_plant(plant, robot)
    plant.Finalize()
    return plant


# ---------------------------------------------------------------------------------------------
# output cost


class _OutputCall:
    """``CalcOutput`` after writing one of two alternating states into a fixed input port."""

    def __init__(self, system, x0, x1, *, desired=None, new_state=True, calc=True, tick=False):
        self.system = system
        self.context = system.CreateDefaultContext()
        self.port = system.get_output_port_actuation()
        self.fixed = system.get_input_port_estimated_state().FixValue(self.context, x0)
        if desired is not None:
            system.get_input_port_desired_state().FixValue(self.context, desired)
        self.xs = (np.array(x0), np.array(x1))
        self.k = 0
        self.new_state = new_state
        self.calc = calc
        self.tick = tick  # a sampled-mode tick: the periodic update, forced in place
        self.port.Eval(self.context)

    def __call__(self):
        if self.new_state:
            self.k ^= 1
            self.fixed.GetMutableData().get_mutable_value().SetFromVector(self.xs[self.k])
        if self.tick:
            self.system.force_tick(self.context)
        elif self.calc:
            self.port.Eval(self.context)

    def value(self) -> np.ndarray:
        return np.array(self.port.Eval(self.context))


def bench_output(arm: dict, args) -> dict:
    mp, q_c = arm["mp"], arm["q_c"]
    plant = arm_plant(mp.robot)
    m = mp.robot.nv
    rng = np.random.default_rng(7)
    q0 = q_c + 0.05 * rng.standard_normal(m)
    x0 = np.concatenate([q0, 0.1 * rng.standard_normal(m)])
    x1 = x0 + 1e-9  # a different state: the cache entries are recomputed, the arithmetic the same
    grav = arm["gravity"]
    # the URDF's effort limits and Franka's rate limit (1000 N m/s: 1 N m a tick): checked every tick
    limits = dict(torque_limit="urdf", torque_rate_limit=1000.0)
    ours = {
        "multi-point (desired)": dict(damping=DAMPING, gravity_compensation=grav),
        "multi-point (desired, gravity comp.)": dict(damping=DAMPING, gravity_compensation=True),
        "multi-point (measured)": dict(gains="measured", damping=DAMPING, gravity_compensation=grav),
        "multi-point (measured, damping_ratio 1)": dict(gains="measured", damping_ratio=1.0, gravity_compensation=grav),
        "multi-point (fixed gains)": dict(gains="fixed", damping=DAMPING, gravity_compensation=grav),
        "multi-point (desired, torque limit)": dict(
            damping=DAMPING, gravity_compensation=grav, torque_limit=limits["torque_limit"]
        ),
    }
    if grav:
        del ours["multi-point (desired, gravity comp.)"]
    ticks = {
        "tick (desired)": dict(damping=DAMPING, gravity_compensation=grav, period=PERIOD),
        "tick (desired, tank + limits)": dict(
            damping=DAMPING, gravity_compensation=grav, period=PERIOD, energy_tank=1.0, **limits
        ),
        "tick (measured)": dict(gains="measured", damping=DAMPING, gravity_compensation=grav, period=PERIOD),
        "tick (measured, tank + limits)": dict(
            gains="measured", damping=DAMPING, gravity_compensation=grav, period=PERIOD, energy_tank=1.0, **limits
        ),
    }
    systems = {
        k: MultiPointComplianceController(mp, q_c, ControllerConfig(**kw), plant=plant)
        for k, kw in {**ours, **ticks}.items()
    }
    K_c = systems["multi-point (desired)"].K_equilibrium
    jsc = JointStiffnessController(plant, np.diag(K_c).copy(), np.full(m, DAMPING))
    xd = np.concatenate([q_c, np.zeros(m)])
    funcs = {"JointStiffnessController": _OutputCall(jsc, x0, x1, desired=xd)}
    for k, s in systems.items():
        funcs[k] = _OutputCall(s, x0, x1, tick=k in ticks)
    # the common part: writing the state into the context (notifies the dependents)
    funcs["state write alone (ours)"] = _OutputCall(systems["multi-point (desired)"], x0, x1, calc=False)
    funcs["state write alone (JSC)"] = _OutputCall(jsc, x0, x1, desired=xd, calc=False)
    funcs["MultiPointCompliance.solve(q)"] = lambda qs=(q0, q0 + 1e-9), k=[0]: (
        k.__setitem__(0, k[0] ^ 1),
        mp.solve(qs[k[0]]),
    )
    # correctness: our torque against a numpy reference; JSC's against its law
    ref = {}
    f = funcs["multi-point (measured)"]
    f.k = 1
    f()
    tau = f.value()
    K = mp.solve(x0[:m]).K_joint
    tau_ref = -K @ (x0[:m] - q_c) - DAMPING * x0[m:]
    if grav:
        tau_ref = tau_ref + mp.robot.gravity(x0[:m])
    ref["max_abs_tau_diff_vs_numpy"] = float(np.max(np.abs(tau - tau_ref)))
    t = BS.compare(funcs, ref="JointStiffnessController", batches=args.batches, batch_s=args.batch_s)
    med = t["median_us"]
    net = {}
    base_ours, base_jsc = med["state write alone (ours)"], med["state write alone (JSC)"]
    jsc_net = med["JointStiffnessController"] - base_jsc
    for k in funcs:
        if k.startswith("multi-point") or k.startswith("tick"):
            net[k] = (med[k] - base_ours) / jsc_net
    tick_ratio = {
        "desired": (med["tick (desired, tank + limits)"] - base_ours) / (med["tick (desired)"] - base_ours),
        "measured": (med["tick (measured, tank + limits)"] - base_ours) / (med["tick (measured)"] - base_ours),
    }
    return {
        "label": arm["label"],
        "shape": list(mp.jacobian(q_c).shape),
        "case": mp.solve(q_c).case.value,
        "timing": t,
        "net_output_us": {"JointStiffnessController": jsc_net, **{k: med[k] - base_ours for k in net}},
        "net_ratio_to_JointStiffnessController": net,
        "tank_and_limits_over_plain_tick": tick_ratio,
        "check": ref,
    }


# ---------------------------------------------------------------------------------------------
# closed loop


def jsc_diagram(arm: dict, kp, kd, *, bare: bool = False):
    """The diagram of ``build_diagram`` with JointStiffnessController (fixed gains) instead of ours.

    ``bare``: the plant and the controller alone (no disturbance, no loggers), as ``build_diagram``
    without ``disturbance`` and ``sample_dt``.
    """
    mp, q_c = arm["mp"], arm["q_c"]
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, 0.0)
    instance = add_arm_plant(plant, mp.robot)
    plant.Finalize()
    m = mp.robot.nv
    ctrl = builder.AddSystem(JointStiffnessController(plant, kp, kd))
    xd = builder.AddSystem(ConstantVectorSource(np.concatenate([q_c, np.zeros(m)])))
    builder.Connect(plant.get_state_output_port(), ctrl.get_input_port_estimated_state())
    builder.Connect(xd.get_output_port(), ctrl.get_input_port_desired_state())
    builder.Connect(ctrl.get_output_port_actuation(), plant.get_actuation_input_port())
    if bare:
        return builder.Build(), plant
    source = builder.AddSystem(DisturbanceSource(plant, arm["disturbance"], instance))
    builder.Connect(source.get_output_port_spatial_forces(), plant.get_applied_spatial_force_input_port())
    for port in (plant.get_state_output_port(), ctrl.get_output_port_actuation(), source.get_output_port_wrench()):
        sink = builder.AddSystem(VectorLogSink(port.size(), SAMPLE_DT))
        builder.Connect(port, sink.get_input_port())
    return builder.Build(), plant


def _run(diagram, plant, q_c, m, q0=None) -> dict:
    simulator = Simulator(diagram)
    ctx = simulator.get_mutable_context()
    pctx = plant.GetMyMutableContextFromRoot(ctx)
    plant.SetPositions(pctx, q_c if q0 is None else q0)
    plant.SetVelocities(pctx, np.zeros(m))
    simulator.Initialize()
    t0 = time.perf_counter()
    simulator.AdvanceTo(DURATION)
    wall = time.perf_counter() - t0
    integ = simulator.get_integrator()
    return {
        "wall_s": wall,
        "steps": int(integ.get_num_steps_taken()),
        "derivative_evaluations": int(integ.get_num_derivative_evaluations()),
        "q_final": np.array(plant.GetPositions(pctx)),
    }


def bench_closed_loop(arm: dict, args) -> dict:
    mp, q_c = arm["mp"], arm["q_c"]
    m = mp.robot.nv
    cfg = ControllerConfig(damping=DAMPING, gravity_compensation=arm["gravity"])
    desired = build_diagram(mp, q_c, disturbance=arm["disturbance"], sample_dt=SAMPLE_DT, controller=cfg)
    measured = build_diagram(
        mp, q_c, disturbance=arm["disturbance"], sample_dt=SAMPLE_DT, controller=cfg.replace(gains="measured")
    )
    K_c = desired.controller.K_equilibrium
    jsc, jsc_plant = jsc_diagram(arm, np.diag(K_c).copy(), np.full(m, DAMPING))
    diagrams = {
        "multi-point (desired)": (desired.diagram, desired.plant),
        "multi-point (measured)": (measured.diagram, measured.plant),
        "JointStiffnessController (fixed gains)": (jsc, jsc_plant),
    }
    runs: dict[str, list] = {name: [] for name in diagrams}
    for r in range(args.sim_reps):
        order = list(diagrams.items())
        for name, (d, p) in order[r % len(order) :] + order[: r % len(order)]:
            runs[name].append(_run(d, p, q_c, m))
    out = {}
    for name, rs in runs.items():
        walls = np.array([x["wall_s"] for x in rs])
        out[name] = {
            "median_wall_s": float(np.median(walls)),
            "min_wall_s": float(walls.min()),
            "real_time_factor": DURATION / float(np.median(walls)),
            "steps": rs[0]["steps"],
            "derivative_evaluations": rs[0]["derivative_evaluations"],
            "median_wall_per_derivative_us": float(np.median(walls)) / rs[0]["derivative_evaluations"] * 1e6,
            "runs": len(rs),
        }
    b = out["JointStiffnessController (fixed gains)"]
    speed = {
        k: b["median_wall_s"] / out[k]["median_wall_s"] for k in ("multi-point (desired)", "multi-point (measured)")
    }
    per_eval = {
        k: b["median_wall_per_derivative_us"] / out[k]["median_wall_per_derivative_us"]
        for k in ("multi-point (desired)", "multi-point (measured)")
    }
    return {
        "label": arm["label"],
        "duration_s": DURATION,
        "results": out,
        "speed_ratio": speed,
        "speed_ratio_per_derivative_evaluation": per_eval,
    }


def bench_bare_loop(arm: dict, args) -> dict:
    """The closed loop alone: the plant and the controller, 2 s from ``BARE_OFFSET`` off ``q_c``.

    No logging, no disturbance, the default controller (``ControllerConfig()``: ``"desired"`` gains,
    ``B_j = 1.0 I``) against JointStiffnessController on the same plant with ``kp = diag K_j(q_c)``
    and the same damping: what the controller's own cost does to a simulation.
    """
    mp, q_c = arm["mp"], arm["q_c"]
    m = mp.robot.nv
    ours = build_diagram(mp, q_c)
    assert ours.controller.config == ControllerConfig()
    jsc, jsc_plant = jsc_diagram(arm, np.diag(ours.controller.K_equilibrium).copy(), np.full(m, DAMPING), bare=True)
    q0 = q_c + BARE_OFFSET
    diagrams = {"multi-point (default)": (ours.diagram, ours.plant), "JointStiffnessController": (jsc, jsc_plant)}
    runs: dict[str, list] = {name: [] for name in diagrams}
    for r in range(args.bare_reps):
        order = list(diagrams.items())
        for name, (d, p) in order[r % 2 :] + order[: r % 2]:
            runs[name].append(_run(d, p, q_c, m, q0))
    out = {}
    for name, rs in runs.items():
        walls = np.array([x["wall_s"] for x in rs])
        out[name] = {
            "median_wall_s": float(np.median(walls)),
            "min_wall_s": float(walls.min()),
            "real_time_factor": DURATION / float(np.median(walls)),
            "steps": rs[0]["steps"],
            "derivative_evaluations": rs[0]["derivative_evaluations"],
            "median_wall_per_derivative_us": float(np.median(walls)) / rs[0]["derivative_evaluations"] * 1e6,
            "runs": len(rs),
        }
    a, b = out["multi-point (default)"], out["JointStiffnessController"]
    # the runs alternate: the ratio of each pair, then the median (the load moves between pairs)
    pairs = [
        j["wall_s"] / o["wall_s"]
        for o, j in zip(runs["multi-point (default)"], runs["JointStiffnessController"], strict=True)
    ]
    return {
        "label": arm["label"],
        "duration_s": DURATION,
        "offset_rad": BARE_OFFSET,
        "results": out,
        "speed_ratio": b["median_wall_s"] / a["median_wall_s"],
        "speed_ratio_of_pairs": float(np.median(pairs)),
        "speed_ratio_per_derivative_evaluation": b["median_wall_per_derivative_us"]
        / a["median_wall_per_derivative_us"],
    }


# ---------------------------------------------------------------------------------------------
# report


def print_output(o: dict) -> None:
    t = o["timing"]
    print(
        f"\n{o['label']}: J {o['shape'][0]} x {o['shape'][1]} ({o['case']}); output = actuation Eval after a new state"
    )
    print(f"  {'function':<46} {'median [us]':>12} {'net [us]':>10} {'net x JSC':>10}")
    for k, v in t["median_us"].items():
        net = o["net_output_us"].get(k)
        r = o["net_ratio_to_JointStiffnessController"].get(k)
        print(f"  {k:<46} {v:12.2f} {'' if net is None else f'{net:10.2f}'} {'' if r is None else f'{r:10.2f}'}")
    tr = o["tank_and_limits_over_plain_tick"]
    print(f"  sampled tick with tank + limits / plain tick: desired {tr['desired']:.2f}, measured {tr['measured']:.2f}")
    print(f"  torque vs numpy reference: max |diff| {o['check']['max_abs_tau_diff_vs_numpy']:.2e} N m")


def print_sim(s: dict) -> None:
    print(f"\n{s['label']}: closed loop, {s['duration_s']} s, continuous plant (RK3), 5 ms logging")
    print(f"  {'diagram':<42} {'wall [s]':>9} {'x real time':>12} {'steps':>7} {'f evals':>8} {'us / f eval':>12}")
    for k, v in s["results"].items():
        print(
            f"  {k:<42} {v['median_wall_s']:9.3f} {v['real_time_factor']:12.1f} {v['steps']:7d} "
            f"{v['derivative_evaluations']:8d} {v['median_wall_per_derivative_us']:12.1f}"
        )
    for k, v in s["speed_ratio"].items():
        per_eval = s["speed_ratio_per_derivative_evaluation"][k]
        print(f"  speed {k} / JSC: {v:.2f} (per derivative evaluation {per_eval:.2f})")


def print_bare(s: dict) -> None:
    print(
        f"\n{s['label']}: bare closed loop, {s['duration_s']} s from {s['offset_rad']} rad off q_c, continuous plant "
        "(RK3), no logging, no disturbance, default controller"
    )
    print(f"  {'diagram':<42} {'wall [s]':>9} {'x real time':>12} {'steps':>7} {'f evals':>8} {'us / f eval':>12}")
    for k, v in s["results"].items():
        print(
            f"  {k:<42} {v['median_wall_s']:9.3f} {v['real_time_factor']:12.1f} {v['steps']:7d} "
            f"{v['derivative_evaluations']:8d} {v['median_wall_per_derivative_us']:12.1f}"
        )
    print(
        f"  speed / JSC: {s['speed_ratio']:.2f} (median of paired runs {s['speed_ratio_of_pairs']:.2f}; per derivative "
        f"evaluation {s['speed_ratio_per_derivative_evaluation']:.2f})"
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="a short run")
    ap.add_argument("--out", type=Path, default=None, help="JSON result path (default benchmarks/out/, git-ignored)")
    ap.add_argument("--update-results", action="store_true", help="write the tracked benchmarks/results/ file")
    ap.add_argument("--no-panda", action="store_true", help="the six-link arm only")
    args = ap.parse_args(argv)
    folder = RESULTS if args.update_results else OUT
    args.out = args.out or folder / f"bench_controller{'_quick' if args.quick else ''}.json"
    args.batches, args.batch_s, args.sim_reps = (5, 0.01, 2) if args.quick else (15, 0.04, 5)
    args.bare_reps = 2 if args.quick else 10

    t_start = time.perf_counter()
    info = BS.machine_info()
    info["drake"] = getattr(pydrake, "__version__", None)
    try:
        from importlib.metadata import version

        info["drake"] = info["drake"] or version("drake")
    except Exception:  # noqa: BLE001
        pass
    info["loadavg_start"] = os.getloadavg() if hasattr(os, "getloadavg") else None
    print(
        f"bench_controller: {info['platform']}, {info['cpu_count']} cpus ({info.get('cpu_model')}), "
        f"python {info['python']}, "
        f"numpy {info['numpy']}, pinocchio {info['pinocchio']}, drake {info['drake']}, "
        f"load average {info['loadavg_start'][0]:.2f}"
    )

    arms = [paper_arm()]
    # the bare loop first, after a collection, before the Panda is built: the other parts leave
    # diagrams alive, whose objects every full collection of the garbage collector then walks, and a
    # Python controller allocates (collections run inside its callbacks) where
    # JointStiffnessController does not
    gc.collect()
    bare = bench_bare_loop(arms[0], args)  # the six-link arm's
    panda_error = None
    if not args.no_panda:
        try:
            arms.append(panda_arm())
        except Exception as exc:  # noqa: BLE001  (example-robot-data missing, ...)
            panda_error = f"{type(exc).__name__}: {exc}"
            print(f"  Panda skipped: {panda_error}")
    outputs, sims = [], []
    for arm in arms:
        o = bench_output(arm, args)
        outputs.append(o)
        print_output(o)
        s = bench_closed_loop(arm, args)
        sims.append(s)
        print_sim(s)
    print_bare(bare)

    targets = []

    def target(name: str, value: float, limit: float, at_most: bool, info: bool = False) -> None:
        ok = bool(value <= limit if at_most else value >= limit)
        targets.append({"target": name, "value": value, "limit": limit, "pass": ok, "info": info})

    # the targets are the paper arm's; the Panda's rows are shown beside them, for information
    for o, s, short in zip(outputs, sims, ("six-link", "Panda"), strict=False):  # --no-panda: one arm
        r, beside = o["net_ratio_to_JointStiffnessController"], short != "six-link"
        target(
            f"{short}: output calc, desired (fixed set-point) <= {TARGET_OUTPUT_DESIRED} x JSC",
            r["multi-point (desired)"],
            TARGET_OUTPUT_DESIRED,
            True,
            beside,
        )
        target(
            f"{short}: output calc, measured <= {TARGET_OUTPUT_MEASURED} x JSC",
            r["multi-point (measured)"],
            TARGET_OUTPUT_MEASURED,
            True,
            beside,
        )
        target(
            f"{short}: output calc, desired with torque limit <= {TARGET_TANK_LIMITS} x without",
            r["multi-point (desired, torque limit)"] / r["multi-point (desired)"],
            TARGET_TANK_LIMITS,
            True,
            beside,
        )
        target(
            f"{short}: 2 s closed loop, desired, speed >= {TARGET_SIM_SPEED} x JSC (fixed gains)",
            s["speed_ratio"]["multi-point (desired)"],
            TARGET_SIM_SPEED,
            False,
            beside,
        )
        for mode, v in o["tank_and_limits_over_plain_tick"].items():
            target(
                f"{short}: sampled tick, {mode}, tank + limits <= {TARGET_TANK_LIMITS} x plain",
                v,
                TARGET_TANK_LIMITS,
                True,
                beside,
            )
    target(
        f"six-link: bare 2 s closed loop, default controller, speed >= {TARGET_SIM_SPEED} x JSC",
        bare["speed_ratio_of_pairs"],
        TARGET_SIM_SPEED,
        False,
    )
    print("\ntargets")
    for t in targets:
        verdict = ("pass" if t["pass"] else "over") if t["info"] else ("PASS" if t["pass"] else "FAIL")
        print(f"  {verdict}  {t['target']:<72} measured {t['value']:.3g} x")

    elapsed = time.perf_counter() - t_start
    info["loadavg_end"] = os.getloadavg() if hasattr(os, "getloadavg") else None
    result = {
        "benchmark": "bench_controller",
        "command": "python benchmarks/bench_controller.py" + (" --quick" if args.quick else ""),
        "quick": args.quick,
        "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "machine": info,
        "settings": {
            "batches": args.batches,
            "batch_s": args.batch_s,
            "sim_reps": args.sim_reps,
            "damping": DAMPING,
            "duration_s": DURATION,
            "sample_dt": SAMPLE_DT,
            "bare_reps": args.bare_reps,
            "threads": "left as they are (OPENBLAS_NUM_THREADS not set): no matrix here reaches "
            "OpenBLAS's threading threshold",
            "timer": "time.perf_counter; median over batches, functions interleaved per batch; "
            "net = median minus the state write alone",
        },
        "panda_skipped": panda_error,
        "output": outputs,
        "closed_loop": sims,
        "bare_closed_loop": bare,
        "targets": targets,
        "elapsed_s": elapsed,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1, default=float) + "\n")
    print(f"wrote {args.out} ({elapsed:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

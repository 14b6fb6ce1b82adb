"""The controller as a robot runs it: a 1 kHz sampled loop with torque and torque-rate limits.

The Panda of example-robot-data, gravity compensated, its hand held by a 6-D compliance point and
struck with 80 N and 6 N m for 50 ms. The controller samples the state every millisecond and holds its
torque (zero-order hold), clips each joint's torque to the URDF's effort limits (the Panda's: 87 N m
on joints 1-4, 12 N m on 5-7) and its change to 1 N m per tick (Franka's 1000 N m/s), and counts in
its ``status`` output every tick a limit acted. The printout
gives the hand's largest displacement, the largest torque and torque step that left the
controller, and the counts.

Run: ``python examples/sampled_controller.py``
"""

import numpy as np

import multipoint_ctrl as mpc
from multipoint_ctrl import ControllerConfig
from multipoint_ctrl.drake import Disturbance, Step, simulate

PERIOD = 1e-3  # [s]: a 1 kHz loop
RATE_LIMIT = 1000.0  # [N m/s]: 1 N m per tick

robot = mpc.robots.load("panda")  # 7 joints, the fingers locked
q_c = mpc.robots.PANDA_Q_READY
hand = mpc.CompliancePoint("hand", "panda_hand", axes="spatial", compliance=[0.0005] * 3 + [0.005] * 3)
mp = mpc.MultiPointCompliance(robot, [hand], null_compliance=0.1)

push = Disturbance("panda_hand", force=(80.0, 0.0, 0.0), torque=(0.0, 0.0, 6.0), profile=Step(0.05, 0.1))
res = simulate(
    mp,
    q_c,
    1.0,
    push,
    sample_dt=PERIOD,
    controller=ControllerConfig(
        damping=2.0, gravity_compensation=True, period=PERIOD, torque_limit="urdf", torque_rate_limit=RATE_LIMIT
    ),
)
steps = np.abs(np.diff(res.tau, axis=0)).max()
print(f"gains = {res.meta['gains']!r}, period = {res.meta['period'] * 1e3:g} ms, {res.meta['ticks']:.0f} ticks")
print(f"peak hand displacement = {np.abs(res.displacements['hand'][:, :3]).max() * 1e3:.1f} mm")
limit = np.array(robot.model.effortLimit)
print(f"largest torque / its limit = {np.max(np.abs(res.tau) / limit):.3f}")
print(f"largest torque step = {steps:.3f} N m per tick (limit {RATE_LIMIT * PERIOD:g})")
print(
    f"ticks with the torque limit acting = {res.meta['saturation_count']:.0f}, "
    f"with the rate limit acting = {res.meta['rate_saturation_count']:.0f}, faults = {res.meta['fault_count']:.0f}"
)

"""Your own arm from a URDF: load it, choose its points, solve, and run it in Drake.

Run: ``python examples/own_urdf_arm.py``. The script writes a small four-joint spatial arm as a URDF
(a stand-in for yours: put your file's path in ``URDF``), controls the end-point's translation
and one row at the elbow, checks that the problem is square and met exactly, then holds a 0.2 N push
at the end-point under gravity and prints the measured compliance against the desired one.

What a URDF needs here: revolute (or prismatic) joints, a ``<transmission>`` per joint so that Drake
makes actuators, and a root link that the Drake helpers weld to the world. Meshes under
``package://NAME/...`` resolve through ``package_dirs=[folder that holds NAME]``, for Pinocchio
and Drake alike.
"""

import tempfile
from pathlib import Path

import numpy as np

import multipoint_ctrl as mpc
from multipoint_ctrl import ControllerConfig
from multipoint_ctrl.drake import Disturbance, Step, simulate


def link(name: str, length: float, mass: float) -> str:
    c = length / 2
    inertia = mass * length**2 / 12
    return f"""
  <link name="{name}">
    <inertial><origin xyz="0 0 {c}"/><mass value="{mass}"/>
      <inertia ixx="{inertia}" iyy="{inertia}" izz="1e-4" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 {c}"/><geometry><cylinder radius="0.03" length="{length}"/></geometry></visual>
  </link>"""


def joint(k: int, parent: str, child: str, z: float, axis: str) -> str:
    return f"""
  <joint name="joint{k}" type="revolute"><parent link="{parent}"/><child link="{child}"/>
    <origin xyz="0 0 {z}"/><axis xyz="{axis}"/><limit lower="-3" upper="3" effort="100" velocity="5"/></joint>
  <transmission name="t{k}"><type>transmission_interface/SimpleTransmission</type>
    <joint name="joint{k}"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="m{k}"><mechanicalReduction>1</mechanicalReduction></actuator></transmission>"""


ARM = (
    '<?xml version="1.0"?>\n<robot name="my_arm">\n  <link name="base_link"/>'
    + link("link1", 0.3, 2.0)
    + link("link2", 0.4, 1.5)
    + link("link3", 0.4, 1.0)
    + link("link4", 0.1, 0.3)
    + joint(1, "base_link", "link1", 0.0, "0 0 1")
    + joint(2, "link1", "link2", 0.3, "0 1 0")
    + joint(3, "link2", "link3", 0.4, "0 1 0")
    + joint(4, "link3", "link4", 0.4, "1 0 0")
    + '\n  <joint name="tip_joint" type="fixed"><parent link="link4"/><child link="tip"/>'
    '<origin xyz="0 0 0.1"/></joint>\n  <link name="tip"/>\n</robot>\n'
)

with tempfile.TemporaryDirectory() as folder:
    URDF = Path(folder) / "my_arm.urdf"
    URDF.write_text(ARM)
    robot = mpc.RobotModel.from_urdf(URDF)
    print(f"{robot.name}: {robot.nq} joints {robot.joint_names}")

    q_c = np.array([0.3, 0.6, -1.1, 0.4])  # [rad]
    hand = mpc.CompliancePoint("hand", frame="tip", axes="translation", compliance=[0.01, 0.01, 0.01])  # [m/N]
    # one row at the elbow (the top of link 2): its world x, stiff
    elbow = mpc.CompliancePoint("elbow", frame="link3", axes=(0,), compliance=[0.002])  # [m/N]
    mp = mpc.MultiPointCompliance(robot, [hand, elbow], null_compliance=0.1)
    sol = mp.solve(q_c)
    J = mp.jacobian(q_c)
    error = np.abs(J @ sol.C_joint @ J.T - mp.C_des).max()  # [m/N]
    print(f"{sol.case.value}, rank {sol.rank}, max |J C_j J^T - C*| = {error:.1e}")

    # a small force: the compliance is a linear property, met where the displacement is small
    push = Disturbance("tip", force=[0.0, 0.2, 0.0], profile=Step(0.1, None))  # [N], world axes
    res = simulate(
        mp,
        q_c,
        6.0,
        disturbance=push,
        sample_dt=0.01,
        controller=ControllerConfig(damping_ratio=1.0, gravity_compensation=True),
    )
    dy = res.final["hand"][1]  # [m], the hand's displacement along y at the end
    print(f"hand compliance along y: measured {dy / 0.2:.4f} m/N, desired 0.0100 m/N")

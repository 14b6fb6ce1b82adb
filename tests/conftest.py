"""Shared fixtures: a seeded generator, the paper's six-link set-up (Fig. 3), Drake plants and one reproduce run.

Robots and Drake plants are session-scoped (they are read-only here); anything a test mutates is
built per test. This file imports the core layer only: Pinocchio, pydrake and the applications are
imported inside the fixtures that need them, so that the core tests run without them.
"""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import numpy as np
import pytest

import multipoint_ctrl as mpc

#: The paper's equilibrium (Fig. 3) and compliance (each point: x, y [m/N], rotation [rad/(N m)]),
#: as the paper gives them; tests/apps/test_scenarios.py checks that the applications use the same.
PAPER_Q_C = np.array([1.2, -0.8, 1.4, -0.6, -1.2, -1.0])
PAPER_COMPLIANCE = (0.05, 0.01, 0.01)


def rot_z(angle: float) -> np.ndarray:
    """The rotation by ``angle`` [rad] about z (3 x 3)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@pytest.fixture
def rng() -> np.random.Generator:
    """A fresh, seeded generator per test (results do not depend on test order)."""
    return np.random.default_rng(20240611)


@pytest.fixture(scope="session")
def planar6() -> mpc.RobotModel:
    from multipoint_ctrl.kinematics import robots

    return robots.load("planar_6link")


@pytest.fixture(scope="session")
def planar7() -> mpc.RobotModel:
    from multipoint_ctrl.kinematics import robots

    return robots.load("planar_7link")


@pytest.fixture(scope="session")
def panda() -> mpc.RobotModel:
    from multipoint_ctrl.kinematics import robots

    return robots.load("panda")


@pytest.fixture(scope="session")
def paper_q() -> np.ndarray:
    return PAPER_Q_C.copy()


@pytest.fixture(scope="session")
def paper_end_point() -> mpc.CompliancePoint:
    """The actual end-point: frame "tip", planar rows, world-aligned task frame."""
    return mpc.CompliancePoint("end", frame="tip", axes="planar", compliance=PAPER_COMPLIANCE)


@pytest.fixture(scope="session")
def paper_virtual_point() -> mpc.CompliancePoint:
    """The virtual end-point in the middle of link 3, task frame = link 3's rotation at q_c."""
    return mpc.CompliancePoint(
        "v1",
        frame="link3",
        offset=(0.1, 0.0, 0.0),
        axes="planar",
        compliance=PAPER_COMPLIANCE,
        task_frame=rot_z(PAPER_Q_C[:3].sum()),
    )


@pytest.fixture
def paper_mp(planar6, paper_end_point, paper_virtual_point) -> mpc.MultiPointCompliance:
    """Multi-point compliance of the paper's experiment (end-point + virtual point on link 3)."""
    return mpc.MultiPointCompliance(planar6, [paper_end_point, paper_virtual_point])


#: Fig. 2 as the paper describes it: label -> (virtual points on links, rows of J, rank, case).
FIG2_PAPER = {
    "a": ((4,), 6, 6, "under-constrained"),
    "b": ((2, 3, 4, 5, 6), 18, 7, "over-constrained"),
    "c": ((6,), 6, 4, "singular"),
}


@pytest.fixture(scope="session")
def fig2_paper() -> dict:
    """Fig. 2 as the paper describes it: ``{label: (virtual links, rows, rank, case)}``."""
    return dict(FIG2_PAPER)


@pytest.fixture(scope="session")
def fig2_results() -> dict:
    """The three solved cases of Fig. 2 (:func:`~multipoint_ctrl.apps.paper.fig2_cases`) by label."""
    from multipoint_ctrl.apps.paper import fig2_cases

    return {c.label: c for c in fig2_cases()}


# ---------------------------------------------------------------------- Drake (independent library)


class DrakeArm:
    """A Drake ``MultibodyPlant`` of one of our URDFs, and the columns of our joints in it."""

    def __init__(self, name: str):
        from pydrake.multibody.parsing import Parser
        from pydrake.multibody.plant import MultibodyPlant

        from multipoint_ctrl.kinematics import robots

        self.plant = MultibodyPlant(0.0)  # no SceneGraph: geometry (and .stl meshes) is not loaded
        parser = Parser(self.plant)
        if name == "panda":
            parser.package_map().Add("example-robot-data", str(robots.example_robot_data_root() / "example-robot-data"))
            base = "panda_link0"
        else:
            base = "base_link"
        parser.AddModels(str(robots.urdf_path(name)))
        self.plant.WeldFrames(self.plant.world_frame(), self.plant.GetFrameByName(base))
        self.plant.Finalize()
        self.context = self.plant.CreateDefaultContext()
        ours = robots.load(name).joint_names
        joints = [self.plant.GetJointByName(j) for j in ours]
        self.q_index = np.array([j.position_start() for j in joints])
        self.v_index = np.array([j.velocity_start() for j in joints])

    def set_q(self, q) -> None:
        """Our joints to ``q``; every other joint (the Panda's fingers) to 0."""
        full = np.zeros(self.plant.num_positions())
        full[self.q_index] = q
        self.plant.SetPositions(self.context, full)

    def jacobian(self, q, body: str, p_BP) -> np.ndarray:
        """6 x m [v; w] Jacobian of point ``p_BP`` of ``body`` in world, our joint columns."""
        from pydrake.multibody.tree import JacobianWrtVariable

        self.set_q(q)
        frame = self.plant.GetBodyByName(body).body_frame()
        Jwv = self.plant.CalcJacobianSpatialVelocity(
            self.context,
            JacobianWrtVariable.kV,
            frame,
            np.asarray(p_BP, dtype=float),
            self.plant.world_frame(),
            self.plant.world_frame(),
        )
        Jwv = Jwv[:, self.v_index]
        return np.vstack((Jwv[3:], Jwv[:3]))  # Drake: [w; v]; ours: [v; w]

    def pose(self, q, body: str):
        self.set_q(q)
        X = self.plant.EvalBodyPoseInWorld(self.context, self.plant.GetBodyByName(body))
        return X.rotation().matrix(), X.translation()

    def mass_matrix(self, q) -> np.ndarray:
        self.set_q(q)
        M = self.plant.CalcMassMatrix(self.context)
        return M[np.ix_(self.v_index, self.v_index)]

    def gravity_forces(self, q) -> np.ndarray:
        """Drake's generalised gravity forces (the force gravity applies, ``-g(q)`` in our sign)."""
        self.set_q(q)
        return self.plant.CalcGravityGeneralizedForces(self.context)[self.v_index]


@pytest.fixture(scope="session")
def drake_arm():
    """``drake_arm(name)``: a cached :class:`DrakeArm` per robot name."""
    cache: dict[str, DrakeArm] = {}

    def get(name: str) -> DrakeArm:
        if name not in cache:
            cache[name] = DrakeArm(name)
        return cache[name]

    return get


@pytest.fixture
def random_q(rng):
    """``random_q(robot, count)``: seeded configurations uniform within the joint limits (5 % inside)."""

    def draw(robot: mpc.RobotModel, count: int) -> list[np.ndarray]:
        lo, hi = robot.q_lower, robot.q_upper
        margin = 0.05 * (hi - lo)
        return [rng.uniform(lo + margin, hi - margin) for _ in range(count)]

    return draw


# ---------------------------------------------------------------------- one reproduce run for the session


@pytest.fixture(scope="session")
def quick_reproduce(tmp_path_factory) -> dict:
    """``multipoint-ctrl reproduce --quick --out OUT``, run once for the whole test run.

    ``{"out": folder, "paths": {key: file} as the command listed them, "stdout": what it printed}``.
    The experiment page's tables (tests/docs), the report page's browser tests and the experiment's own tests
    all read it.
    """
    from multipoint_ctrl.apps import cli

    out = tmp_path_factory.mktemp("reproduce") / "out"
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        status = cli.main(["reproduce", "--quick", "--out", str(out)])
    assert status == 0, printed.getvalue()
    stdout = printed.getvalue()
    listed = stdout.split("wrote:", 1)[1].splitlines()
    paths = {key: Path(path) for key, path in (line.split(None, 1) for line in listed if line.strip())}
    return {"out": out, "paths": paths, "stdout": stdout}


@pytest.fixture(scope="session")
def script_output():
    """``script_output(path)``: what a script of the repository prints (stdout), run once per session.

    ``.py`` files run with this interpreter, ``.sh`` files with bash and this interpreter's folder
    first on ``PATH`` (so that ``multipoint-ctrl`` and ``dask`` are this environment's); the working
    folder is the repository. A script that fails fails the test, with its stderr.
    """
    import os
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[1]
    done: dict[tuple[str, ...], str] = {}

    def run(path: str, *args: str, timeout: float = 300) -> str:
        key = (path, *args)
        if key not in done:
            runner = ["bash"] if path.endswith(".sh") else [sys.executable]
            env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"}
            out = subprocess.run(
                [*runner, str(root / path), *args], capture_output=True, text=True, timeout=timeout, cwd=root, env=env
            )
            assert out.returncode == 0, out.stderr[-3000:]
            done[key] = out.stdout
        return done[key]

    return run


@pytest.fixture(scope="session")
def collision_panda() -> mpc.RobotModel:
    """The Panda loaded from example-robot-data's ``panda_collision.urdf`` (what the localizer samples)."""
    from multipoint_ctrl.kinematics import robots

    path = robots.urdf_path("panda").with_name("panda_collision.urdf")
    return mpc.RobotModel.from_urdf(
        path, [robots.example_robot_data_root()], name="panda", joints=robots.ARMS["panda"].joints
    )


@pytest.fixture(scope="session")
def pressed_link6():
    """``press(mp, q) -> (link, p_W, n_W, tau_ext)``: a sample of the Panda's link 6 that ``mp``'s contact
    localizer places from the joint torque ``J_P^T f`` of a 20 N push along the inward normal alone."""

    def press(mp: mpc.MultiPointCompliance, q: np.ndarray) -> tuple[str, np.ndarray, np.ndarray, np.ndarray]:
        from multipoint_ctrl.kinematics.contact_sensing import shared_localizer

        source = mp.point_sources[0]
        loc = shared_localizer(source.robot, source.spec)
        robot = mp.robot
        p_all = loc.world_points(q)
        link = "panda_link6"
        robot.update(q)
        fid = robot.frame_id(link)
        X = robot.data.oMi[robot.model.frames[fid].parentJoint]
        for k in np.flatnonzero(loc.link_of == loc.links.index(link))[::37]:
            n_W = X.rotation @ loc.normals_J[k]
            tau = robot.point_jacobian(fid, p_all[k])[:3].T @ (-20.0 * n_W)
            est = loc.locate(q, tau)
            if est.located and np.linalg.norm(est.p_W - p_all[k]) < 0.01:
                return link, p_all[k], n_W, tau
        raise AssertionError("no sample of panda_link6 is located from its own torque")

    return press

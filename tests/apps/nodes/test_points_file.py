"""Points files (points_file.py): the shipped example, TOML and YAML alike, and the refusals."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from multipoint_ctrl.apps.nodes.points_file import load_points_file, parse_points
from multipoint_ctrl.errors import InputError, JointLimitError
from multipoint_ctrl.kinematics import robots
from multipoint_ctrl.kinematics.robots import PANDA_Q_READY

EXAMPLE = Path(__file__).resolve().parents[3] / "examples" / "panda_points.toml"

YAML = """
robot: panda
null_compliance: 0.1
damping: 2.0
points:
  - name: hand
    frame: panda_hand
    offset: [0.0, 0.0, 0.1]
    axes: spatial
    compliance: [0.002, 0.002, 0.002, 0.05, 0.05, 0.05]
    weight: 1.0
    task_frame: world
  - name: elbow
    frame: panda_link4
    axes: [y]
    compliance: [0.001]
"""


def test_the_example_describes_a_square_panda_problem():
    pf = load_points_file(EXAMPLE)
    assert [p.name for p in pf.points] == ["hand", "elbow"]
    assert pf.q_equilibrium is None and pf.controller == {"damping": 2.0}
    mp = pf.compliance()
    sol = mp.solve(PANDA_Q_READY)
    assert sol.case.value == "square" and sol.K_joint is not None
    J = mp.jacobian(PANDA_Q_READY)
    np.testing.assert_allclose(J @ sol.C_joint @ J.T, mp.C_des, atol=1e-12)  # met exactly
    assert pf.points[1].rows == (1,)  # "y": the world y row


def test_yaml_says_the_same_as_toml(tmp_path):
    path = tmp_path / "points.yaml"
    path.write_text(YAML)
    a, b = load_points_file(path), load_points_file(EXAMPLE)
    assert [p.rows for p in a.points] == [p.rows for p in b.points]
    for p, q in zip(a.points, b.points, strict=True):
        np.testing.assert_array_equal(p.compliance, q.compliance)
        np.testing.assert_array_equal(p.offset, q.offset)
    assert (a.null_compliance, a.controller) == (b.null_compliance, b.controller)


def test_a_rotation_task_frame_and_an_equilibrium_are_read():
    R = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    pf = parse_points(
        {
            "q_equilibrium": list(PANDA_Q_READY),
            "points": [
                {"name": "h", "frame": "panda_hand", "axes": [0, 1], "compliance": [0.01, 0.02], "task_frame": R}
            ],
        }
    )
    np.testing.assert_array_equal(pf.q_equilibrium, PANDA_Q_READY)
    np.testing.assert_array_equal(pf.points[0].task_frame, np.array(R))


@pytest.mark.parametrize(
    ("data", "match"),
    [
        ({"points": [{"name": "h", "frame": "panda_hand", "compliance": [0.1] * 6}], "dampng": 1.0}, "dampng"),
        ({"points": []}, "points"),
        ({"robot": "kuka", "points": [{"name": "h", "frame": "panda_hand", "compliance": [0.1] * 6}]}, "robot"),
        ({"points": [{"name": "h", "frame": "panda_hand", "compliance": [0.1] * 6, "stiffness": 1}]}, "stiffness"),
        ({"points": [{"name": "h", "frame": "panda_hand"}]}, "compliance"),
        ({"points": [{"name": "h", "frame": "panda_hand", "axes": ["q"], "compliance": [0.1]}]}, "axes"),
        ({"points": [{"name": "h", "frame": "panda_hand", "compliance": [0.1] * 5}]}, "points\\[0\\]"),
        ({"points": [{"name": "h", "frame": "panda_hand", "compliance": [0.1] * 6}], "damping": True}, "damping"),
    ],
)
def test_what_is_refused_is_named(data, match):
    with pytest.raises(InputError, match=match):
        parse_points(data)


def test_a_file_that_does_not_parse_is_an_input_error(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("points = [\n")
    with pytest.raises(InputError, match="bad.toml"):
        load_points_file(bad)
    with pytest.raises(InputError, match=r"\.toml, \.yaml"):
        load_points_file(tmp_path / "points.json")
    with pytest.raises(InputError, match="readable"):
        load_points_file(tmp_path / "absent.toml")


def test_an_equilibrium_outside_the_joint_limits_is_refused():
    """The Panda's joint 4 lives in [-3.07, -0.07] rad: a q_equilibrium at +0.5 is an error naming it."""
    q = list(PANDA_Q_READY)
    q[3] = 0.5
    pf = parse_points(
        {"q_equilibrium": q, "points": [{"name": "h", "frame": "panda_hand", "compliance": [0.01] * 6}]},
        "arm.toml",
        Path("arm.toml"),
    )
    with pytest.raises(JointLimitError, match=r"^arm.toml: q_equilibrium: expected .*'panda_joint4' = 0\.5 beyond"):
        pf.compliance()


POINT = {"name": "h", "frame": "panda_hand", "compliance": [0.1] * 6}


def test_the_controller_options_load_into_a_controller_config():
    from multipoint_ctrl import ControllerConfig, EnergyTank
    from multipoint_ctrl.drake.lcm import node_controller

    pf = parse_points({"points": [POINT], "damping": 2.0, "controller": {"gains": "fixed", "energy_tank": 0.5}})
    assert pf.controller == {"damping": 2.0, "gains": "fixed", "energy_tank": 0.5}
    node = pf.controller_config(node_controller())  # over the node's own: its period and rate limit kept
    assert node == ControllerConfig(
        gains="fixed",
        damping=2.0,
        period=1e-3,
        torque_rate_limit=1000.0,
        energy_tank=EnergyTank(0.5),
        actuation_low_pass=30.0,
        actuation_delay=1,
    )
    # the example: damping 2 over the node's defaults, which keep their 1 J tank
    example = load_points_file(EXAMPLE).controller_config(node_controller())
    assert example.damping == 2.0 and example.energy_tank == EnergyTank(1.0)


@pytest.mark.parametrize(
    ("data", "match"),
    [
        ({"controller": {"dampng": 1.0}}, r"points file: controller: .*'dampng'; did you mean 'damping'"),
        ({"controller": {"energy_tank": {"capacty": 1.0}}}, "did you mean 'capacity'"),
        ({"controller": {"gains": "every_step"}}, "no longer accepted"),
        ({"controller": {"damping": -1.0}}, "damping: expected a non-negative"),
        ({"controller": [1.0]}, "controller: expected a table of controller options"),
        ({"damping": 1.0, "controller": {"damping": 2.0}}, "expected each option once, got damping"),
    ],
)
def test_controller_options_are_checked_when_the_file_is_read(data, match):
    with pytest.raises(InputError, match=match):
        parse_points({"points": [POINT], **data})


def test_a_points_file_asks_for_no_load_port(tmp_path):
    from multipoint_ctrl.errors import InputError

    text = EXAMPLE.read_text()
    path = tmp_path / "points.toml"
    path.write_text(
        text + '\n[controller]\nload = "port"\n'
        if "[controller]" not in text
        else text.replace("[controller]", '[controller]\nload = "port"', 1)
    )
    with pytest.raises(InputError, match="no wrench source"):
        load_points_file(path).controller_config()


def test_a_contact_table_adds_contact_points_to_the_arm():
    from multipoint_ctrl.kinematics.contact_points import ContactPoints, ContactPointSource

    data = {
        "robot": "panda",
        "controller": {"gains": "measured", "energy_tank": 1.0},
        "points": [{"name": "hand", "frame": "panda_hand", "axes": "translation", "compliance": [0.002] * 3}],
        "contact": {"normal_compliance": 0.003, "tangent_compliance": 0.001, "links": ["panda_link6"]},
    }
    pf = parse_points(data)
    assert pf.contact == ContactPoints(normal_compliance=0.003, tangent_compliance=0.001, links=("panda_link6",))
    mp = pf.compliance()
    assert [type(s) for s in mp.point_sources] == [ContactPointSource]
    with pytest.raises(InputError, match=r"contact: expected keys among .*normal_compliance.*, got stiffness"):
        parse_points({**data, "contact": {"stiffness": 100.0}})
    with pytest.raises(InputError, match="contact: release_force: expected a force below contact_force"):
        parse_points({**data, "contact": {"release_force": 9.0}})


def test_a_singular_band_solves_with_the_continuous_solver():
    """``singular_band`` makes the arm's solver the continuous one: its gains are that solver's."""
    from multipoint_ctrl.core.continuous import ContinuousSolver
    from multipoint_ctrl.kinematics.multipoint import MultiPointCompliance

    data = {
        "points": [{"name": "hand", "frame": "panda_hand", "axes": "spatial", "compliance": [0.002] * 3 + [0.5] * 3}],
        "null_compliance": 0.01,
    }
    exact = parse_points(data)
    assert exact.singular_band is None and exact.compliance().solver is None
    pf = parse_points({**data, "singular_band": [0.05, 0.15]})
    assert pf.singular_band == (0.05, 0.15)
    mp = pf.compliance()
    assert isinstance(mp.solver, ContinuousSolver) and mp.solver.band == (0.05, 0.15)
    # near the Panda's straight-arm singularity the two solvers differ; the file's is the continuous one's
    robot = robots.load("panda")
    q = np.array(PANDA_Q_READY)
    q[3] = -0.08
    want = MultiPointCompliance(robot, list(pf.points), null_compliance=0.01, solver=ContinuousSolver((0.05, 0.15)))
    K_file, K_want, K_exact = mp.stiffness(q)[0], want.stiffness(q)[0], exact.compliance().stiffness(q)[0]
    assert K_file is not None and K_want is not None and K_exact is not None
    np.testing.assert_allclose(K_file, K_want, rtol=1e-12, atol=1e-9)
    assert np.linalg.norm(K_file - K_exact) > 1e-3 * np.linalg.norm(K_exact)


@pytest.mark.parametrize(
    ("band", "match"),
    [
        (0.1, r"singular_band: expected two numbers \[s_lo, s_hi\]"),
        ([0.1], r"singular_band: expected two numbers"),
        ([0.2, 0.1], r"singular_band: band: expected two finite numbers \(s_lo, s_hi\) with 0 <= s_lo < s_hi"),
        ([0.05, "x"], r"singular_band: expected a finite number, got 'x'"),
    ],
)
def test_a_bad_singular_band_is_named(band, match):
    data = {"points": [{"name": "h", "frame": "panda_hand", "compliance": [0.1] * 6}], "singular_band": band}
    with pytest.raises(InputError, match=match):
        parse_points(data)


def test_the_contact_example_builds_a_controller_with_a_contact_sensor():
    from multipoint_ctrl.drake import MultiPointComplianceController
    from multipoint_ctrl.drake.lcm import node_controller

    pf = load_points_file(EXAMPLE.with_name("panda_contact_points.toml"))
    assert pf.contact is not None and pf.contact.weight == 100.0
    cfg = pf.controller_config(node_controller())
    ctrl = MultiPointComplianceController(pf.compliance(), PANDA_Q_READY, cfg)
    assert len(ctrl.contact_sensors) == 1 and ctrl.contact_sensors[0].localizer.size > 1000

"""The scripts in examples/ run as written, and print what their docstrings promise."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.fixture
def run(script_output):
    """``run(name)``: what ``examples/name`` prints, run once per session (the docs pages quote it too)."""
    return lambda name: script_output(f"examples/{name}")


def number(pattern: str, text: str) -> float:
    m = re.search(pattern, text)
    assert m, (pattern, text)
    return float(m.group(1))


def test_every_example_is_tested():
    tested = {"own_diagram.py", "obstacle_points.py", "own_urdf_arm.py", "sampled_controller.py", "iiwa_station.py"}
    assert {p.name for p in EXAMPLES.glob("*.py")} == tested


def test_own_diagram(run):
    out = run("own_diagram.py")
    # the virtual point moves about 12 mm towards the boxes (the reproduce table: 12.2 mm at B_j = I)
    assert 5.0 < number(r"peak \|y_v1\| = ([\d.]+) mm", out) < 20.0
    assert 0.0 < number(r"largest commanded torque = ([\d.]+) N m", out) < 100.0


def test_obstacle_points(run):
    out = run("obstacle_points.py")
    assert "obstacles:link3/obstacle_left" in out and "obstacles:link3/obstacle_right" in out
    baseline = number(r"active stiffness \(end-point alone\)\s+minimum clearance\s+(-?[\d.]+) mm", out)
    with_points = number(r"end-point \+ obstacle points\s+minimum clearance\s+(-?[\d.]+) mm", out)
    assert baseline < 0.0 < with_points  # the baseline collides, the obstacle points keep the links clear


def test_own_urdf_arm(run):
    out = run("own_urdf_arm.py")
    assert "my_arm: 4 joints" in out and "square, rank 4" in out
    assert number(r"max \|J C_j J\^T - C\*\| = ([\d.e+-]+)", out) < 1e-12
    assert number(r"measured ([\d.]+) m/N", out) == pytest.approx(0.01, rel=0.03)


def test_sampled_controller(run):
    out = run("sampled_controller.py")
    assert "gains = 'desired', period = 1 ms, 1000 ticks" in out
    assert number(r"largest torque / its limit = ([\d.]+)", out) <= 1.0
    assert number(r"largest torque step = ([\d.]+) N m per tick", out) <= 1.0 + 1e-9
    assert number(r"with the rate limit acting = (\d+)", out) > 0  # the limit did act
    assert number(r"peak hand displacement = ([\d.]+) mm", out) < 50.0  # and the hand came back into place
    assert number(r"faults = (\d+)", out) == 0


def test_iiwa_station(run):
    out = run("iiwa_station.py")
    assert number(r"max \|q - q_c\| = ([\d.e+-]+) rad", out) < 1e-6
    assert "C* F = [0.0, 4.0, -3.0] mm" in out
    assert abs(number(r"held row \(world y\) moved (-?[\d.]+) mm", out)) < 0.05

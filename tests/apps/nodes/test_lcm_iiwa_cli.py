"""``multipoint-ctrl iiwa``: the points file (robot = "iiwa") and the node against the simulated driver."""

from __future__ import annotations

from pathlib import Path

from multipoint_ctrl.apps.cli import main
from multipoint_ctrl.apps.nodes.points_file import load_points_file

POINTS = Path(__file__).resolve().parents[3] / "examples" / "iiwa_points.toml"


def test_the_points_file_names_the_iiwa():
    pf = load_points_file(POINTS)
    assert pf.robot == "iiwa" and pf.compliance().robot.name == "iiwa14"
    assert [p.name for p in pf.points] == ["hand", "elbow"]


def test_iiwa_simulated(capsys):
    assert main(["iiwa", "--points", str(POINTS), "--simulated", "--duration", "0.5"]) == 0
    out = capsys.readouterr().out
    # 500 statuses at 1 ms; the first 0.3 s are the driver's start guard (no command)
    assert "commands for 500 statuses" in out
    n = int(out.split(" commands for ")[0].split()[-1])
    assert 195 <= n <= 201

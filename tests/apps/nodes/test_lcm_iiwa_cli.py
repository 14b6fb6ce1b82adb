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


def test_iiwa_simulated_says_each_second_as_it_passes_and_ctrl_c_how_far_it_got():
    """The line of the first second comes while the run goes on: a Ctrl-C then (raised by the reader of that
    line) stops a 30 s run at 1 s, and the node says how far it got."""
    import pytest

    from multipoint_ctrl.apps.nodes.lcm_iiwa import run_simulated

    lines: list[str] = []

    def say(line: str) -> None:
        lines.append(line)
        if line.startswith("t   1.0 s"):
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_simulated(load_points_file(POINTS), duration=30.0, say=say)
    assert lines[1].startswith("t   1.0 s | commands ") and "rad from q_c" in lines[1]
    n = int(lines[1].split("commands")[1].split("/s")[0])
    assert 690 <= n <= 701  # 1 ms statuses, none answered in the driver's 0.3 s start guard
    assert lines[2].startswith("Ctrl-C at t = 1.000 s simulated") and lines[2].endswith("statuses")
    assert len(lines) == 3  # nothing after: the run stopped there

"""``multipoint-ctrl lcm panda`` (experiments/lcm_node.py): --simulated end to end; the robot path's refusals.

The real-robot path needs drake-franka-driver and a Panda: here only its refusal without a status.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from multipoint_ctrl.apps.cli import main
from multipoint_ctrl.apps.nodes import lcm_panda as lcm_node
from multipoint_ctrl.apps.nodes.points_file import load_points_file

EXAMPLE = str(Path(__file__).resolve().parents[3] / "examples" / "panda_points.toml")


def test_lcm_panda_simulated_runs_end_to_end_and_reports(capsys):
    assert main(["lcm", "panda", "--points", EXAMPLE, "--simulated", "--duration", "1.5"]) == 0
    out = capsys.readouterr().out
    assert "memq://" in out and "PANDA_STATUS" in out and "PANDA_COMMAND" in out
    assert "1300 commands for 1300 statuses, each answering its status's utime: True" in out
    assert "refused by the driver's checks: 0" in out
    assert "flagged status_stopped = 1" in out


def test_run_simulated_figures(capsys):
    out = lcm_node.run_simulated(load_points_file(EXAMPLE), duration=1.2, say=lambda m: None)
    assert out["commands"] == out["statuses"] == 1000
    assert out["commands_answer_their_status"] and out["commands_refused_by_driver_checks"] == 0
    assert out["max_torque_step_Nm"] <= 1.0
    assert out["hold_max_joint_offset_rad"] < 1e-6
    # 10 N for 0.6 s on a hand of 0.002 m/N: about the static 20 mm (with B_j = 2 I it overshoots)
    assert 10.0 < out["push_point_displacement_mm"] < 30.0
    # the driver's expire_sec: an answer to the last status would then be dropped
    assert out["status_stopped_flagged"] and out["stopped_after_ms"] == pytest.approx(100.0, abs=1.5)
    assert out["commands_seen_unapplied"] <= 1  # the first: the driver held before any command arrived


def test_lcm_panda_without_a_driver_says_so(monkeypatch, capsys):
    monkeypatch.setattr(lcm_node, "FIRST_STATUS_TIMEOUT", 0.05)
    code = main(["lcm", "panda", "--points", EXAMPLE, "--lcm-url", "memq://", "--duration", "0.1"])
    assert code == 2
    err = capsys.readouterr().err
    assert "PANDA_STATUS" in err and "drake-franka-driver" in err


@pytest.mark.parametrize(
    ("argv", "hz"), [([], 30.0), (["--low_pass_freq", "1000"], 1000.0), (["--low-pass-freq", "50"], 50.0)]
)
def test_low_pass_freq_reaches_the_nodes_loop_check_its_gate_and_the_station(monkeypatch, capsys, argv, hz):
    """``--low_pass_freq`` (default 30, the driver's) is the node's loop check's filter, the one its gate
    recognises ``tau_J_d`` through, and the simulated station's: with one of them off, every status
    would show none of the node's commands applied (the gate matches to 1e-6 N m)."""
    from multipoint_ctrl.drake import lcm as drake_lcm
    from multipoint_ctrl.drake import lcm_station

    built = {}

    def diagram_spy(*args, **kwargs):
        built["diagram"] = d = drake_lcm.lcm_controller_diagram.__wrapped_spy__(*args, **kwargs)
        return d

    def station_spy(*args, **kwargs):
        built["station"] = s = lcm_station.simulated_panda_station.__wrapped_spy__(*args, **kwargs)
        return s

    diagram_spy.__wrapped_spy__ = drake_lcm.lcm_controller_diagram
    station_spy.__wrapped_spy__ = lcm_station.simulated_panda_station
    monkeypatch.setattr(drake_lcm, "lcm_controller_diagram", diagram_spy)
    monkeypatch.setattr(lcm_station, "simulated_panda_station", station_spy)
    assert main(["lcm", "panda", "--points", EXAMPLE, "--simulated", "--duration", "1.2", *argv]) == 0
    out = capsys.readouterr().out
    law = built["diagram"].GetSubsystemByName("multipoint_compliance_controller").law
    assert law.config.actuation_low_pass == (None if hz >= 1000.0 else hz)
    assert law.config.actuation_delay == 1
    assert built["station"].driver.low_pass_freq == hz
    assert built["station"].driver.filtered == (hz < 1000.0)
    assert f"driver's --low_pass_freq {hz:g} Hz" in out
    applied, unapplied = map(int, re.search(r"applied: (\d+), showing none: (\d+)", out).groups())
    assert applied >= 997 and unapplied <= 1  # at most the first status, whose hold may differ from the first command


def test_low_pass_freq_is_checked_before_anything_runs(capsys):
    from multipoint_ctrl.drake.lcm import DRIVER_LOW_PASS_FREQ

    assert lcm_node.LOW_PASS_FREQ == DRIVER_LOW_PASS_FREQ
    assert main(["lcm", "panda", "--points", EXAMPLE, "--lcm-url", "memq://", "--low_pass_freq", "0"]) == 2
    assert "low_pass_freq: expected a positive" in capsys.readouterr().err

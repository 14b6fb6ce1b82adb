"""The node against the simulated station where drake-franka-driver does not apply its commands.

An invalid command ends the driver (its status stops for good); a driver in ``status_only`` gets no
commands; commands that all expire show up as unapplied; and the sampled-loop check with the
driver's 30 Hz filter and its tick of delay against closed-loop runs of the station.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from drake import lcmt_panda_command, lcmt_panda_status
from pydrake.lcm import DrakeLcm

import multipoint_ctrl as mpc
from multipoint_ctrl import ControllerConfig
from multipoint_ctrl.apps.nodes.lcm_panda import status_line
from multipoint_ctrl.drake.lcm import PandaLcmNode, lcm_controller_diagram, node_controller
from multipoint_ctrl.drake.lcm_station import run_with_station, simulated_panda_station
from multipoint_ctrl.errors import SampledLoopWarning
from multipoint_ctrl.kinematics.robots import PANDA_Q_READY

DT = 1e-3  # [s] the station's tick


@pytest.fixture(scope="module")
def panda_mp(panda):
    hand = mpc.CompliancePoint("hand", "panda_hand", (0.0, 0.0, 0.1), "spatial", [0.002] * 3 + [0.05] * 3)
    return mpc.MultiPointCompliance(panda, [hand], null_compliance=0.1)


def make_node(mp, lcm, **kw):
    return PandaLcmNode(
        lcm_controller_diagram(mp, PANDA_Q_READY, lcm, controller=node_controller().replace(damping=2.0), **kw), lcm
    )


class SpoilingNode:
    """The node, and once at ``at`` [s] an invalid command after its answer (stamped fresh: the same utime)."""

    def __init__(self, node, at, spoil):
        self.node, self.lcm, self.at, self.spoil = node, node.lcm, at, spoil
        self.sent_at = None

    def step(self, now=None):
        ticked = self.node.step(now)
        if ticked and self.sent_at is None and now >= self.at:
            msg = lcmt_panda_command()
            msg.utime = int(self.node.link_status()["status_utime"])  # exact: an epoch utime is below 2^53
            msg.control_mode_expected = lcmt_panda_status.CONTROL_MODE_TORQUE
            msg.num_joint_torque, msg.joint_torque = 7, list(self.node.torque())
            self.spoil(msg)
            self.lcm.Publish("PANDA_COMMAND", msg.encode())
            self.sent_at = now
        return ticked

    def link_status(self):
        return self.node.link_status()

    def status(self):
        return self.node.status()


def _wrong_mode(msg):
    msg.control_mode_expected = lcmt_panda_status.CONTROL_MODE_POSITION


def _wrong_size(msg):
    msg.num_joint_torque, msg.joint_torque = 6, msg.joint_torque[:6]


def _nan(msg):
    msg.joint_torque = [float("nan"), *msg.joint_torque[1:]]


@pytest.mark.parametrize("spoil", [_wrong_mode, _wrong_size, _nan], ids=["mode", "size", "nan"])
def test_an_invalid_command_ends_the_drivers_status_for_good(panda_mp, spoil):
    """drake-franka-driver throws and exits on it: no status after it, ever; the node stops at expire_sec."""
    duration, at = 0.4, 0.1
    lcm = DrakeLcm("memq://")
    node = SpoilingNode(make_node(panda_mp, lcm), at, spoil)
    station = simulated_panda_station(lcm, panda_mp.robot, on_invalid="exit")
    run = run_with_station(node, station, duration)
    assert node.sent_at == pytest.approx(at, abs=1e-12)
    assert run.driver["alive"] == 0 and run.driver["invalid"] == 1
    # the status the bad command answers, and at most the next (the tick that read it): then none
    k_bad = int(round(at / DT))
    assert k_bad + 1 <= len(run.status_utimes) <= k_bad + 2, len(run.status_utimes)
    assert run.t[-1] == pytest.approx(duration)  # the station ran on to the end, silent
    # the node: commanding until the last status is expire_sec (0.1 s) old, then stopped for good
    assert run.link_status["status_stopped"] == 1.0 and run.link_status["commanding"] == 0.0
    last = max(c[0] for c in run.commands)
    assert last == pytest.approx((len(run.status_utimes) - 1) * DT, abs=1e-12)  # no answer without a status
    # the same command on a station that drops it instead: the status goes on
    lcm = DrakeLcm("memq://")
    held = run_with_station(
        SpoilingNode(make_node(panda_mp, lcm), at, spoil),
        simulated_panda_station(lcm, panda_mp.robot, on_invalid="hold"),
        duration,
    )
    assert held.driver["alive"] == 1 and held.driver["invalid"] == 1
    assert len(held.status_utimes) == int(round(duration / DT)) + 1
    assert held.link_status["commanding"] == 1.0


def test_a_driver_in_status_only_gets_no_commands_and_the_node_says_so(panda_mp):
    lcm = DrakeLcm("memq://")
    node = make_node(panda_mp, lcm)
    station = simulated_panda_station(lcm, panda_mp.robot, control_mode="status_only")
    run = run_with_station(node, station, 0.3)
    assert len(run.status_utimes) == 301  # the statuses come, at 1 kHz
    assert run.commands == []
    link = run.link_status
    assert link["status_seen"] == 1.0 and link["status_count"] == 301.0
    assert link["robot_mode"] == lcmt_panda_status.kIdle
    assert link["commanding"] == 0.0 and link["command_count"] == 0.0 and link["status_stopped"] == 0.0
    assert run.status["ticks"] == 0.0  # the controller never ticked
    line = status_line(0.3, link, run.status, node.torque(), (301.0, 0.0))
    assert "NOT commanding: robot_mode kIdle (kIdle: a driver in status_only)" in line


class StaleRelay:
    """Passes the node's commands (on NODE_COMMAND) to the driver (PANDA_COMMAND) with ``shift`` [us] on their utime."""

    def __init__(self, lcm, shift):
        self.lcm, self.shift = lcm, shift
        lcm.Subscribe("NODE_COMMAND", self._relay)

    def _relay(self, data):
        msg = lcmt_panda_command.decode(data)
        msg.utime += self.shift
        self.lcm.Publish("PANDA_COMMAND", msg.encode())


@pytest.mark.parametrize("stale_ms", [0, 200])
def test_commands_that_all_expire_show_up_as_unapplied(panda_mp, stale_ms):
    """Stamps 0.2 s behind the driver's clock (> expire_sec 0.1 s): each is dropped, the driver holds;
    the node's check of joint_torque_desired counts every status, and its line of each second says so.
    From 0.02 rad off q_c the node commands tens of N m: the driver's damping is none of them."""
    lcm = DrakeLcm("memq://")
    StaleRelay(lcm, -1000 * stale_ms)
    node = make_node(panda_mp, lcm, command_channel="NODE_COMMAND")
    station = simulated_panda_station(lcm, panda_mp.robot, q0=PANDA_Q_READY + 0.02)
    run = run_with_station(node, station, 0.5)
    n_status = len(run.status_utimes)
    assert n_status == 501 and len(run.commands) >= n_status - 2
    link = run.link_status
    # the first status comes before any command, and the relay may pass the last on after the run
    checked = link["applied_count"] + link["unapplied_count"]
    assert n_status - 3 <= checked <= n_status - 1
    # the status after the first command shows the hold before it (the tick of delay): the rest count
    unapplied = link["unapplied_count"] - 1.0
    line = status_line(0.5, link, run.status, node.torque(), (1000.0, 1000.0), unapplied)
    if stale_ms:
        assert run.driver["applied"] == 0 and run.driver["expired"] >= n_status - 3
        assert all(any("more than 0.1 s" in p for p in ps) for ps in run.problems)
        assert link["applied_count"] == 0.0 and unapplied >= n_status - 4
        assert link["commanding"] == 1.0  # the node cannot tell expiry from its side but by tau_J_d
        assert "statuses show NO command of ours applied" in line
    else:  # the same relay with fresh stamps: each applied, each recognised
        assert run.driver["expired"] == 0 and run.driver["applied"] >= n_status - 3
        assert link["unapplied_count"] == 1.0
        assert "NO command" not in line


# ---------------------------------------------------------------------- the sampled loop in the station

STIFF_HAND = [1 / 2000] * 3 + [1 / 200] * 3  # DESIGN section 7: 2000 N/m, 200 N m/rad


@pytest.fixture(scope="module")
def stiff_mp(panda):
    hand = mpc.CompliancePoint("hand", "panda_hand", axes="spatial", compliance=STIFF_HAND)
    return mpc.MultiPointCompliance(panda, [hand], null_compliance=0.1)


def _envelope_growth(stiff_mp, damping, low_pass_freq, duration=2.0):
    """``(radius, early, late, warnings)``: the largest joint offset from q_c over [0.5, 1) s and [1.5, 2) s
    of a closed-loop run from a 1 mrad offset (no energy tank: the linear loop)."""
    lcm = DrakeLcm("memq://")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        diagram = lcm_controller_diagram(
            stiff_mp, PANDA_Q_READY, lcm, low_pass_freq=low_pass_freq, controller=ControllerConfig(damping=damping)
        )
    node = PandaLcmNode(diagram, lcm)
    offset = 1e-3 * np.random.default_rng(0).standard_normal(7)
    station = simulated_panda_station(lcm, stiff_mp.robot, q0=PANDA_Q_READY + offset, low_pass_freq=low_pass_freq)
    run = run_with_station(node, station, duration)
    e = np.abs(run.q - PANDA_Q_READY).max(axis=1)
    early = e[(run.t >= 0.5) & (run.t < 1.0)].max()
    late = e[(run.t >= 1.5) & (run.t < 2.0)].max()
    loops = [w for w in caught if issubclass(w.category, SampledLoopWarning)]
    return node.controller.law.sampled_radius, early, late, loops


def test_the_sampled_loop_check_with_the_filter_and_delay_predicts_the_station(stiff_mp):
    """At the ready pose, B_j = 5 I, the 30 Hz filter and one tick of delay: radius 1.0004 (unstable),
    warned at build, and the station's offset grows; B_j = 4 I (0.9979) and the filter off (0.9979)
    settle. Over the 1000 ticks between the windows a radius of 1.0004 is a growth of e^0.39 = 1.5,
    0.9979 a decay to e^-2.1 = 0.12 (the first 0.5 s lets the faster modes die out); the station's
    integrator is not the check's exact hold, so only the side of 1 is asserted, with a margin."""
    radius, early, late, loops = _envelope_growth(stiff_mp, 5.0, 30.0)
    assert radius == pytest.approx(1.0004, abs=5e-5)
    assert len(loops) == 1 and "spectral radius 1.0003" in str(loops[0].message)
    assert "30 Hz low-pass filter and 1 tick of delay" in str(loops[0].message)
    assert late > 1.2 * early, (early, late)  # it grows
    for damping, low_pass_freq in ((4.0, 30.0), (5.0, 1000.0)):
        radius, early, late, loops = _envelope_growth(stiff_mp, damping, low_pass_freq)
        assert radius == pytest.approx(0.9979, abs=5e-5)
        assert loops == []
        assert late < 0.5 * early, (damping, low_pass_freq, early, late)  # it settles

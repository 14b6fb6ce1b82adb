"""multipoint_ctrl.notices: one line on the module's logger, once per cause; errors inside raising()."""

from __future__ import annotations

import logging

import pytest

import multipoint_ctrl as mpc
from multipoint_ctrl import notices
from multipoint_ctrl.errors import JointDampingNotice, Notice, PointRowsNotice

LOGGER = "multipoint_ctrl.tests"


@pytest.fixture(autouse=True)
def fresh():
    notices.forget()
    yield
    notices.forget()


def test_logged_once_per_cause_in_one_line(caplog):
    with caplog.at_level(logging.WARNING, logger=LOGGER):
        assert notices.notify(LOGGER, JointDampingNotice, ("arm", 1), "first\n   line")
        assert not notices.notify(LOGGER, JointDampingNotice, ("arm", 1), "first line again")
        assert notices.notify(LOGGER, JointDampingNotice, ("arm", 2), "another cause")
        assert notices.notify(LOGGER, PointRowsNotice, ("arm", 1), "another kind")
    records = [r for r in caplog.records if r.name == LOGGER]
    assert [r.getMessage() for r in records] == ["first line", "another cause", "another kind"]
    assert [r.notice for r in records] == ["JointDampingNotice", "JointDampingNotice", "PointRowsNotice"]
    assert all(r.levelno == logging.WARNING for r in records)


def test_raising_makes_every_notice_an_error(caplog):
    with notices.raising():
        for _ in range(2):  # every time, not once
            with pytest.raises(JointDampingNotice, match="^damping left out$") as info:
                notices.notify(LOGGER, JointDampingNotice, "k", "damping left out")
            assert isinstance(info.value, Notice) and isinstance(info.value, mpc.MultipointCtrlError)
    with caplog.at_level(logging.WARNING, logger=LOGGER):
        assert notices.notify(LOGGER, JointDampingNotice, "k", "damping left out")  # logged again outside
    notices.set_raising(True)
    try:
        with pytest.raises(JointDampingNotice):
            notices.notify(LOGGER, JointDampingNotice, "k", "x")
    finally:
        notices.set_raising(False)
    assert not notices.notify(LOGGER, JointDampingNotice, "k", "x")


def test_silenced_by_the_loggers_level(caplog):
    logger = logging.getLogger(LOGGER)
    logger.setLevel(logging.ERROR)
    try:
        with caplog.at_level(logging.WARNING):
            logger.setLevel(logging.ERROR)
            notices.notify(LOGGER, JointDampingNotice, "quiet", "not shown")
        assert not [r for r in caplog.records if r.name == LOGGER]
    finally:
        logger.setLevel(logging.NOTSET)

"""drake/disturbance.py: a callable profile is checked at every evaluation, not only at t = 0."""

from __future__ import annotations

import math

import numpy as np
import pytest

import multipoint_ctrl as mpc
from multipoint_ctrl.drake import Disturbance, simulate


def late_nan(t: float) -> float:
    return 1.0 if t < 0.05 else math.nan


@pytest.mark.parametrize(
    "profile, match",
    [
        (late_nan, r"^profile: expected a finite scale, got nan at t = 0\.0[5-9]"),
        (lambda t: 1.0 if t < 0.05 else "1", r"^profile\(t = 0\.0[5-9].* s\): expected a finite scale \(a number\)"),
        (lambda t: 1.0 if t < 0.05 else 1 / 0, r"^profile: expected a callable .* at t = 0\.0[5-9].*ZeroDivisionError"),
    ],
)
def test_profile_that_turns_bad_later_names_the_time(paper_mp, paper_q, profile, match):
    d = Disturbance("tip", force=[1.0, 0.0, 0.0], profile=profile)
    assert d.scale(0.0) == 1.0
    with pytest.raises(mpc.InputError, match=match):
        simulate(paper_mp, paper_q, 0.1, disturbance=d)


def test_profile_numbers_of_any_real_type(paper_mp):
    for value in (1, np.float32(0.5), np.array(0.25), np.int64(2)):
        assert Disturbance("tip", profile=lambda t, v=value: v).scale(0.3) == float(value)
    with pytest.raises(mpc.InputError, match=r"^profile\(t = 0\.0 s\): expected a finite scale"):
        Disturbance("tip", profile=lambda t: True)

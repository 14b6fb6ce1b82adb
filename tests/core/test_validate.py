"""core/validate.py: the argument checks, on the inputs fuzzing found."""

from __future__ import annotations

import numpy as np
import pytest

import multipoint_ctrl as mpc
from multipoint_ctrl.core import validate as V


@pytest.mark.parametrize("value", ["0.1", True, np.bool_(False), 0.1 + 0j, None, [0.1], b"1"])
def test_real_scalar_refuses_non_numbers(value):
    with pytest.raises(mpc.InputError, match="^x: expected a real number, got"):
        V.real_scalar(value, "x")


@pytest.mark.parametrize("value", [3, 0.5, np.float32(0.25), np.int16(-2), np.array(1.5)])
def test_real_scalar_takes_ints_and_floats(value):
    assert V.real_scalar(value, "x") == float(value)


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_finite_scalar(value):
    with pytest.raises(mpc.InputError, match="^x: expected a finite number"):
        V.finite_scalar(value, "x")


@pytest.mark.parametrize("value", [1.0, 1, 2.5, 0.0, -1e-3])
def test_rank_tolerance_in_open_unit_interval(value):
    with pytest.raises(mpc.InputError, match="^rank_tol: expected a"):
        V.rank_tolerance(value)
    assert V.rank_tolerance(0.999) == 0.999


@pytest.mark.parametrize(
    "value, what",
    [
        (np.ones(3, dtype=complex), "complex numbers"),
        (np.array(["1", "2"]), "strings"),
        (np.array([True, False]), "booleans"),
        ([1, "a"], "strings"),
        ([1, None], "objects"),
    ],
)
def test_as_float_array_refuses_non_real_dtypes(value, what):
    with pytest.raises(
        mpc.InputError, match=f"^a: expected an array of numbers \\(int or float\\), got an array of {what}"
    ):
        V.as_float_array(value, "a")


def test_as_float_array_converts_real_dtypes():
    for value in ([1, 2], np.arange(3, dtype=np.int8), np.ones(2, dtype=np.float32), np.uint8(3)):
        out = V.as_float_array(value, "a")
        assert out.dtype == np.float64
        np.testing.assert_array_equal(out, np.asarray(value, dtype=float))


@pytest.mark.parametrize("scale", [1e-12, 1e-10, 1.0, 1e8])
def test_symmetry_relative_to_scale(scale):
    bad = scale * np.array([[1.0, 0.3], [0.0, 1.0]])
    with pytest.raises(mpc.NotSymmetricError, match="^A"):
        V.check_symmetric(bad, "A")
    ok = scale * np.array([[1.0, 0.3], [0.3 * (1 + 1e-12), 1.0]])
    V.check_symmetric(ok, "A")
    V.check_symmetric(np.zeros((2, 2)), "A")


@pytest.mark.parametrize("name", ["null_compliance", "Z"])
def test_small_non_symmetric_null_term_refused(name):
    """The solver's null_compliance and Z: judged at their own scale too."""
    M = 1e-10 * np.array([[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    with pytest.raises(mpc.NotSymmetricError, match=f"^{name}"):
        mpc.solve_joint_compliance(np.eye(2, 3), np.eye(2), **{name: M})


def test_tiny_indefinite_compliance_refused():
    """The fuzzed case: a 1e-10, non-symmetric 2 x 2 compliance used to give K_joint = diag(1e10), K C - I = 5."""
    C = 1e-10 * np.array([[1.0, -2.0], [2.0, 1.0]])
    with pytest.raises(mpc.NotSymmetricError, match="^C_des"):
        mpc.solve_joint_compliance(np.eye(2), C)


@pytest.mark.parametrize("value", ["0.1", True, 0.1 + 0.0j])
def test_null_compliance_and_rank_tol_numbers_only(value):
    with pytest.raises(mpc.InputError, match="^null_compliance: expected a positive number"):
        mpc.solve_joint_compliance(np.eye(2, 3), np.eye(2), null_compliance=value)
    with pytest.raises(mpc.InputError, match="^rank_tol: expected a positive number"):
        mpc.solve_joint_compliance(np.eye(2, 3), np.eye(2), rank_tol=value)


def test_rank_tol_of_one_or_more_refused():
    """rank_tol >= 1 gave rank 0: every point silently ignored."""
    for tol in (1.0, 5.0):
        with pytest.raises(mpc.InputError, match=r"^rank_tol: expected a relative tolerance in \(0, 1\)"):
            mpc.solve_joint_compliance(np.eye(2, 3), np.eye(2), rank_tol=tol)

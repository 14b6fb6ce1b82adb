"""The exception tree (errors.py): every error is a MultipointCtrlError and a ValueError or KeyError,
its message names the argument, what was expected and what came, and it carries that data."""

from __future__ import annotations

import pickle
import warnings

import pytest

import multipoint_ctrl as mpc
from multipoint_ctrl import errors
from multipoint_ctrl.errors import (
    DuplicateNameError,
    FrameNotFound,
    InputError,
    MultipointCtrlError,
    NotFiniteError,
    NotPositiveDefiniteError,
    NotSymmetricError,
    SampledLoopWarning,
    ShapeError,
    SingularWeightError,
    UnknownRobotError,
)


@pytest.mark.parametrize(
    "cls, builtin",
    [
        (InputError, ValueError),
        (ShapeError, ValueError),
        (NotFiniteError, ValueError),
        (NotSymmetricError, ValueError),
        (NotPositiveDefiniteError, ValueError),
        (SingularWeightError, ValueError),
        (DuplicateNameError, ValueError),
        (FrameNotFound, KeyError),
        (UnknownRobotError, KeyError),
    ],
)
def test_every_error_is_ours_and_a_builtin(cls, builtin):
    assert issubclass(cls, MultipointCtrlError) and issubclass(cls, builtin)


def test_value_errors_are_input_errors_and_key_errors_are_not():
    for cls in (ShapeError, NotFiniteError, NotSymmetricError, NotPositiveDefiniteError, SingularWeightError):
        assert issubclass(cls, InputError)
    for cls in (FrameNotFound, UnknownRobotError):
        assert not issubclass(cls, ValueError)


def test_the_top_level_exports_every_error():
    names = [
        n
        for n in errors.__all__
        if isinstance(getattr(errors, n), type)
        and issubclass(getattr(errors, n), MultipointCtrlError)
        and not issubclass(getattr(errors, n), errors.Notice)
    ]
    assert {"MultipointCtrlError", "InputError", "ShapeError", "FrameNotFound", "JointLimitError"} <= set(names)
    for name in names:
        assert name in mpc.__all__, name
        assert getattr(mpc, name) is getattr(errors, name), name


def test_an_unknown_option_is_an_input_error_and_a_type_error():
    from multipoint_ctrl.errors import UnknownOptionError

    err = UnknownOptionError("simulate: ... 'dampng'; did you mean 'damping'?", "simulate", "dampng", "damping")
    assert isinstance(err, InputError) and isinstance(err, ValueError) and isinstance(err, TypeError)
    assert (err.where, err.name, err.closest) == ("simulate", "dampng", "damping")
    assert str(err) == "simulate: ... 'dampng'; did you mean 'damping'?"
    back = pickle.loads(pickle.dumps(err))  # (through a process pool)
    assert type(back) is UnknownOptionError and (str(back), back.closest) == (str(err), "damping")


def test_sampled_loop_warning_is_a_warning_not_an_error():
    assert issubclass(SampledLoopWarning, UserWarning) and not issubclass(SampledLoopWarning, MultipointCtrlError)
    with pytest.warns(SampledLoopWarning, match="diverges"):
        warnings.warn("loop diverges", SampledLoopWarning, stacklevel=1)


def test_shape_error_message_and_fields():
    err = ShapeError("J", "(6, None)", [3, 4])
    assert str(err) == "J: expected shape (6, None), got (3, 4)"
    assert (err.name, err.expected, err.got) == ("J", "(6, None)", (3, 4))
    assert isinstance(err.got, tuple)  # a list that came is kept as a tuple


def test_not_finite_error_message_and_fields():
    err = NotFiniteError("q", 2)
    assert str(err) == "q: expected finite values, got 2 NaN or infinite entries"
    assert (err.name, err.count) == ("q", 2)


def test_not_symmetric_error_message_and_fields():
    err = NotSymmetricError("C_des", 1.23456e-3)
    assert str(err) == "C_des: expected a symmetric matrix, got max |A - A^T| = 0.00123"
    assert (err.name, err.asymmetry) == ("C_des", 1.23456e-3)


def test_not_positive_definite_error_message_and_fields():
    err = NotPositiveDefiniteError("N", "a positive definite matrix", -0.5)
    assert str(err) == "N: expected a positive definite matrix, got smallest eigenvalue -0.5"
    assert (err.name, err.min_eigenvalue) == ("N", -0.5)


def test_singular_weight_error_message():
    err = SingularWeightError("W", "zero diagonal entries at rows [2]")
    assert str(err) == "W: expected a nonsingular weighting matrix, got zero diagonal entries at rows [2]"
    assert err.name == "W"


def test_frame_not_found_lists_frames_and_is_not_quoted():
    err = FrameNotFound("lnk3", ("link1", "link2"), argument="points['v1'].frame")
    text = "points['v1'].frame: expected one of the model's frames, got 'lnk3'; frames: link1, link2"
    assert str(err) == text  # KeyError's str would quote the message: overridden
    assert err.message == text and err.name == "lnk3" and err.frames == ["link1", "link2"]
    assert str(FrameNotFound("x", iter(["a"]))).startswith("frame: expected")  # default argument, any iterable
    with pytest.raises(KeyError):
        raise err


def test_unknown_robot_error_lists_names_and_is_not_quoted():
    err = UnknownRobotError("pandas", ["panda", "planar_6link"])
    assert str(err) == "name: expected one of panda, planar_6link, got 'pandas'"
    assert err.name == "pandas" and err.known == ["panda", "planar_6link"]


def test_plain_errors_keep_their_message():
    assert str(InputError("x: expected 1, got 2")) == "x: expected 1, got 2"
    assert str(DuplicateNameError("points: expected distinct point names, got duplicates ['a']")).startswith("points:")


@pytest.mark.parametrize(
    "err",
    [
        InputError("x: expected 1, got 2"),
        DuplicateNameError("points: duplicates"),
    ],
)
def test_errors_without_extra_arguments_pickle(err):
    """A plain error crosses a process boundary (multiprocessing, a Dask worker) with its message."""
    back = pickle.loads(pickle.dumps(err))
    assert type(back) is type(err) and str(back) == str(err)


@pytest.mark.parametrize(
    "err",
    [
        ShapeError("J", "(6, None)", (3, 4)),
        NotFiniteError("q", 2),
        NotSymmetricError("C_des", 1e-3),
        NotPositiveDefiniteError("N", "a positive definite matrix", -0.5),
        SingularWeightError("W", "condition number inf"),
        FrameNotFound("lnk3", ["link1"]),
        UnknownRobotError("pandas", ["panda"]),
        FrameNotFound("tool0", ["tool0"], "frame", expected="a frame of type 'op_frame' named 'tool0'"),
        errors.JointLimitError("q_c", [("joint2", "upper", 2.0, 2.5)]),
        errors.TaskFrameError("points['e'].task_frame: raised ZeroDivisionError at q = [0.0]"),
    ],
    ids=lambda e: type(e).__name__,
)
def test_errors_with_structured_arguments_pickle(err):
    """Across a process pool (or a Dask worker) the error arrives as itself, fields and all."""
    back = pickle.loads(pickle.dumps(err))
    assert type(back) is type(err) and str(back) == str(err)
    assert vars(back) == vars(err)

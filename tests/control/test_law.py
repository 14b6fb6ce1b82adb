"""The impedance terms and the damping design (control/law.py): eq. (19) by hand, modal damping."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from multipoint_ctrl.control.law import ModalDamping, impedance_terms, impedance_torque, modal_damping


def test_impedance_torque_by_hand(rng):
    m = 5
    K, B = np.diag(rng.uniform(1, 5, m)), np.diag(rng.uniform(0.1, 1, m))
    q, v, q_d, v_d, g = (rng.standard_normal(m) for _ in range(5))
    np.testing.assert_allclose(impedance_torque(K, B, q, v, q_d), -K @ (q - q_d) - B @ v, rtol=1e-14)
    np.testing.assert_allclose(
        impedance_torque(K, B, q, v, q_d, g, v_d), -K @ (q - q_d) - B @ (v - v_d) + g, rtol=1e-14
    )
    np.testing.assert_allclose(impedance_torque(K, 0.7, q, v, q_d), -K @ (q - q_d) - 0.7 * v, rtol=1e-14)


def test_modal_damping_gives_every_mode_the_ratio(rng):
    m = 6
    A = rng.standard_normal((m, m))
    K, M = A @ A.T + m * np.eye(m), np.diag(rng.uniform(0.1, 2.0, m))
    B = modal_damping(K, M, 0.7)
    lam, Phi = scipy.linalg.eigh(K, M)
    np.testing.assert_allclose(Phi.T @ B @ Phi, np.diag(2 * 0.7 * np.sqrt(lam)), atol=1e-10)


def test_impedance_torque_names_a_wrong_size(rng):
    from multipoint_ctrl.errors import ShapeError

    K = np.eye(6)
    with pytest.raises(ShapeError, match=r"q: expected shape \(6,\), got \(5,\)"):
        impedance_torque(K, 1.0, np.zeros(5), np.zeros(6), np.zeros(6))
    with pytest.raises(ShapeError, match=r"gravity: expected shape \(6,\), got \(7,\)"):
        impedance_torque(K, 1.0, np.zeros(6), np.zeros(6), np.zeros(6), np.zeros(7))


def test_modal_damping_refuses_bad_matrices():
    from multipoint_ctrl.errors import NotFiniteError, NotPositiveDefiniteError

    K, M = np.eye(3), np.eye(3)
    with pytest.raises(NotFiniteError, match="K: expected finite"):
        modal_damping(np.full((3, 3), np.nan), M, 0.5)
    with pytest.raises(NotPositiveDefiniteError, match="M: expected a symmetric positive definite"):
        modal_damping(K, -np.eye(3), 0.5)
    with pytest.raises(ValueError, match="zeta"):
        modal_damping(K, M, 0.0)


def test_impedance_terms_are_the_parts_of_the_torque(rng):
    m = 4
    K, B = np.diag(rng.uniform(1, 5, m)), np.diag(rng.uniform(0.1, 1, m))
    q, v, q_d, v_d = (rng.standard_normal(m) for _ in range(4))
    d, spring, dv, damping = impedance_terms(K, B, q, v, q_d, v_d)
    np.testing.assert_allclose(spring - damping, impedance_torque(K, B, q, v, q_d, None, v_d), rtol=1e-14)
    np.testing.assert_allclose(d, q_d - q, rtol=1e-15)
    np.testing.assert_allclose(dv, v - v_d, rtol=1e-15)


def test_the_fixed_ratio_design_equals_modal_damping(rng):
    A = rng.standard_normal((5, 5))
    K, M = A @ A.T + np.eye(5), np.diag(rng.uniform(0.2, 2.0, 5))
    np.testing.assert_allclose(ModalDamping(0.6)(K, M), modal_damping(K, M, 0.6), rtol=1e-13, atol=1e-13)
    with pytest.raises(ValueError, match="zeta"):
        ModalDamping(-1.0)

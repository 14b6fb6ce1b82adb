"""Kinematics of compliance points on an arm: Pinocchio models, Jacobians, obstacles (Coal)."""

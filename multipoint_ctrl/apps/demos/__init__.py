"""Demos beyond the paper: obstacle-driven virtual end-points on the planar arm and on the Franka Panda."""

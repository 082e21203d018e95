"""ROS-free analysis of a scenario's closed loop: Lyapunov function and coupling power along a run,
the linearised sampled loop (frozen-time spectral radii, eigenvalues), delay margins checked against
nonlinear runs, perturbation-direction sensitivity and coupling-gain tuning.

Everything here is built from the core functions (:mod:`mixed_coord.core.laws`,
:mod:`mixed_coord.core.geometry`, the coupling registry) and the in-process engines; nothing here
imports rclpy, matplotlib or the command line.
"""

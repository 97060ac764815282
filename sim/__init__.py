"""Simulation of bimanual regrasps: a kinematic conformance model and experiments.

The kinematic model (:func:`simulate_grasps`) produces the observations a real execution would,
with the truth beside them: the ground-truth generator for the estimator's tests and sweeps.
"""

from sim.kinematic import KinematicConfig, KinematicTrial, free_part, simulate_grasps

__all__ = ["KinematicConfig", "KinematicTrial", "free_part", "simulate_grasps"]

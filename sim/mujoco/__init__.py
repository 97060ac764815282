"""The MuJoCo two-arm cell: scene, controllers, admittance, episodes, error sources, calibration.

The public names are exported by :mod:`sim` (``sim.run_episode``, ``sim.EpisodeConfig``,
``sim.ErrorModel``, ...), loaded on first use there. This package imports nothing on its own, so
that its pure modules (:mod:`sim.mujoco.error_model`, :mod:`sim.mujoco.episode_types`,
:mod:`sim.mujoco.admittance`, :mod:`sim.mujoco.convex`) can be used without loading MuJoCo.
"""

__all__: list[str] = []

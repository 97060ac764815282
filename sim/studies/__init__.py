"""Studies built on the simulation: Monte Carlo comparisons, sweeps, the paper's Table I, figures.

Each study has one entry point, a ``regrasp`` subcommand (:mod:`sim.cli`); its public functions
are exported by :mod:`sim`. This package imports nothing on its own, so that a study that needs
no MuJoCo (the kinematic Monte Carlo) does not load it.
"""

__all__: list[str] = []

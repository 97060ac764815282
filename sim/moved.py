"""The module paths ``sim/`` had before 0.2.0, as deprecated aliases of their new homes.

Version 0.2.0 split ``sim/`` by concern (:mod:`sim.mujoco`, :mod:`sim.studies`). Code that
still imports ``sim.episode``, ``sim.mujoco_scene``, ``sim.monte_carlo``, ... gets the new
module itself, with a :class:`DeprecationWarning` that names it, for one release. One import
hook serves every old path, so the package's tree shows only the new layout.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import warnings
from types import ModuleType

__all__ = ["MOVED", "install"]

#: Old module name to its new home.
MOVED: dict[str, str] = {
    **{f"sim.{m}": f"sim.mujoco.{m}" for m in (
        "admittance", "arm_base_log", "calibration_loop", "controller", "convex", "episode",
        "episode_setup", "episode_types", "error_model", "handover_estimates", "render")},
    "sim.mujoco_scene": "sim.mujoco.scene",
    **{f"sim.{m}": f"sim.studies.{m}" for m in (
        "closed_form_study", "error_study", "experiments", "figures", "monte_carlo",
        "outlier_study", "report", "robustness", "sweeps", "table1")},
}


class _Alias(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Finds an old name and loads it as the new module (the same object, not a copy)."""

    def find_spec(self, fullname: str, path: object, target: object = None
                  ) -> importlib.machinery.ModuleSpec | None:
        if fullname not in MOVED:
            return None
        return importlib.machinery.ModuleSpec(fullname, self)

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        new = MOVED[spec.name]
        warnings.warn(f"{spec.name} moved to {new} in 0.2.0; import it from there (or its "
                      f"names from sim); the old path goes in the next release",
                      DeprecationWarning, stacklevel=2)
        return importlib.import_module(new)

    def exec_module(self, module: ModuleType) -> None:
        # The module is the new one, already executed; importing it under the old name as
        # well makes sys.modules hold it twice, which is what an alias is.
        pass


def install() -> None:
    """Register the alias hook once (``import sim`` does)."""
    if not any(isinstance(f, _Alias) for f in sys.meta_path):
        sys.meta_path.append(_Alias())

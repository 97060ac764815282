"""Estimation back ends by name, imported on first use, and the one way to finish an estimate.

A back end is a function ``f(observations, **options) -> PoseEstimate`` registered under a
name with the keyword options it takes (:func:`register_backend`). The registry holds the
*path* of the function (``"estimator.gtsam_backend:estimate_gtsam"``), so ``import estimator``
imports neither GTSAM nor CasADi: a back end's module is imported the first time it is used.
:func:`estimator.estimate` checks the options against the declared ones before anything is
imported or computed.

An optimising back end validates its inputs with :func:`estimator.problem.prepare`, solves, and
hands the pose to :func:`finish_estimate`, which computes what every optimised estimate reports
the same way for every back end: the whitened residuals, the covariance (unless the back end
has its own, e.g. GTSAM's marginal), the phase timings and the diagnostics (on first access).
docs/backends.md adds a back end in one file.
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from estimator import kernels
from estimator.conditioning import scaled_covariance
from estimator.errors import InvalidOptionError, UnknownMethodError
from estimator.types import PoseEstimate

__all__ = [
    "METHODS",
    "Backend",
    "backend",
    "finish_estimate",
    "register_backend",
    "registered_backends",
    "unregister_backend",
]

#: What a back end takes: :class:`estimator.GraspObservation` (reference-frame grasps) or
#: :class:`estimator.MeasuredGrasp` (raw per-arm readings).
InputKind = Literal["observations", "measured"]


@dataclass(frozen=True)
class Backend:
    """A registered estimation method.

    Attributes:
        name: The ``method=`` name.
        target: The function, or its import path ``"package.module:function"`` (imported on
            first use).
        options: The keyword options it takes (the only ones :func:`estimator.estimate`
            passes on).
        input: ``"observations"`` (listed in :data:`METHODS`) or ``"measured"``.
        summary: One line for help texts.
    """

    name: str
    target: str | Callable[..., PoseEstimate]
    options: tuple[str, ...]
    input: InputKind = "observations"
    summary: str = ""

    def load(self) -> Callable[..., PoseEstimate]:
        """The back end's function, importing its module on first use."""
        if callable(self.target):
            return self.target
        module, _, attr = self.target.partition(":")
        return getattr(importlib.import_module(module), attr)

    def check_options(self, options: Mapping[str, Any]) -> None:
        """Raise :class:`InvalidOptionError` for an option the back end does not declare."""
        unknown = sorted(set(options) - set(self.options))
        if unknown:
            raise InvalidOptionError(
                f"method {self.name!r} takes no option {', '.join(map(repr, unknown))}; its "
                f"options: {', '.join(self.options) or 'none'}"
            )


_REGISTRY: dict[str, Backend] = {}


def register_backend(
    name: str,
    target: str | Callable[..., PoseEstimate],
    *,
    options: tuple[str, ...] | list[str],
    input: InputKind = "observations",
    summary: str = "",
    replace: bool = False,
) -> Backend:
    """Register an estimation method under ``name``.

    Args:
        name: The ``method=`` name.
        target: ``f(observations, **options) -> PoseEstimate`` or its import path
            ``"package.module:function"``.
        options: The keyword options ``f`` takes.
        input: ``"observations"`` or ``"measured"`` (see :class:`Backend`).
        summary: One line for help texts.
        replace: Allow replacing a registered name.

    Returns:
        The :class:`Backend`.

    Raises:
        InvalidOptionError: If ``name`` is taken (and ``replace`` is false), or ``target`` is
            neither callable nor a ``"module:function"`` path.
    """
    if not isinstance(name, str) or not name:
        raise InvalidOptionError(f"a back end needs a non-empty string name, got {name!r}")
    if name in _REGISTRY and not replace:
        raise InvalidOptionError(
            f"a back end named {name!r} is already registered ({_REGISTRY[name].target!r}); "
            "pass replace=True to replace it"
        )
    if not callable(target) and not (isinstance(target, str) and ":" in target):
        raise InvalidOptionError(
            f"target must be a function or a 'package.module:function' path, got {target!r}"
        )
    if input not in ("observations", "measured"):
        raise InvalidOptionError(f"input must be 'observations' or 'measured', got {input!r}")
    entry = Backend(name, target, tuple(options), input, summary)
    _REGISTRY[name] = entry
    return entry


def unregister_backend(name: str) -> None:
    """Remove a registered back end.

    Raises:
        UnknownMethodError: If ``name`` is not registered.
    """
    backend(name)
    del _REGISTRY[name]


def backend(name: str) -> Backend:
    """The registered back end ``name``.

    Raises:
        UnknownMethodError: If ``name`` is not registered, listing the known names.
    """
    try:
        return _REGISTRY[name]
    except (KeyError, TypeError):
        raise UnknownMethodError(
            f"unknown method {name!r}; known methods: {', '.join(sorted(_REGISTRY))}"
        ) from None


def registered_backends() -> tuple[Backend, ...]:
    """Every registered back end, in registration order."""
    return tuple(_REGISTRY.values())


class _Methods(Mapping[str, Callable[..., PoseEstimate]]):
    """The ``observations`` back ends as ``name -> function``, each imported on first lookup."""

    def __getitem__(self, name: str) -> Callable[..., PoseEstimate]:
        entry = _REGISTRY.get(name)
        if entry is None or entry.input != "observations":
            raise KeyError(name)
        return entry.load()

    def __iter__(self) -> Iterator[str]:
        return iter([n for n, b in _REGISTRY.items() if b.input == "observations"])

    def __len__(self) -> int:
        return sum(b.input == "observations" for b in _REGISTRY.values())

    def __repr__(self) -> str:
        return f"METHODS({list(self)})"


#: Estimators by name (``GraspObservation`` input), a live read-only view of the registry:
#: ``METHODS["gtsam"]`` imports GTSAM then, not before.
METHODS: Mapping[str, Callable[..., PoseEstimate]] = _Methods()

register_backend(
    "paper", "estimator.closed_form:estimate_paper", options=("eq17", "min_angle_deg"),
    summary="the paper's closed form, eqs. 3-17 (three grasps)",
)
register_backend(
    "exact", "estimator.closed_form:estimate_exact", options=("min_angle_deg",),
    summary="exact closed form: Kabsch on the jaw axes, then the offsets",
)
register_backend(
    "gtsam", "estimator.gtsam_backend:estimate_gtsam",
    options=("initial", "prior", "robust", "robust_threshold", "confidence", "max_iterations",
             "rank_tol", "min_angle_deg", "grasp_factors"),
    summary="maximum likelihood on a GTSAM factor graph (prior, robust kernels)",
)
register_backend(
    "casadi", "estimator.casadi_backend:estimate_casadi",
    options=("initial", "prior", "confidence", "max_iterations", "step_tol", "rank_tol",
             "min_angle_deg"),
    summary="maximum likelihood by Gauss-Newton compiled in CasADi",
)
register_backend(
    "handover_graph", "estimator.handover_graph:estimate_handover",
    options=("T_world_base", "reading_sigma_translation", "reading_sigma_rotation", "initial",
             "max_iterations", "rank_tol"),
    input="measured",
    summary="maximum likelihood from the raw per-arm readings of a carried object",
)


def finish_estimate(
    problem: Any,
    T_ref_object: np.ndarray,
    *,
    method: str,
    iterations: int,
    times: tuple[float, float, float],
    confidence: float,
    rank_tol: float,
    covariance: np.ndarray | Callable[[], np.ndarray] | None = None,
    linearisation: tuple[np.ndarray, np.ndarray] | None = None,
    residuals: np.ndarray | None = None,
    final_cost: float | None = None,
    extras: Mapping[str, Any] | None = None,
) -> PoseEstimate:
    """The :class:`PoseEstimate` of an optimised back end at its solution ``T_ref_object``.

    Args:
        problem: The back end's :class:`estimator.problem.PreparedProblem`.
        T_ref_object: ``(4, 4)`` the solution, reference frame, m.
        method: The back end's name.
        iterations: Its iterations.
        times: ``perf_counter()`` readings at the call's start, after :func:`prepare` and at
            the end of the solve: they give the ``"start"`` and ``"solve"`` timings.
        confidence: Confidence of the slip tests of the diagnostics.
        rank_tol: Relative singular value below which a direction is unobservable.
        covariance: ``(6, 6)`` body ``[omega, v]`` covariance if the back end has its own (or a
            function computing it, timed as the ``"covariance"`` phase); else ``inv(J^T J)`` of
            the stacked whitened Jacobian (and the prior's) at the solution.
        linearisation: ``(r (3N [+6],), J (3N [+6], 6))`` at the solution if the back end has
            them; else computed here (all grasps at once), unless ``covariance`` and
            ``residuals`` are both given.
        residuals: ``(N, 3)`` whitened grasp residuals at the solution, if the back end has
            them (and ``final_cost`` then defaults to half their squared sum).
        final_cost: The solver's objective (default half the squared whitened residual).
        extras: Method-specific entries of ``info``.

    Returns:
        The estimate; ``diagnostics`` are computed on first access, with
        :func:`estimator.diagnose`'s numbers.
    """
    t_start, t_prepared, t_solved = times
    obs, prior = problem.observations, problem.prior
    n = len(obs)
    r_all = None
    if linearisation is None and not (residuals is not None and covariance is not None):
        r, J = kernels.pinned_residuals(
            np.asarray(T_ref_object, dtype=float),
            np.array([o.T_grasp_object for o in obs]),
            np.array([o.T_ref_grasp for o in obs]),
            np.array([o.sqrt_information for o in obs]),
            jacobian=True,
        )
        r_all, J_all = r.reshape(-1), J.reshape(-1, 6)
        if prior is not None:
            rp, Jp = prior.residual(T_ref_object)
            r_all, J_all = np.concatenate([r_all, rp]), np.vstack([J_all, Jp])
    elif linearisation is not None:
        r_all, J_all = linearisation
    if covariance is None:
        stack = getattr(obs, "stack", None)
        covariance = scaled_covariance(J_all, normal_equations=prior is None and stack is not None
                                       and stack.plan.well_conditioned)
    elif callable(covariance):
        covariance = covariance()
    t_done = time.perf_counter()
    if residuals is None:
        residuals = r_all[: 3 * n].reshape(n, 3)
    if final_cost is not None:
        cost = float(final_cost)
    elif r_all is not None:
        cost = 0.5 * float(r_all @ r_all)
    else:
        cost = 0.5 * float(np.sum(residuals**2))
    solve_time = t_done - t_prepared

    def diagnose() -> Any:
        # Imported here: diagnostics imports the problem module, and an import statement on
        # every estimate costs microseconds that only a diagnostics reader needs to pay.
        from estimator.diagnostics import diagnose_linearised

        return diagnose_linearised(
            T_ref_object, obs, prior, confidence, rank_tol, problem.observability, None,
            iterations=iterations, final_cost=cost, solve_time=solve_time,
            rejected=tuple((extras or {}).get("rejected", ())))[0]

    return PoseEstimate.adopt(
        T_ref_object, method, residuals, covariance=covariance,
        info=dict(extras) if extras else {}, iterations=iterations,
        timings={"start": t_prepared - t_start, "solve": t_solved - t_prepared,
                 "covariance": t_done - t_solved},
        diagnose=diagnose,
    )

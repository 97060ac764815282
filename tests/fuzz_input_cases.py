"""Fuzz cases for the planning and simulation entry points and the CLI (issue 11).

Same oracle as ``tests/fuzz_estimator_cases.py``: every case is ``"correct"`` (a result that
matches what is known to be true), ``"named"`` (the package's named error, or for the CLI exit
code 2 with one line on standard error), ``"wrong"`` (a result where the input was known to be
bad, or a wrong result, with no error) or ``"crash"`` (any other exception, a traceback, or a
multi-line message). ``tests/test_fuzz_inputs.py`` asserts the first two only;
``benchmarks/fuzz_table.py`` counts them.

Entry points: :func:`planning.load_mesh` (known solids with known defects injected),
:func:`planning.plan_grasps` (meshes, grippers, generators and options of any value), the
configuration of :func:`sim.mujoco.episode.run_episode` (validation only: a case that would simulate
is checked through :class:`sim.mujoco.episode_types.EpisodeConfig` and never run) and every
``regrasp`` subcommand's arguments (:func:`sim.cli.check_argv`, and :func:`sim.cli.main` on the
argument lists that must be refused, so that no work starts).
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import itertools
import math
import numbers

import numpy as np
import trimesh
from hypothesis import strategies as st

import planning
from planning.errors import PlanningError
from sim.errors import SimError

#: Values of the wrong kind or out of range for any argument.
weird = st.one_of(
    st.none(), st.booleans(), st.integers(-(10**6), 10**6),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=4),
    st.lists(st.floats(-2, 2), max_size=3), st.dictionaries(st.text(max_size=2), st.integers(),
                                                           max_size=2),
    st.sampled_from([np.float32(0.5), np.int64(3), np.nan, np.bool_(True), np.eye(4), b"x",
                     1e308, -0.0, 5e-324, object()]),
)


# --- load_mesh -----------------------------------------------------------------------------

def _l_solid(t: float, a: float) -> trimesh.Trimesh:
    return planning.l_bar(thickness=t, long_arm=a, short_arm=a)


DEFECTS = ("none", "open", "duplicate", "flip_face", "invert", "overlap", "separate",
           "nested", "nan", "mm", "cm", "inch", "tiny", "shuffle")


@st.composite
def mesh_cases(draw):
    """A solid of known volume, maybe with one known defect, and a ``scale`` argument."""
    kind = draw(st.sampled_from(["box", "cylinder", "l"]))
    size = draw(st.lists(st.floats(0.01, 0.2), min_size=3, max_size=3))
    if kind == "box":
        mesh = trimesh.creation.box(size)
    elif kind == "cylinder":
        mesh = trimesh.creation.cylinder(radius=size[0] / 2, height=size[1], sections=16)
    else:
        mesh = _l_solid(size[0] / 4, size[0] / 4 + size[1])
    volume = float(mesh.volume)
    defect = draw(st.sampled_from(DEFECTS))
    v, f = mesh.vertices.copy(), mesh.faces.copy()
    if defect == "open":
        f = f[: -draw(st.integers(1, 3))]
    elif defect == "duplicate":
        f = np.vstack([f, f[: draw(st.integers(1, len(f)))]])
    elif defect == "flip_face":
        f[0] = f[0, ::-1]
    elif defect == "invert":
        f = f[:, ::-1]
    elif defect in ("overlap", "separate", "nested"):
        other = mesh.copy()
        if defect == "nested":
            other.apply_scale(0.3)
            other.apply_translation(mesh.centroid - other.centroid)
        else:
            shift = mesh.extents[0] * (0.3 if defect == "overlap" else 2.0)
            other.apply_translation([shift, 0.0, 0.0])
        both = trimesh.util.concatenate([mesh, other])
        v, f = both.vertices, both.faces
    elif defect == "nan":
        v[draw(st.integers(0, len(v) - 1))] = np.nan
    elif defect in ("mm", "cm", "inch"):
        v = v / {"mm": 1e-3, "cm": 1e-2, "inch": 0.0254}[defect]
    elif defect == "tiny":
        v = v * 1e-3
    elif defect == "shuffle":
        f = f[draw(st.permutations(range(len(f))))]
    scale = draw(st.one_of(st.none(), st.sampled_from([1.0, 0.5, 2.0, np.float64(1.0)]), weird))
    volume *= {"mm": 1e9, "cm": 1e6, "inch": 0.0254**-3, "tiny": 1e-9}.get(defect, 1.0)
    return {"mesh": trimesh.Trimesh(v, f, process=False), "volume": volume, "defect": defect,
            "bad": defect not in ("none", "shuffle", "mm", "cm", "inch", "tiny"),
            "scale": scale}


def _good_scale(scale: object) -> bool:
    if scale is None:
        return True
    real = isinstance(scale, numbers.Real) and not isinstance(scale, bool | np.bool_)
    return real and math.isfinite(scale) and scale > 0


def classify_mesh(case: dict) -> tuple[str, str]:
    """``load_mesh(mesh, scale=...)`` against the known volume and defect."""
    scale = case["scale"]
    try:
        out = planning.load_mesh(case["mesh"], scale=scale)
    except PlanningError as exc:
        return "named", type(exc).__name__
    except Exception as exc:
        return "crash", f"{case['defect']} scale={scale!r}: {type(exc).__name__}: {exc}"
    s = 1.0 if scale is None else float(scale)
    expected = case["volume"] * s**3
    extent = float(np.max(case["mesh"].extents)) * s
    if case["bad"] or not _good_scale(scale) or not 1e-3 <= extent <= 2.0:
        return "wrong", f"{case['defect']} scale={scale!r} accepted (volume {out.volume:.3g})"
    if not math.isclose(out.volume, expected, rel_tol=1e-6):
        return "wrong", f"volume {out.volume:.6g} m^3, expected {expected:.6g}"
    return "correct", ""


# --- plan_grasps ---------------------------------------------------------------------------

GRASP_OPTIONS = ("n_samples", "angle_tol", "n_rotations", "pad_margin", "min_contact_fraction",
                 "clearance", "dedup_distance", "ray_engine", "bogus_option")


@st.composite
def grasp_cases(draw):
    """A small solid (or not a mesh), a gripper (or not), a generator (or not) and options."""
    size = draw(st.lists(st.floats(0.005, 0.09), min_size=3, max_size=3))
    mesh = draw(st.sampled_from(["box", "l", "sphere", "weird"]))
    if mesh == "box":
        obj = trimesh.creation.box(size)
    elif mesh == "l":
        obj = _l_solid(0.02, 0.06)
    elif mesh == "sphere":
        obj = trimesh.creation.icosphere(subdivisions=2, radius=size[0] / 2)
    else:
        obj = draw(weird)
    gripper = draw(st.sampled_from(["hande", "weird"]))
    gripper = planning.HandE() if gripper == "hande" else draw(weird)
    rng = draw(st.sampled_from(["rng", "weird"]))
    rng = np.random.default_rng(draw(st.integers(0, 100))) if rng == "rng" else draw(weird)
    options = {}
    for name in draw(st.lists(st.sampled_from(GRASP_OPTIONS), max_size=2, unique=True)):
        options[name] = draw(st.one_of(weird, st.sampled_from([1, 30, 0.05, 1e-3, "embree"])))
    options.setdefault("n_samples", 60)
    return {"mesh": obj, "gripper": gripper, "rng": rng, "options": options}


def classify_grasps(case: dict) -> tuple[str, str]:
    """``plan_grasps``: every grasp inside the stroke with pads on the mesh, or a named error."""
    try:
        grasps = planning.plan_grasps(case["mesh"], case["gripper"], case["rng"],
                                      **case["options"])
    except PlanningError as exc:
        return "named", type(exc).__name__
    except Exception as exc:
        kinds = {k: type(case[k]).__name__ for k in ("mesh", "gripper", "rng")}
        return "crash", f"options={case['options']!r} {kinds}: {type(exc).__name__}: {exc}"
    mesh, gripper = case["mesh"], case["gripper"]
    for g in grasps:
        T = g.T_object_grasp
        y = T[:3, 1]
        if not (np.all(np.isfinite(T)) and 0 < g.width <= gripper.stroke + 1e-9):
            return "wrong", f"grasp width {g.width!r} or a non-finite pose"
        # Both pad centres lie on the surface: the grasp frame is centred between them.
        pads = np.array([T[:3, 3] + 0.5 * g.width * y, T[:3, 3] - 0.5 * g.width * y])
        if float(np.max(np.abs(mesh.nearest.signed_distance(pads)))) > 1e-4:
            return "wrong", "a pad centre is off the surface"
    return "correct", f"{len(grasps)} grasps"


# --- run_episode configuration -------------------------------------------------------------

def _episode_fields():
    from sim.mujoco.episode_types import EpisodeConfig

    return {f.name: f for f in dataclasses.fields(EpisodeConfig)}


@st.composite
def episode_config_cases(draw):
    """A seed and one to three configuration fields, each of a good or a weird value."""
    fields = sorted(_episode_fields())
    names = draw(st.lists(st.sampled_from([*fields, "not_an_option"]), min_size=1, max_size=3,
                          unique=True))
    defaults = {n: f.default for n, f in _episode_fields().items()
                if f.default is not dataclasses.MISSING}
    config = {n: draw(st.one_of(weird, st.sampled_from([0, 1, 0.001, 2.5, 600, True, "box"]),
                                st.just(defaults.get(n, 1.0))))
              for n in names}
    seed = draw(st.one_of(st.integers(0, 10**6), weird))
    return {"seed": seed, "config": config}


def _valid_value(name: str, value: object) -> bool:
    """The oracle: is ``value`` a valid ``EpisodeConfig.name`` (by the documented rules)?"""
    from sim.mujoco.contact import ContactSettings

    fields = _episode_fields()
    if name not in fields:
        return False
    default = fields[name].default
    real = isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)
    if name == "contact":
        return isinstance(value, ContactSettings)
    if name == "plan_belief_kind":
        return value in ("gaussian", "box")
    if isinstance(default, bool):
        return isinstance(value, bool | np.bool_)
    if name in ("plan_sigma_position", "plan_sigma_yaw"):
        return value is None or (real and math.isfinite(value) and value >= 0)
    if isinstance(default, int):
        low = 0 if name == "plan_improve_expansions" else 1  # 0: the first plan
        return isinstance(value, numbers.Integral) and real and value >= low
    if not (real and math.isfinite(value) and value >= 0):
        return False
    if name == "min_plan_probability":
        return value <= 1
    positive = ("stiffness", "mass", "inertia", "grip_force", "joint_speed",
                "first_carry_speed", "carry_speed", "fourth_carry_speed", "finger_speed",
                "handover_finger_speed", "close_timeout", "sigma_translation", "sigma_rotation",
                "ik_tolerance")
    return value > 0 if name in positive else True


def _valid_seed(seed: object) -> bool:
    return isinstance(seed, numbers.Integral) and not isinstance(seed, bool | np.bool_) \
        and seed >= 0


def classify_episode_config(case: dict) -> tuple[str, str]:
    """``run_episode`` with a bad value must raise before simulating; a valid one is checked in
    ``EpisodeConfig`` only (no episode runs in the fuzz)."""
    from sim.mujoco.episode import run_episode
    from sim.mujoco.episode_types import EpisodeConfig

    config, seed = case["config"], case["seed"]
    valid = _valid_seed(seed) and all(_valid_value(n, v) for n, v in config.items())
    if valid:
        try:
            cfg = EpisodeConfig(**config)
        except SimError as exc:
            return "wrong", f"valid {config!r} refused: {exc}"
        except Exception as exc:
            return "crash", f"{config!r}: {type(exc).__name__}: {exc}"
        same = all(getattr(cfg, n) == v or (v is None and getattr(cfg, n) is None)
                   for n, v in config.items())
        return ("correct", "") if same else ("wrong", f"{config!r} changed to {cfg!r}")
    try:
        run_episode("l_bar", seed, **config)
    except SimError as exc:
        return "named", type(exc).__name__
    except Exception as exc:
        return "crash", f"seed={seed!r} {config!r}: {type(exc).__name__}: {exc}"
    return "wrong", f"seed={seed!r} {config!r} ran an episode"


# --- the command line ----------------------------------------------------------------------

#: Per subcommand, its options and a few values for each: good, bad and odd.
_NUMBERS = ["0", "1", "-1", "3", "0.5", "-0.5", "nan", "inf", "1e3", "x", "", "--"]
CLI_OPTIONS = {
    "demo": {"--object": ["l_bar", "diamond_l", "cube"], "--seed": _NUMBERS,
             "--kinematic": None, "--noise-free": None},
    "plan": {"--object": ["l_bar", "cube"], "--mesh": ["/nonexistent.stl", "x.stl"],
             "--scale": _NUMBERS, "--rest": _NUMBERS, "--rank": ["eq1", "information", "x"],
             "--yaw-deg": _NUMBERS, "--seed": _NUMBERS, "--out": ["/tmp/fuzz-out"],
             "--no-handover": None},
    "simulate": {"--object": ["l_bar", "cube"], "--mesh": ["/nonexistent.stl"],
                 "--scale": _NUMBERS, "--seed": _NUMBERS, "--clearance-mm": _NUMBERS,
                 "--density": _NUMBERS, "--video": ["a.avi", "a.mp4", "a", "a.gif"],
                 "--position-control": None, "--json": None, "--prune": None,
                 "--improve-expansions": _NUMBERS},
    "estimate": {"": ["/nonexistent.json", "", "x"], "--method": ["gtsam", "all", "x", "3"],
                 "--robust": ["huber", "x", ""], "--calibration": ["/nonexistent.json"],
                 "--json": None},
    "calibrate": {"": ["/nonexistent.json", "a.json"], "--arm": ["a", "b", "c", ""],
                  "--out": ["/tmp/fuzz-cal.json"], "--allow-unobservable": None,
                  "--json": None},
    "compare": {"--log": ["/nonexistent.json"], "--trials": _NUMBERS, "--noise-mm": _NUMBERS,
                "--noise-deg": _NUMBERS, "--seed": _NUMBERS, "--workers": _NUMBERS,
                "--json": None},
    "sweep": {"--object": ["l_bar", "diamond_l", "t_bar"], "--trials": _NUMBERS,
              "--sweep-trials": _NUMBERS, "--seed": _NUMBERS, "--workers": _NUMBERS},
    "table1": {"--seeds": _NUMBERS, "--objects": ["l_bar", "cube"],
               "--method": ["exact", "x"], "--out": ["/tmp/fuzz-t1.md"]},
    "robustness": {"--objects": ["l_bar", "cube"], "--levels": ["0:0", "2:1.5", "x", "-1:0",
                                                                 "nan:1"],
                   "--episodes": _NUMBERS, "--seed": _NUMBERS, "--limit-samples": _NUMBERS,
                   "--min-plan-probability": _NUMBERS, "--workers": _NUMBERS,
                   "--prune": None, "--improve-expansions": _NUMBERS},
}


@st.composite
def cli_cases(draw):
    """``[subcommand, options...]`` with fuzzed values, sometimes a stray token or ``--help``."""
    command = draw(st.sampled_from([*CLI_OPTIONS, "bogus", ""]))
    argv = [command] if command else []
    options = CLI_OPTIONS.get(command, {})
    for name in draw(st.lists(st.sampled_from(sorted(options) or ["--x"]), max_size=4)):
        values = options.get(name)
        if name:
            argv.append(name)
        if values is not None:
            argv.append(draw(st.one_of(st.sampled_from(values), st.text(max_size=3))))
    if draw(st.integers(0, 9)) == 0:
        argv.insert(draw(st.integers(0, len(argv))),
                    draw(st.sampled_from(["--help", "--version", "-v", "--x"])))
    return argv


#: Options whose value must be a non-negative integer (>= 1 for counts) or a finite number.
_CLI_INTS = {"--seed": 0, "--seeds": 0, "--rest": 0, "--workers": 0, "--trials": 1,
             "--sweep-trials": 1, "--episodes": 1, "--limit-samples": 1,
             "--improve-expansions": 0}
_CLI_FLOATS = ("--scale", "--yaw-deg", "--clearance-mm", "--density", "--noise-mm",
               "--noise-deg", "--min-plan-probability")


def _known_bad(argv: list[str]) -> str:
    """A value in ``argv`` that the documented ranges refuse ("" if none is known bad)."""
    last = dict(itertools.pairwise(argv))  # a repeated option: the last one counts
    for name, value in last.items():
        try:
            number = float(value)
        except ValueError:
            continue
        if name in _CLI_INTS and number < _CLI_INTS[name]:
            return f"{name} {value}"
        if name in _CLI_FLOATS and not math.isfinite(number):
            return f"{name} {value}"
        if name in ("--scale", "--density") and number <= 0:
            return f"{name} {value}"
    return ""


def _one_line(text: str) -> bool:
    return text.count("\n") == 1 and text.endswith("\n")


def classify_cli(argv: list[str]) -> tuple[str, str]:
    """Exit 0 (it would run) or 2 with one line; ``main`` agrees on every refused list."""
    from sim.cli import check_argv, main

    err, out = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            code = check_argv(argv)
    except BaseException as exc:
        return "crash", f"{argv!r}: {type(exc).__name__}: {exc}"
    if code == 0:
        bad = _known_bad(argv) if "--help" not in argv and "--version" not in argv else ""
        return ("wrong", f"{argv!r}: {bad} accepted") if bad else ("correct", "")
    if code != 2 or not _one_line(err.getvalue()):
        return "crash", f"{argv!r}: exit {code}, stderr {err.getvalue()!r}"
    err2 = io.StringIO()
    try:
        with contextlib.redirect_stderr(err2), contextlib.redirect_stdout(io.StringIO()):
            code2 = main(argv)
    except SystemExit as exc:
        code2 = exc.code
    except BaseException as exc:
        return "crash", f"main({argv!r}): {type(exc).__name__}: {exc}"
    if code2 != 2 or err2.getvalue() != err.getvalue():
        return "crash", f"main({argv!r}): exit {code2}, stderr {err2.getvalue()!r}"
    return "named", ""

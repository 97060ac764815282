"""Issue 11, class 7: validation that comes before the work, with the right words.

Meshes that read as watertight but have the wrong volume (overlapping shells, a surface through
itself, duplicated faces), the unit named for a mesh in the wrong unit, and the episode's
configuration checked by type before any planning or simulation.
"""

import math

import numpy as np
import pytest
import trimesh

import planning
from planning.mesh_checks import crossing_edges, duplicated_faces, guess_unit
from planning.parts import Part, get_part, part_names
from sim.errors import SceneError, SimConfigError
from sim.mujoco.config_checks import check_seed
from sim.mujoco.contact import ContactSettings
from sim.mujoco.episode import run_episode
from sim.mujoco.episode_types import EpisodeConfig


def _box(size=(0.03, 0.03, 0.06), at=(0.0, 0.0, 0.0)):
    m = trimesh.creation.box(size)
    m.apply_translation(at)
    return m


def test_overlapping_boxes_are_refused_and_their_volume_is_shown_wrong():
    two = trimesh.util.concatenate([_box(), _box(at=(0.01, 0, 0))])
    # What the check guards against: the mesh looks valid and its volume counts 18 cm^3 twice.
    assert two.is_watertight and two.is_winding_consistent and two.is_volume
    assert two.volume == pytest.approx(2 * 54e-6)
    with pytest.raises(planning.MeshSelfIntersectionError, match=r"2 overlapping shells.*108"):
        planning.load_mesh(two)


def test_a_shell_inside_another_and_separate_pieces_are_refused_a_cavity_is_not():
    with pytest.raises(planning.MeshSelfIntersectionError, match="lies inside"):
        planning.load_mesh(trimesh.util.concatenate([_box(), _box((0.01, 0.01, 0.01))]))
    with pytest.raises(planning.MeshSelfIntersectionError, match="2 separate shells"):
        planning.load_mesh(trimesh.util.concatenate([_box(), _box(at=(0.1, 0, 0))]))
    cavity = _box((0.01, 0.01, 0.01))
    cavity.invert()
    hollow = planning.load_mesh(trimesh.util.concatenate([_box(), cavity]))
    assert hollow.volume == pytest.approx(54e-6 - 1e-6)


def test_a_surface_through_itself_is_refused():
    m = _box()
    v = m.vertices.copy()
    v[0] += [0.0, 0.0, 0.09]  # one corner pushed through the opposite face
    bent = trimesh.Trimesh(v, m.faces, process=False)
    assert crossing_edges(bent) > 0
    with pytest.raises(planning.MeshSelfIntersectionError, match="passes through itself"):
        planning.load_mesh(bent)


def test_every_built_in_part_passes_the_new_checks():
    for name in part_names():
        mesh = get_part(name).mesh
        assert crossing_edges(mesh) == 0 and duplicated_faces(mesh) == 0, name
        planning.check_mesh(mesh)


def test_duplicated_faces_are_named_as_such():
    m = _box()
    dup = trimesh.Trimesh(m.vertices, np.vstack([m.faces, m.faces[:6]]), process=False)
    with pytest.raises(planning.MeshDuplicateFacesError, match="6 of 18 faces are duplicates"):
        planning.load_mesh(dup)
    # Still a MeshNotWatertightError for callers that catch the general class.
    assert issubclass(planning.MeshDuplicateFacesError, planning.MeshNotWatertightError)


@pytest.mark.parametrize(("size_m", "unit", "factor"), [
    ((0.125, 0.025, 0.025), "millimetres", 1e3),
    ((0.125, 0.025, 0.025), "centimetres", 1e2),
    ((0.0635, 0.0254, 0.0254), "inches", 1 / 0.0254),
])
def test_the_unit_guess_names_the_unit_the_file_is_in(size_m, unit, factor):
    mesh = trimesh.creation.box(np.array(size_m) * factor)
    with pytest.raises(planning.MeshScaleError, match=f"probably in {unit}") as info:
        planning.load_mesh(mesh)
    scale = {"millimetres": 0.001, "centimetres": 0.01, "inches": 0.0254}[unit]
    assert f"scale={scale:g}" in str(info.value)
    fixed = planning.load_mesh(mesh, scale=scale)
    assert fixed.extents.max() == pytest.approx(max(size_m))


def test_the_unit_guess_lists_the_other_plausible_units_and_is_silent_when_none_fits():
    assert "if it is in centimetres" in guess_unit(100.0)
    assert guess_unit(1e6) == ""


def test_an_open_part_given_to_run_episode_is_a_config_error_not_plan_failed():
    open_box = _box()
    open_box = trimesh.Trimesh(open_box.vertices, open_box.faces[:-1], process=False)
    for obj in (open_box, Part("open", "open", open_box, np.eye(4))):
        with pytest.raises(SimConfigError, match="not watertight"):
            run_episode(obj, 0)
    two = trimesh.util.concatenate([_box(), _box(at=(0.01, 0, 0))])
    with pytest.raises(SimConfigError, match="overlapping shells"):
        run_episode(two, 0)


@pytest.mark.parametrize(("config", "match"), [
    ({"slip_position": -1}, "slip_position.*-1"),
    ({"slip_rotation": -1}, "slip_rotation.*-1"),
    ({"grip_force": 0}, "grip_force.*0"),
    ({"close_timeout": 0}, "close_timeout"),
    ({"stiffness": True}, "stiffness.*True"),
    ({"admittance": 1}, "admittance.*1"),
    ({"robust_planning": "yes"}, "robust_planning.*'yes'"),
    ({"planner_samples": 600.0}, "planner_samples.*600.0"),
    ({"planner_samples": 0}, "planner_samples.*0"),
    ({"planner_more_samples": (1500, 0)}, r"planner_more_samples.*\(1500, 0\)"),
    ({"planner_more_samples": (1500.0,)}, r"planner_more_samples\[0\].*1500.0"),
    ({"planner_more_samples": 1500}, "planner_more_samples.*sequence.*1500"),
    ({"settle_time": math.inf}, "settle_time.*inf"),
    ({"placement_sigma_yaw": math.nan}, "placement_sigma_yaw.*nan"),
    ({"plan_sigma_yaw": -1}, "plan_sigma_yaw.*-1"),
    ({"plan_belief_kind": 3}, "plan_belief_kind.*3"),
    ({"contact": {"timestep": 1e-3}}, "contact.*ContactSettings.*dict"),
    ({"sigma_translation": "2e-4"}, "sigma_translation.*'2e-4'"),
])
def test_episode_config_values_are_checked_by_type_before_their_range(config, match):
    with pytest.raises(SimConfigError, match=match):
        EpisodeConfig(**config)


def test_integers_and_numpy_scalars_are_accepted_as_floats():
    cfg = EpisodeConfig(slip_position=0, stiffness=np.float32(150.0), planner_samples=np.int64(8))
    assert type(cfg.slip_position) is float and cfg.slip_position == 0.0
    assert type(cfg.stiffness) is float and type(cfg.planner_samples) is int


@pytest.mark.parametrize(("settings", "match"), [
    ({"timestep": "1e-3"}, "timestep.*'1e-3'"),
    ({"friction": (1.0, 0.1)}, "friction.*3 numbers"),
    ({"friction": (1.0, math.nan, 0.0)}, r"friction\[1\].*nan"),
    ({"pad_condim": 4.0}, "pad_condim.*4.0"),
    ({"integrator": "verlet"}, "integrator.*'verlet'"),
    ({"object_decomposition": "vhacd"}, "object_decomposition.*'vhacd'"),
    ({"solver_iterations": 0}, "solver_iterations.*0"),
])
def test_contact_settings_are_checked_by_type(settings, match):
    with pytest.raises(SceneError, match=match):
        ContactSettings(**settings)


@pytest.mark.parametrize("seed", ["1", 1.0, -1, True, None, [1]])
def test_bad_seeds_are_named_errors(seed):
    with pytest.raises(SimConfigError, match="seed must be a non-negative integer"):
        check_seed(seed, SimConfigError)
    with pytest.raises(SimConfigError, match="seed"):
        run_episode("l_bar", seed)


@pytest.mark.parametrize(("argument", "match"), [
    ({"cell": {}}, "cell must be DualArmCell"),
    ({"errors": {}}, "errors must be ErrorModel"),
    ({"calibration": 3}, "calibration must be CalibrationResult"),
    ({"plan": (1, 2)}, "plan must be a"),
    ({"on_step": 3}, "on_step must be callable"),
])
def test_a_wrong_object_where_a_config_object_belongs_is_named(argument, match):
    with pytest.raises(SimConfigError, match=match):
        run_episode("l_bar", 0, **argument)


def test_validation_comes_before_planning():
    # A sphere has no antipodal grasp: planning it would end PLAN_FAILED. A bad value must be
    # refused before that, so the error, not the outcome, comes back.
    sphere = trimesh.creation.icosphere(radius=0.02)
    assert run_episode(sphere, 0, planner_samples=50).outcome.name == "PLAN_FAILED"
    with pytest.raises(SimConfigError, match="slip_position"):
        run_episode(sphere, 0, planner_samples=50, slip_position=-1)

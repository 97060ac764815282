"""The part registry and the built-in parts: one definition, used everywhere, each part sound."""

import math

import numpy as np
import pytest
import trimesh
from scipy.spatial import Delaunay

import planning
from planning.parts import (
    BUILTIN_PARTS,
    get_part,
    part_from_mesh,
    part_names,
    part_triplet,
    resolve_part,
)
from planning.shapes import extrude_profile, hex_prism, stepped_block, t_bar, z_bracket
from sim.errors import SimConfigError
from sim.mujoco.convex import convex_parts
from sim.studies.table1 import run_table1

NEW = ("t_bar", "hex_prism", "z_bracket", "stepped_block", "rounded_bracket")


def test_registry_lists_every_part_and_names_unknown_ones():
    assert set(NEW) | {"l_bar", "diamond_l"} <= set(part_names())
    with pytest.raises(planning.UnknownObjectError, match=r"'cube'.*l_bar, diamond_l, t_bar"):
        get_part("cube")
    assert get_part("l_bar").paper_triplet.shape == (3, 4, 4)
    assert get_part("t_bar").paper_triplet is None


@pytest.mark.parametrize("name", part_names())
def test_every_built_in_part_is_a_stable_solid_on_its_z0_face(name):
    part = get_part(name)
    mesh = part.mesh
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0
    assert mesh.bounds[0, 2] == pytest.approx(0.0, abs=1e-12)
    assert np.allclose(part.T_table_object, np.eye(4))
    # The centre of mass lies over the footprint: it stays standing when placed.
    base = mesh.vertices[np.abs(mesh.vertices[:, 2]) < 1e-9, :2]
    assert Delaunay(base).find_simplex(mesh.center_mass[:2]) >= 0
    # Exact convex parts exist for every built-in polyhedron.
    dec = convex_parts(mesh)
    assert dec.exact
    assert sum(p.volume for p in dec.parts) == pytest.approx(mesh.volume, rel=1e-9)


def test_shapes_have_their_closed_form_volumes():
    assert t_bar().volume == pytest.approx((0.120 * 0.020 + 0.020 * 0.080) * 0.025, rel=1e-12)
    s = 0.030 / math.sqrt(3.0)
    assert hex_prism().volume == pytest.approx(1.5 * math.sqrt(3.0) * s**2 * 0.045, rel=1e-12)
    assert stepped_block().volume == pytest.approx(
        (0.120 * 0.020 + 0.030 * 0.025) * 0.040, rel=1e-12)
    # Z: two flanges of 20 mm x (35 mm + the web's foot) and a parallelogram web.
    z = z_bracket()
    assert z.extents[2] == pytest.approx(0.025)
    assert 0.0 < z.volume < 0.070 * 0.111 * 0.025


def test_extrusion_rejects_a_self_intersecting_profile():
    bowtie = np.array([[0.0, 0.0], [0.03, 0.02], [0.03, 0.0], [0.0, 0.02]])
    with pytest.raises(planning.MeshError, match=r"not a simple polygon \(edges cross\)"):
        extrude_profile(bowtie, 0.01)


@pytest.mark.parametrize(("name", "angles"), [
    ("t_bar", (90.0, 90.0, 90.0)), ("hex_prism", (90.0, 90.0, 60.0)),
    ("z_bracket", (90.0, 90.0, 60.0)), ("stepped_block", (90.0, 90.0, 90.0)),
])
def test_planned_triplet_of_a_new_part_has_its_designed_angles(name, angles):
    T = part_triplet(get_part(name), np.random.default_rng(0))
    y = T[:, :3, 1]
    got = sorted(math.degrees(math.acos(min(1.0, abs(float(y[i] @ y[j])))))
                 for i, j in ((0, 1), (0, 2), (1, 2)))
    assert got == pytest.approx(sorted(angles), abs=0.5)
    assert abs(np.linalg.det(y)) > 0.8


def test_a_mesh_rests_on_its_z_min_face_or_a_stable_pose():
    box = trimesh.creation.box(extents=(0.04, 0.03, 0.02))
    assert np.allclose(resolve_part(box).T_table_object[:3, :3], np.eye(3))
    upright = box.copy().apply_transform(trimesh.transformations.rotation_matrix(
        math.pi / 2, [1.0, 0.0, 0.0]))  # now 20 mm along y, 30 mm tall
    rested = upright.copy().apply_transform(part_from_mesh(upright).T_table_object)
    assert rested.extents[2] == pytest.approx(0.020, abs=1e-9)  # on its largest face
    assert rested.bounds[0, 2] == pytest.approx(0.0, abs=1e-9)
    with pytest.raises(planning.MeshError, match=r"rest 99 .* \d+ stable poses"):
        part_from_mesh(upright, rest=99)


def test_table1_takes_every_registry_part_and_rejects_others():
    with pytest.raises(SimConfigError, match=r"among \[.*'t_bar'.*\], got 'cube'"):
        run_table1(seeds=[0], objects=["cube"])
    assert set(BUILTIN_PARTS) == set(part_names())


def test_the_curved_part_decomposes_both_ways():
    mesh = get_part("rounded_bracket").mesh
    exact, approx = convex_parts(mesh, method="exact"), convex_parts(mesh, method="coacd")
    assert exact.exact and len(exact.parts) > 2  # the fillet strips need cuts of their own
    assert sum(p.volume for p in exact.parts) == pytest.approx(mesh.volume, rel=1e-9)
    assert approx.method == "coacd"
    assert sum(p.volume for p in approx.parts) == pytest.approx(mesh.volume, rel=5e-3)
    # Neither fills the notch beyond the fillet.
    notch = np.array([[0.0, -0.05, 0.06]])
    assert not any(p.contains(notch)[0] for p in (*exact.parts, *approx.parts))

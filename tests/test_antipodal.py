import sys
import warnings

import coal
import numpy as np
import pytest
import trimesh

from planning import (
    AntipodalConfig,
    ConfigError,
    HandE,
    NoGraspError,
    PlanningError,
    diamond_l,
    l_bar,
    make_ray_intersector,
    plan_grasps,
)
from planning.antipodal import _collision_free

GRIPPER = HandE()
ANGLE_TOL = np.deg2rad(3.0)


@pytest.fixture(scope="module", params=["l_bar", "diamond_l"])
def planned(request):
    mesh = {"l_bar": l_bar, "diamond_l": diamond_l}[request.param]()
    grasps = plan_grasps(mesh, GRIPPER, np.random.default_rng(7), n_samples=200)
    return mesh, grasps


def pad_points(grasp, side: float, n: int = 16) -> np.ndarray:
    """Cell centres of an n x n grid on one pad (side -1 or +1), object frame."""
    cells = (np.arange(n) + 0.5) / n - 0.5
    a, b = cells * GRIPPER.pad_width, cells * GRIPPER.pad_height
    A, B = (v.ravel() for v in np.meshgrid(a, b))
    local = np.column_stack([A, np.full(A.size, side * 0.5 * grasp.width), B, np.ones(A.size)])
    return (grasp.T_object_grasp @ local.T).T[:, :3]


def box_points(grasp, box, shrink: float = 2e-4, n: int = 4) -> np.ndarray:
    """Grid inside a gripper box (shrunk so the pad face itself is excluded), object frame."""
    h = box.half_extents - shrink
    g = [np.linspace(-1, 1, n) * hi for hi in h]
    P = np.stack(np.meshgrid(*g), axis=-1).reshape(-1, 3)
    T = grasp.T_object_grasp @ box.T_grasp_box
    return P @ T[:3, :3].T + T[:3, 3]


def test_frames_are_right_handed_jaw_frames(planned):
    _, grasps = planned
    assert len(grasps) > 20
    for g in grasps:
        R = g.T_object_grasp[:3, :3]
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(R[:, 0], np.cross(R[:, 1], R[:, 2]), atol=1e-12)
        np.testing.assert_array_equal(g.T_object_grasp[3], [0, 0, 0, 1])


def test_pads_lie_flat_on_the_faces(planned):
    mesh, grasps = planned
    for g in grasps:
        assert 0.0 < g.width <= GRIPPER.stroke
        for side, face in zip((-1.0, 1.0), g.faces, strict=True):
            pts = pad_points(g, side)
            _, dist, tri = trimesh.proximity.closest_point(mesh, pts)
            on = dist < 1e-7
            # the pad centre is on the surface and most of the pad lies on it
            centre_dist = trimesh.proximity.closest_point(mesh, g.contacts[[int(side > 0)]])[1]
            assert centre_dist[0] < 1e-9
            assert on.mean() >= 0.7
            pad_area = GRIPPER.pad_width * GRIPPER.pad_height
            assert g.contact_area <= on.mean() * pad_area + 0.1 * pad_area
            # every on-surface pad point sits on a face whose outward normal faces the pad
            outward = side * g.axis  # the -y pad rests on a face whose normal is -y
            assert np.all(mesh.face_normals[tri[on]] @ outward >= np.cos(ANGLE_TOL))
            assert mesh.face_normals[face] @ outward >= np.cos(ANGLE_TOL)
        assert g.contact_area >= 0.7 * GRIPPER.pad_width * GRIPPER.pad_height


def test_gripper_is_collision_free_closed_and_open(planned):
    mesh, grasps = planned
    bvh = coal.BVHModelOBBRSS()
    bvh.beginModel(len(mesh.faces), len(mesh.vertices))
    bvh.addVertices(mesh.vertices)
    bvh.addTriangles(mesh.faces.astype(np.int64))
    bvh.endModel()
    request = coal.CollisionRequest()
    points = []
    for g in grasps:
        for width in (g.width, min(g.width + 2e-3, GRIPPER.stroke)):
            for box in GRIPPER.boxes(width):
                points.append(box_points(g, box))
                result = coal.CollisionResult()
                T = g.T_object_grasp @ box.T_grasp_box
                shape = coal.Box(*(2 * (box.half_extents - 2e-4)))
                assert not coal.collide(shape, coal.Transform3s(T[:3, :3], T[:3, 3]), bvh,
                                        coal.Transform3s(), request, result)
    assert not mesh.contains(np.vstack(points)).any()


def test_contacts_are_antiparallel_first_exits(planned):
    mesh, grasps = planned
    contacts = np.array([g.contacts for g in grasps])
    axes = np.array([g.axis for g in grasps])
    # re-cast from outside the +y contact towards the object: first hit is the +y contact
    origins = contacts[:, 1] + 1e-3 * axes
    loc, ray, _ = mesh.ray.intersects_location(origins, -axes, multiple_hits=False)
    order = np.argsort(ray)
    np.testing.assert_allclose(loc[order], contacts[ray[order], 1], atol=1e-7)
    widths = np.linalg.norm(contacts[:, 1] - contacts[:, 0], axis=1)
    np.testing.assert_allclose(widths, [g.width for g in grasps], atol=1e-9)
    assert mesh.contains(contacts.mean(axis=1)).all()


def test_same_seed_same_grasps():
    a = plan_grasps(l_bar(), GRIPPER, np.random.default_rng(3), n_samples=80)
    b = plan_grasps(l_bar(), GRIPPER, np.random.default_rng(3), n_samples=80)
    np.testing.assert_array_equal([g.T_object_grasp for g in a], [g.T_object_grasp for g in b])


def test_python_ray_engine_agrees_with_embree():
    cfg = AntipodalConfig(n_samples=30)
    a = plan_grasps(l_bar(), GRIPPER, np.random.default_rng(5), config=cfg)
    b = plan_grasps(l_bar(), GRIPPER, np.random.default_rng(5), config=cfg, ray_engine="python")
    np.testing.assert_allclose([g.T_object_grasp for g in a], [g.T_object_grasp for g in b],
                               atol=1e-6)


def test_fallback_warns_when_embree_is_missing(monkeypatch):
    mesh = l_bar()
    monkeypatch.delattr(trimesh.ray, "ray_pyembree", raising=False)
    monkeypatch.setitem(sys.modules, "trimesh.ray.ray_pyembree", None)
    with pytest.warns(RuntimeWarning, match="embree"):
        rays = make_ray_intersector(mesh)
    assert isinstance(rays, trimesh.ray.ray_triangle.RayMeshIntersector)
    with pytest.raises(ConfigError, match="embree"):
        make_ray_intersector(mesh, "embree")


def test_sphere_has_no_flat_faces_for_the_pads():
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.02)
    with pytest.raises(NoGraspError, match=r"none of the \d+ poses \(\d+ pairs x 12 rotations\) "
                                           r"keeps 80% of both 21 x 21 mm pads"):
        plan_grasps(sphere, GRIPPER, np.random.default_rng(0), n_samples=100)


def test_irregular_ball_with_strict_tolerance_has_no_antiparallel_exit():
    # a hull of random points on a sphere has no central symmetry (an icosphere does, so
    # its opposite faces are exactly antiparallel)
    points = np.random.default_rng(0).normal(size=(300, 3))
    ball = trimesh.convex.convex_hull(0.02 * points / np.linalg.norm(points, axis=1)[:, None])
    with pytest.raises(NoGraspError, match=r"0 of 50 samples had an antiparallel exit within "
                                           r"0.01 deg \(50 rays exited; the most"):
        plan_grasps(ball, GRIPPER, np.random.default_rng(0), n_samples=50,
                    angle_tol=np.deg2rad(0.01))


def test_cube_wider_than_stroke():
    cube = trimesh.creation.box((0.08, 0.08, 0.08))
    with pytest.raises(NoGraspError, match=r"too big.*all \d+ antiparallel face pairs are wider "
                                           r"than the 50 mm stroke \(narrowest 80 mm\); a "
                                           r"gripper with a stroke of at least 80 mm"):
        plan_grasps(cube, GRIPPER, np.random.default_rng(0), n_samples=100)


def test_gripper_inside_a_large_object_is_a_collision():
    big = trimesh.creation.box((0.6, 0.6, 0.6))
    rays = make_ray_intersector(big)
    T = np.eye(4)[None]
    free, n_inside, n_coal = _collision_free(big, rays, GRIPPER, AntipodalConfig(), T,
                                             np.array([0.02]), np.array([0]))
    assert not free[0] and n_inside == 1 and n_coal == 0  # the BVH alone would miss it


def test_bad_config_is_rejected():
    with pytest.raises(ConfigError, match="ray_offset 1e-08"):
        plan_grasps(l_bar(), GRIPPER, np.random.default_rng(0), ray_offset=1e-8)
    with pytest.raises(ConfigError, match="min_contact_fraction"):
        AntipodalConfig(min_contact_fraction=0.0)
    with pytest.raises(ConfigError, match="no_such_option"):
        plan_grasps(l_bar(), GRIPPER, np.random.default_rng(0), no_such_option=1)
    assert issubclass(NoGraspError, PlanningError)


def test_no_warning_with_embree():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        plan_grasps(l_bar(), GRIPPER, np.random.default_rng(0), n_samples=20,
                    ray_engine="embree")

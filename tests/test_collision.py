"""Collision checker tests with answers known by construction (issue 6)."""

from __future__ import annotations

import numpy as np
import pytest

import trimesh

from orient_opt.collision import CollisionChecker, axis_rotations  # noqa: E402
from orient_opt.errors import CollisionSetupError, MeshError, ShapeError, ToolAxisError  # noqa: E402
from orient_opt.tools import BallEnd, FlatEnd, HolderSegment, ToolAssembly  # noqa: E402

CLEAR = 1.0
GOUGE = 0.05

_SHARED: dict = {}


def shared(key, build):
    """``build()`` once per process under ``key``: the checkers are built once, and
    mutation testing's forked runs (one mutant each) inherit them instead of building
    them again."""
    if key not in _SHARED:
        _SHARED[key] = build()
    return _SHARED[key]


def flat_tool():
    # cutter r3 z 0..12, shank r3 z 12..30, holder r10 z 30..60, spindle r30 z 60..100
    return ToolAssembly(cutter=FlatEnd(radius=3, flute_length=12, overall_length=50),
                        shank_diameter=6,
                        holder=(HolderSegment(length=30, bottom_diameter=20, top_diameter=20),),
                        gauge_length=60,
                        spindle_nose=HolderSegment(length=40, bottom_diameter=60, top_diameter=60))


def box(lo, hi):
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    m = trimesh.creation.box(extents=hi - lo)
    m.apply_translation((lo + hi) / 2)
    return m


@pytest.fixture(scope="module")
def plane_checker():
    # a slab whose top face is the plane z = 0
    return shared("plane", lambda: CollisionChecker(box((-150, -150, -20), (150, 150, 0)), flat_tool(),
                                                    clearance=CLEAR, gouge_tol=GOUGE))


def vertical(tips):
    tips = np.atleast_2d(np.asarray(tips, float))
    return tips, np.tile([0.0, 0.0, 1.0], (len(tips), 1))


# ------------------------------------------------------------------ plane heights
@pytest.mark.parametrize("d", [0.25, 1.0, 7.5])
def test_cylinder_over_plane_clears_by_exactly_d(plane_checker, d):
    rep = plane_checker.check(*vertical([[3.0, -2.0, d]]), distances=True)
    assert not rep.in_collision.any()
    k = rep.column
    np.testing.assert_allclose(rep.clearance[0, k("cutter")], d, atol=1e-6)
    np.testing.assert_allclose(rep.clearance[0, k("shank")], d + 12.0, atol=1e-6)
    np.testing.assert_allclose(rep.clearance[0, k("holder")], d + 30.0, atol=1e-6)
    np.testing.assert_allclose(rep.clearance[0, k("spindle")], d + 60.0, atol=1e-6)


def test_cutter_touching_plane_is_not_a_collision(plane_checker):
    rep = plane_checker.check(*vertical([[0.0, 0.0, 0.0]]))
    assert not rep.in_collision.any()


def test_cutter_below_plane_beyond_gouge_tol_collides(plane_checker):
    rep = plane_checker.check(*vertical([[0.0, 0.0, -(GOUGE + 0.02)], [0.0, 0.0, -(GOUGE - 0.02)]]))
    c = rep.column("cutter")
    assert rep.in_collision[:, c].tolist() == [True, False]
    np.testing.assert_allclose(rep.penetration[0, c], 0.02, atol=1e-6)
    assert np.isfinite(rep.contact_points[0, c]).all()
    assert abs(rep.contact_points[0, c, 2]) < 0.1


def test_tool_lying_on_plane_holder_inside_clearance_collides(plane_checker):
    # axis along +X, tip at height z: holder radius 10 -> holder clearance z - 10
    z = np.array([10.5, 11.5])
    tips = np.c_[np.zeros(2), np.zeros(2), z]
    axes = np.tile([1.0, 0.0, 0.0], (2, 1))
    rep = plane_checker.check(tips, axes, distances=True)
    h = rep.column("holder")
    assert rep.in_collision[:, h].tolist() == [True, False]
    np.testing.assert_allclose(rep.clearance[1, h], 1.5, atol=1e-6)


# ------------------------------------------------------------------ holder vs wall
@pytest.fixture(scope="module")
def pocket_checker():
    floor = box((-60, -60, -10), (60, 60, 0))
    wall = box((20, -60, 0), (30, 60, 40))    # inner face x = 20, top z = 40
    return shared("pocket", lambda: CollisionChecker(floor, flat_tool(), fixtures=(wall,), clearance=CLEAR,
                                                     gouge_tol=GOUGE))


def test_holder_hits_wall_beside_pocket(pocket_checker):
    # holder radius 10 (+1 clearance) reaches x_t + 11; wall at x = 20
    rep = pocket_checker.check(*vertical([[9.5, 0.0, 0.0], [8.5, 0.0, 0.0]]), distances=True)
    h = rep.column("holder")
    assert rep.in_collision[:, h].tolist() == [True, False]
    assert not rep.in_collision[:, rep.column("cutter")].any()
    assert not rep.in_collision[:, rep.column("shank")].any()
    np.testing.assert_allclose(rep.clearance[1, h], 20.0 - 18.5, atol=1e-6)
    np.testing.assert_allclose(rep.clearance[1, rep.column("shank")], 20.0 - 11.5, atol=1e-6)


def test_counts_and_colliding_poses(pocket_checker):
    rep = pocket_checker.check(*vertical([[9.5, 0, 0], [8.5, 0, 0], [0, 0, -1.0]]))
    assert rep.colliding_poses.tolist() == [0, 2]
    assert rep.counts() == {"cutter": 1, "shank": 0, "holder": 1, "spindle": 0}


# ------------------------------------------------------------------ containment
@pytest.fixture(scope="module")
def big_block():
    return box((-200, -200, -400), (200, 200, 0))


@pytest.mark.parametrize("field_nodes", [300_000, 0])
def test_tool_wholly_inside_part_is_contained(big_block, field_nodes):
    ch = shared(("contained", field_nodes), lambda: CollisionChecker(
        big_block, flat_tool(), clearance=CLEAR, gouge_tol=GOUGE, field_nodes=field_nodes))
    rep = ch.check(*vertical([[0.0, 0.0, -250.0], [0.0, 0.0, 10.0]]))
    assert rep.in_collision[0].all() and rep.contained[0].all()
    assert not rep.in_collision[1].any()
    # penetration of a contained body: its axis point lies >= 100 mm deep
    assert (rep.penetration[0] > 100.0).all()


def test_open_surface_has_no_containment():
    sheet = trimesh.creation.box(extents=(100, 100, 1)).slice_plane([0, 0, 0], [0, 0, 1])
    assert not sheet.is_watertight
    ch = shared("sheet", lambda: CollisionChecker(sheet, flat_tool(), clearance=CLEAR, gouge_tol=GOUGE))
    assert not ch.solid
    rep = ch.check(*vertical([[0.0, 0.0, 0.5 + 1e-3], [0.0, 0.0, -5.0]]))
    assert rep.in_collision[:, 0].tolist() == [False, True]


# ------------------------------------------------------------------ pruning oracle
def test_pruned_checker_agrees_with_unpruned_fcl_loop():
    rng = np.random.default_rng(7)
    part = trimesh.creation.icosphere(subdivisions=3, radius=40.0)
    tool = ToolAssembly(cutter=BallEnd(radius=3, flute_length=12, overall_length=50),
                        shank_diameter=6,
                        holder=(HolderSegment(length=30, bottom_diameter=20, top_diameter=30),),
                        gauge_length=60)
    fast = shared("ball-pruned", lambda: CollisionChecker(part, tool, clearance=2.0, gouge_tol=0.02))
    slow = shared("ball-unpruned", lambda: CollisionChecker(part, tool, clearance=2.0, gouge_tol=0.02,
                                                            field_nodes=0, prefilter="none"))
    n = 400
    dirs = rng.normal(size=(n, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    tips = dirs * rng.uniform(0.0, 90.0, (n, 1))
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    a, b = fast.check(tips, axes), slow.check(tips, axes)
    assert a.pruned > 0 and b.pruned == 0
    np.testing.assert_array_equal(a.in_collision, b.in_collision)
    np.testing.assert_array_equal(a.contained, b.contained)
    assert 0 < a.pose_in_collision.sum() < n


def test_distances_with_pruning_equal_plain_fcl_distance():
    part = trimesh.creation.icosphere(subdivisions=3, radius=40.0)
    fast = shared("sphere-field", lambda: CollisionChecker(part, flat_tool(), clearance=1.0, gouge_tol=0.02))
    slow = shared("sphere-nofield", lambda: CollisionChecker(part, flat_tool(), clearance=1.0, gouge_tol=0.02,
                                                             field_nodes=0))
    rng = np.random.default_rng(3)
    dirs = rng.normal(size=(30, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    tips, axes = dirs * 45.0, dirs
    a, b = fast.check(tips, axes, distances=True), slow.check(tips, axes, distances=True)
    np.testing.assert_allclose(a.clearance, b.clearance, atol=1e-9)
    np.testing.assert_allclose(a.clearance[:, 0], 5.0, atol=0.3)  # polygonal sphere


# ------------------------------------------------------------------ motion
def test_colliding_move_between_two_clean_poses():
    from orient_opt.kinematics import load_machine

    floor = box((-60, -60, -10), (60, 60, 0))
    fin = box((-2, -60, 0), (2, 60, 20))
    ch = shared("fin", lambda: CollisionChecker(floor, flat_tool(), fixtures=(fin,), clearance=CLEAR,
                                                gouge_tol=GOUGE))
    m = load_machine("xyzac-trt")
    tips = np.array([[-30.0, 0.0, 5.0], [30.0, 0.0, 5.0], [30.0, 10.0, 5.0]])
    assert not ch.check(*vertical(tips)).in_collision.any()
    joints = m.joints_from_rotary(tips, np.zeros((3, 2)))
    mot = ch.check_motion(m, joints, samples=8)
    assert mot.colliding_moves.tolist() == [0]
    assert mot.move_in_collision[0, mot.components.index("cutter")]
    assert 0.0 < mot.first_t[0] < 1.0 and np.isnan(mot.first_t[1])


# ------------------------------------------------------------------ helpers / errors
def test_axis_rotations_map_z_to_axis():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(50, 3))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    a[0] = [0, 0, -1.0]
    R = axis_rotations(a)
    np.testing.assert_allclose(R[:, :, 2], a, atol=1e-12)
    np.testing.assert_allclose(np.einsum("nij,nik->njk", R, R), np.broadcast_to(np.eye(3), R.shape),
                               atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)


def test_non_unit_axis_is_rejected(plane_checker):
    with pytest.raises(ToolAxisError, match="axes must be unit"):
        plane_checker.check([[0, 0, 1.0]], [[0, 0, 2.0]])


def test_mismatched_lengths_rejected(plane_checker):
    with pytest.raises(ShapeError, match="same length"):
        plane_checker.check(np.zeros((2, 3)), [[0, 0, 1.0]])


def test_part_must_be_a_trimesh():
    with pytest.raises(MeshError, match="part_mesh must be a trimesh.Trimesh"):
        CollisionChecker(np.zeros((3, 3)), flat_tool())


def test_min_distance_mode_gives_the_exact_per_pose_minimum(pocket_checker):
    rng = np.random.default_rng(11)
    tips = np.c_[rng.uniform(-10, 10, 25), rng.uniform(-20, 20, 25), rng.uniform(0, 5, 25)]
    axes = np.c_[rng.normal(0, 0.2, 25), rng.normal(0, 0.2, 25), np.ones(25)]
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    full = pocket_checker.check(tips, axes, distances=True)
    fast = pocket_checker.check(tips, axes, distances="min")
    np.testing.assert_allclose(fast.min_clearance(), full.min_clearance(), atol=1e-9)
    assert np.isnan(fast.clearance).sum() > np.isnan(full.clearance).sum()


@pytest.mark.parametrize("depth", [0.3, 1.2])
def test_bisected_penetration_is_the_gouge_beyond_tolerance(plane_checker, depth):
    rep = plane_checker.check(*vertical([[5.0, 5.0, -depth]]), distances=True,
                              penetration="bisect")
    c = rep.column("cutter")
    assert rep.in_collision[0, c]
    np.testing.assert_allclose(rep.penetration[0, c], depth - GOUGE, atol=3e-3)
    np.testing.assert_allclose(rep.clearance[0, c], -depth, atol=3e-3)


def test_bisected_penetration_of_holder_into_clearance(plane_checker):
    # axis along +X at height 10.5: the inflated holder (radius 11) dips 0.5 into the plane
    rep = plane_checker.check([[0.0, 0.0, 10.5]], [[1.0, 0.0, 0.0]], penetration="bisect")
    np.testing.assert_allclose(rep.penetration[0, rep.column("holder")], 0.5, atol=5e-3)


def test_collision_summary_marks_resolved_pairs(pocket_checker):
    from orient_opt.collision import collision_summary

    before = pocket_checker.check(*vertical([[9.5, 0, 0], [8.5, 0, 0], [0, 0, -1.0]]),
                                  distances=True)
    after = pocket_checker.check(*vertical([[8.5, 0, 0], [8.5, 0, 0], [0, 0, -1.0]]),
                                 distances=True)
    s = collision_summary(before, after, pass_index=[0, 0, 1])
    assert s["before"]["holder"] == 1 and s["after"]["holder"] == 0
    rows = {(p["index"], p["component"]): p for p in s["poses"]}
    assert set(rows) == {(0, "holder"), (2, "cutter")}
    assert rows[(0, "holder")]["resolved"] and not rows[(2, "cutter")]["resolved"]
    np.testing.assert_allclose(rows[(0, "holder")]["clearance_mm"], 1.5, atol=1e-6)
    assert rows[(2, "cutter")]["pass"] == 1 and rows[(2, "cutter")]["clearance_mm"] < 0


def bullnose_tool():
    from orient_opt.tools import BullNose

    # bull nose R5 r1 z 0..12, shank R5 12..30, holder cone R10 -> R15 z 30..60
    return ToolAssembly(cutter=BullNose(radius=5, corner_radius=1, flute_length=12,
                                        overall_length=50),
                        shank_diameter=10,
                        holder=(HolderSegment(length=30, bottom_diameter=20, top_diameter=30),),
                        gauge_length=60)


@pytest.fixture(scope="module")
def bull_checker():
    return shared("bull", lambda: CollisionChecker(box((-150, -150, -20), (150, 150, 0)), bullnose_tool(),
                                                   clearance=CLEAR, gouge_tol=GOUGE))


def test_bullnose_flat_bottom_clears_plane_by_exactly_d(bull_checker):
    rep = bull_checker.check(*vertical([[0.0, 0.0, 0.0], [0.0, 0.0, 0.75]]), distances=True)
    assert not rep.in_collision.any()
    np.testing.assert_allclose(rep.clearance[1, rep.column("cutter")], 0.75, atol=1e-6)


def test_bullnose_gouge_beyond_tolerance_collides(bull_checker):
    rep = bull_checker.check(*vertical([[0.0, 0.0, -(GOUGE + 0.02)], [0, 0, -(GOUGE - 0.02)]]),
                             penetration="bisect")
    c = rep.column("cutter")
    assert rep.in_collision[:, c].tolist() == [True, False]
    np.testing.assert_allclose(rep.penetration[0, c], 0.02, atol=3e-3)


def test_tilted_bullnose_corner_is_the_lowest_point(bull_checker):
    # axis tilted 30 deg toward +X: the lowest point of the corner torus (centre circle
    # radius R - r = 4 at height r = 1, tube r) lies (R - r) sin 30 + r (1 - cos 30)
    # = 2.134 mm below the tip; allowed gouge 0.05, polygon error <= 0.04
    th = np.radians(30.0)
    axis = np.array([[np.sin(th), 0.0, np.cos(th)]])
    lowest = 4.0 * np.sin(th) + 1.0 * (1.0 - np.cos(th))
    ok = bull_checker.check([[0.0, 0.0, lowest + 0.02]], axis)
    bad = bull_checker.check([[0.0, 0.0, lowest - 0.08]], axis)
    assert not ok.in_collision[0, 0] and bad.in_collision[0, 0]


def test_cone_holder_clearance_is_conservative_and_tight(bull_checker):
    # tool lying along +X at height z: the cone's lowest generator is at radius 10..15,
    # nominal clearance of the holder = z - 15 (its wide end); 16-gon circumscribes
    rep = bull_checker.check([[0.0, 0.0, 20.0]], [[1.0, 0.0, 0.0]], distances=True)
    c = rep.clearance[0, rep.column("holder")]
    assert 5.0 - 15.0 * (1 / np.cos(np.pi / 16) - 1) - 1e-6 <= c <= 5.0 + 1e-6


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=25, deadline=None)
@given(d=st.floats(0.01, 80.0), x=st.floats(-100.0, 100.0), y=st.floats(-100.0, 100.0))
def test_plane_clearance_equals_height_for_any_pose(plane_checker, d, x, y):
    rep = plane_checker.check(*vertical([[x, y, d]]), distances=True)
    np.testing.assert_allclose(rep.clearance[0, 0], d, atol=1e-6)
    assert not rep.in_collision.any()


def test_blocked_check_equals_single_batch():
    part = trimesh.creation.icosphere(subdivisions=2, radius=30.0)
    rng = np.random.default_rng(2)
    tips = rng.uniform(-40, 40, (60, 3))
    axes = rng.normal(size=(60, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    one = shared("block-1000", lambda: CollisionChecker(part, flat_tool(), block=1000))
    many = shared("block-7", lambda: CollisionChecker(part, flat_tool(), block=7))
    one, many = one.check(tips, axes, distances="min"), many.check(tips, axes, distances="min")
    np.testing.assert_array_equal(one.in_collision, many.in_collision)
    np.testing.assert_allclose(one.clearance, many.clearance, equal_nan=True)
    assert one.fcl_calls == many.fcl_calls


def test_first_hit_mode_flags_the_same_poses(pocket_checker):
    rng = np.random.default_rng(5)
    tips = np.c_[rng.uniform(0, 15, 80), rng.uniform(-20, 20, 80), rng.uniform(-2, 3, 80)]
    axes = np.c_[rng.normal(0, 0.3, 80), rng.normal(0, 0.3, 80), np.ones(80)]
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    full = pocket_checker.check(tips, axes)
    fast = pocket_checker.check(tips, axes, first_hit=True)
    np.testing.assert_array_equal(full.pose_in_collision, fast.pose_in_collision)
    assert fast.fcl_calls <= full.fcl_calls
    assert (fast.in_collision.sum(axis=1) <= 1).all()


def test_worst_poses_rank_penetration_then_clearance(plane_checker):
    z = [5.0, -0.3, 0.5, -1.0, 2.0]
    rep = plane_checker.check(*vertical(np.c_[np.zeros(5), np.zeros(5), z]), distances="min",
                              penetration="bisect")
    assert rep.worst(4).tolist() == [3, 1, 2, 4]


# ------------------------------------------------------------------ exact sphere prefilter
def ball_tool():
    return ToolAssembly(cutter=BallEnd(radius=3, flute_length=12, overall_length=50),
                        shank_diameter=6,
                        holder=(HolderSegment(length=30, bottom_diameter=20, top_diameter=30),),
                        gauge_length=60,
                        spindle_nose=HolderSegment(length=40, bottom_diameter=60, top_diameter=60))


def bumpy_block(n=60):
    """A watertight block with a wavy top ``z = 3 sin(x/7) cos(y/9)`` (fine triangles)."""
    g = np.linspace(-60, 60, n)
    x, y = np.meshgrid(g, g, indexing="ij")
    top = np.c_[x.ravel(), y.ravel(), (3 * np.sin(x / 7) * np.cos(y / 9)).ravel()]
    bot = np.c_[x.ravel(), y.ravel(), np.full(n * n, -30.0)]
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    tri = np.r_[np.c_[a.ravel(), b.ravel(), c.ravel()], np.c_[a.ravel(), c.ravel(), d.ravel()]]
    ring = np.r_[idx[:, 0], idx[-1, 1:], idx[-2::-1, -1], idx[0, -2:0:-1]]
    r2 = np.roll(ring, -1)
    side = np.r_[np.c_[ring, ring + n * n, r2], np.c_[r2, ring + n * n, r2 + n * n]]
    m = trimesh.Trimesh(np.vstack([top, bot]), np.r_[tri, tri[:, ::-1] + n * n, side])
    trimesh.repair.fix_normals(m)
    assert m.is_watertight
    return m


def near_surface_poses(part, rng, n):
    """Ball-end contact poses over the part's top, some lifted, some plunged, tilted up
    to 60 deg (holder and spindle reach the surface on the steep ones)."""
    xy = rng.uniform(-50, 50, (n, 2))
    loc, ray, tri = part.ray.intersects_location(np.c_[xy, np.full(n, 50.0)],
                                                 np.tile([0, 0, -1.0], (n, 1)),
                                                 multiple_hits=False)
    order = np.argsort(ray)
    cc, nrm = loc[order], part.face_normals[tri[order]]
    tilt = np.radians(rng.uniform(0, 60, len(cc)))
    phi = rng.uniform(0, 2 * np.pi, len(cc))
    axes = np.c_[np.sin(tilt) * np.cos(phi), np.sin(tilt) * np.sin(phi), np.cos(tilt)]
    lift = rng.choice([0.0, 0.02, -0.2, 1.0, -3.0], len(cc))
    return cc + 3.0 * nrm - 3.0 * axes + lift[:, None] * nrm, axes


@pytest.fixture(scope="module")
def bumpy_checkers():
    pytest.importorskip("numba")
    part = bumpy_block()
    kw = dict(clearance=1.0, gouge_tol=0.05)
    return shared("bumpy", lambda: (CollisionChecker(part, ball_tool(), **kw),
                                    CollisionChecker(part, ball_tool(), prefilter="none", **kw), part))


@pytest.mark.parametrize("first_hit", [False, True])
def test_sphere_prefilter_gives_the_answers_of_fcl_on_every_pair(bumpy_checkers, first_hit):
    fast, exact, part = bumpy_checkers
    tips, axes = near_surface_poses(part, np.random.default_rng(31), 1500)
    a = fast.check(tips, axes, contacts=False, first_hit=first_hit)
    b = exact.check(tips, axes, contacts=False, first_hit=first_hit)
    np.testing.assert_array_equal(a.in_collision, b.in_collision)
    np.testing.assert_array_equal(a.contained, b.contained)
    if not first_hit:  # every component collides somewhere (first_hit marks the lowest only)
        assert (b.in_collision.sum(axis=0) > 0).all()
    assert 0 < b.pose_in_collision.sum() < len(tips)
    assert a.fcl_calls < 0.2 * b.fcl_calls


def test_sphere_prefilter_keeps_contacts_and_penetration(bumpy_checkers):
    fast, exact, part = bumpy_checkers
    tips, axes = near_surface_poses(part, np.random.default_rng(32), 300)
    a, b = fast.check(tips, axes), exact.check(tips, axes)
    np.testing.assert_array_equal(a.in_collision, b.in_collision)
    np.testing.assert_allclose(a.penetration, b.penetration, atol=1e-9)
    np.testing.assert_allclose(a.contact_points, b.contact_points, atol=1e-9)


def test_ball_blocked_by_spheres_equals_fcl(bumpy_checkers):
    fast, exact, part = bumpy_checkers
    rng = np.random.default_rng(33)
    xy = rng.uniform(-50, 50, (400, 2))
    centres = np.c_[xy, 3 * np.sin(xy[:, 0] / 7) * np.cos(xy[:, 1] / 9) + rng.uniform(-1, 6, 400)]
    got = fast.ball_blocked(centres)
    np.testing.assert_array_equal(got, exact.ball_blocked(centres))
    assert 0 < got.sum() < len(got)


@pytest.mark.parametrize("distance, expected", [(0.5, "HIT"), (2.5, "CLEAR"), (1.5, "UNDECIDED")])
def test_sphere_classification_against_one_triangle(distance, expected):
    sph = pytest.importorskip("orient_opt.collision._spheres")
    tri = np.array([[[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [0.0, 10.0, 0.0]]])
    tree = sph.build_tree(tri)
    # above the edge x = 0 (the closest point is on it), radii 1 (inner) and 2 (outer)
    centre = np.array([[-distance * 0.6, 3.0, distance * 0.8]])
    out = np.empty(1, np.int8)
    sph.classify(*tree[:5], tri[tree[5]], centre, np.array([1.0]), np.array([2.0]), out)
    assert out[0] == getattr(sph, expected)


def test_ray_parity_on_the_tree_equals_trimesh_contains(bumpy_checkers):
    fast, exact, part = bumpy_checkers
    pts = np.random.default_rng(34).uniform(part.bounds[0] - 5, part.bounds[1] + 5, (2000, 3))
    got = fast._contains(pts)
    np.testing.assert_array_equal(got, part.contains(pts))
    assert 0 < got.sum() < len(pts)


def _reference_pair_status(checker, tips, axes, pairs):
    """Every sphere of every pair classified (grid bound, then the tree): CLEAR when all
    outer spheres are, else HIT when an inner one is, else UNDECIDED."""
    sph = checker._sph
    out = []
    for n, p in pairs:
        s = np.flatnonzero(checker._spiece == p)
        centres = tips[n] + axes[n] * checker._sz[s][:, None]
        rin, rout = checker._srin[s], checker._srout[s]
        st = np.full(len(s), sph.CLEAR, np.int8)
        ask = checker.field.lower_bound(centres) <= np.maximum(rin, rout)
        sub = np.empty(int(ask.sum()), np.int8)
        sph.classify(*checker._tree, np.ascontiguousarray(centres[ask]), rin[ask], rout[ask], sub)
        st[ask] = sub
        outer, inner = rout > 0, rin > 0
        out.append(sph.CLEAR if np.all(st[outer] == sph.CLEAR) else
                   sph.HIT if np.any(st[inner] == sph.HIT) else sph.UNDECIDED)
    return np.array(out, np.int8)


def test_pair_decisions_equal_every_sphere_classified(bumpy_checkers):
    fast, _, part = bumpy_checkers
    tips, axes = near_surface_poses(part, np.random.default_rng(35), 200)
    need = np.ones((len(tips), len(fast.pieces)), bool)
    hit, clear = fast._sphere_decide(tips, axes, need)
    ref = _reference_pair_status(fast, tips, axes, list(zip(*np.nonzero(need))))
    got = np.where(clear, fast._sph.CLEAR, np.where(hit, fast._sph.HIT, fast._sph.UNDECIDED))
    np.testing.assert_array_equal(got[need], ref)
    assert {0, 1, 2} <= set(ref.tolist())


def test_compiled_grid_bound_equals_the_distance_field(bumpy_checkers):
    fast, _, part = bumpy_checkers
    f = fast.field
    pts = np.random.default_rng(36).uniform(part.bounds[0] - 10, part.bounds[1] + 10, (3000, 3))
    got = [fast._sph._grid_lower_bound(f.origin, float(f.h), f.lower, f.aabb, *p) for p in pts]
    np.testing.assert_array_equal(got, f._lower_bound_numpy(pts))


def test_distance_field_bound_of_point_arrays_equals_its_numpy_path(bumpy_checkers):
    fast, _, part = bumpy_checkers
    f = fast.field
    pts = np.random.default_rng(37).uniform(part.bounds[0] - 10, part.bounds[1] + 10, (500, 7, 3))
    got = f.lower_bound(pts)
    assert got.shape == (500, 7)
    np.testing.assert_array_equal(got, f._lower_bound_numpy(pts))
    assert np.all(got[:, 0] == f.lower_bound(pts[:, 0]))


def test_distance_field_sides_of_point_arrays_equal_its_numpy_path():
    from orient_opt.collision import build_field
    f = build_field(trimesh.creation.icosphere(subdivisions=3, radius=20.0))
    pts = np.random.default_rng(38).uniform(-35, 35, (4000, 3, 3))
    got = f.side(pts)
    assert got.shape == (4000, 3) and got.dtype == np.int8
    assert set(np.unique(got).tolist()) == {-1, 0, 1}
    np.testing.assert_array_equal(got, f._side_numpy(pts))


# ------------------------------------------------------------------ side propagation
def _runs_reference(touch, side):
    """Every non-touching component of a run of adjacent non-touching components takes
    the run's known side (rows built with at most one known side per run)."""
    out = side.copy()
    for n in range(len(touch)):
        k = 0
        while k < touch.shape[1]:
            if touch[n, k]:
                k += 1
                continue
            e = k
            while e < touch.shape[1] and not touch[n, e]:
                e += 1
            known = side[n, k:e][side[n, k:e] != 0]
            if known.size:
                out[n, k:e] = known[0]
            k = e
    return out


def _consistent_rows(rng, n, K):
    touch = rng.random((n, K)) < 0.3
    side = np.zeros((n, K), np.int8)
    for i in range(n):
        s = rng.choice([-1, 1], size=K + 1)
        run_side = s[np.cumsum(touch[i])]        # one side per run (a touch starts a new run)
        known = ~touch[i] & (rng.random(K) < 0.3)
        side[i, known] = run_side[known]
    return touch, side


@pytest.mark.parametrize("K", [2, 4, 6])
def test_a_known_side_spreads_over_its_run_of_non_touching_components_only(K):
    touch, side = _consistent_rows(np.random.default_rng(K), 400, K)
    want = _runs_reference(touch, side)
    got = side.copy()
    CollisionChecker._propagate_side(touch, got)
    np.testing.assert_array_equal(got, want)


def test_a_side_known_at_the_top_reaches_the_bottom_of_a_long_run():
    # right-to-left spreading moves one component per sweep: needs every sweep
    touch = np.zeros((1, 6), bool)
    side = np.array([[0, 0, 0, 0, 0, -1]], np.int8)
    CollisionChecker._propagate_side(touch, side)
    assert side.tolist() == [[-1] * 6]


def test_the_first_and_last_components_are_not_neighbours():
    touch = np.array([[False, True, False, False]])
    side = np.array([[0, 0, 0, 1]], np.int8)
    CollisionChecker._propagate_side(touch, side)
    assert side.tolist() == [[0, 0, 1, 1]]


# ------------------------------------------------------------------ exact side test
def test_no_points_have_no_sides(plane_checker):
    out = plane_checker._contains(np.zeros((0, 3)))
    assert out.shape == (0,) and out.dtype == bool


def test_points_the_tree_leaves_open_are_decided_by_the_mesh(plane_checker, monkeypatch):
    real = plane_checker._sph

    class OpenTree:
        def __getattr__(self, name):
            return getattr(real, name)

        @staticmethod
        def inside(*args):
            args[-1][:] = -1                    # every point undecided

    monkeypatch.setattr(plane_checker, "_sph", OpenTree())
    pts = np.array([[0.0, 0.0, -10.0], [0.0, 0.0, 5.0], [100.0, 20.0, -1.0], [200.0, 0.0, -10.0]])
    assert plane_checker._contains(pts).tolist() == [True, False, True, False]


# ------------------------------------------------------------------ motion
@pytest.fixture(scope="module")
def fin_motion():
    from orient_opt.kinematics import load_machine
    floor = box((-60, -60, -10), (60, 60, 0))
    fin = box((-2, -60, 0), (2, 60, 20))
    ch = shared("fin", lambda: CollisionChecker(floor, flat_tool(), fixtures=(fin,), clearance=CLEAR,
                                                gouge_tol=GOUGE))
    m = load_machine("xyzac-trt")

    def joints(tips):
        tips = np.asarray(tips, float)
        return m.joints_from_rotary(tips, np.zeros((len(tips), 2)))
    return ch, m, joints


def test_motion_is_sampled_eight_times_a_move_by_default(fin_motion):
    ch, m, joints = fin_motion
    assert ch.check_motion(m, joints([[-30, 0, 5], [30, 0, 5]])).samples == 8


def test_two_samples_check_the_middle_of_each_move(fin_motion):
    ch, m, joints = fin_motion
    mot = ch.check_motion(m, joints([[-30, 0, 5], [30, 0, 5], [30, 20, 5]]), samples=2)
    assert mot.colliding_moves.tolist() == [0] and mot.first_t[0] == 0.5


def test_fewer_than_two_samples_are_refused(fin_motion):
    ch, m, joints = fin_motion
    with pytest.raises(CollisionSetupError, match="samples must be >= 2; received 1"):
        ch.check_motion(m, joints([[-30, 0, 5], [30, 0, 5]]), samples=1)


def test_joints_of_the_wrong_shape_are_refused_by_name(fin_motion):
    ch, m, _ = fin_motion
    with pytest.raises(ShapeError, match="joints"):
        ch.check_motion(m, np.zeros((3, 4)))


def test_a_single_pose_has_no_moves(fin_motion):
    ch, m, joints = fin_motion
    mot = ch.check_motion(m, joints([[-30, 0, 5]]))
    K = len(ch.components)
    assert mot.components == ch.components and mot.samples == 8
    assert mot.move_in_collision.shape == (0, K) and mot.move_in_collision.dtype == bool
    assert mot.first_t.shape == (0,) and mot.penetration.shape == (0, K)


def test_the_one_move_between_two_poses_is_checked(fin_motion):
    ch, m, joints = fin_motion
    assert ch.check_motion(m, joints([[-30, 0, 5], [30, 0, 5]])).colliding_moves.tolist() == [0]


def test_each_move_is_interpolated_between_its_own_two_poses(fin_motion):
    ch, m, joints = fin_motion
    mot = ch.check_motion(m, joints([[-30, 0, 5], [-20, 0, 5], [30, 0, 5], [30, 20, 5]]))
    assert mot.colliding_moves.tolist() == [1]


def test_the_first_colliding_sample_and_the_worst_penetration_of_each_move(fin_motion):
    # with the rotaries at 0 the tip moves on the straight line: every sample checked alone
    ch, m, joints = fin_motion
    tips = np.array([[-30, 0, 5], [10, 0, 5], [40, 0, 5], [-5, 0, 3], [-5, 30, -1.0]])
    S = 8
    mot = ch.check_motion(m, joints(tips), samples=S)
    t = np.arange(1, S) / S
    for i in range(len(tips) - 1):
        pts = tips[i] + t[:, None] * (tips[i + 1] - tips[i])
        rep = ch.check(*vertical(pts))
        hit = rep.pose_in_collision
        if hit.any():
            assert mot.first_t[i] == t[np.argmax(hit)], i
        else:
            assert np.isnan(mot.first_t[i]), i
        np.testing.assert_allclose(mot.penetration[i], np.nan_to_num(rep.penetration).max(axis=0), err_msg=str(i))
    assert len(set(np.round(mot.first_t[np.isfinite(mot.first_t)], 9))) > 1
    assert mot.penetration.max() > 0.5


def test_motion_checks_only_the_components_asked(fin_motion):
    ch, m, joints = fin_motion
    q = joints([[-30, 0, 5], [30, 0, 5]])
    assert ch.check_motion(m, q).colliding_moves.tolist() == [0]
    mot = ch.check_motion(m, q, components=["holder", "spindle"])
    assert mot.colliding_moves.size == 0 and not mot.move_in_collision.any()


def test_motion_counts_the_colliding_moves_of_each_component(fin_motion):
    # the fin (z 0..20) meets the cutter (z 5..17) and the shank (17..35), not the holder
    ch, m, joints = fin_motion
    mot = ch.check_motion(m, joints([[-30, 0, 5], [30, 0, 5], [30, 20, 5]]))
    assert mot.counts() == {"cutter": 1, "shank": 1, "holder": 0, "spindle": 0}


# ------------------------------------------------------------------ the report
def test_concatenated_reports_are_the_report_of_all_their_poses(plane_checker):
    from orient_opt.collision import CollisionReport
    z = np.array([5.0, -0.3, 0.5, -1.0, 2.0, -0.2])
    tips, axes = vertical(np.c_[np.linspace(-20, 20, 6), np.zeros(6), z])
    whole = plane_checker.check(tips, axes, distances=True)
    parts = [plane_checker.check(tips[a:b], axes[a:b], distances=True) for a, b in ((0, 2), (2, 3), (3, 6))]
    for chunks in (parts, parts[:2]):
        n = sum(len(r.in_collision) for r in chunks)
        cat = CollisionReport.concatenate(chunks)
        assert cat.components == whole.components
        np.testing.assert_array_equal(cat.checked, whole.checked)
        for f in ("in_collision", "contained", "penetration", "contact_points", "clearance"):
            np.testing.assert_array_equal(getattr(cat, f), getattr(whole, f)[:n], err_msg=f)
        assert cat.fcl_calls == sum(r.fcl_calls for r in chunks)
        assert cat.pruned == sum(r.pruned for r in chunks)
    assert CollisionReport.concatenate(parts[1:2]) is parts[1]


def test_a_report_checked_without_distances_has_no_clearance(plane_checker):
    rep = plane_checker.check(*vertical([[0.0, 0.0, 5.0]]))
    assert np.isnan(rep.clearance).all()


def test_a_blocked_check_checks_only_the_components_asked():
    part = trimesh.creation.icosphere(subdivisions=2, radius=30.0)
    ch = shared("block-7", lambda: CollisionChecker(part, flat_tool(), block=7))
    rng = np.random.default_rng(4)
    tips = rng.uniform(-35, 35, (20, 3))
    axes = rng.normal(size=(20, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    rep = ch.check(tips, axes, components=["cutter"])
    assert rep.checked.tolist() == [c == "cutter" for c in ch.components]
    assert not rep.in_collision[:, 1:].any() and rep.in_collision[:, 0].any()


def test_an_unknown_penetration_mode_is_refused_by_name(plane_checker):
    with pytest.raises(CollisionSetupError, match="penetration must be 'contact' or 'bisect'; received 'deep'"):
        plane_checker.check(*vertical([[0.0, 0.0, 5.0]]), penetration="deep")


def test_an_unknown_component_column_names_it(plane_checker):
    rep = plane_checker.check(*vertical([[0.0, 0.0, 5.0]]))
    with pytest.raises(KeyError, match="arbor"):
        rep.column("arbor")


def test_min_clearance_without_components_is_unknown_for_every_pose(plane_checker):
    rep = plane_checker.check(*vertical([[0.0, 0.0, 5.0], [0.0, 0.0, 1.0]]), distances=True)
    out = rep.min_clearance(exclude=rep.components)
    assert out.shape == (2,) and np.isnan(out).all()


def _report(in_collision, penetration, clearance):
    from orient_opt.collision import CollisionReport
    ic = np.asarray(in_collision, bool)
    n, k = ic.shape
    return CollisionReport(components=("cutter", "holder")[:k], in_collision=ic, contained=np.zeros_like(ic),
                           penetration=np.asarray(penetration, float), contact_points=np.full((n, k, 3), np.nan),
                           clearance=np.asarray(clearance, float), checked=np.ones(k, bool))


def test_the_worst_poses_are_three_by_default(plane_checker):
    rep = _report(np.zeros((5, 2)), np.zeros((5, 2)), np.c_[np.ones(5), np.arange(5.0)])
    assert rep.worst().tolist() == [0, 1, 2]


def test_worst_ranks_an_unknown_penetration_first_then_by_depth_then_clearance_unknown_last():
    nan = np.nan
    col = [[0, 0], [1, 0], [0, 0], [0, 1], [1, 0], [0, 0], [0, 0]]
    pen = [[0, 0], [0.2, 0], [0, 0], [0, 0.5], [nan, 0], [0, 0], [0, 0]]
    clr = [[9, 3.0], [nan, nan], [9, nan], [nan, nan], [nan, nan], [9, 1.0], [9, 2.0]]
    assert _report(col, pen, clr).worst(7).tolist() == [4, 3, 1, 5, 6, 0, 2]


# ------------------------------------------------------------------ check: its options
def test_unknown_components_are_refused_by_name(plane_checker):
    with pytest.raises(CollisionSetupError, match=r"components \['arbor'\] unknown; expected some of \['cutter'"):
        plane_checker.check(*vertical([[0.0, 0.0, 5.0]]), components=["cutter", "arbor"])


def test_a_check_of_some_components_leaves_the_others_unchecked(plane_checker):
    # the tool lying on the plane: its holder (radius 10) is inside the clearance at z = 10.5
    tips, axes = np.array([[0.0, 0.0, 10.5]]), np.array([[1.0, 0.0, 0.0]])
    h = plane_checker.components.index("holder")
    assert plane_checker.check(tips, axes).in_collision[0, h]
    rep = plane_checker.check(tips, axes, components=["cutter", "shank"])
    assert rep.checked.tolist() == [c in ("cutter", "shank") for c in plane_checker.components]
    assert not rep.in_collision.any()


def test_a_blocked_check_passes_every_option_on():
    part = trimesh.creation.icosphere(subdivisions=2, radius=30.0)
    one = shared("block-1000", lambda: CollisionChecker(part, flat_tool(), block=1000))
    many = shared("block-7", lambda: CollisionChecker(part, flat_tool(), block=7))
    rng = np.random.default_rng(6)
    tips = rng.uniform(-38, 38, (40, 3))
    axes = rng.normal(size=(40, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    for kw in ({"contacts": False}, {"penetration": "bisect"}, {"first_hit": True},
               {"components": ["shank", "holder"]}):
        a, b = one.check(tips, axes, **kw), many.check(tips, axes, **kw)
        assert a.in_collision.any(), kw
        np.testing.assert_array_equal(a.in_collision, b.in_collision, err_msg=str(kw))
        np.testing.assert_array_equal(a.checked, b.checked, err_msg=str(kw))
        np.testing.assert_allclose(a.penetration, b.penetration, equal_nan=True, err_msg=str(kw))


def test_every_pose_and_piece_is_decided_once_by_the_grid_the_spheres_or_fcl(bumpy_checkers):
    fast, exact, part = bumpy_checkers
    tips, axes = near_surface_poses(part, np.random.default_rng(12), 300)
    P = len(fast.pieces)
    a = fast.check(tips, axes)
    assert a.pruned > 0 and a.fcl_calls > 0 and a.pruned + a.fcl_calls == len(tips) * P
    plain = shared("plain-ball", lambda: CollisionChecker(part, ball_tool(), clearance=1.0, gouge_tol=0.05,
                                                          field_nodes=0, prefilter="none"))
    b = plain.check(tips, axes)
    assert b.pruned == 0 and b.fcl_calls == len(tips) * P


def test_first_hit_tests_every_piece_of_a_clean_pose_with_fcl(bumpy_checkers):
    _, _, part = bumpy_checkers
    plain = shared("plain-ball", lambda: CollisionChecker(part, ball_tool(), clearance=1.0, gouge_tol=0.05,
                                                          field_nodes=0, prefilter="none"))
    tips, axes = vertical(np.c_[np.linspace(-20, 20, 5), np.zeros(5), np.full(5, 40.0)])
    rep = plain.check(tips, axes, first_hit=True)
    assert not rep.in_collision.any() and rep.fcl_calls == 5 * len(plain.pieces)


def test_first_hit_finds_the_colliding_poses_among_poses_deep_in_the_part(bumpy_checkers):
    fast, exact, part = bumpy_checkers
    tips, axes = near_surface_poses(part, np.random.default_rng(33), 400)
    deep = vertical(np.c_[np.linspace(-30, 30, 6), np.zeros(6), np.full(6, -20.0)])
    tips, axes = np.vstack([tips, deep[0]]), np.vstack([axes, deep[1]])
    full = exact.check(tips, axes)
    quick = fast.check(tips, axes, first_hit=True)
    assert full.pose_in_collision[-6:].all() and 0 < full.pose_in_collision[:-6].sum() < 400
    np.testing.assert_array_equal(quick.pose_in_collision, full.pose_in_collision)
    assert (quick.in_collision[:-6].sum(axis=1) <= 1).all()


# ------------------------------------------------------------------ containment past a touch
@pytest.fixture(scope="module")
def down_through_the_top():
    """The tool pointing down through the top face of a big block, no grid: the cutter in
    the air, the shank crossing the face, the holder and the spindle wholly inside."""
    ch = shared("big-nogrid", lambda: CollisionChecker(box((-200, -200, -400), (200, 200, 0)), flat_tool(),
                                                       clearance=CLEAR, gouge_tol=GOUGE, field_nodes=0))
    return ch, np.array([[0.0, 0.0, 13.0]]), np.array([[0.0, 0.0, -1.0]])


def test_components_inside_the_part_beyond_a_touching_one_are_contained(down_through_the_top):
    ch, tips, axes = down_through_the_top
    rep = ch.check(tips, axes)
    assert rep.in_collision[0].tolist() == [False, True, True, True]
    assert rep.contained[0].tolist() == [False, False, True, True]


def test_an_unchecked_component_still_separates_the_sides(down_through_the_top):
    ch, tips, axes = down_through_the_top
    rep = ch.check(tips, axes, components=["cutter", "holder"])
    assert rep.in_collision[0].tolist() == [False, False, True, False]


def test_first_hit_marks_only_the_first_colliding_component(down_through_the_top):
    ch, tips, axes = down_through_the_top
    rep = ch.check(tips, axes, first_hit=True)
    assert rep.in_collision[0].tolist() == [False, True, False, False]


def test_a_contained_bodys_contact_point_is_on_the_part(big_block):
    ch = shared(("contained", 0), lambda: CollisionChecker(big_block, flat_tool(), clearance=CLEAR,
                                                          gouge_tol=GOUGE, field_nodes=0))
    rep = ch.check(*vertical([[0.0, 0.0, -250.0]]))
    cp = rep.contact_points[0]
    assert rep.contained[0].all() and np.isfinite(cp).all()
    _, dist, _ = trimesh.proximity.closest_point(big_block, cp)
    np.testing.assert_allclose(dist, 0.0, atol=1e-9)


def test_an_open_surface_contains_no_component():
    sheet = trimesh.creation.box(extents=(100, 100, 1)).slice_plane([0, 0, 0], [0, 0, 1])
    ch = shared("sheet", lambda: CollisionChecker(sheet, flat_tool(), clearance=CLEAR, gouge_tol=GOUGE))
    rep = ch.check(*vertical([[0.0, 0.0, -5.0], [0.0, 0.0, -40.0], [0.0, 0.0, 5.0]]))
    assert not rep.contained.any()

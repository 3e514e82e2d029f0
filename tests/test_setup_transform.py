"""The job's setup placement ``Q_table = Rz Ry Rx Q_part + origin`` against an independent
construction (``scipy.spatial.transform.Rotation``, extrinsic x-y-z Euler angles), with
compound rotations and offsets, in ``Job.setup_transform`` and through the planner."""

from __future__ import annotations

import textwrap

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from job_texts import ball_tool
from orient_opt import load_job, plan

JOB = """
[job]
name = "setup"
[surface]
generator = "saddle"
params = {{ size = 40.0, height = 4.0 }}
""" + ball_tool(shank_diameter=6.0) + """[machine]
preset = "xyzac-trt"
overrides = {{ linear_min_mm = [-400.0, -400.0, -400.0], linear_max_mm = [400.0, 400.0, 400.0] }}
[setup]
origin = {origin}
rotation_deg = {rotation}
[toolpath]
chord_tol = 0.2
scallop_height = 0.3
max_step = 6.0
[smoothing]
enabled = false
[collision]
enabled = false
[feed]
nonlinear_tol = 50.0
"""


def reference(rotation_deg, origin):
    """``(R, t)`` of ``Q_table = Rz(rz) Ry(ry) Rx(rx) Q_part + origin``: rotations about
    the fixed table axes x, then y, then z (scipy's extrinsic ``"xyz"``)."""
    return Rotation.from_euler("xyz", rotation_deg, degrees=True).as_matrix(), np.asarray(origin, float)


def job_file(tmp_path, rotation, origin, name="job.toml"):
    p = tmp_path / name
    p.write_text(textwrap.dedent(JOB.format(rotation=list(rotation), origin=list(origin))))
    return load_job(p)


COMPOUND = [((37.0, -52.0, 118.0), (12.5, -7.25, 30.0)),
            ((-170.0, 80.0, -33.0), (-40.0, 25.0, -5.0)),
            ((5.0, 15.0, 25.0), (0.0, 0.0, 0.0)),
            ((0.0, 0.0, 0.0), (1.0, 2.0, 3.0))]


@pytest.mark.parametrize("rotation,origin", COMPOUND)
def test_setup_transform_equals_the_extrinsic_xyz_rotation(tmp_path, rotation, origin):
    R, t = job_file(tmp_path, rotation, origin).setup_transform()
    R_ref, t_ref = reference(rotation, origin)
    np.testing.assert_allclose(R, R_ref, atol=1e-14)
    np.testing.assert_allclose(t, t_ref, atol=0)


def test_setup_rotation_order_matters_for_compound_angles(tmp_path):
    # the reversed order Rx Ry Rz is a different placement: the check above can fail
    rotation = (37.0, -52.0, 118.0)
    R, _ = job_file(tmp_path, rotation, (0, 0, 0)).setup_transform()
    reversed_order = Rotation.from_euler("zyx", rotation[::-1], degrees=True).as_matrix()
    assert np.abs(R - reversed_order).max() > 0.5


def test_setup_maps_part_axes_onto_the_table_by_construction(tmp_path):
    # 90 deg about x (+y -> +z, +z -> -y), then 90 deg about z (+x -> +y, -y -> +x)
    R, t = job_file(tmp_path, (90.0, 0.0, 90.0), (5.0, 6.0, 7.0)).setup_transform()
    np.testing.assert_allclose(R @ [0, 1, 0] + t, [5, 6, 8], atol=1e-12)
    np.testing.assert_allclose(R @ [1, 0, 0] + t, [5, 7, 7], atol=1e-12)
    np.testing.assert_allclose(R @ [0, 0, 1] + t, [6, 6, 7], atol=1e-12)


def test_planner_places_the_part_with_the_reference_transform(tmp_path):
    # the same job on the table at the origin and placed by a compound setup: the
    # toolpath is planned in the part frame, so the placed plan's CC points, tips and
    # axes are the reference transform of the unplaced ones (smoothing off: axes are normals)
    rotation, origin = (20.0, -15.0, 118.0), (12.5, -7.25, 30.0)
    p0 = plan(job_file(tmp_path, (0, 0, 0), (0, 0, 0), "flat.toml"))
    p1 = plan(job_file(tmp_path, rotation, origin, "placed.toml"))
    R, t = reference(rotation, origin)
    k0, k1 = ~np.asarray(p0.inserted, bool), ~np.asarray(p1.inserted, bool)
    assert k0.sum() == k1.sum() > 100
    np.testing.assert_allclose(p1.cc_points[k1], p0.cc_points[k0] @ R.T + t, atol=1e-9)
    np.testing.assert_allclose(p1.tip[k1], p0.tip[k0] @ R.T + t, atol=1e-6)
    # inside the singular cone (2 deg about the table's C axis) the planner holds C and
    # the axis leaves the normal; the pole is another part direction in each setup
    a0, a1 = p0.tool_axes[k0], p1.tool_axes[k1]
    away = (a0[:, 2] < np.cos(np.radians(3))) & (a1[:, 2] < np.cos(np.radians(3)))
    assert away.mean() > 0.9
    np.testing.assert_allclose(a1[away], a0[away] @ R.T, atol=1e-9)


@pytest.mark.parametrize("rotation,origin", COMPOUND[:2])
def test_the_frame_moves_points_meshes_and_directions_by_the_reference_transform(tmp_path, rotation, origin):
    import trimesh

    from orient_opt.planner.frame import Frame
    f = Frame.of_job(job_file(tmp_path, rotation, origin))
    R, t = reference(rotation, origin)
    p = np.random.default_rng(2).normal(size=(20, 3)) * 30
    np.testing.assert_allclose(f.points_to_table(p), p @ R.T + t, atol=1e-12)
    np.testing.assert_allclose(f.vectors_to_table(p), p @ R.T, atol=1e-12)
    np.testing.assert_allclose(f.points_to_part(p @ R.T + t), p, atol=1e-12)
    np.testing.assert_allclose(f.vectors_to_part(p @ R.T), p, atol=1e-12)
    mesh = trimesh.creation.box((10.0, 20.0, 30.0))
    placed = f.place(mesh)
    np.testing.assert_allclose(placed.vertices, mesh.vertices @ R.T + t, atol=1e-12)
    np.testing.assert_array_equal(mesh.vertices, trimesh.creation.box((10.0, 20.0, 30.0)).vertices)

"""Mesh primitives (wovenscan.primitives) against closed forms.

Truths: the areas and normals of hand-made triangles, the radial normals and the area of
a fine sphere (4 pi R^2 up to the polyhedral deficit, which shrinks as h^2), Rodrigues'
formula against the matrix exponential of the skew matrix, rotations mapping their
defining vectors, and SO(3) membership.
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.linalg import expm

from wovenscan import primitives as P
from wovenscan.errors import InputError, one_line

#: float64 rounding of a few 3x3 products
RTOL = 1e-12


def test_face_and_vertex_areas_of_a_right_triangle_pair():
    pts = np.array([[0.0, 0, 0], [2, 0, 0], [0, 3, 0], [2, 3, 0], [9, 9, 9]])
    faces = np.array([[0, 1, 2], [1, 3, 2]])
    n, a = P.face_normals_areas(pts, faces)
    np.testing.assert_allclose(a, [3.0, 3.0], rtol=RTOL)
    np.testing.assert_allclose(n, [[0, 0, 1], [0, 0, 1]], atol=RTOL)
    va = P.vertex_areas(pts, faces)
    np.testing.assert_allclose(va, [1.0, 2.0, 2.0, 1.0, 0.0], rtol=RTOL)
    vn = P.vertex_normals(pts, faces)
    np.testing.assert_allclose(vn[:4], np.tile([0, 0, 1.0], (4, 1)), atol=RTOL)
    np.testing.assert_array_equal(vn[4], 0.0)  # used by no face


def test_degenerate_face_has_zero_normal():
    pts = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0]])
    n, a = P.face_normals_areas(pts, np.array([[0, 1, 2]]))
    assert a[0] == 0.0
    np.testing.assert_array_equal(n, 0.0)


def test_vertex_normals_of_a_sphere_are_radial():
    R = 7.0
    m = trimesh.creation.icosphere(subdivisions=4, radius=R)
    V, F = np.asarray(m.vertices), np.asarray(m.faces)
    vn = P.vertex_normals(V, F)
    np.testing.assert_allclose(np.einsum("ij,ij->i", vn, V / R), 1.0, atol=1e-3)
    # the same area-weighted sum as trimesh's sparse incidence product
    peer = trimesh.geometry.mean_vertex_normals(len(V), F, P.face_cross(V, F))
    np.testing.assert_allclose(vn, peer, atol=1e-14)
    area = P.face_areas(V, F).sum()
    assert area == pytest.approx(4 * np.pi * R**2, rel=2e-3)
    assert P.vertex_areas(V, F).sum() == pytest.approx(area, rel=RTOL)


@pytest.mark.parametrize("w", [[0.3, -0.2, 0.9], [1e-14, 0, 0], [0, 0, np.pi - 1e-3]])
def test_rotvec_matches_the_matrix_exponential(w):
    np.testing.assert_allclose(P.rotvec_to_matrix(w), expm(P.skew(w)), atol=RTOL)
    assert P.rotation_angle(P.rotvec_to_matrix(w)) == pytest.approx(np.linalg.norm(w), abs=1e-7)


def test_axis_angle_turns_x_into_y():
    R = P.axis_angle_matrix([0, 0, 5.0], np.pi / 2)
    np.testing.assert_allclose(R @ [1.0, 0, 0], [0, 1.0, 0], atol=RTOL)


@pytest.mark.parametrize("d", [[1.0, 2, 3], [0, 0, 1.0], [0, 0, -1.0], [1e-16, 0, -1.0], [-1, 0, 0.0]])
def test_rotation_to_z_maps_d_onto_z(d):
    d = np.asarray(d) / np.linalg.norm(d)
    R = P.rotation_to_z(d)
    np.testing.assert_allclose(R @ d, [0, 0, 1.0], atol=1e-12)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)


def test_random_rotation_is_in_so3_and_seeded():
    a = P.random_rotation(np.random.default_rng(1))
    b = P.random_rotation(np.random.default_rng(1))
    np.testing.assert_array_equal(a, b)
    np.testing.assert_allclose(a.T @ a, np.eye(3), atol=1e-12)
    assert np.linalg.det(a) == pytest.approx(1.0, abs=1e-12)


def test_tangent_frames_are_right_handed_orthonormal():
    n = np.random.default_rng(2).normal(size=(50, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    e1, e2 = P.tangent_frames(n)
    np.testing.assert_allclose(np.cross(e1, e2), n, atol=1e-12)
    np.testing.assert_allclose(np.einsum("ij,ij->i", e1, n), 0.0, atol=1e-12)


def test_transform_helpers_round_trip():
    R = P.axis_angle_matrix([1.0, 1, 0], 0.4)
    T = P.homogeneous(R, [1.0, 2, 3])
    x = np.random.default_rng(3).normal(size=(5, 3))
    np.testing.assert_allclose(P.apply_transform(np.linalg.inv(T), P.apply_transform(T, x)), x, atol=1e-12)


def test_one_line_collapses_whitespace_and_names_foreign_types():
    assert one_line(InputError("bad\n  value")) == "bad value"
    assert one_line(KeyError("x"), with_type=True) == "KeyError: 'x'"
    assert one_line(KeyError("x")) == "'x'"
    assert one_line(ValueError()) == "ValueError"


def test_trimesh_is_imported_only_when_vertex_normals_are_asked_for():
    """The vertex normals are trimesh's sum; its import (~0.3 s) stays off the CLI's start
    and off every module import, and lands only with the first call."""
    import subprocess
    import sys

    code = ("import sys, numpy as np\n"
            "import wovenscan.primitives as P, wovenscan.cli, wovenscan.io, wovenscan.geometry\n"
            "before = 'trimesh' in sys.modules\n"
            "P.vertex_normals(np.eye(3), np.array([[0, 1, 2]]))\n"
            "print(before, 'trimesh' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "True"]


def test_boundary_edges_are_the_edges_of_one_face():
    """Two triangles of a unit square: the four sides, not the shared diagonal; a closed
    icosphere has none; no faces, no edges."""
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    np.testing.assert_array_equal(P.boundary_edges(faces), [[0, 1], [0, 3], [1, 2], [2, 3]])
    m = trimesh.creation.icosphere(subdivisions=2)
    assert P.boundary_edges(np.asarray(m.faces)).shape == (0, 2)
    assert P.boundary_edges(np.zeros((0, 3), np.int64)).shape == (0, 2)
    # int32 faces of a large mesh: the edge keys are formed in int64 (no overflow)
    big = np.array([[0, 70000, 140000]], dtype=np.int32)
    np.testing.assert_array_equal(P.boundary_edges(big), [[0, 70000], [0, 140000], [70000, 140000]])

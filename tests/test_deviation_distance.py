"""Exact point-to-mesh distance: brute force, analytic truths, precision, bad input."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from wovenscan.deviation import FEATURE_NAMES, MeshDistance, point_to_mesh_distance
from wovenscan.deviation.distance import FEATURE_FACE
from wovenscan.errors import InputError

from _distance_reference import segment_d2 as _segment_d2

#: distances agree with the independent truth to this many times the mesh scale
EXACT_RTOL = 1e-12
#: both search backends must pass every exactness test
BACKENDS = ["numba", "numpy"]


def reference_distance(points, V, F):
    """All-pairs truth by a different algorithm: plane projection + inside test by
    solving for barycentrics, else the nearest of the three edges."""
    p = points[:, None, :]
    a, b, c = V[F[:, 0]][None], V[F[:, 1]][None], V[F[:, 2]][None]
    e1, e2 = b - a, c - a
    n = np.cross(e1, e2)
    n2 = np.einsum("...i,...i->...", n, n)
    # solve (p - a) = s e1 + t e2 + h n  by Cramer's rule
    r = p - a
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.einsum("...i,...i->...", np.cross(r, e2), n) / n2
        t = np.einsum("...i,...i->...", np.cross(e1, r), n) / n2
        h2 = np.einsum("...i,...i->...", r, n) ** 2 / n2
    inside = (n2 > 1e-30 * np.einsum("...i,...i->...", e1, e1) ** 2) & (s >= 0) & (t >= 0) & (s + t <= 1)
    edges = np.minimum(np.minimum(_segment_d2(p, a, b), _segment_d2(p, b, c)), _segment_d2(p, c, a))
    d2 = np.where(inside, np.minimum(h2, edges), edges)
    return np.sqrt(d2.min(axis=1))


def random_mesh(rng, n_vertices=40, n_faces=120):
    V = rng.normal(size=(n_vertices, 3)) * 10.0
    F = np.array([rng.choice(n_vertices, 3, replace=False) for _ in range(n_faces)])
    # degenerate triangles: repeated vertex, collinear, and a sliver
    V = np.vstack([V, [[0, 0, 0], [1, 1, 1], [2, 2, 2], [5, 0, 0], [15, 0, 0], [10, 1e-7, 0]]])
    k = n_vertices
    F = np.vstack([F, [[0, 0, 1], [k, k + 1, k + 2], [k + 3, k + 4, k + 5], [2, 2, 2]]])
    return V, F


def special_points(V, F, rng):
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    on_vertices = V[: len(V) : 3]
    on_edges = 0.5 * (a + b)[::4]
    w = rng.dirichlet([1, 1, 1], len(F))
    on_faces = (w[:, :1] * a + w[:, 1:2] * b + w[:, 2:] * c)[::4]
    return np.vstack([on_vertices, on_edges, on_faces])


@pytest.mark.parametrize("backend", BACKENDS)
def test_matches_brute_force_on_random_meshes_with_degenerate_triangles(rng, backend):
    for trial in range(3):
        V, F = random_mesh(rng)
        P = np.vstack([rng.normal(size=(400, 3)) * 15.0, special_points(V, F, rng)])
        res = point_to_mesh_distance(P, V, F, backend=backend)
        truth = reference_distance(P, V, F)
        scale = np.abs(V).max()
        np.testing.assert_allclose(res.distance, truth, rtol=0, atol=EXACT_RTOL * scale)
        # the closest point lies on the reported face, at the reported distance
        bary = res.barycentric
        assert np.all(bary > -1e-12) and np.allclose(bary.sum(1), 1.0)
        on_face = np.einsum("nk,nkd->nd", bary, V[F[res.face]])
        np.testing.assert_allclose(res.closest, on_face, atol=1e-11 * scale)
        np.testing.assert_allclose(np.linalg.norm(P - res.closest, axis=1), res.distance,
                                   atol=1e-11 * scale)


@pytest.mark.parametrize("backend", BACKENDS)
def test_points_on_vertices_edges_and_faces_have_zero_distance_and_right_feature(rng, backend):
    V, F = trimesh.creation.icosphere(2).vertices * 20.0, trimesh.creation.icosphere(2).faces
    res_v = point_to_mesh_distance(V, V, F, backend=backend)
    assert res_v.distance.max() < 1e-12 * 20
    # a vertex feature, or (rounding) an edge whose closest point is that end vertex
    is_vertex = np.isin(res_v.feature, [1, 2, 3]) | (res_v.barycentric.max(1) > 1 - 1e-12)
    assert is_vertex.all()
    np.testing.assert_allclose(res_v.closest, V, atol=1e-12 * 20)
    mids = 0.5 * (V[F[:, 0]] + V[F[:, 1]])
    res_e = point_to_mesh_distance(mids, V, F, backend=backend)
    assert res_e.distance.max() < 1e-12 * 20
    on_edge = np.isin(res_e.feature, [4, 5, 6]) | (res_e.barycentric.min(1) < 1e-12)
    assert on_edge.all()
    np.testing.assert_allclose(res_e.closest, mids, atol=1e-12 * 20)
    cen = V[F].mean(1)
    res_f = point_to_mesh_distance(cen, V, F, backend=backend)
    assert res_f.distance.max() < 1e-12 * 20
    assert np.all(res_f.feature == 0) and np.array_equal(res_f.face, np.arange(len(F)))
    assert FEATURE_NAMES[0] == "face"


@pytest.mark.parametrize("backend", BACKENDS)
def test_plane_grid_analytic_distance(rng, backend):
    """A triangulated square [0, 10]^2 in z = 0: distance to a rectangle in closed form."""
    n = 21
    x, y = np.meshgrid(np.linspace(0, 10, n), np.linspace(0, 10, n), indexing="ij")
    V = np.stack([x.ravel(), y.ravel(), np.zeros(n * n)], 1)
    idx = np.arange(n * n).reshape(n, n)
    q = np.stack([idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()], 1)
    F = np.vstack([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])
    P = rng.uniform(-5, 15, size=(3000, 3))
    dx = np.maximum(0, np.maximum(-P[:, 0], P[:, 0] - 10))
    dy = np.maximum(0, np.maximum(-P[:, 1], P[:, 1] - 10))
    truth = np.sqrt(dx ** 2 + dy ** 2 + P[:, 2] ** 2)
    res = point_to_mesh_distance(P, V, F, backend=backend)
    np.testing.assert_allclose(res.distance, truth, rtol=0, atol=1e-12 * 10)


@pytest.mark.parametrize("backend", BACKENDS)
def test_inside_convex_polyhedron_is_min_plane_distance(rng, backend):
    """Inside a convex mesh, the distance is the smallest distance to a face plane."""
    m = trimesh.creation.icosphere(3)
    V, F = m.vertices * 30.0, m.faces
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    P = rng.normal(size=(2000, 3))
    P *= (rng.uniform(0, 27, len(P)) / np.linalg.norm(P, axis=1))[:, None]
    off = np.einsum("ij,ij->i", n, V[F[:, 0]])
    truth = (off[None, :] - P @ n.T).min(1)
    assert truth.min() > 0
    res = point_to_mesh_distance(P, V, F, backend=backend)
    np.testing.assert_allclose(res.distance, truth, rtol=0, atol=1e-12 * 30)


def test_mixed_triangle_sizes_use_several_levels_and_stay_exact(rng):
    """Tiny triangles next to huge ones: several radius levels, still exact."""
    fine = trimesh.creation.icosphere(3)
    V1, F1 = fine.vertices * 5.0, fine.faces
    big = trimesh.creation.box(extents=(200.0, 200.0, 1.0))
    V2, F2 = big.vertices + [0, 0, -20.0], big.faces + len(V1)
    V, F = np.vstack([V1, V2]), np.vstack([F1, F2])
    P = rng.uniform(-60, 60, size=(1500, 3))
    truth = reference_distance(P, V, F)
    res = MeshDistance(V, F, backend="numpy").query(P, chunk=256)
    assert len(res.levels) >= 2
    np.testing.assert_allclose(res.distance, truth, rtol=0, atol=1e-12 * 100)
    res = MeshDistance(V, F, backend="numba").query(P)
    np.testing.assert_allclose(res.distance, truth, rtol=0, atol=1e-12 * 100)


@pytest.mark.parametrize("backend", BACKENDS)
def test_large_offset_keeps_precision(rng, backend):
    """1e6 mm offset: same distances to ~1e-9 relative (float32 would lose millimetres)."""
    m = trimesh.creation.icosphere(3)
    V, F = m.vertices * 40.0, m.faces
    P = m.sample(3000, seed=1) * 40.0 + rng.normal(size=(3000, 3)) * 2.0
    base = point_to_mesh_distance(P, V, F, backend=backend).distance
    off = np.array([1e6, -1e6, 1e6])
    shifted = point_to_mesh_distance(P + off, V + off, F, backend=backend)
    keep = base > 0.1
    np.testing.assert_allclose(shifted.distance[keep], base[keep], rtol=1e-9)
    np.testing.assert_allclose(shifted.distance, base, rtol=0, atol=1e-8)


def test_chunking_and_k_do_not_change_the_answer(rng):
    m = trimesh.creation.icosphere(3)
    V, F = m.vertices * 10.0, m.faces
    P = rng.normal(size=(5000, 3)) * 12.0
    idx = MeshDistance(V, F)
    a = idx.query(P)
    b = idx.query(P, chunk=97, k=1)
    c = idx.query(P, chunk=100000, k=32)
    np.testing.assert_array_equal(a.distance, b.distance)
    np.testing.assert_array_equal(a.distance, c.distance)


def test_empty_query_and_bad_input():
    V = np.eye(3)
    F = np.array([[0, 1, 2]])
    assert point_to_mesh_distance(np.zeros((0, 3)), V, F).distance.shape == (0,)
    with pytest.raises(InputError, match=r"faces: the mesh has no triangles"):
        point_to_mesh_distance(np.zeros((1, 3)), V, np.zeros((0, 3), int))
    with pytest.raises(InputError, match=r"faces: face 0 has a vertex index out of range \(indices 0\.\.3, 3 vertices\)"):
        point_to_mesh_distance(np.zeros((1, 3)), V, [[0, 1, 3]])
    with pytest.raises(InputError, match=r"points: 1 non-finite row\(s\) \(NaN first at row 1\)"):
        point_to_mesh_distance([[0, 0, 0], [np.nan, 0, 0]], V, F)
    with pytest.raises(InputError, match=r"points: expected shape \(n, 3\), got \(2,\)"):
        point_to_mesh_distance([0.0, 1.0], V, F)
    with pytest.raises(InputError, match=r"^backend: unknown value 'numbaa' \(did you mean 'numba'\?\); "
                                         r"choose from auto, numba, numpy$"):
        point_to_mesh_distance(np.zeros((1, 3)), V, F, backend="numbaa")
    with pytest.raises(InputError, match=r"^workers: expected -1 \(all cores\) or a positive integer, got 0$"):
        point_to_mesh_distance(np.zeros((1, 3)), V, F, workers=0)
    for backend in BACKENDS:
        assert point_to_mesh_distance(np.zeros((0, 3)), V, F, backend=backend).closest.shape == (0, 3)


def test_inputs_are_not_mutated(rng):
    V, F = random_mesh(rng)
    P = rng.normal(size=(50, 3))
    V0, F0, P0 = V.copy(), F.copy(), P.copy()
    point_to_mesh_distance(P, V, F)
    assert np.array_equal(V, V0) and np.array_equal(F, F0) and np.array_equal(P, P0)


def test_far_queries_over_tiny_triangles_stay_exact(rng):
    """Rounding in the pruning bounds scales with distance^2 / triangle size: far queries
    over micrometre triangles must still find the true closest triangle."""
    n = 25
    x, y = np.meshgrid(np.linspace(0, 0.024, n), np.linspace(0, 0.024, n), indexing="ij")
    z = 1e-4 * np.sin(400 * x) * np.cos(300 * y)
    V = np.stack([x.ravel(), y.ravel(), z.ravel()], 1)
    idx = np.arange(n * n).reshape(n, n)
    q = np.stack([idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()], 1)
    F = np.vstack([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])
    P = np.column_stack([rng.uniform(-0.01, 0.035, 400), rng.uniform(-0.01, 0.035, 400),
                         rng.choice([-1, 1], 400) * 10 ** rng.uniform(-3, 3, 400)])
    truth = reference_distance(P, V, F)
    for backend in BACKENDS:
        res = point_to_mesh_distance(P, V, F, backend=backend)
        np.testing.assert_allclose(res.distance, truth, rtol=1e-12, atol=1e-15)


def _wavy_sheet(n=60):
    x, y = np.meshgrid(np.linspace(0, 30, n), np.linspace(0, 30, n), indexing="ij")
    V = np.stack([x.ravel(), y.ravel(), 2.0 * np.sin(x.ravel() / 3.0) * np.cos(y.ravel() / 4.0)], 1)
    idx = np.arange(n * n).reshape(n, n)
    q = np.stack([idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()], 1)
    return V, np.vstack([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])


def test_backends_agree_bit_for_bit(rng):
    """The compiled BVH and the numpy/KD path run the same kernel on the same centred
    data and both contain the true closest face: identical distances, and identical
    closest points and faces wherever the closest face is unique."""
    V, F = _wavy_sheet()
    V = V + [1e6, 2e5, -3e5]
    P = np.vstack([rng.uniform(V.min(0) - 5, V.max(0) + 5, (4000, 3)),
                   V[rng.choice(len(V), 500)] + rng.normal(size=(500, 3)) * 0.3])
    a = MeshDistance(V, F, backend="numba").query(P, workers=-1)
    b = MeshDistance(V, F, backend="numpy").query(P)
    np.testing.assert_array_equal(a.distance, b.distance)
    same = a.face == b.face
    # a different face only on a tie (equal bits above), at a shared vertex or edge, where
    # the numba backend takes the lowest index
    assert np.all(a.face[~same] < b.face[~same])
    assert np.all(a.feature[~same] != FEATURE_FACE) and np.all(b.feature[~same] != FEATURE_FACE)
    np.testing.assert_array_equal(a.closest[same], b.closest[same])
    np.testing.assert_array_equal(a.barycentric[same], b.barycentric[same])
    np.testing.assert_array_equal(a.feature[same], b.feature[same])
    np.testing.assert_allclose(a.closest, b.closest, rtol=0, atol=1e-12 * 1e6)


def test_numba_ties_go_to_the_lowest_face_index():
    """A query exactly at a mesh vertex is at distance 0 from every incident face (the
    kernel gives exactly 0 there): the reported face is the lowest incident index."""
    m = trimesh.creation.icosphere(2)
    V, F = m.vertices * 20.0, m.faces
    res = point_to_mesh_distance(V, V, F, backend="numba")
    lowest = np.full(len(V), len(F))
    np.minimum.at(lowest, F.ravel(), np.repeat(np.arange(len(F)), 3))
    assert np.all(res.distance == 0.0)
    np.testing.assert_array_equal(res.face, lowest)


def test_numba_result_does_not_depend_on_threads_or_query_order(rng):
    V, F = _wavy_sheet(40)
    P = rng.uniform(V.min(0) - 3, V.max(0) + 3, (3000, 3))
    idx = MeshDistance(V, F, backend="numba")
    a = idx.query(P, workers=1)
    b = idx.query(P, workers=-1)
    perm = rng.permutation(len(P))
    c = idx.query(P[perm], workers=2)
    for name in ("distance", "face", "closest", "barycentric", "feature"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        np.testing.assert_array_equal(getattr(a, name)[perm], getattr(c, name))
    # a few queries (below one work block) take the unsorted path: same answers
    d = idx.query(P[:7])
    np.testing.assert_array_equal(d.distance, a.distance[:7])
    assert idx.n_bvh_nodes > 0 and a.levels == ()


def _wide_leaves(WB, WC):
    """(first, count, box) of every leaf reachable in the 4-wide tree."""
    out, stack = [], [0]
    while stack:
        w = stack.pop()
        for k in range(4):
            kind = WC[w, 4 + k]
            if kind > 0:
                out.append((WC[w, k], kind, WB[w, [k, 4 + k, 8 + k, 12 + k, 16 + k, 20 + k]]))
            elif kind == 0:
                stack.append(WC[w, k])
    return out


@pytest.mark.parametrize("n_faces", [1, 2, 3, 5, 9, 17, 33, 120, 700])
def test_wide_tree_holds_every_triangle_once_inside_its_box(rng, n_faces):
    """The 4-wide tree (any size: a root leaf, partly filled nodes, odd depths) holds
    each triangle in exactly one leaf, and each leaf box bounds its triangles exactly."""
    V = rng.normal(size=(3 * n_faces, 3)) * 10.0
    F = np.arange(3 * n_faces).reshape(-1, 3)
    idx = MeshDistance(V, F, backend="numba")
    WB, WC = idx._wide
    perm = idx._bvh[3]
    leaves = _wide_leaves(WB, WC)
    slots = np.concatenate([np.arange(s, s + c) for s, c, _ in leaves])
    np.testing.assert_array_equal(np.sort(slots), np.arange(n_faces))
    Vc = V - idx.centre
    for s, c, box in leaves:
        pts = Vc[F[perm[s:s + c]].ravel()]
        np.testing.assert_array_equal(box, np.concatenate([pts.min(0), pts.max(0)]))
    # empty slots can never be visited: an infinite box distance
    empty = WC[:, 4:] < 0
    assert np.all(WB[:, :12][np.tile(empty, 3)] == np.inf)


@pytest.mark.parametrize("n_faces", [1, 2, 3, 5, 9, 17, 33, 120, 700])
def test_wide_and_binary_trees_give_the_same_bits(rng, n_faces):
    """bvh_width 4 and 2 traverse different trees over the same leaves: identical
    answers (distance, face with lowest-index ties, closest point, feature), and the
    distances match the brute-force truth, degenerate triangles included."""
    V, F = random_mesh(rng, n_vertices=max(6, n_faces), n_faces=n_faces)
    P = np.vstack([rng.normal(size=(600, 3)) * 15.0, special_points(V, F, rng), V])
    a = MeshDistance(V, F, backend="numba", bvh_width=4).query(P, workers=-1)
    b = MeshDistance(V, F, backend="numba", bvh_width=2).query(P, workers=1)
    for name in ("distance", "face", "closest", "barycentric", "feature"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    truth = reference_distance(P, V, F)
    np.testing.assert_allclose(a.distance, truth, rtol=0, atol=EXACT_RTOL * np.abs(V).max())


def test_wide_tree_matches_numpy_backend_on_a_large_offset_sheet(rng):
    """Many queries (several blocks, sorted path) on a sheet at 1e6 mm: the 4-wide
    traversal gives the numpy backend's distances bit for bit."""
    V, F = _wavy_sheet(80)
    V = V + [1e6, -1e6, 5e5]
    P = np.vstack([V[rng.choice(len(V), 6000)] + rng.normal(size=(6000, 3)) * 0.5,
                   rng.uniform(V.min(0) - 10, V.max(0) + 10, (3000, 3))])
    a = MeshDistance(V, F, backend="numba", bvh_width=4).query(P, workers=-1)
    b = MeshDistance(V, F, backend="numpy").query(P)
    np.testing.assert_array_equal(a.distance, b.distance)


def test_morton_codes_interleave_the_quantised_axes(rng):
    """The table-driven Morton code equals the bit-by-bit interleave (x in bit 0)."""
    from wovenscan.deviation import _bvh
    P = rng.normal(size=(2000, 3))
    P[:5] = [[-1e9, 0, 0], [1e9, 0, 0], [0, 0, 0], [0.3, 0.2, 0.1], [-9, 9, -9]]
    lo = np.array([-2.0, -2.0, -2.0])
    scale = 1023.0 / 4.0
    k = np.clip(np.floor((P - lo) * scale), 0, 1023).astype(np.int64)
    ref = np.zeros(len(P), np.int64)
    for bit in range(10):
        for ax in range(3):
            ref |= ((k[:, ax] >> bit) & 1) << (3 * bit + ax)
    np.testing.assert_array_equal(_bvh.morton_codes(P, lo, scale), ref)


def test_bad_bvh_width():
    with pytest.raises(InputError, match=r"^bvh_width: unknown value 3; choose from 4, 2$"):
        MeshDistance(np.eye(3), [[0, 1, 2]], bvh_width=3)


@pytest.mark.parametrize("backend", BACKENDS)
def test_sliver_triangles_give_the_plane_distance(rng, backend):
    """Thin triangles (height 1e-4 .. 1e-7 of the length), randomly rotated: points on
    them, or off them along the normal by h, are at distance |h|. (Ericson's
    barycentrics square the sliver's conditioning and misplace such points by up to
    1e-3 of the length; the sliver path does not.)"""
    from scipy.spatial.transform import Rotation
    tris = []
    for height in (1e-3, 1e-5, 1e-7):
        tri = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [rng.uniform(1, 9), height, 0.0]])
        tris.append(tri)
    for k, tri in enumerate(tris):
        R = Rotation.from_rotvec(rng.normal(size=3)).as_matrix() if k < 2 else np.eye(3)
        V = tri @ R.T + rng.normal(size=3) * 5.0
        F = np.array([[0, 1, 2]])
        n = np.cross(V[1] - V[0], V[2] - V[0])
        n /= np.linalg.norm(n)
        w = rng.dirichlet([1, 1, 1], 400)
        h = np.concatenate([np.zeros(200), rng.uniform(-2, 2, 200)])
        P = w @ V + h[:, None] * n
        res = point_to_mesh_distance(P, V, F, backend=backend)
        # exact plane distance up to the sliver's own conditioning (normal direction
        # known to ~1e-16 length / height)
        tol = 1e-15 * 10.0 / max(tri[2, 1], 1e-3) * 10.0 + 1e-12 * 10.0
        np.testing.assert_allclose(res.distance, np.abs(h), rtol=0, atol=tol)

"""Face (vector) areas and area-weighted vertex normals."""

from __future__ import annotations

import numpy as np
import pytest

from dentfair_usd.core import synthetic
from dentfair_usd.core.normals import (
    carry_normals,
    face_areas,
    face_vector_areas,
    vertex_normals,
)
from dentfair_usd.core.topology import MeshTopology


def _cube(size=1.0):
    """Unit cube, 6 quads wound counter-clockwise seen from outside."""
    p = size * np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
    # vertex index = 4 x + 2 y + z
    quads = [
        [0, 1, 3, 2],  # x = 0, normal -x
        [4, 6, 7, 5],  # x = 1, +x
        [0, 4, 5, 1],  # y = 0, -y
        [2, 3, 7, 6],  # y = 1, +y
        [0, 2, 6, 4],  # z = 0, -z
        [1, 5, 7, 3],  # z = 1, +z
    ]
    return p, np.full(6, 4), np.array(quads).ravel()


def test_cube_face_vector_areas_point_outward():
    p, c, i = _cube(2.0)
    topo = MeshTopology(8, c, i)
    fva = face_vector_areas(p, topo)
    expect = 4.0 * np.array([[-1, 0, 0], [1, 0, 0], [0, -1, 0], [0, 1, 0], [0, 0, -1], [0, 0, 1]])
    np.testing.assert_allclose(fva, expect, atol=1e-12)
    np.testing.assert_allclose(face_areas(p, topo), 4.0)


def test_cube_corner_normal_is_the_diagonal():
    p, c, i = _cube()
    topo = MeshTopology(8, c, i)
    n = vertex_normals(p, topo)
    centre = p - 0.5
    np.testing.assert_allclose(n, centre / np.linalg.norm(centre, axis=1, keepdims=True),
                               atol=1e-12)


def test_area_weighting():
    # Vertex 0 is shared by a big square in z = 0 (area 4) and a small right triangle in the
    # plane x = 0 (area 0.5): the normal is the normalised sum of the vector areas.
    p = np.array([[0, 0, 0], [2, 0, 0], [2, 2, 0], [0, 2, 0], [0, 0, 1.0]], float)
    topo = MeshTopology(5, np.array([4, 3]), np.array([0, 1, 2, 3, 0, 3, 4]))
    n = vertex_normals(p, topo)
    # Triangle (0, 3, 4): (p3 - p0) x (p4 - p0) / 2 = (2, 0, 0) ... / 2 -> (1, 0, 0).
    expect = np.array([1.0, 0.0, 4.0]) / np.hypot(1.0, 4.0)
    np.testing.assert_allclose(n[0], expect, atol=1e-12)
    np.testing.assert_allclose(n[1], [0, 0, 1], atol=1e-12)  # only the square


def test_newell_area_of_ngon_and_warped_quad():
    ang = np.linspace(0, 2 * np.pi, 7)[:-1]
    hexagon = np.stack([np.cos(ang), np.sin(ang), np.full(6, 3.0)], axis=1)  # off-origin
    topo = MeshTopology(6, np.array([6]), np.arange(6))
    assert face_areas(hexagon, topo)[0] == pytest.approx(1.5 * np.sqrt(3))
    # Warped quad: vector area equals the sum of the two triangles' vector areas.
    q = np.array([[0, 0, 0], [1, 0, 0.2], [1, 1, 0], [0, 1, 0.3]], float)
    tq = MeshTopology(4, np.array([4]), np.arange(4))
    t1 = 0.5 * np.cross(q[1] - q[0], q[2] - q[0])
    t2 = 0.5 * np.cross(q[2] - q[0], q[3] - q[0])
    np.testing.assert_allclose(face_vector_areas(q, tq)[0], t1 + t2, atol=1e-12)


def test_left_handed_flips_exactly():
    p, c, i = synthetic.sphere(12, 24)
    topo = MeshTopology(len(p), c, i)
    n = vertex_normals(p, topo)
    assert np.all(np.einsum("ij,ij->i", n, p) > 0.99)  # outward on the unit sphere
    np.testing.assert_array_equal(vertex_normals(p, topo, left_handed=True), -n)


def test_zero_for_isolated_and_zero_area_vertices():
    p = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [7, 7, 7], [2, 0, 0], [3, 0, 0], [4, 0, 0],
                  [9, 9, 9]], float)
    # Triangle 0-1-2; vertex 3 only on a 2-gon; 4-5-6 a collinear (zero-area) triangle;
    # vertex 7 isolated.
    topo = MeshTopology(8, np.array([3, 3, 2]), np.array([0, 1, 2, 4, 5, 6, 0, 3]))
    n = vertex_normals(p, topo)
    np.testing.assert_allclose(n[:3], [[0, 0, 1]] * 3, atol=1e-12)
    assert np.all(n[3:] == 0)
    assert np.all(np.isfinite(n))
    np.testing.assert_allclose(face_areas(p, topo), [0.5, 0.0, 0.0], atol=1e-12)


def test_sheet_normals_and_unit_length():
    p, c, i = synthetic.irregular_sheet(400)
    topo = MeshTopology(len(p), c, i)
    n = vertex_normals(p, topo)
    np.testing.assert_allclose(n, np.tile([0, 0, 1.0], (len(p), 1)), atol=1e-12)
    p2 = p + np.random.default_rng(0).normal(0, 0.01, p.shape)
    np.testing.assert_allclose(np.linalg.norm(vertex_normals(p2, topo), axis=1), 1.0)


def _bumped_sheet(n=15):
    """A flat sheet and the same sheet with a bump over a few vertices near its middle."""
    pts, counts, indices = synthetic.sheet(n, n, size=2.0)
    after = pts.copy()
    r2 = np.sum(pts[:, :2] ** 2, axis=1)
    near = r2 < 0.1
    after[near, 2] += 0.2 * (0.1 - r2[near])
    return pts, after, MeshTopology(len(pts), counts, indices), near


@pytest.mark.parametrize("interpolation", ["vertex", "faceVarying", "uniform"])
def test_carry_normals_follows_the_surface_and_leaves_the_rest(interpolation):
    """Geometric normals carried from the flat sheet to the bumped one are the bumped sheet's
    own; a constant offset from them (a custom normal) is kept; what the bump does not reach
    is the same bits."""
    before, after, topo, near = _bumped_sheet()
    idx = topo.face_vertex_indices

    def geometric(pts):
        if interpolation == "uniform":
            f = face_vector_areas(pts, topo)
            return f / np.linalg.norm(f, axis=1, keepdims=True)
        n = vertex_normals(pts, topo)
        return n[idx] if interpolation == "faceVarying" else n

    authored = geometric(before).astype(np.float32)
    carried = carry_normals(authored, interpolation, before, after, topo)
    assert carried.dtype == np.float32 and carried.shape == authored.shape
    np.testing.assert_allclose(carried, geometric(after), atol=2e-6)
    # the rows the bump cannot reach: no moved vertex on any face around them
    hit = np.isin(np.arange(topo.n_faces), topo.corner_face[near[idx]])  # faces that moved
    ring = np.zeros(topo.n_vertices, bool)
    ring[idx[hit[topo.corner_face]]] = True  # vertices of those faces
    far = {"vertex": ~ring, "faceVarying": ~ring[idx], "uniform": ~hit}[interpolation]
    assert far.sum() > 0.5 * far.size
    assert carried[far].tobytes() == authored[far].tobytes()
    assert np.abs(carried[~far] - authored[~far]).max() > 0.05  # the bump turned them
    # a custom normal, tilted off the geometric one, keeps its tilt on the moved surface
    tilt = np.array([[1, 0, 0], [0, np.cos(0.3), -np.sin(0.3)], [0, np.sin(0.3), np.cos(0.3)]])
    custom = (authored.astype(np.float64) @ tilt.T)
    out = carry_normals(custom, interpolation, before, after, topo)
    cos = lambda a, b: np.sum(a * b, axis=1)  # noqa: E731
    np.testing.assert_allclose(cos(out, geometric(after)), cos(custom, authored), atol=1e-6)


def test_carry_normals_checks_its_input():
    before, after, topo, _ = _bumped_sheet(5)
    n = vertex_normals(before, topo)
    assert carry_normals(n, "varying", before, before, topo).tobytes() == n.tobytes()
    with pytest.raises(ValueError, match="constant"):
        carry_normals(n[:1], "constant", before, after, topo)
    with pytest.raises(ValueError, match="shape"):
        carry_normals(n[:-1], "vertex", before, after, topo)

"""MeshTopology: edges, umbrella (boundary included), corners, fans, validation, rings."""

from __future__ import annotations

import numpy as np
import pytest

from dentfair_usd.core import synthetic
from dentfair_usd.core.topology import MeshTopology, graph_rings, graph_row_max

from .conftest import strip_graph


def _grid(nu=3, nv=3):
    p, c, i = synthetic.sheet(nu, nv)
    return MeshTopology(len(p), c, i)


def test_edges_unique_sorted_and_counted():
    topo = _grid(3, 3)  # 2 x 2 quads: 12 edges
    e = topo.edges
    assert e.shape == (12, 2)
    assert np.all(e[:, 0] < e[:, 1])
    assert len({tuple(x) for x in e}) == 12
    # Closed torus quad grid: E = 2 V.
    p, c, i = synthetic.torus(10, 6)
    t = MeshTopology(len(p), c, i)
    assert t.n_edges == 2 * len(p)
    assert np.all(t.degree == 4)


def test_umbrella_includes_boundary_vertices_neighbours():
    topo = _grid(3, 3)  # vertex i * 3 + j
    assert topo.degree.tolist() == [2, 3, 2, 3, 4, 3, 2, 3, 2]
    ptr, idx = topo.umbrella_indptr, topo.umbrella_indices
    assert idx[ptr[0]:ptr[1]].tolist() == [1, 3]  # corner: both boundary edges
    assert idx[ptr[1]:ptr[2]].tolist() == [0, 2, 4]  # edge vertex: both boundary neighbours
    # A lone triangle: every vertex sees the other two (a directed half-edge umbrella would
    # give each only one).
    t = MeshTopology(3, [3], [0, 1, 2])
    assert t.degree.tolist() == [2, 2, 2]
    assert t.boundary_vertices.all()
    # CSR consistency: rows expanded, edge ids point at the right edge, adjacency symmetric.
    rows = topo.umbrella_rows
    ends = topo.edges[topo.umbrella_edge]
    assert np.all(np.sort(ends, 1) == np.sort(np.stack([rows, idx], 1), 1))
    adj = topo.adjacency
    assert (adj != adj.T).nnz == 0 and adj.sum() == 2 * topo.n_edges


def test_boundary_vertices_of_sheet_and_closed_torus():
    topo = _grid(4, 5)
    on = topo.boundary_vertices.reshape(4, 5)
    expect = np.ones((4, 5), bool)
    expect[1:-1, 1:-1] = False
    assert np.array_equal(on, expect)
    p, c, i = synthetic.torus(8, 5)
    assert not MeshTopology(len(p), c, i).boundary_vertices.any()


def test_isolated_vertices():
    topo = MeshTopology(6, [3], [0, 1, 2])  # 3, 4, 5 unreferenced
    assert topo.degree.tolist() == [2, 2, 2, 0, 0, 0]
    assert topo.adjacency.shape == (6, 6)
    assert topo.adjacency[4].nnz == 0
    assert topo.rings(np.array([0])).tolist() == [0, 1, 1, -1, -1, -1]
    assert not topo.boundary_vertices[3:].any()


def test_repeated_faces_and_repeated_vertices():
    # The same triangle twice: edges not duplicated, areas counted per repetition.
    t = MeshTopology(3, [3, 3], [0, 1, 2, 0, 1, 2])
    assert t.n_edges == 3
    assert t.degree.tolist() == [2, 2, 2]
    np.testing.assert_allclose(t.edge_face_areas(np.array([0.5, 0.5])), [1.0, 1.0, 1.0])
    # The edges of a repeated face are used twice: not boundary.
    assert not t.boundary_vertices.any()
    # A quad with a repeated vertex (collapsed to a triangle) has no self edge.
    q = MeshTopology(3, [4], [0, 1, 1, 2])
    assert q.n_edges == 3
    assert (q.corner_edge == -1).sum() == 1
    assert np.all(q.edges[:, 0] != q.edges[:, 1])
    # Fully collapsed face: no edges at all, nothing crashes.
    z = MeshTopology(2, [4], [1, 1, 1, 1])
    assert z.n_edges == 0 and z.degree.tolist() == [0, 0]


def test_ngons_corners_and_fan():
    # A pentagon and a triangle sharing the edge (0, 4) -> corner order matters.
    topo = MeshTopology(6, [5, 3], [0, 1, 2, 3, 4, 4, 5, 0])
    assert topo.n_edges == 5 + 2
    assert topo.face_offsets.tolist() == [0, 5, 8]
    assert topo.corner_face.tolist() == [0, 0, 0, 0, 0, 1, 1, 1]
    assert topo.corner_next.tolist() == [1, 2, 3, 4, 0, 6, 7, 5]
    assert np.array_equal(topo.corner_prev[topo.corner_next], np.arange(8))
    assert topo.triangles.tolist() == [[0, 1, 2], [0, 2, 3], [0, 3, 4], [4, 5, 0]]
    assert topo.triangle_face.tolist() == [0, 0, 0, 1]
    # A 2-corner "face" contributes an edge but no triangle.
    s = MeshTopology(3, [2, 3], [0, 1, 0, 1, 2])
    assert s.n_edges == 3 and len(s.triangles) == 1


def test_edge_face_areas_sums_both_sides():
    topo = _grid(3, 3)
    w = topo.edge_face_areas(np.array([1.0, 2.0, 3.0, 4.0]))
    interior = ~(topo.boundary_vertices[topo.edges].all(axis=1))
    assert sorted(w[interior].tolist()) == [3.0, 4.0, 6.0, 7.0]  # shared by two quads
    assert w.sum() == pytest.approx(4 * (1 + 2 + 3 + 4))  # each quad has 4 edges


@pytest.mark.parametrize("counts, indices, n, match", [
    ([3, 3], [0, 1, 2, 0, 1], 3, "sums to 6"),
    ([4], [0, 1, 2], 3, "sums to 4"),
    ([3], [0, 1, 3], 3, "outside"),
    ([3], [0, -1, 2], 3, "outside"),
    ([-3], [], 3, "negative"),
    ([3.0], [0, 1, 2], 3, "integers"),
    ([3], [0.0, 1.0, 2.0], 3, "integers"),
    ([[3]], [0, 1, 2], 3, "one-dimensional"),
])
def test_invalid_topology_raises(counts, indices, n, match):
    with pytest.raises(ValueError, match=match):
        MeshTopology(n, np.array(counts), np.array(indices))


def test_error_names_the_bad_index():
    with pytest.raises(ValueError, match="holds 7, outside \\[0, 4\\)"):
        MeshTopology(4, np.array([3]), np.array([0, 7, 2]))


def test_empty_mesh():
    topo = MeshTopology(0, np.zeros(0, np.int64), np.zeros(0, np.int64))
    assert topo.n_faces == 0 and topo.n_edges == 0
    assert topo.umbrella_indptr.tolist() == [0]


def test_rings_hop_distance_and_mask():
    topo = _grid(1 + 1, 6)  # a 2 x 6 strip: vertex i * 6 + j
    r = topo.rings(np.array([0]))
    assert r.reshape(2, 6).tolist() == [[0, 1, 2, 3, 4, 5], [1, 2, 3, 4, 5, 6]]
    mask = np.ones(12, bool)
    mask[[3, 9]] = False  # cut the strip at column 3
    r = topo.rings(np.array([0]), mask)
    assert r.reshape(2, 6).tolist() == [[0, 1, 2, -1, -1, -1], [1, 2, 3, -1, -1, -1]]
    assert topo.rings(np.array([], np.int64)).tolist() == [-1] * 12
    # Several seeds: distance to the nearest.
    assert topo.rings(np.array([0, 5])).reshape(2, 6)[0].tolist() == [0, 1, 2, 2, 1, 0]


def test_graph_rings_count_hops_and_mark_unreached():
    adj, x = strip_graph(20, 3)
    seeds = np.flatnonzero(x == 5)
    np.testing.assert_array_equal(graph_rings(adj, seeds), np.abs(x - 5))
    cut = adj.tolil()
    cut[:, x == 10] = 0
    cut[x == 10, :] = 0
    ring = graph_rings(cut.tocsr(), seeds)
    assert np.all(ring[x >= 10] == -1) and np.all(ring[x < 10] == np.abs(x - 5)[x < 10])
    assert np.all(graph_rings(adj, np.zeros(0, dtype=int)) == -1)


def test_graph_row_max_reads_each_rows_columns_and_gives_empty_rows_zero():
    import scipy.sparse as sp

    # Rows 1 and 3 empty (3 at the end); stored values are ignored.
    pattern = sp.csr_matrix((np.full(4, 7.0), ([0, 0, 2, 2], [1, 3, 0, 2])), shape=(4, 4))
    values = np.array([-2.0, 0.5, -1.0, 0.25])
    np.testing.assert_array_equal(graph_row_max(values, pattern), [0.5, 0.0, -1.0, 0.0])


def test_index_mask_marks_the_given_vertices_only():
    from dentfair_usd.core.topology import index_mask

    m = index_mask(np.array([3, 0, 3]), 5)
    assert m.dtype == bool and m.tolist() == [True, False, False, True, False]
    assert not index_mask(np.array([], dtype=int), 4).any()

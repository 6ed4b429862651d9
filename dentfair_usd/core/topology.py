"""Polygon mesh topology, computed once per mesh and reused for every frame.

The topology holds only integer structure (no positions), so one instance serves all frames of
a cache whose ``faceVertexCounts``/``faceVertexIndices`` do not change.  Derived structures are
built lazily and cached, as in trimesh.

Conventions
-----------
* Faces are given as in ``UsdGeom.Mesh``: ``face_vertex_counts`` (F,) and the flat
  ``face_vertex_indices`` (K,) with ``K == face_vertex_counts.sum()``.
* A *corner* is one entry of ``face_vertex_indices``; corner ``k`` belongs to face
  ``corner_face[k]`` and is followed in that face by corner ``corner_next[k]``.
* Edges are unique, undirected, stored as ``(i, j)`` with ``i < j``.  A face that repeats a
  vertex (a degenerate quad collapsed to a triangle, say) contributes no self edge.
* The umbrella of a vertex is every vertex sharing an edge with it, boundary vertices included
  (unlike libraries that build it from directed half-edges).
"""

from __future__ import annotations

from functools import cached_property

import numpy as np
import scipy.sparse as sp

__all__ = ["MeshTopology", "graph_rings", "graph_row_max", "index_mask"]


def index_mask(index: np.ndarray, n: int) -> np.ndarray:
    """(n,) bool, True at ``index``."""
    out = np.zeros(n, dtype=bool)
    out[index] = True
    return out


def graph_rings(adjacency: sp.spmatrix, seeds: np.ndarray) -> np.ndarray:
    """Hop distance (ring number) from a seed set over a graph.

    Parameters
    ----------
    adjacency : (M, M) sparse, symmetric
    seeds : (S,) int
        Ring-0 vertices.

    Returns
    -------
    (M,) int64, -1 where unreached.
    """
    from scipy.sparse.csgraph import dijkstra

    seeds = np.asarray(seeds, dtype=np.int64)
    out = np.full(adjacency.shape[0], -1, dtype=np.int64)
    if seeds.size == 0:
        return out
    dist = dijkstra(adjacency, directed=False, indices=seeds, unweighted=True, min_only=True)
    reached = np.isfinite(dist)
    out[reached] = dist[reached].astype(np.int64)
    return out


def graph_row_max(values: np.ndarray, pattern: sp.csr_matrix) -> np.ndarray:
    """Largest of ``values`` over each row's columns of a CSR pattern (its stored values are
    not read); 0 for an empty row.

    One ``np.maximum.reduceat`` over the rows, about 7x faster than a masked sparse row max.

    Parameters
    ----------
    values : (M,) float
    pattern : (R, M) CSR

    Returns
    -------
    (R,) float64
    """
    starts, has = pattern.indptr[:-1], np.diff(pattern.indptr) > 0
    out = np.zeros(pattern.shape[0])
    out[has] = np.maximum.reduceat(np.asarray(values, dtype=np.float64)[pattern.indices],
                                   starts[has])
    return out


class MeshTopology:
    """Integer topology of a polygon mesh (triangles, quads, n-gons) and cached derivations.

    Parameters
    ----------
    n_vertices : int
        Number of points N. Vertices no face references are allowed (isolated vertices).
    face_vertex_counts : (F,) int array
        Vertices per face; faces with fewer than 3 vertices contribute edges but no area.
    face_vertex_indices : (K,) int array
        Flat vertex indices, ``K == face_vertex_counts.sum()``, each in ``[0, N)``.

    Raises
    ------
    ValueError
        If the arrays are not integer, the counts are negative, do not sum to K, or an index is
        out of range.
    """

    def __init__(
        self,
        n_vertices: int,
        face_vertex_counts: np.ndarray,
        face_vertex_indices: np.ndarray,
    ) -> None:
        counts = np.asarray(face_vertex_counts)
        indices = np.asarray(face_vertex_indices)
        for name, arr in (("face_vertex_counts", counts), ("face_vertex_indices", indices)):
            if arr.ndim != 1:
                raise ValueError(f"{name} must be one-dimensional, got shape {arr.shape}")
            if arr.size and not np.issubdtype(arr.dtype, np.integer):
                raise ValueError(f"{name} must hold integers, got dtype {arr.dtype}")
        counts = counts.astype(np.int64, copy=False)
        indices = indices.astype(np.int64, copy=False)
        if counts.size and counts.min() < 0:
            raise ValueError("face_vertex_counts has a negative count")
        if int(counts.sum()) != indices.size:
            raise ValueError(
                f"face_vertex_counts sums to {int(counts.sum())} but face_vertex_indices "
                f"has {indices.size} entries"
            )
        if indices.size and (indices.min() < 0 or indices.max() >= n_vertices):
            bad = indices[(indices < 0) | (indices >= n_vertices)][0]
            raise ValueError(
                f"face_vertex_indices holds {int(bad)}, outside [0, {n_vertices}) for "
                f"{n_vertices} points"
            )
        self.n_vertices = int(n_vertices)
        self.face_vertex_counts = counts
        self.face_vertex_indices = indices

    # ------------------------------------------------------------------ faces and corners
    @property
    def n_faces(self) -> int:
        return int(self.face_vertex_counts.size)

    @cached_property
    def face_offsets(self) -> np.ndarray:
        """(F+1,) int64: corners of face f are ``face_offsets[f]:face_offsets[f+1]``."""
        return np.concatenate([[0], np.cumsum(self.face_vertex_counts)])

    @cached_property
    def corner_face(self) -> np.ndarray:
        """(K,) int64: the face of every corner."""
        return np.repeat(np.arange(self.n_faces, dtype=np.int64), self.face_vertex_counts)

    @cached_property
    def corner_next(self) -> np.ndarray:
        """(K,) int64: the next corner of the same face (cyclic)."""
        k = np.arange(self.face_vertex_indices.size, dtype=np.int64)
        start = self.face_offsets[:-1][self.corner_face]
        count = self.face_vertex_counts[self.corner_face]
        return start + (k - start + 1) % np.maximum(count, 1)

    @cached_property
    def corner_prev(self) -> np.ndarray:
        """(K,) int64: the previous corner of the same face (cyclic)."""
        prev = np.empty_like(self.corner_next)
        prev[self.corner_next] = np.arange(self.corner_next.size, dtype=np.int64)
        return prev

    @cached_property
    def triangles(self) -> np.ndarray:
        """(T, 3) int64 vertex indices of a fan triangulation of every face with >= 3 corners."""
        return self.face_vertex_indices[self.triangle_corners]

    @cached_property
    def triangle_corners(self) -> np.ndarray:
        """(T, 3) int64 corner indices of the fan triangulation (corner 0 of the face first)."""
        counts = self.face_vertex_counts
        n_tri = np.maximum(counts - 2, 0)
        tri_face = np.repeat(np.arange(self.n_faces, dtype=np.int64), n_tri)
        # Position of each triangle inside its face's fan: 0 .. count-3.
        first_tri = np.concatenate([[0], np.cumsum(n_tri)])[:-1]
        local = np.arange(tri_face.size, dtype=np.int64) - first_tri[tri_face]
        base = self.face_offsets[:-1][tri_face]
        return np.stack([base, base + local + 1, base + local + 2], axis=1)

    @cached_property
    def triangle_face(self) -> np.ndarray:
        """(T,) int64: the polygon each fan triangle came from."""
        return self.corner_face[self.triangle_corners[:, 0]]

    # ------------------------------------------------------------------ edges
    @cached_property
    def _edge_data(self) -> tuple[np.ndarray, np.ndarray]:
        a = self.face_vertex_indices
        b = a[self.corner_next]
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        key = lo * self.n_vertices + hi
        valid = lo != hi  # a repeated vertex in a face is not an edge
        uniq, inverse = np.unique(key[valid], return_inverse=True)
        corner_edge = np.full(a.size, -1, dtype=np.int64)
        corner_edge[valid] = inverse
        edges = np.stack([uniq // self.n_vertices, uniq % self.n_vertices], axis=1)
        return edges.astype(np.int64), corner_edge

    @cached_property
    def edges(self) -> np.ndarray:
        """(E, 2) int64 unique undirected edges, ``edges[:, 0] < edges[:, 1]``."""
        return self._edge_data[0]

    @cached_property
    def corner_edge(self) -> np.ndarray:
        """(K,) int64: edge from corner k to its next corner, or -1 for a degenerate pair."""
        return self._edge_data[1]

    @property
    def n_edges(self) -> int:
        return int(self.edges.shape[0])

    # ------------------------------------------------------------------ umbrella (CSR)
    @cached_property
    def _umbrella(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        e = self.edges
        rows = np.concatenate([e[:, 0], e[:, 1]])
        cols = np.concatenate([e[:, 1], e[:, 0]])
        eid = np.concatenate([np.arange(len(e)), np.arange(len(e))]).astype(np.int64)
        order = np.lexsort((cols, rows))
        rows, cols, eid = rows[order], cols[order], eid[order]
        indptr = np.zeros(self.n_vertices + 1, dtype=np.int64)
        np.add.at(indptr, rows + 1, 1)
        return np.cumsum(indptr), cols, eid

    @property
    def umbrella_indptr(self) -> np.ndarray:
        """(N+1,) int64 CSR row pointer of the umbrella."""
        return self._umbrella[0]

    @property
    def umbrella_indices(self) -> np.ndarray:
        """(2E,) int64 neighbour of every umbrella entry (sorted within a row)."""
        return self._umbrella[1]

    @property
    def umbrella_edge(self) -> np.ndarray:
        """(2E,) int64 edge id of every umbrella entry."""
        return self._umbrella[2]

    @cached_property
    def umbrella_rows(self) -> np.ndarray:
        """(2E,) int64 owning vertex of every umbrella entry (the CSR row, expanded)."""
        return np.repeat(np.arange(self.n_vertices, dtype=np.int64), np.diff(self.umbrella_indptr))

    @cached_property
    def degree(self) -> np.ndarray:
        """(N,) int64 number of umbrella neighbours (0 for an isolated vertex)."""
        return np.diff(self.umbrella_indptr)

    @cached_property
    def adjacency(self) -> sp.csr_matrix:
        """(N, N) CSR matrix with a 1 for every umbrella entry, symmetric."""
        data = np.ones(self.umbrella_indices.size, dtype=np.float64)
        return sp.csr_matrix(
            (data, self.umbrella_indices, self.umbrella_indptr),
            shape=(self.n_vertices, self.n_vertices),
        )

    @cached_property
    def boundary_vertices(self) -> np.ndarray:
        """(N,) bool: vertex on an edge used by exactly one face side (an open boundary)."""
        ce = self.corner_edge
        uses = np.bincount(ce[ce >= 0], minlength=self.n_edges)
        return index_mask(self.edges[uses == 1].ravel(), self.n_vertices)

    def edge_face_areas(self, face_areas: np.ndarray) -> np.ndarray:
        """Sum of the areas of the faces sharing each edge.

        Parameters
        ----------
        face_areas : (F,) float
            Area of every face (see :func:`dentfair_usd.core.normals.face_areas`).

        Returns
        -------
        (E,) float64
            Taubin's per-edge weight before normalisation; a face repeated in the input counts
            once per repetition.
        """
        ce = self.corner_edge
        ok = ce >= 0
        return np.bincount(
            ce[ok], weights=face_areas[self.corner_face[ok]], minlength=self.n_edges
        ).astype(np.float64)

    def rings(self, seeds: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
        """Hop distance (ring number) from a seed set over the umbrella graph.

        Parameters
        ----------
        seeds : (S,) int
            Ring-0 vertices.
        mask : (N,) bool, optional
            Vertices the front may enter; others stay unreached.

        Returns
        -------
        (N,) int64
            Ring index of every vertex, -1 where unreached.
        """
        graph = self.adjacency
        if mask is not None:
            keep = mask.astype(np.float64)
            graph = (sp.diags(keep) @ graph @ sp.diags(keep)).tocsr()
        return graph_rings(graph, seeds)

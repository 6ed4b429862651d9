"""Curvature on polygon meshes: the fast umbrella estimate (eq. 8) and Taubin's tensor (eqs. 5-7).

Sign convention (used everywhere in the package)
------------------------------------------------
With unit normals ``n`` (right-handed winding, outward on a closed surface), the normal
curvature along an edge is ``k_ij = 2 n_i . (p_j - p_i) / |p_j - p_i|^2``. It is **positive
where the surface bends toward its normal** (concave: the floor of a dent, the inside of a
valley) and **negative where it bends away** (convex: a sphere of radius R with outward normals
has k = -1/R everywhere, a cylinder has k = -1/R around and 0 along its axis). Principal
curvatures are ordered ``k1 >= k2``: ``k1``/``d1`` is the most concave direction (across a dent's
valley), ``k2``/``d2`` the most convex (across a wrinkle's ridge).
"""

from __future__ import annotations

import numpy as np

from .topology import MeshTopology

__all__ = [
    "edge_normal_curvatures",
    "fast_curvature",
    "tangent_basis",
    "taubin_tensor",
    "principal_curvatures",
    "eig_sym2",
]


def edge_normal_curvatures(
    points: np.ndarray, topo: MeshTopology, normals: np.ndarray, rows: np.ndarray | None = None
) -> np.ndarray:
    """Eq. 8 normal curvature ``k_ij`` for umbrella entries.

    Parameters
    ----------
    points : (N, 3) float
    topo : MeshTopology
    normals : (N, 3) float, unit
    rows : (M,) int, optional
        Umbrella entry indices (positions in ``topo.umbrella_indices``); all entries if omitted.

    Returns
    -------
    (M,) float64, in 1/length units; 0 for zero-length edges.
    """
    i = topo.umbrella_rows if rows is None else topo.umbrella_rows[rows]
    j = topo.umbrella_indices if rows is None else topo.umbrella_indices[rows]
    d = points[j] - points[i]
    l2 = np.einsum("ij,ij->i", d, d)
    num = 2.0 * np.einsum("ij,ij->i", normals[i], d)
    return np.divide(num, l2, out=np.zeros_like(l2), where=l2 > 0)


def fast_curvature(points: np.ndarray, topo: MeshTopology, normals: np.ndarray) -> np.ndarray:
    """Cheap per-vertex curvature: the mean of the eq. 8 curvatures over the umbrella.

    Approximates the mean curvature ``(k1 + k2) / 2`` (same sign convention: positive concave).

    Returns
    -------
    (N,) float64, 0 for isolated vertices.
    """
    k = edge_normal_curvatures(points, topo, normals)
    s = np.bincount(topo.umbrella_rows, weights=k, minlength=topo.n_vertices)
    deg = topo.degree
    return np.divide(s, deg, out=np.zeros(topo.n_vertices), where=deg > 0)


def tangent_basis(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit tangents ``(b1, b2)``, each (M, 3), with ``b1 x b2 = n``; arbitrary for n = 0."""
    n = np.asarray(normals, dtype=np.float64)
    axis = np.zeros_like(n)
    axis[np.arange(len(n)), np.argmin(np.abs(n), axis=1)] = 1.0
    b1 = np.cross(n, axis)
    norm = np.linalg.norm(b1, axis=1, keepdims=True)
    b1 = np.divide(b1, norm, out=np.tile([1.0, 0.0, 0.0], (len(n), 1)), where=norm > 0)
    b2 = np.cross(n, b1)
    return b1, b2


def eig_sym2(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, ...]:
    """Eigen-decomposition of symmetric 2x2 matrices ``[[a, b], [b, c]]``, vectorised.

    Returns
    -------
    lam1, lam2 : (M,) float64, ``lam1 >= lam2``
    v1 : (M, 2) float64
        Unit eigenvector of ``lam1`` (the other is its perpendicular).
    """
    half_tr = 0.5 * (a + c)
    diff = 0.5 * (a - c)
    r = np.hypot(diff, b)
    lam1, lam2 = half_tr + r, half_tr - r
    theta = 0.5 * np.arctan2(2.0 * b, a - c)  # angle of the eigenvector of lam1
    v1 = np.stack([np.cos(theta), np.sin(theta)], axis=1)
    return lam1, lam2, v1


def taubin_tensor(
    points: np.ndarray,
    topo: MeshTopology,
    normals: np.ndarray,
    vertices: np.ndarray,
    edge_weights: np.ndarray,
) -> np.ndarray:
    """Taubin's curvature tensor (eq. 7) at some vertices.

    ``M_i = sum_j w_ij k_ij T_ij T_ij^T`` with ``T_ij`` the unit projection of ``p_j - p_i``
    on the tangent plane at ``p_i`` and ``w_ij`` the per-edge face areas normalised to sum 1.

    Parameters
    ----------
    points : (N, 3) float
    topo : MeshTopology
    normals : (N, 3) float, unit
    vertices : (M,) int
    edge_weights : (E,) float
        Unnormalised per-edge weights, typically :meth:`MeshTopology.edge_face_areas`.

    Returns
    -------
    (M, 3, 3) float64 symmetric tensors (normal is an eigenvector with eigenvalue ~0).
    """
    vertices = np.asarray(vertices, dtype=np.int64)
    ptr = topo.umbrella_indptr
    counts = ptr[vertices + 1] - ptr[vertices]
    owner = np.repeat(np.arange(vertices.size), counts)
    start = np.repeat(ptr[vertices], counts)
    entries = start + (np.arange(owner.size) - np.repeat(np.cumsum(counts) - counts, counts))
    i = vertices[owner]
    j = topo.umbrella_indices[entries]
    n = normals[i]
    d = points[j] - points[i]
    l2 = np.einsum("ij,ij->i", d, d)
    k = np.divide(2.0 * np.einsum("ij,ij->i", n, d), l2, out=np.zeros_like(l2), where=l2 > 0)
    t = d - np.einsum("ij,ij->i", d, n)[:, None] * n
    tn = np.linalg.norm(t, axis=1, keepdims=True)
    t = np.divide(t, tn, out=np.zeros_like(t), where=tn > 0)
    w = edge_weights[topo.umbrella_edge[entries]]
    wsum = np.bincount(owner, weights=w, minlength=vertices.size)
    w = w / np.where(wsum > 0, wsum, 1.0)[owner]
    outer = (w * k)[:, None, None] * t[:, :, None] * t[:, None, :]
    out = np.zeros((vertices.size, 9))
    for c in range(9):
        out[:, c] = np.bincount(owner, weights=outer.reshape(-1, 9)[:, c], minlength=vertices.size)
    return out.reshape(-1, 3, 3)


def principal_curvatures(
    points: np.ndarray,
    topo: MeshTopology,
    normals: np.ndarray,
    vertices: np.ndarray | None = None,
    edge_weights: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Principal curvatures and directions from Taubin's tensor, reduced to the tangent plane.

    The 3x3 tensor is projected on a tangent basis first: its normal eigenvector (eigenvalue
    ~0) would otherwise be picked as a "principal direction". Eq. 6 maps the tangent-plane
    eigenvalues ``m1 >= m2`` to ``k1 = 3 m1 - m2``, ``k2 = 3 m2 - m1``.

    Parameters
    ----------
    points : (N, 3) float
    topo : MeshTopology
    normals : (N, 3) float, unit
    vertices : (M,) int, optional (default all)
    edge_weights : (E,) float, optional (default the per-edge face areas)

    Returns
    -------
    k1, k2 : (M,) float64, ``k1 >= k2`` (positive concave, see module docstring)
    d1, d2 : (M, 3) float64 unit tangent directions of ``k1`` and ``k2``
    """
    from .normals import face_areas

    if vertices is None:
        vertices = np.arange(topo.n_vertices)
    vertices = np.asarray(vertices, dtype=np.int64)
    if edge_weights is None:
        edge_weights = topo.edge_face_areas(face_areas(points, topo))
    m3 = taubin_tensor(points, topo, normals, vertices, edge_weights)
    b1, b2 = tangent_basis(normals[vertices])
    a = np.einsum("mi,mij,mj->m", b1, m3, b1)
    b = np.einsum("mi,mij,mj->m", b1, m3, b2)
    c = np.einsum("mi,mij,mj->m", b2, m3, b2)
    m1, m2, v = eig_sym2(a, b, c)
    d1 = v[:, :1] * b1 + v[:, 1:] * b2
    d2 = -v[:, 1:] * b1 + v[:, :1] * b2
    return 3.0 * m1 - m2, 3.0 * m2 - m1, d1, d2

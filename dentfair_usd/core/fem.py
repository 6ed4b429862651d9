"""Linear FEM on a region's triangles: the anisotropic stiffness and lumped mass the converged
fills solve with (quads split along both diagonals, :func:`fem_triangles`), the per-vertex
diffusion tensors that weight it across the dent (:func:`diffusion_tensors`), and the
cotangent mean curvature (:func:`cotan_mean_curvature`).

The sparsity pattern is computed once per region (:func:`fem_pattern`), so a frame's assembly
is one ``bincount`` (:class:`FaceGradients`).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .topology import MeshTopology

__all__ = [
    "fem_triangles",
    "diffusion_tensors",
    "anisotropic_stiffness",
    "FaceGradients",
    "nondegenerate",
    "fem_pattern",
    "stencil_consistency",
    "cotan_mean_curvature",
]


def fem_triangles(topo: MeshTopology) -> tuple[np.ndarray, np.ndarray]:
    """Triangles for the finite-element operators, free of a diagonal bias on quads.

    A quad is split along both diagonals (four triangles, each weighted 1/2), so a direction
    field at 45 degrees to the grid sees the same stencil as one along it; triangles are kept;
    n-gons are fanned.

    Returns
    -------
    triangles : (T, 3) int64 vertex indices
    weights : (T,) float64 area weights
    """
    counts = topo.face_vertex_counts
    idx = topo.face_vertex_indices
    quads = np.flatnonzero(counts == 4)
    o = topo.face_offsets[quads]
    q = idx[np.stack([o, o + 1, o + 2, o + 3], axis=1)]
    split = np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]], q[:, [1, 2, 3]], q[:, [1, 3, 0]]])
    fan = topo.triangle_corners[counts[topo.triangle_face] != 4]
    tris = np.concatenate([split, idx[fan]]).astype(np.int64)
    weights = np.concatenate([np.full(len(split), 0.5), np.ones(len(fan))])
    return tris, weights


def diffusion_tensors(
    directions: np.ndarray, coherence: np.ndarray, normals: np.ndarray, anisotropy: float
) -> np.ndarray:
    """Per-vertex tangent diffusion tensors that smooth across the dent, not along it.

    ``D_i = (1 - a) (c_i t_i t_i^T + (1 - c_i) P_i / 2) + a P_i / 2`` with ``P_i`` the tangent
    projector, ``t_i`` the direction across the dent, ``c_i`` its coherence and ``a`` the
    along-valley coupling (``anisotropy``; 1 is isotropic). Trace 1 everywhere.

    Parameters
    ----------
    directions : (M, 3) float, unit tangent
    coherence : (M,) float in [0, 1]
    normals : (M, 3) float, unit
    anisotropy : float in (0, 1]

    Returns
    -------
    (M, 3, 3) float64
    """
    proj = np.eye(3)[None] - normals[:, :, None] * normals[:, None, :]
    tt = directions[:, :, None] * directions[:, None, :]
    c = coherence[:, None, None]
    return (1.0 - anisotropy) * (c * tt + (1.0 - c) * 0.5 * proj) + anisotropy * 0.5 * proj


def anisotropic_stiffness(
    points: np.ndarray,
    triangles: np.ndarray,
    tri_weights: np.ndarray,
    tensors: np.ndarray,
    pattern: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> tuple[sp.csr_matrix, np.ndarray]:
    """Linear-FEM stiffness ``K_ij = sum_f A_f grad(phi_i) . D_f grad(phi_j)`` and lumped mass.

    ``D_f`` is the mean of the three vertex tensors projected on the face plane. ``-M^-1 K``
    is a consistent anisotropic Laplacian on any triangulation: unlike umbrella weights it has
    no first-order drift on irregular or diagonally split meshes.

    Parameters
    ----------
    points : (M, 3) float
    triangles : (T, 3) int
    tri_weights : (T,) float
    tensors : (M, 3, 3) float, from :func:`diffusion_tensors`
    pattern : optional
        :func:`fem_pattern` of ``triangles``, to skip recomputing it.

    Returns
    -------
    K : (M, M) CSR, symmetric positive semi-definite
    mass : (M,) float64 lumped vertex areas
    """
    grads = FaceGradients(points, triangles, tri_weights, pattern)
    return grads.stiffness(tensors), grads.mass


class FaceGradients:
    """The hat functions' gradients on every face of ``points``, to assemble FEM matrices.

    Built once per frame; each :meth:`stiffness` then costs one tensor product and one
    ``bincount``, so a matrix that may not be needed can be assembled later.

    Parameters
    ----------
    points : (M, 3) float
    triangles : (T, 3) int
    tri_weights : (T,) float
    pattern : optional
        :func:`fem_pattern` of ``triangles``, to skip recomputing it.

    Attributes
    ----------
    mass : (M,) float64
        Lumped vertex areas.
    """

    def __init__(self, points: np.ndarray, triangles: np.ndarray, tri_weights: np.ndarray,
                 pattern: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> None:
        m = points.shape[0]
        a, b, c = (points[triangles[:, k]] for k in range(3))
        nrm = np.cross(b - a, c - a)
        area2 = np.linalg.norm(nrm, axis=1)
        ok = nondegenerate(area2, a, b, c)
        nh = np.divide(nrm, area2[:, None], out=np.zeros_like(nrm), where=ok[:, None])
        # grad(phi_k) = (n x e_k) / (2A), e_k the edge opposite vertex k.
        # (3 hat functions, 3 components, T): component arrays for the assembly.
        self._rot_t = np.stack([np.cross(nh, c - b), np.cross(nh, a - c), np.cross(nh, b - a)]
                               ).transpose(0, 2, 1)
        self._coef = np.divide(tri_weights, 2.0 * area2, out=np.zeros_like(area2), where=ok)
        self._triangles = triangles
        self._pattern = fem_pattern(triangles, m) if pattern is None else pattern
        self._m = m
        self.mass = _lumped_mass(triangles, tri_weights, area2, m)

    def stiffness(self, tensors: np.ndarray) -> sp.csr_matrix:
        """(M, M) CSR stiffness of the (M, 3, 3) symmetric vertex ``tensors``."""
        tris = self._triangles
        indptr, indices, slot = self._pattern
        # The mean vertex tensor; no projection on the face plane is needed because the
        # gradients lie in that plane.
        d = (tensors[tris[:, 0]] + tensors[tris[:, 1]] + tensors[tris[:, 2]]).transpose(1, 2, 0)
        # local[a, b] = g_a . D g_b per face, component arrays over faces: the 6 entries of a
        # symmetric 3 x 3 from 3 matrix-vector products (the (T, 3, 3) einsum took twice as
        # long on the speed benchmark's 44k faces).
        g = self._rot_t
        dg = [[d[i, 0] * g[b, 0] + d[i, 1] * g[b, 1] + d[i, 2] * g[b, 2] for i in range(3)]
              for b in range(3)]
        local = np.empty((len(tris), 3, 3))
        scale = self._coef / 3.0
        for a in range(3):
            for b in range(a, 3):
                local[:, a, b] = local[:, b, a] = scale * (
                    g[a, 0] * dg[b][0] + g[a, 1] * dg[b][1] + g[a, 2] * dg[b][2])
        data = np.bincount(slot, weights=local.ravel(), minlength=indices.size)
        return sp.csr_matrix((data, indices, indptr), shape=(self._m, self._m))


# A triangle is left out of the FEM matrices (as one of zero area is) where twice its area is
# below this fraction of its longest edge squared: a sliver whose cotangent exceeds ~1e6. Two
# vertices of a neck 1e-14 to 1e-10 apart (a collapsed edge short of exact) put stiffness
# entries of ~1e10 into the order-2 system (their squares into its product) and moved
# vertices a ring away by 0.58 on a radius of 1; at exactly 0, or 1e-9 and more, they moved
# 0.11 at most, as without the collapse.
DEGENERATE_AREA = 1e-6


def nondegenerate(area2: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray
                  ) -> np.ndarray:
    """(T,) bool: triangles ``(a, b, c)`` (each (T, 3)) with ``area2`` (twice their area)
    above ``DEGENERATE_AREA`` times their longest edge squared."""
    longest = np.maximum(np.maximum(np.einsum("ij,ij->i", b - a, b - a),
                                    np.einsum("ij,ij->i", c - b, c - b)),
                         np.einsum("ij,ij->i", a - c, a - c))
    return area2 > DEGENERATE_AREA * longest


def _lumped_mass(triangles: np.ndarray, tri_weights: np.ndarray, area2: np.ndarray,
                 m: int) -> np.ndarray:
    """(m,) lumped vertex areas: a third of each weighted face area (``area2`` is twice it)."""
    return np.bincount(triangles.ravel(), weights=np.repeat(tri_weights * area2 / 6.0, 3),
                       minlength=m)


def fem_pattern(triangles: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """CSR sparsity of the FEM matrices and, for each of the 9 T local entries, its slot.

    Computed once per region, so each frame's assembly is a single ``bincount``.

    Returns
    -------
    indptr : (m+1,) int64
    indices : (nnz,) int64
    slot : (9 T,) int64
        Position in ``indices`` of local entry ``(t, k, l)`` (row-major).
    """
    rows = np.repeat(triangles, 3, axis=1).ravel()
    cols = np.tile(triangles, (1, 3)).ravel()
    key = rows * m + cols
    uniq, slot = np.unique(key, return_inverse=True)
    r, c = uniq // m, uniq % m
    indptr = np.zeros(m + 1, dtype=np.int64)
    np.add.at(indptr, r + 1, 1)
    return np.cumsum(indptr), c.astype(np.int64), slot.astype(np.int64)


def stencil_consistency(
    stiffness: sp.spmatrix, mass: np.ndarray, points: np.ndarray, normals: np.ndarray,
) -> np.ndarray:
    """How each row of an FEM Laplacian responds to curvature, relative to a consistent one.

    ``rho_v = -(sum_j K_vj |t_vj|^2 / 2) / M_v``, ``t_vj`` the edge ``x_j - x_v`` projected on
    ``v``'s tangent plane: the operator applied to the paraboloid of unit curvature ``|t|^2 /
    2`` at ``v``. A consistent stencil (a regular grid, quads split both ways) gives 1 for
    trace-1 tensors; alternating-diagonal or irregular triangles give a per-vertex pattern
    around 1, and the normal part of ``-K x / M`` on a sphere is then ``rho_v`` times its mean
    curvature.

    Parameters
    ----------
    stiffness : (M, M) sparse, with trace-1 tensors (:func:`diffusion_tensors`)
    mass : (M,) float
    points : (M, 3) float
    normals : (M, 3) float, unit

    Returns
    -------
    (M,) float64, 0 where the mass is 0; meaningless for rows whose faces are not all present
    """
    k = sp.csr_matrix(stiffness)
    rows = np.repeat(np.arange(k.shape[0]), np.diff(k.indptr))
    d = points[k.indices] - points[rows]
    n = normals[rows]
    t2 = np.einsum("ij,ij->i", d, d) - np.einsum("ij,ij->i", d, n) ** 2
    s = np.bincount(rows, weights=0.5 * k.data * t2, minlength=k.shape[0])
    return np.divide(-s, mass, out=np.zeros_like(mass), where=mass > 0)


def cotan_mean_curvature(
    points: np.ndarray, triangles: np.ndarray, tri_weights: np.ndarray, normals: np.ndarray,
) -> np.ndarray:
    """Mean curvature from the cotangent Laplacian: ``H = (L x / A) . n / 2``.

    ``L x / A`` (cotangent weights over lumped vertex areas) is the discrete
    Laplace-Beltrami of the position, the mean-curvature normal ``2 H n`` in this package's
    sign (positive where the surface bends toward its normal). Exact for the operator, so it
    shows linear FEM's vertex pattern on alternating diagonals; rows of vertices whose faces
    are not all present are meaningless. Assembled without a matrix, in one pass over the
    faces.

    Parameters
    ----------
    points : (M, 3) float
    triangles : (T, 3) int
    tri_weights : (T,) float
        Area weights (:func:`fem_triangles`).
    normals : (M, 3) float, unit

    Returns
    -------
    (M,) float64, in 1/length
    """
    m = points.shape[0]
    corner = [points[triangles[:, k]] for k in range(3)]
    # Edge k is opposite corner k; the cotangent at corner k is e_{k+1} . e_{k+2} over 2A,
    # with the edges running around the face.
    edge = [corner[(k + 2) % 3] - corner[(k + 1) % 3] for k in range(3)]
    area2 = np.linalg.norm(np.cross(edge[0], edge[1]), axis=1)
    ok = nondegenerate(area2, *corner)
    w = np.divide(0.5 * tri_weights, area2, out=np.zeros_like(area2), where=ok)
    lap = np.zeros((m, 3))
    for k in range(3):
        i, j = triangles[:, (k + 1) % 3], triangles[:, (k + 2) % 3]
        cot = -np.einsum("ij,ij->i", edge[(k + 1) % 3], edge[(k + 2) % 3]) * w
        flow = cot[:, None] * edge[k]  # from vertex i to vertex j along edge k
        for c in range(3):
            lap[:, c] += np.bincount(i, weights=flow[:, c], minlength=m)
            lap[:, c] -= np.bincount(j, weights=flow[:, c], minlength=m)
    area = _lumped_mass(triangles, tri_weights, area2, m)
    return 0.5 * np.einsum("ij,ij->i", lap, normals) / np.maximum(area, 1e-300)

"""Curvature on polygon meshes: the fast umbrella estimate (eq. 8) and principal curvatures.

:func:`principal_curvatures` defaults to a least-squares height quadric over the 2-ring of
face-sharing neighbours (quad diagonals included), which measured far more accurate than
Taubin's tensor (eqs. 5-7, kept as ``method="taubin"``), and than the normal-curvature fit and
Rusinkiewicz's per-face tensor, on irregular and noisy meshes; see
``scripts/bench_curvature.py`` for the numbers and :func:`principal_curvatures` for the choice.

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

import weakref

import numpy as np
import scipy.sparse as sp

from .linalg import solve_spd_batch
from .topology import MeshTopology

__all__ = [
    "edge_normal_curvatures",
    "fast_curvature",
    "tangent_basis",
    "taubin_tensor",
    "principal_curvatures",
    "eig_sym2",
    "face_adjacency",
    "ring_samples",
    "quadric_residual",
    "METHODS",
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
    """Two unit tangents ``(b1, b2)``, each (M, 3), with ``b1 x b2 = n``; x and y for n = 0."""
    n = np.asarray(normals, dtype=np.float64)
    axis = np.zeros_like(n)
    axis[np.arange(len(n)), np.argmin(np.abs(n), axis=1)] = 1.0
    b1 = np.cross(n, axis)
    norm = np.linalg.norm(b1, axis=1, keepdims=True)
    b1 = np.divide(b1, norm, out=np.tile([1.0, 0.0, 0.0], (len(n), 1)), where=norm > 0)
    b2 = np.cross(n, b1)
    zero = np.linalg.norm(b2, axis=1) < 0.5  # n = 0: keep an orthonormal (if meaningless) pair
    b2[zero] = np.cross([0.0, 0.0, 1.0], b1[zero])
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


# ---------------------------------------------------------------------- neighbourhoods
# Per-topology cache of the face-sharing adjacency: the topology is immutable and reused for
# every frame, and a weak key lets it go when the mesh does.
_FACE_ADJ: weakref.WeakKeyDictionary[MeshTopology, sp.csr_matrix] = weakref.WeakKeyDictionary()


def face_adjacency(topo: MeshTopology) -> sp.csr_matrix:
    """(N, N) CSR 0/1 matrix linking vertices that share a face, the diagonal included.

    For triangles this is the umbrella; for quads it adds the face-diagonal vertices, which
    give a quad grid's vertex eight sample directions instead of four.
    """
    cached = _FACE_ADJ.get(topo)
    if cached is not None:
        return cached
    k = topo.face_vertex_indices.size
    inc = sp.csr_matrix(
        (np.ones(k), (topo.face_vertex_indices, topo.corner_face)),
        shape=(topo.n_vertices, max(topo.n_faces, 1)),
    )
    adj = (inc @ inc.T + sp.identity(topo.n_vertices, format="csr")).tocsr()
    adj.data[:] = 1.0
    adj.sort_indices()
    _FACE_ADJ[topo] = adj
    return adj


_RINGS: weakref.WeakKeyDictionary[MeshTopology, dict[int, sp.csr_matrix]] = (
    weakref.WeakKeyDictionary()
)


def ring_matrix(topo: MeshTopology, rings: int) -> sp.csr_matrix:
    """(N, N) CSR 0/1 matrix of the vertices within ``rings`` face-sharing steps (sorted rows).

    Topology only, so it is built once per mesh and ring count and sliced for each call.
    """
    rings = max(int(rings), 1)
    per_topo = _RINGS.setdefault(topo, {})
    cached = per_topo.get(rings)
    if cached is None:
        adj = face_adjacency(topo)
        cached = adj
        for _ in range(rings - 1):
            cached = cached @ adj
            cached.data[:] = 1.0
        cached = cached.tocsr()
        cached.sort_indices()
        per_topo[rings] = cached
    return cached


def ring_samples(
    topo: MeshTopology, vertices: np.ndarray, rings: int
) -> tuple[np.ndarray, np.ndarray]:
    """Vertices within ``rings`` face-sharing steps of each of ``vertices`` (itself included).

    Returns
    -------
    owner : (S,) int64
        Position in ``vertices`` of every sample (sorted).
    j : (S,) int64
        The sample vertex.
    """
    sel = ring_matrix(topo, rings)[np.asarray(vertices, dtype=np.int64)]
    owner = np.repeat(np.arange(sel.shape[0], dtype=np.int64), np.diff(sel.indptr))
    return owner, sel.indices.astype(np.int64)


def _segment_sum(owner: np.ndarray, values: np.ndarray, m: int) -> np.ndarray:
    """Sum ``values`` (S, ...) per owner into (m, ...) with one sparse product."""
    s = owner.size
    op = sp.csr_matrix((np.ones(s), (owner, np.arange(s))), shape=(m, s))
    flat = values.reshape(s, -1)
    return np.asarray(op @ flat).reshape((m,) + values.shape[1:])


# ---------------------------------------------------------------------- estimators
def _taubin_2x2(
    points: np.ndarray, topo: MeshTopology, normals: np.ndarray, vertices: np.ndarray,
    edge_weights: np.ndarray | None, b1: np.ndarray, b2: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Taubin's tensor in the (b1, b2) basis: ``k1, k2`` (M,) and the k1 eigenvector (M, 2)."""
    from .normals import face_areas

    if edge_weights is None:
        edge_weights = topo.edge_face_areas(face_areas(points, topo))
    m3 = taubin_tensor(points, topo, normals, vertices, edge_weights)
    a = np.einsum("mi,mij,mj->m", b1, m3, b1)
    b = np.einsum("mi,mij,mj->m", b1, m3, b2)
    c = np.einsum("mi,mij,mj->m", b2, m3, b2)
    m1, m2, v = eig_sym2(a, b, c)
    # Eq. 6: over a continuum of directions the tensor's eigenvalues are (3 k1 + k2) / 8 and
    # (k1 + 3 k2) / 8, which this inverts; a 4-direction quad umbrella breaks that assumption.
    k1, k2 = 3.0 * m1 - m2, 3.0 * m2 - m1
    return k1, k2, v


def _normal_lsq_2x2(
    points: np.ndarray, topo: MeshTopology, normals: np.ndarray, vertices: np.ndarray,
    b1: np.ndarray, b2: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least-squares fit of the tangent tensor to eq. 8's k_ij over the face-sharing 1-ring."""
    owner, j = ring_samples(topo, vertices, 1)
    i = vertices[owner]
    keep = j != i
    owner, i, j = owner[keep], i[keep], j[keep]
    n = normals[i]
    d = points[j] - points[i]
    l2 = np.einsum("ij,ij->i", d, d)
    k = np.divide(2.0 * np.einsum("ij,ij->i", n, d), l2, out=np.zeros_like(l2), where=l2 > 0)
    x = np.einsum("ij,ij->i", d, b1[owner])
    y = np.einsum("ij,ij->i", d, b2[owner])
    t2 = x * x + y * y
    ok = t2 > 1e-24 * np.maximum(l2, 1e-300)
    inv = np.divide(1.0, t2, out=np.zeros_like(t2), where=ok)
    # Unit tangent direction (cos, sin): k(theta) = a cos^2 + 2 b cos sin + c sin^2.
    phi = np.stack([x * x * inv, 2.0 * x * y * inv, y * y * inv], axis=1)
    m = vertices.size
    ata = _segment_sum(owner, phi[:, :, None] * phi[:, None, :], m)
    atb = _segment_sum(owner, phi * k[:, None], m)
    ata += 1e-9 * np.eye(3)  # vertices with < 3 usable directions stay solvable
    a, b, c = solve_spd_batch(ata.transpose(1, 2, 0), atb.T)
    k1, k2, v = eig_sym2(a, b, c)
    return k1, k2, v


# Degree in (x, y) of the 14 sample moments x^4 .. y before the count (see _quadric_2x2).
_XY_DEGREE = np.array([4, 4, 4, 4, 4, 3, 3, 3, 3, 2, 2, 2, 1, 1])
_Z_DEGREE = np.array([3, 3, 3, 2, 2, 1])  # of z x^2, z xy, z y^2, z x, z y, z
# The normal matrix of the basis (x^2, xy, y^2, x, y, 1) as indices into the 15 moments
# x^4, x^3y, x^2y^2, xy^3, y^4, x^3, x^2y, xy^2, y^3, x^2, xy, y^2, x, y, 1.
_ATA_MOMENT = np.array([
    [0, 1, 2, 5, 6, 9],
    [1, 2, 3, 6, 7, 10],
    [2, 3, 4, 7, 8, 11],
    [5, 6, 7, 9, 10, 12],
    [6, 7, 8, 10, 11, 13],
    [9, 10, 11, 12, 13, 14],
])


def _tangent_samples(
    points: np.ndarray, topo: MeshTopology, normals: np.ndarray, vertices: np.ndarray,
    b1: np.ndarray, b2: np.ndarray, rings: int,
) -> tuple[sp.csr_matrix, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The ``rings`` neighbourhood of each of ``vertices`` in its tangent frame.

    Returns the (m, N) ring selection, the (m,) samples per vertex, and the (S,) coordinates
    ``x, y`` along ``b1, b2`` and height ``z`` along the normal of every sample relative to
    its vertex, grouped by vertex in row order.
    """
    sel = ring_matrix(topo, rings)[vertices]
    per = np.diff(sel.indptr)
    # np.repeat of the owner's rows beats a gather, and three repeated frame components per
    # axis beat one (S, 3, 3) einsum (8 against 11 ms on the speed benchmark's 240k samples).
    d = (points[sel.indices] - np.repeat(points[vertices], per, axis=0)).T
    x, y, z = (d[0] * np.repeat(axis[:, 0], per) + d[1] * np.repeat(axis[:, 1], per)
               + d[2] * np.repeat(axis[:, 2], per) for axis in (b1, b2, normals[vertices]))
    return sel, per, x, y, z


def _quadric_2x2(
    points: np.ndarray, topo: MeshTopology, normals: np.ndarray, vertices: np.ndarray,
    b1: np.ndarray, b2: np.ndarray, rings: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Height-field quadric fit ``z = A x^2 + B xy + C y^2 + D x + E y + F`` on ``rings``.

    The constant term lets the patch miss the (possibly noisy) centre vertex; the linear terms
    absorb a tilted vertex normal. Curvatures come from the graph's shape operator at (0, 0).
    """
    m = vertices.size
    sel, per, x, y, z = _tangent_samples(points, topo, normals, vertices, b1, b2, rings)
    # Normal equations from moments: basis (x^2, xy, y^2, x, y, 1) needs the 15 moments
    # sum x^a y^b (a + b <= 4) and the 6 sums z x^a y^b (a + b <= 2). The 20 sample columns
    # are rows of one array so a single reduceat sums them per owner (~9x faster than 20
    # bincounts); the patch scale rho is divided out of the sums, not out of every sample.
    col = np.empty((20, x.size))
    x2 = np.multiply(x, x, out=col[9])
    xy = np.multiply(x, y, out=col[10])
    y2 = np.multiply(y, y, out=col[11])
    col[12], col[13], col[19] = x, y, z
    for k, (u, v) in enumerate(((x2, x2), (x2, xy), (x2, y2), (xy, y2), (y2, y2),
                                (x2, x), (x2, y), (x, y2), (y2, y))):
        np.multiply(u, v, out=col[k])
    np.multiply(col[9:14], z, out=col[14:19])
    # Everything per owner is laid out (entry, owner): one array operation per entry.
    nonempty = per > 0
    if nonempty.all():
        sums = np.add.reduceat(col, sel.indptr[:-1], axis=1)
    else:  # reduceat would give an empty owner its next sample
        sums = np.zeros((20, m))
        sums[:, nonempty] = np.add.reduceat(col, sel.indptr[:-1][nonempty], axis=1)
    cnt = per.astype(np.float64)
    rho = np.sqrt((sums[9] + sums[11]) / np.maximum(cnt, 1))
    rho = np.where(rho > 0, rho, 1.0)  # all samples coincide: any scale, the fit is flat
    # Dimensionless moments (x, y, z over rho): the ridge below means the same everywhere.
    # Powers rho^-1..rho^-4 by products, gathered per entry (a power per entry cost 3 ms).
    inv = np.empty((5, m))
    inv[0] = 1.0
    inv[1] = 1.0 / rho
    for k in range(2, 5):
        inv[k] = inv[k - 1] * inv[1]
    mom = np.empty((21, m))
    mom[:14] = sums[:14] * inv[_XY_DEGREE]
    mom[14] = cnt
    mom[15:] = sums[14:] * inv[_Z_DEGREE]
    ata = mom[_ATA_MOMENT]  # (6, 6, m)
    # Ridge: keeps boundary, isolated and collapsed neighbourhoods solvable (it pulls the fit
    # toward a flat patch) while costing ~1e-6 relative on a well-sampled one. The xy term's
    # half weight makes the penalty A^2 + B^2/2 + C^2 + D^2 + E^2 + F^2 invariant under a
    # rotation of the tangent basis, so results do not depend on the arbitrary b1.
    ridge = 1e-6 * np.maximum(cnt, 1.0)
    for i, w in enumerate((1.0, 0.5, 1.0, 1.0, 1.0, 1.0)):
        ata[i, i] += w * ridge
    ca, cb, cc, cd, ce, _ = solve_spd_batch(ata, mom[15:])
    fxx, fxy, fyy = 2.0 * ca / rho, cb / rho, 2.0 * cc / rho
    # Shape operator of the graph: first form I = [[E, F], [F, G]], second II = Hess / w.
    e_, f_, g_ = 1.0 + cd * cd, cd * ce, 1.0 + ce * ce
    w = np.sqrt(1.0 + cd * cd + ce * ce)
    l_, m_, n_ = fxx / w, fxy / w, fyy / w
    det = e_ * g_ - f_ * f_
    h = (e_ * n_ + g_ * l_ - 2.0 * f_ * m_) / (2.0 * det)
    kg = (l_ * n_ - m_ * m_) / det
    disc = np.sqrt(np.maximum(h * h - kg, 0.0))
    k1, k2 = h + disc, h - disc
    # Eigenvector of k1 from either row of (II - k1 I) v = 0, whichever is better conditioned.
    va = np.stack([m_ - k1 * f_, -(l_ - k1 * e_)], axis=1)
    vb = np.stack([n_ - k1 * g_, -(m_ - k1 * f_)], axis=1)
    na, nb = np.einsum("ij,ij->i", va, va), np.einsum("ij,ij->i", vb, vb)
    v = np.where((na >= nb)[:, None], va, vb)
    nv = np.sqrt(np.maximum(na, nb))[:, None]
    v = np.divide(v, nv, out=np.tile([1.0, 0.0], (m, 1)), where=nv > 1e-300)
    # (v_x, v_y) are graph coordinates: the 3-D tangent (v_x, v_y, D v_x + E v_y) projects on
    # the vertex's tangent plane as v_x b1 + v_y b2, renormalised by the caller.
    return k1, k2, v


def quadric_residual(
    points: np.ndarray, topo: MeshTopology, normals: np.ndarray, vertices: np.ndarray,
    rings: int = 2,
) -> np.ndarray:
    """RMS distance of each vertex's ``rings`` neighbourhood from its least-squares quadric.

    The height field ``z = A x^2 + B xy + C y^2 + D x + E y + F`` over the vertex's tangent
    plane (as :func:`principal_curvatures`' fit) is fitted to the neighbourhood, the vertex
    included; the residual is divided by the degrees of freedom left (samples minus 6, at
    least 1). A smooth surface leaves ``O(h^3)`` whatever the mesh's pattern, where a
    Laplacian stencil carries the pattern (valence 4 and 8 on alternating diagonals); noise
    of sigma leaves about sigma.

    Parameters
    ----------
    points : (N, 3) float
    topo : MeshTopology
    normals : (N, 3) float, unit
    vertices : (m,) int
    rings : int

    Returns
    -------
    (m,) float64, in the points' units
    """
    vertices = np.asarray(vertices, dtype=np.int64)
    m = vertices.size
    b1, b2 = tangent_basis(normals[vertices])
    _, per, x, y, z = _tangent_samples(points, topo, normals, vertices, b1, b2, rings)
    owner = np.repeat(np.arange(m), per)
    basis = np.stack([x * x, x * y, y * y, x, y, np.ones_like(x)])  # (6, S)

    def per_owner(values: np.ndarray) -> np.ndarray:
        return np.bincount(owner, weights=values, minlength=m)

    ata = np.empty((6, 6, m))
    for i in range(6):
        for j in range(i + 1):
            ata[i, j] = ata[j, i] = per_owner(basis[i] * basis[j])
    # A ridge scaled to each term's size keeps thin neighbourhoods (boundaries) solvable.
    h2 = per_owner(x * x + y * y) / np.maximum(per, 1)
    for i, scale in enumerate((h2 * h2, h2 * h2, h2 * h2, h2, h2, np.ones(m))):
        ata[i, i] += 1e-6 * scale * per
    coef = solve_spd_batch(ata, np.stack([per_owner(b * z) for b in basis]))
    left = z - np.einsum("is,is->s", basis, coef[:, owner])
    return np.sqrt(per_owner(left * left) / np.maximum(per - 6, 1))


def _split_triangles(topo: MeshTopology) -> tuple[np.ndarray, np.ndarray]:
    """Triangles for per-face estimates: quads split along both diagonals (weight 1/2 each, no
    diagonal bias), other faces fanned (weight 1). Returns (T, 3) vertices and (T,) weights."""
    counts, idx = topo.face_vertex_counts, topo.face_vertex_indices
    quad = counts == 4
    o = topo.face_offsets[:-1][quad]
    q = idx[np.stack([o, o + 1, o + 2, o + 3], axis=1)]
    split = np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]], q[:, [1, 2, 3]], q[:, [1, 3, 0]]])
    other = topo.triangles[~quad[topo.triangle_face]]
    tris = np.concatenate([split, other]).astype(np.int64)
    w = np.concatenate([np.full(len(split), 0.5), np.ones(len(other))])
    return tris, w


def _rotate_into(
    u: np.ndarray, v: np.ndarray, n_old: np.ndarray, n_new: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Rotate tangent axes (u, v) of normal ``n_old`` about ``n_old x n_new`` onto ``n_new``."""
    ndot = np.einsum("ij,ij->i", n_old, n_new)
    perp = n_new - ndot[:, None] * n_old
    denom = 1.0 + ndot
    dperp = np.divide(n_old + n_new, denom[:, None], out=np.zeros_like(n_old),
                      where=denom[:, None] > 1e-12)
    nu = u - dperp * np.einsum("ij,ij->i", u, perp)[:, None]
    nv = v - dperp * np.einsum("ij,ij->i", v, perp)[:, None]
    flip = denom <= 1e-12  # opposite normals: a half turn
    nu[flip], nv[flip] = -u[flip], -v[flip]
    return nu, nv


def _rusinkiewicz_2x2(
    points: np.ndarray, topo: MeshTopology, normals: np.ndarray, vertices: np.ndarray,
    b1: np.ndarray, b2: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rusinkiewicz (2004): per-face second fundamental form fitted to the normal differences
    along its edges, re-expressed in each corner vertex's tangent frame, area-averaged."""
    tris, tw = _split_triangles(topo)
    m = vertices.size
    pos = np.full(topo.n_vertices, -1, dtype=np.int64)
    pos[vertices] = np.arange(m)
    # Only the triangles touching a requested vertex (repeated requests: see the caller).
    tris_sel = (pos[tris] >= 0).any(axis=1)
    tris, tw = tris[tris_sel], tw[tris_sel]
    p = points[tris]  # (T, 3, 3)
    nrm = normals[tris]
    e = p[:, [2, 0, 1]] - p[:, [1, 2, 0]]  # e_j = p_prev(j) - p_next(j), opposite corner j
    dn = nrm[:, [2, 0, 1]] - nrm[:, [1, 2, 0]]
    fn = np.cross(e[:, 0], e[:, 1])
    area2 = np.linalg.norm(fn, axis=1)
    fn = np.divide(fn, area2[:, None], out=np.zeros_like(fn), where=area2[:, None] > 0)
    el = np.linalg.norm(e[:, 0], axis=1, keepdims=True)
    t = np.divide(e[:, 0], el, out=np.zeros_like(fn), where=el > 0)
    b = np.cross(fn, t)
    eu, ev = np.einsum("tjk,tk->tj", e, t), np.einsum("tjk,tk->tj", e, b)
    dnu, dnv = np.einsum("tjk,tk->tj", dn, t), np.einsum("tjk,tk->tj", dn, b)
    # Normal equations of  [eu ev 0; 0 eu ev] [a b c]^T = [dnu; dnv]  over the three edges.
    w00, w01, w22 = (eu * eu).sum(1), (eu * ev).sum(1), (ev * ev).sum(1)
    ata = np.zeros((len(tris), 3, 3))
    ata[:, 0, 0], ata[:, 0, 1], ata[:, 1, 0] = w00, w01, w01
    ata[:, 1, 1], ata[:, 1, 2], ata[:, 2, 1], ata[:, 2, 2] = w00 + w22, w01, w01, w22
    rhs = np.stack([(dnu * eu).sum(1), (dnu * ev + dnv * eu).sum(1), (dnv * ev).sum(1)], 1)
    scale = np.maximum(w00 + w22, 1e-300)
    ata += (1e-9 * scale)[:, None, None] * np.eye(3)  # slivers: solvable, pulled to flat
    fa, fb, fc = solve_spd_batch(ata.transpose(1, 2, 0), rhs.T)
    # Corner entries for requested vertices: rotate the vertex frame into the face plane.
    tri_id, corner = np.nonzero(pos[tris] >= 0)
    owner = pos[tris[tri_id, corner]]
    nv = normals[vertices][owner]
    u1, v1 = _rotate_into(b1[owner], b2[owner], nv, fn[tri_id])
    tt, bb = t[tri_id], b[tri_id]
    x1, y1 = np.einsum("ij,ij->i", u1, tt), np.einsum("ij,ij->i", u1, bb)
    x2, y2 = np.einsum("ij,ij->i", v1, tt), np.einsum("ij,ij->i", v1, bb)
    a_, b_, c_ = fa[tri_id], fb[tri_id], fc[tri_id]
    kuu = a_ * x1 * x1 + 2.0 * b_ * x1 * y1 + c_ * y1 * y1
    kuv = a_ * x1 * x2 + b_ * (x1 * y2 + x2 * y1) + c_ * y1 * y2
    kvv = a_ * x2 * x2 + 2.0 * b_ * x2 * y2 + c_ * y2 * y2
    w = (tw * area2)[tri_id]
    wsum = np.bincount(owner, weights=w, minlength=m)
    inv = np.divide(1.0, wsum, out=np.zeros(m), where=wsum > 0)
    # dn = S dx is +1/R on a sphere with outward normals: the package's k is its negative.
    a = -np.bincount(owner, weights=w * kuu, minlength=m) * inv
    b = -np.bincount(owner, weights=w * kuv, minlength=m) * inv
    c = -np.bincount(owner, weights=w * kvv, minlength=m) * inv
    return eig_sym2(a, b, c)


METHODS = ("quadric", "lsq", "rusinkiewicz", "taubin")


def principal_curvatures(
    points: np.ndarray,
    topo: MeshTopology,
    normals: np.ndarray,
    vertices: np.ndarray | None = None,
    edge_weights: np.ndarray | None = None,
    *,
    method: str = "quadric",
    rings: int = 2,
    smooth_rings: int = 0,
    smooth_values: bool = False,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Principal curvatures and directions at some vertices.

    Methods (accuracy and cost measured by ``scripts/bench_curvature.py``):

    * ``"quadric"`` (default): least-squares height quadric over the ``rings``-ring of
      face-sharing neighbours in the vertex's tangent frame, curvatures from its shape operator.
    * ``"lsq"``: the 2x2 tangent tensor fitted in least squares to eq. 8's normal curvatures
      toward the face-sharing 1-ring (quad diagonals included); no patch, so the cheapest and
      the most local (a crease one ring away does not leak in), but sensitive to noise.
    * ``"rusinkiewicz"``: per-face second fundamental form from the vertex normals'
      differences along its edges (quads split along both diagonals), rotated into each
      vertex's tangent frame and area-averaged (Rusinkiewicz 2004); as good as the normals.
    * ``"taubin"``: Taubin's integral tensor (eq. 7) over the umbrella with eq. 6's eigenvalue
      map; biased on quad grids (eq. 6 assumes many umbrella directions).

    ``smooth_rings > 0`` then averages the 3x3 tensor ``k1 d1 d1^T + k2 d2 d2^T`` over that many
    face-sharing rings and re-projects it onto each vertex's tangent plane; its eigenvectors
    give the directions (an anisotropy-weighted, sign-free average: denoising at the cost of
    blurring where directions turn quickly), its eigenvalues the values only with
    ``smooth_values=True`` (otherwise each vertex keeps its own, so a narrow valley keeps its
    peak; averaged values also shrink where the normal turns within the radius, by 15 % on a
    tube of 24 edges around with 2 rings). Measured on noisy meshes: ``smooth_rings=2`` cuts
    the direction error by ~40 %.

    The default (quadric, 2 rings, no smoothing) met every accuracy target on clean meshes,
    kept the best magnitudes at dent valleys, and is the cheapest fit that is stable on
    irregular triangles (1 ring is better on clean quads, poor on triangles and noise).

    Parameters
    ----------
    points : (N, 3) float
    topo : MeshTopology
    normals : (N, 3) float, unit (zero rows allowed: the vertex then gets some valid output)
    vertices : (M,) int, optional (default all)
    edge_weights : (E,) float, optional
        Taubin's per-edge weights (default the per-edge face areas); ``"taubin"`` only.
    method : {"quadric", "lsq", "rusinkiewicz", "taubin"}
    rings : int
        Fit neighbourhood of ``"quadric"`` (>= 1; 1 suffices on quads, 2 on triangles).
    smooth_rings : int
        Tensor averaging radius, 0 for none.
    smooth_values : bool
        Also return the averaged tensor's eigenvalues as ``k1, k2``.

    Returns
    -------
    k1, k2 : (M,) float64, ``k1 >= k2``, in 1/length (positive concave, see module docstring)
    d1, d2 : (M, 3) float64 unit tangent directions of ``k1`` and ``k2``, ``d2 = n x d1``
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if rings < 1 or smooth_rings < 0:
        raise ValueError(f"rings must be >= 1 and smooth_rings >= 0, got {rings}, {smooth_rings}")
    points = np.asarray(points, dtype=np.float64)
    normals = np.asarray(normals, dtype=np.float64)
    all_vertices = vertices is None
    if all_vertices:
        vertices = np.arange(topo.n_vertices)
    vertices = np.asarray(vertices, dtype=np.int64)
    if smooth_rings:
        # Estimate on the smoothing neighbourhood of the requested vertices, then average.
        owner, j = ring_samples(topo, vertices, smooth_rings)
        support = np.arange(topo.n_vertices) if all_vertices else np.unique(j)
        k1, k2, d1, d2 = principal_curvatures(
            points, topo, normals, support, edge_weights, method=method, rings=rings
        )
        t3 = k1[:, None, None] * d1[:, :, None] * d1[:, None, :]
        t3 += k2[:, None, None] * d2[:, :, None] * d2[:, None, :]
        pos = np.searchsorted(support, j)
        cnt = np.bincount(owner, minlength=vertices.size).astype(np.float64)
        m3 = _segment_sum(owner, t3[pos], vertices.size) / np.maximum(cnt, 1.0)[:, None, None]
        b1, b2 = tangent_basis(normals[vertices])
        a = np.einsum("mi,mij,mj->m", b1, m3, b1)
        b = np.einsum("mi,mij,mj->m", b1, m3, b2)
        c = np.einsum("mi,mij,mj->m", b2, m3, b2)
        ks1, ks2, v = eig_sym2(a, b, c)
        if smooth_values:
            k1, k2 = ks1, ks2
        else:  # the vertex's own values: averaging would flatten a narrow valley's peak
            own = np.searchsorted(support, vertices)
            k1, k2 = k1[own], k2[own]
    else:
        b1, b2 = tangent_basis(normals[vertices])
        if method == "taubin":
            k1, k2, v = _taubin_2x2(points, topo, normals, vertices, edge_weights, b1, b2)
        elif method == "rusinkiewicz":
            uniq, inv = np.unique(vertices, return_inverse=True)
            bu1, bu2 = tangent_basis(normals[uniq])
            k1, k2, v = _rusinkiewicz_2x2(points, topo, normals, uniq, bu1, bu2)
            k1, k2 = k1[inv], k2[inv]
            # v is in the unique vertices' basis, which is the same basis (same normals).
            v = v[inv]
        elif method == "lsq":
            k1, k2, v = _normal_lsq_2x2(points, topo, normals, vertices, b1, b2)
        else:
            k1, k2, v = _quadric_2x2(points, topo, normals, vertices, b1, b2, rings)
    d1 = v[:, :1] * b1 + v[:, 1:] * b2
    d1 /= np.maximum(np.linalg.norm(d1, axis=1, keepdims=True), 1e-300)
    d2 = np.cross(normals[vertices], d1)
    nd2 = np.linalg.norm(d2, axis=1, keepdims=True)
    d2 = np.divide(d2, nd2, out=-v[:, 1:] * b1 + v[:, :1] * b2, where=nd2 > 0.5)
    return k1, k2, d1, d2

"""Anisotropic fairing guided by the direction across the dent (paper eq. 3), per frame.

The steps of the paper, one function each:
:func:`anisotropic_weights` (``f(i, j)``), :func:`anisotropic_operator` (eq. 3's averaging),
:func:`solve_fairing` (its converged fixed point, or that of the operator applied twice),
:func:`explicit_fairing` (the paper's finite sweeps), :func:`blend` (step 7), and
:func:`dentfair_frame`, which runs them all on one frame.

Everything per frame happens on a :class:`Region`: the painted vertices, the ring around them
and the faces touching them, renumbered once per mesh so each frame's cost follows the painted
area, not the mesh.
"""

from __future__ import annotations

import zlib
from collections import OrderedDict
from functools import cached_property
from typing import NamedTuple

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .curvature import fast_curvature, principal_curvatures, quadric_residual
from .directions import (
    TangentFrames,
    directions_to_field,
    field_to_directions,
    front_rings,
    propagate_directions,
    relax_directions,
)
from .linalg import factor_spd, fiedler_vector
from .normals import vertex_normals
from .options import DentFairOptions
from .seeds import (
    GraphSmoother,
    UmbrellaGraph,
    curvature_background,
    graph_average,
    seed_confidence,
    select_seeds,
)
from .smoothing import taubin_smooth, umbrella_operator
from .topology import MeshTopology, graph_rings, graph_row_max

__all__ = [
    "Region",
    "RegionCache",
    "anisotropic_weights",
    "anisotropic_operator",
    "solve_fairing",
    "curvature_fill",
    "converged_fill",
    "Fill",
    "fem_pattern",
    "FaceGradients",
    "stencil_consistency",
    "fill_scores",
    "soft_choice",
    "cotan_average",
    "is_noisy",
    "noise_weight",
    "noise_state",
    "denoise",
    "move_bound",
    "explicit_fairing",
    "blend",
    "curvature_excess",
    "evenly_curved",
    "cotan_mean_curvature",
    "half_max_radius",
    "zone_half_width",
    "rim_share",
    "dentfair_frame",
    "frame_analysis",
    "FrameAnalysis",
    "PathState",
    "frame_zone",
    "Zone",
    "guidance_rings",
]


class Region:
    """The painted region of a mesh with two layers of fixed vertices around it, renumbered.

    Local vertex order: the region's vertices (``n_region``); then the other vertices of the
    faces touching the region (the *ring*; region + ring is the *domain*, ``n_domain``); then
    the other vertices of the faces touching the domain. The local :class:`MeshTopology` holds
    exactly the faces touching the domain, so normals, umbrellas and FEM rows of domain
    vertices are complete, which is all the order-2 operator needs. Everything derived from
    the topology alone is built here, once per mesh: the region's umbrella graph
    (``region_adjacency``, ``graph``), its background smoother (``smoother``, factored on first
    use) and the FEM triangles and sparsity pattern. ``key`` names the region (a checksum
    of its vertices, the same in every process).

    Parameters
    ----------
    topo : MeshTopology
        The whole mesh.
    mask : (N,) bool
        Region vertices (envelope > 0).
    """

    def __init__(self, topo: MeshTopology, mask: np.ndarray) -> None:
        region = np.flatnonzero(mask)
        ring = np.setdiff1d(_face_ring(topo, mask), region)
        domain = np.zeros(topo.n_vertices, dtype=bool)
        domain[region] = True
        domain[ring] = True
        outer = np.setdiff1d(_face_ring(topo, domain), np.flatnonzero(domain))
        self.vertices = np.concatenate([region, ring, outer]).astype(np.int64)
        self.n_region = int(region.size)
        # Names the region in every process alike (a zone read on one frame is averaged only
        # with zones of the same region): a checksum of its vertices, not Python's salted hash.
        self.key = zlib.crc32(self.vertices[:self.n_region].tobytes())
        self.n_domain = int(region.size + ring.size)
        g2l = np.full(topo.n_vertices, -1, dtype=np.int64)
        g2l[self.vertices] = np.arange(self.vertices.size)
        corners = domain[topo.face_vertex_indices]
        face_mask = np.bincount(topo.corner_face[corners], minlength=topo.n_faces) > 0
        keep = face_mask[topo.corner_face]
        self.topology = MeshTopology(
            self.vertices.size,
            topo.face_vertex_counts[face_mask],
            g2l[topo.face_vertex_indices[keep]],
        )
        t = self.topology
        rows, cols = t.umbrella_rows, t.umbrella_indices
        reg = (rows < self.n_region) & (cols < self.n_region)
        self.region_adjacency = sp.csr_matrix(
            (np.ones(int(reg.sum())), (rows[reg], cols[reg])),
            shape=(self.n_region, self.n_region),
        )
        self.fem_triangles, self.fem_weights = fem_triangles(t)
        self.fem_pattern = fem_pattern(self.fem_triangles, t.n_vertices)
        self.graph = UmbrellaGraph(self.region_adjacency)
        # Factors are built on first use, once per smoothing length of its grid.
        self.smoother = GraphSmoother(self.region_adjacency, BACKGROUND_LENGTH)

    @cached_property
    def fiedler(self) -> np.ndarray | None:
        """(M,) the Fiedler vector of the local umbrella graph (:func:`fiedler_vector`),
        whose order on a system's unknowns is the fill's candidate banded ordering; computed
        on first use, once per region (0.16-0.51 s on the speed benchmark's 11.6k local vertices),
        and None above ``SPECTRAL_MAX_VERTICES`` (the systems go to SuperLU there anyway)."""
        t = self.topology
        if t.n_vertices > SPECTRAL_MAX_VERTICES:
            return None
        return fiedler_vector(sp.csr_matrix((np.ones(t.umbrella_rows.size),
                                             (t.umbrella_rows, t.umbrella_indices)),
                                            shape=(t.n_vertices, t.n_vertices)))


# Regions up to this many local vertices get a spectral candidate ordering for their banded
# factorizations (Region.fiedler). On the speed benchmark's zone (9.5k unknowns of a band
# that wraps around a cylinder) it narrows the order-2 system's band from 184 (reverse
# Cuthill-McKee, whose fronts hold two cross-sections and run diagonally) to 114.
SPECTRAL_MAX_VERTICES = 60_000


def _face_ring(topo: MeshTopology, mask: np.ndarray) -> np.ndarray:
    """Vertices of every face that touches a masked vertex (the mask included)."""
    touching = np.bincount(
        topo.corner_face[mask[topo.face_vertex_indices]], minlength=topo.n_faces
    ) > 0
    return np.unique(topo.face_vertex_indices[touching[topo.corner_face]])


class RegionCache:
    """Regions of one mesh keyed by their vertex mask (an envelope rarely changes support)."""

    def __init__(self, topo: MeshTopology, size: int = 4) -> None:
        self.topo = topo
        self.size = size
        self._cache: OrderedDict[bytes, Region] = OrderedDict()

    def get(self, mask: np.ndarray) -> Region:
        key = np.packbits(mask).tobytes()
        region = self._cache.get(key)
        if region is None:
            region = Region(self.topo, mask)
            self._cache[key] = region
            if len(self._cache) > self.size:
                self._cache.popitem(last=False)
        else:
            self._cache.move_to_end(key)
        return region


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


def solve_fairing(
    stiffness: sp.csr_matrix, mass: np.ndarray, points: np.ndarray, free: np.ndarray,
    order: int = 2, hold: np.ndarray | None = None, key: np.ndarray | None = None,
) -> np.ndarray:
    """Converged anisotropic fairing: ``(K (M^-1 K)^(order-1) x)_U = 0``, others held.

    Order 1 is eq. 3 run to convergence (across the dent it tends to a straight chord).
    Order 2, the default, also matches the surroundings' slope on both sides, filling the dent
    to the surrounding curvature. Order 3 also matches the change of curvature, so it follows
    a surface whose curvature varies across the dent (a wave) where order 2 bends to a cubic.
    All three systems are symmetric positive definite on ``U``.

    Parameters
    ----------
    stiffness : (M, M) sparse, from :func:`anisotropic_stiffness`
    mass : (M,) float
    points : (M, 3) float
    free : (M,) bool
        The unknowns ``U``; their faces' and, for order ``o``, the faces of their
        ``o - 1``-ring neighbours must be complete in the matrix.
    order : {1, 2, 3}
    hold : (M,) float >= 0, optional
        Adds ``sum_i hold_i |x_i - p_i|^2`` to the fairing energy, pulling free vertices
        toward ``points`` (0 leaves a vertex free). In the system's units: vertex area over
        length to the power ``2 order`` (see :func:`converged_fill`).
    key : (M,) float, optional
        A candidate banded ordering by value (:attr:`Region.fiedler`; :func:`factor_spd`).

    Returns
    -------
    (M, 3) float64: ``points`` with the free rows replaced.
    """
    if order not in (1, 2, 3):
        raise ValueError(f"order must be 1, 2 or 3, got {order}")
    system = stiffness[free]
    if order > 1:
        inv = sp.diags(np.divide(1.0, mass, out=np.zeros_like(mass), where=mass > 0))
        for _ in range(order - 1):
            system = system @ inv @ stiffness
        system = system.tocsr()
    w = np.zeros(int(free.sum())) if hold is None else hold[free]
    b = w[:, None] * points[free] - system[:, ~free] @ points[~free]
    x = factor_spd(system[:, free] + sp.diags(w), None if key is None else key[free]).solve(b)
    out = np.array(points, dtype=np.float64)
    out[free] = x
    return out


def curvature_fill(
    stiffness: sp.csr_matrix,
    mass: np.ndarray,
    points: np.ndarray,
    free: np.ndarray,
    topo: MeshTopology,
    tensors: np.ndarray,
    triangles: np.ndarray,
    tri_weights: np.ndarray,
    normal_iterations: int = 4,
    metric_passes: int = 2,
    smooth_rings: int = 0,
    pattern: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    mean_curvature: np.ndarray | None = None,
    hold: np.ndarray | None = None,
    key: np.ndarray | None = None,
) -> np.ndarray:
    """Fill the dent to the surrounding *curvature*: a rest-curvature anisotropic fairing.

    Polynomial fills (order 1 or 2) interpolate positions, so on a sphere or a bent neck they
    sag below the arc by roughly ``span^4 / 384 R^3``. Here the Laplacian of the surface is
    interpolated instead, as its normal part ``eta`` (the normal curvature across the dent)
    and its small tangential part ``tau``, both read on the fixed ring around the free set and
    carried across it harmonically (along the dent's direction, through the same anisotropic
    operator); the surface then solves ``K x = -M (eta n(x) + tau)``, which a sphere or a
    cylinder satisfy exactly. The normals ``n(x)`` come from the previous iterate (a few
    fixed-point iterations, started from the input), and the operator is rebuilt on the
    filled surface ``metric_passes`` times, since the dent's slopes distort the input's metric.

    Parameters
    ----------
    stiffness : (M, M) sparse, :func:`anisotropic_stiffness` of ``points``
    mass : (M,) float
    points : (M, 3) float
    free : (M,) bool
        The unknowns; their faces must be complete.
    topo : MeshTopology
        For the normals.
    tensors : (M, 3, 3) float
        The diffusion tensors, to rebuild the operator on the filled surface.
    triangles, tri_weights
        As for :func:`anisotropic_stiffness`.
    normal_iterations : int
        Fixed-point iterations on the normals per pass.
    metric_passes : int
        Rebuilds of the operator on the current fill.
    smooth_rings : int
        Rings of averaging of the boundary samples over the fixed vertices.
    pattern : optional
        :func:`fem_pattern` of ``triangles``.
    mean_curvature : (M,) float, optional
        ``(k1 + k2) / 2`` from another estimator, to carry as ``eta`` instead of the operator's
        own pointwise value wherever it is not NaN (only fixed vertices coupled to free ones
        matter). For trace-1 isotropic tensors the operator is half the Laplace-Beltrami, so
        its ``eta`` is this mean curvature times the stencil's consistency ``rho_v``
        (:func:`stencil_consistency`, read on the input): the carried value is scaled by it at
        each free vertex. Linear FEM's pointwise value is exact for the operator on quad grids
        but carries a vertex pattern on alternating-diagonal triangles, which carrying it
        blurs. Free vertices with a ``hold`` need it too.
    hold : (M,) float >= 0, optional
        As for :func:`solve_fairing` (order 1); a held vertex is also pulled toward its own
        ``(eta, tau)`` in their harmonic interpolation.
    key : (M,) float, optional
        As for :func:`solve_fairing`.

    Returns
    -------
    (M, 3) float64: ``points`` with the free rows replaced.
    """
    fixed = ~free
    inv = np.divide(1.0, mass, out=np.zeros_like(mass), where=mass > 0)
    lap = -(stiffness @ points) * inv[:, None]
    n0 = vertex_normals(points, topo)
    eta = np.einsum("ij,ij->i", lap, n0)
    values = np.concatenate([eta[:, None], lap - eta[:, None] * n0], axis=1)
    rho = None
    if mean_curvature is not None:
        known = ~np.isnan(mean_curvature)
        values[known, 0] = mean_curvature[known]
        # The operator's own normal curvature is rho_v times the mean curvature; a fill that
        # imposed the mean curvature itself would carry rho's pattern as a bump per vertex.
        rho = stencil_consistency(stiffness, mass, points, n0)[free][:, None]
    # Linear FEM's pointwise Laplacian carries a mesh pattern on irregular or diagonally split
    # triangles; averaging it over the fixed vertices keeps the boundary samples unbiased.
    weight = fixed.astype(np.float64)
    adj = topo.adjacency
    for _ in range(int(smooth_rings)):
        num = adj @ (values * weight[:, None]) + values * weight[:, None]
        den = adj @ weight + weight
        values = np.where(fixed[:, None], num / np.maximum(den, 1e-300)[:, None], values)
    boundary = values[fixed]
    x = np.array(points, dtype=np.float64)
    k = stiffness
    m = mass
    w = np.zeros(int(free.sum())) if hold is None else hold[free]
    for _ in range(int(metric_passes) + 1):
        k_u = k[free]
        lu = factor_spd(k_u[:, free] + sp.diags(w), None if key is None else key[free])
        k_uf = k_u[:, fixed]
        # Harmonic interpolation of (eta, tau).
        carried = lu.solve(w[:, None] * values[free] - k_uf @ boundary)
        rhs0 = w[:, None] * points[free] - k_uf @ points[fixed]
        m_u = m[free][:, None]
        eta = carried[:, :1] if rho is None else carried[:, :1] * rho
        for _ in range(max(int(normal_iterations), 1)):
            n = vertex_normals(x, topo)[free]
            x[free] = lu.solve(rhs0 - m_u * (eta * n + carried[:, 1:]))
        k, m = anisotropic_stiffness(x, triangles, tri_weights, tensors, pattern)
    return x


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


def anisotropic_weights(
    points: np.ndarray,
    normals: np.ndarray,
    directions: np.ndarray,
    coherence: np.ndarray,
    rows: np.ndarray,
    cols: np.ndarray,
    anisotropy: float = 0.01,
) -> np.ndarray:
    """The paper's umbrella weights ``f(i, j)`` of eq. 3 from the alignment of ``p_i p_j``.

    ``f = (1 - a) (c_i cos^2 + (1 - c_i) / 2) + a / 2`` with ``cos = |t_i . e_ij|`` for the
    unit edge ``e_ij`` projected on the tangent plane at ``p_i``, ``c_i`` the field's coherence
    and ``a`` the along-valley coupling (as in :func:`diffusion_tensors`). Squaring keeps every
    weight positive: a signed dot product nearly cancels around a vertex.

    Parameters
    ----------
    points, normals, directions : (M, 3) float
    coherence : (M,) float in [0, 1]
    rows, cols : (Q,) int
        Umbrella entries ``(i, j)``.
    anisotropy : float in (0, 1]

    Returns
    -------
    (Q,) float64, > 0.
    """
    e = points[cols] - points[rows]
    n = normals[rows]
    e = e - np.einsum("ij,ij->i", e, n)[:, None] * n
    length = np.linalg.norm(e, axis=1)
    cos = np.abs(np.einsum("ij,ij->i", e, directions[rows])) / np.maximum(length, 1e-300)
    c = coherence[rows]
    along = c * np.minimum(cos, 1.0) ** 2 + (1.0 - c) * 0.5
    return (1.0 - anisotropy) * along + 0.5 * anisotropy


def anisotropic_operator(
    weights: np.ndarray, rows: np.ndarray, cols: np.ndarray, n_rows: int, n_cols: int
) -> sp.csr_matrix:
    """Eq. 3's averaging as a matrix: ``(L x)_i = sum_j f_ij (x_j - x_i) / sum_j f_ij``.

    Returns
    -------
    (n_rows, n_cols) CSR matrix (rows without entries are zero).
    """
    wsum = np.bincount(rows, weights=weights, minlength=n_rows)
    w = weights / wsum[rows]
    off = sp.csr_matrix((w, (rows, cols)), shape=(n_rows, n_cols))
    diag = sp.csr_matrix(
        (-(wsum > 0).astype(np.float64), (np.arange(n_rows), np.arange(n_rows))),
        shape=(n_rows, n_cols),
    )
    return (off + diag).tocsr()


def explicit_fairing(
    operator: sp.csr_matrix,
    points: np.ndarray,
    envelope: np.ndarray,
    iterations: int,
    order: int = 1,
) -> np.ndarray:
    """The paper's finite sweeps of eq. 3: ``p <- p + e (L p)``, the envelope as step size.

    For ``order=2`` a sweep is ``p <- p - (e / 4) L(L p)`` (stable for the normalised ``L``).

    Parameters
    ----------
    operator : (M, M) sparse
    points : (M, 3) float
    envelope : (M,) float in [0, 1], 0 outside the free set
    iterations : int

    Returns
    -------
    (M, 3) float64
    """
    p = np.array(points, dtype=np.float64)
    step = np.asarray(envelope, dtype=np.float64)[:, None]
    for _ in range(int(iterations)):
        lp = operator @ p
        p += step * lp if order == 1 else -0.25 * step * (operator @ lp)
    return p


def blend(
    points: np.ndarray, topo: MeshTopology, envelope: np.ndarray, iterations: int,
    n_rows: int,
) -> np.ndarray:
    """Paper step 7: plain umbrella sweeps, envelope-scaled, to join the pulled area smoothly.

    Parameters
    ----------
    points : (M, 3) float
    topo : MeshTopology
    envelope : (M,) float; vertices with 0 do not move
    iterations : int
    n_rows : int
        Only vertices ``< n_rows`` (whose umbrellas are complete) may move.

    Returns
    -------
    (M, 3) float64
    """
    p = np.array(points, dtype=np.float64)
    if iterations <= 0:
        return p
    avg = umbrella_operator(topo)[:n_rows]
    step = np.asarray(envelope, dtype=np.float64)[:n_rows, None]
    for _ in range(int(iterations)):
        p[:n_rows] += step * (avg @ p - p[:n_rows])
    return p


def curvature_roughness(points: np.ndarray, topo: MeshTopology, free: np.ndarray) -> float:
    """How unevenly a filled surface is curved over and around the fill: sum of squared mean
    curvature differences across the edges touching the free vertices (quadric fit).

    Used to choose between candidate fills: the surface a dent was pressed into is, over the
    dent's span, as evenly curved as its surroundings; a fill that sags, bulges or leaves
    part of the dent shows as a change of curvature.
    """
    edges = topo.edges
    touch = free[edges[:, 0]] | free[edges[:, 1]]
    e = edges[touch]
    verts = np.unique(e)
    n = vertex_normals(points, topo)
    k1, k2, _, _ = principal_curvatures(points, topo, n, verts)
    mean = np.zeros(topo.n_vertices)
    mean[verts] = 0.5 * (k1 + k2)
    return float(np.sum((mean[e[:, 0]] - mean[e[:, 1]]) ** 2))


def curvature_kinks(points: np.ndarray, topo: MeshTopology, free: np.ndarray) -> float:
    """How sharply a filled surface's curvature turns over and around the fill: sum of the
    squared umbrella Laplacian of the mean curvature (quadric fit) at the vertices of the edges
    touching the free vertices.

    :func:`curvature_roughness`'s second difference. Where the surroundings' curvature varies
    (a wave), their own change across the fill counts against every fill in the first
    difference, most against one that follows it; the second difference is near zero along a
    steady change and large where a fill's curvature stops following it at the fill's edge.
    """
    edges, adj = topo.edges, topo.adjacency
    touch = free[edges[:, 0]] | free[edges[:, 1]]
    verts = np.unique(edges[touch])
    ring = np.union1d(verts, adj[verts].indices)
    k1, k2, _, _ = principal_curvatures(points, topo, vertex_normals(points, topo), ring)
    mean = np.zeros(topo.n_vertices)
    mean[ring] = 0.5 * (k1 + k2)
    lap = mean[verts] - (adj[verts] @ mean) / topo.degree[verts]
    return float(np.sum(lap**2))


def fill_scores(
    candidates: list[np.ndarray], points: np.ndarray, topo: MeshTopology, free: np.ndarray,
    bound: float,
) -> list[float]:
    """:func:`curvature_roughness` of each candidate fill; ``inf`` for one that is not finite or
    moves a free vertex further than ``bound`` from ``points`` (a diverging fill)."""
    scores = []
    for c in candidates:
        move = np.abs(c[free] - points[free]).max() if free.any() else 0.0
        ok = bool(np.all(np.isfinite(c))) and move <= bound
        r = curvature_roughness(c, topo, free) if ok else np.inf
        scores.append(r if np.isfinite(r) else np.inf)
    return scores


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


def evenly_curved(
    fill_curvature: np.ndarray, free: np.ndarray, topo: MeshTopology,
    surface_curvature: np.ndarray, n_domain: int,
) -> bool:
    """A fill whose mean curvature changes across an edge touching the free vertices by less
    than ``EVEN_FILL`` of the surroundings' mean curvature (RMS over both): no other fill
    could be told to be more even, so ``fill="auto"`` keeps it without building them.

    Parameters
    ----------
    fill_curvature : (M,) float
        The fill's mean curvature (:func:`cotan_mean_curvature`); only the domain's is read.
    free : (M,) bool
    topo : MeshTopology
    surface_curvature : (M,) float
        The input's fitted mean curvature; its RMS is taken over the fixed vertices of the
        domain (outside the dent's zone).
    n_domain : int
        The first ``n_domain`` vertices have complete neighbourhoods (:class:`Region`).
    """
    e = topo.edges
    e = e[(free[e[:, 0]] | free[e[:, 1]]) & (e[:, 0] < n_domain) & (e[:, 1] < n_domain)]
    around = np.asarray(surface_curvature, dtype=np.float64)[:n_domain][~free[:n_domain]]
    if len(e) == 0 or around.size == 0:
        return False
    h = np.asarray(fill_curvature, dtype=np.float64)
    return float(np.mean((h[e[:, 0]] - h[e[:, 1]]) ** 2)) < EVEN_FILL**2 * float(
        np.mean(around**2))


def move_bound(linear: list[np.ndarray], points: np.ndarray, free: np.ndarray) -> float:
    """Twice the largest move of a free vertex in the linear (always stable) fills."""
    return 2.0 * max(
        (np.abs(c[free] - points[free]).max() if free.any() else 0.0) for c in linear
    )


def envelope_weight(envelope: np.ndarray, sweeps: int) -> np.ndarray:
    """The fraction of the converged correction applied at each vertex.

    In eq. 3 the envelope is each sweep's step toward the relaxed position, so after ``n``
    sweeps toward a fixed target a vertex has gone ``1 - (1 - e)^n`` of the way. The converged
    fast path applies that fraction of its correction: ``sweeps = 1`` scales the correction
    by the envelope itself; larger values make a mid-grey envelope correct almost fully while
    keeping the soft start at the envelope's edge (0 stays exactly 0, 1 stays 1).

    Parameters
    ----------
    envelope : (M,) float in [0, 1]
    sweeps : int >= 1

    Returns
    -------
    (M,) float64 in [0, 1]
    """
    e = np.asarray(envelope, dtype=np.float64)
    return 1.0 - (1.0 - e) ** int(sweeps)


def normal_part(correction: np.ndarray, surface: np.ndarray, topo: MeshTopology,
                normals: np.ndarray | None = None) -> np.ndarray:
    """The component of a correction along the corrected surface's normals.

    The fill's tangential motion is only a re-spacing of vertices along the surface (it would
    slide texture and skew quads); the dent is the normal part.

    Parameters
    ----------
    correction, surface : (M, 3) float
    topo : MeshTopology
    normals : (M, 3) float, optional
        ``surface``'s unit vertex normals (either orientation), where already computed.

    Returns
    -------
    (M, 3) float64
    """
    n = vertex_normals(surface, topo) if normals is None else normals
    return np.einsum("ij,ij->i", correction, n)[:, None] * n


NOISE_THRESHOLD = 0.05
# Light noise (sigma 0.025-0.1 % of the size) took the clean path off its feet: the fill judge
# and the curvature fills read noise for shape (measured 2026-12-19 on the nine quality
# meshes, frame 5: at 0.05 %, 0.05-1.75, mean 0.68; denoised 0.05-0.19, mean 0.13). Both
# estimators must agree below NOISE_THRESHOLD; clean meshes reach 0.016 (alternating
# diagonals) and 0.0023 (the dents) at most, light noise of 0.025 % 0.014-0.026 and 0.009-0.017.
LIGHT_NOISE = 0.012
FIT_NOISE = 0.008
NOISE_BAND = 0.25
# Below the ramps, a clean fix under light noise still shimmers (its seeds and its fill
# judge follow the noise: temporal jitter 3-14 on the spheres at 0.01-0.015 % of the size);
# where both estimators measure some noise, over these floors (the clean quality meshes: at
# most 0.016 with the fit at 0.0004, and 0.0023 by the fit with the umbrella at 0.001), that
# clean correction is averaged by the temporal window as a denoised fill is.
LIGHT_FLOOR = 0.005
FIT_FLOOR = 0.003
NOISE_SAMPLES = 2000
DENOISE_ITERATIONS = 30
NOISY_MIN_COMPONENT = 12
# Soft seeds: where a denoised frame has no group of NOISY_MIN_COMPONENT seeds, groups down to
# NOISY_SOFT_COMPONENT are taken and the fill is scaled by their confidence (0.2-0.8 for 8-11
# vertices; seeds.seed_confidence), so a faint valley's fix fades in and out with the
# evidence instead of popping when its group crosses 12. Measured with the temporal window on
# the 18 noisy and baked-noise cases: no residual higher, mean 0.253 -> 0.247 (baked
# irregular 0.339 -> 0.270); baked jitter ridge_quad 1.31 -> 0.94, irregular 5.58 -> 2.26,
# the rest unchanged; noisy sweep: none worse by 0.01, 5 faint sheets and waves better (up to
# 0.944 -> 0.380). The price: on the test suite's dent-free noisy neck, 20 of 24 noise draws
# get a fill (11 of 24 with the hard cut alone) of at most 0.010 (1.5 noise sigmas), the
# same as before, and the mean distance to the cylinder is unchanged (0.00254). 6 gave
# 0.2467 and 2.10, at 23 of 24 draws.
NOISY_SOFT_COMPONENT = 8
# On a denoised surface the dent's anomaly is cut at 0.3 of the seeds' excess (0.1 when clean)
# and kept where connected to the seeds. Measured on the noisy cases (3 frames each): the
# residual drops on all of them, and the zone covers 52-72 % of the dent on the noisy neck and
# quad sphere, up from 32-56 % with the previous 3-MAD noise floor (which the dent's own flanks
# inflate). Cuts of 0.1-0.2 and 0.5-0.7 did worse on all of them, 0.4 on all but one.
NOISY_ANOMALY = 0.3
# ... and the curvature the zone is read from is averaged over 4 more rings, so residual noise
# does not break the anomaly up (residual -3 to -17 % on the noisy cases, 3 frames each).
NOISY_ZONE_SMOOTHING = 4


def cotan_average(points: np.ndarray, region: Region, normals: np.ndarray) -> sp.csr_matrix:
    """Row-normalised positive cotangent weights of the region's FEM triangles.

    The off-diagonal of the isotropic stiffness, negatives dropped, each row scaled to sum 1:
    an average over the umbrella that, unlike the uniform one, is exact for the coordinates of
    a flat grid of rectangles or right triangles (their diagonals get weight 0), so smoothing
    with it does not slide vertices along such a surface.

    Parameters
    ----------
    points, normals : (M, 3) float
    region : Region

    Returns
    -------
    (M, M) CSR, rows summing to 1 (0 for a vertex without positive weights)
    """
    iso = diffusion_tensors(np.zeros_like(points), np.zeros(len(points)), normals, 1.0)
    k, _ = anisotropic_stiffness(points, region.fem_triangles, region.fem_weights, iso,
                                 region.fem_pattern)
    w = (-k).tocsr()
    w.setdiag(0.0)
    w.data = np.maximum(w.data, 0.0)
    w.eliminate_zeros()
    total = np.asarray(w.sum(axis=1)).ravel()
    return (sp.diags(np.divide(1.0, total, out=np.zeros_like(total), where=total > 0)) @ w).tocsr()


def median_edge_length(points: np.ndarray, topo: MeshTopology) -> float:
    """Median length of ``topo``'s edges on ``points``, in the points' units."""
    e = topo.edges
    return float(np.median(np.linalg.norm(points[e[:, 0]] - points[e[:, 1]], axis=1)))


def noise_level(points: np.ndarray, topo: MeshTopology, normals: np.ndarray, n_rows: int) -> float:
    """Robust high-frequency roughness of a surface, in edge lengths.

    The normal component of the umbrella Laplacian is smooth on a smooth surface (it is the
    curvature times the squared edge length); noise makes it jump from vertex to vertex. The
    level is 1.4826 MAD of that component minus its own umbrella mean, over the first
    ``n_rows`` vertices, divided by the median edge length: about 0 on clean meshes, and about
    the noise sigma over the edge length on noisy ones.
    """
    avg = umbrella_operator(topo)
    lap = np.einsum("ij,ij->i", avg @ points - points, normals)
    high = (lap - avg @ lap)[:n_rows]
    h = median_edge_length(points, topo)
    spread = 1.4826 * float(np.median(np.abs(high - np.median(high))))
    return spread / max(h, 1e-300)


def fit_noise_level(points: np.ndarray, topo: MeshTopology, normals: np.ndarray,
                    n_rows: int) -> float:
    """Roughness against the surface's own quadrics, in edge lengths: the median over the
    first ``n_rows`` vertices (every ``stride``-th, at most ``NOISE_SAMPLES``) of the RMS
    distance of each vertex's 2-ring from its least-squares quadric
    (:func:`~.curvature.quadric_residual`), over the median edge length.

    Blind to the mesh's pattern, which :func:`noise_level`'s stencil sees (0.016 on a clean
    alternating-diagonal sphere, 0.0004 here), but not to a dent as sharp as a 2-ring (0.014
    on the speed benchmark's clean groove, which fills half its painted band); about the noise
    sigma over the edge length on a noisy surface.
    """
    rows = np.arange(0, n_rows, max(1, -(-n_rows // NOISE_SAMPLES)))
    if rows.size == 0:
        return 0.0
    h = median_edge_length(points, topo)
    return float(np.median(quadric_residual(points, topo, normals, rows))) / max(h, 1e-300)


def _ramp(x: float, threshold: float) -> float:
    """0 below ``threshold (1 - NOISE_BAND)``, 1 from ``threshold`` on, linear in between."""
    lo = threshold * (1.0 - NOISE_BAND)
    return float(np.clip((x - lo) / (threshold - lo), 0.0, 1.0))


def noise_weight(points: np.ndarray, topo: MeshTopology, normals: np.ndarray,
                 n_rows: int) -> float:
    """How much of the first ``n_rows``' fix comes from a denoised copy, in [0, 1].

    1 where :func:`noise_level` is above ``NOISE_THRESHOLD``. Below it, light noise: 1 where
    it is above ``LIGHT_NOISE`` and :func:`fit_noise_level` above ``FIT_NOISE`` (each
    estimator is fooled by something the other is not: a mesh pattern, a sharp dent), and
    the lesser of their ramps up to those thresholds over ``NOISE_BAND`` of each, so that a
    level that wanders below a threshold from frame to frame blends the two fixes instead of
    switching between them. The ramps end at the thresholds: the clean fix under light noise
    shimmers (temporal jitter 3-21), and a frame above both keeps none of it.
    """
    return noise_state(points, topo, normals, n_rows)[0]


def noise_state(points: np.ndarray, topo: MeshTopology, normals: np.ndarray,
                n_rows: int) -> tuple[float, bool]:
    """:func:`noise_weight`, and whether the first ``n_rows`` carry measurable light noise:
    :func:`noise_level` above ``LIGHT_FLOOR`` and :func:`fit_noise_level` above ``FIT_FLOOR``
    (then a clean fix's correction is averaged by the temporal window too)."""
    level = noise_level(points, topo, normals, n_rows)
    if level > NOISE_THRESHOLD:
        return 1.0, True
    if level <= min(LIGHT_FLOOR, LIGHT_NOISE * (1.0 - NOISE_BAND)):
        return 0.0, False
    fit = fit_noise_level(points, topo, normals, n_rows)
    return (min(_ramp(level, LIGHT_NOISE), _ramp(fit, FIT_NOISE)),
            level > LIGHT_FLOOR and fit > FIT_FLOOR)


def is_noisy(points: np.ndarray, topo: MeshTopology, normals: np.ndarray, n_rows: int) -> bool:
    """Whether the first ``n_rows`` are worked wholly on a denoised copy: a
    :func:`noise_weight` of 1 (noise above ``NOISE_THRESHOLD``, or above both light-noise
    thresholds)."""
    return noise_weight(points, topo, normals, n_rows) >= 1.0


def denoise(
    points: np.ndarray, topo: MeshTopology, n_rows: int, operator: sp.csr_matrix | None = None
) -> np.ndarray:
    """The working copy of a noisy surface: its first ``n_rows`` smoothed by
    ``DENOISE_ITERATIONS`` Taubin sweeps (with ``operator`` as the average, default the
    umbrella), the other rows held. Returns (M, 3) float64."""
    mask = np.zeros(len(points))
    mask[:n_rows] = 1.0
    return taubin_smooth(points, topo, mask, DENOISE_ITERATIONS, operator=operator)


def dent_zone(
    ring: np.ndarray,
    curvature: np.ndarray,
    adjacency: sp.csr_matrix,
    seeds: np.ndarray,
    sign: int,
    width: float,
    anomaly: float = 0.1,
    denoised: bool = False,
    background_spread: float = 0.0,
    half_width: float | None = None,
) -> tuple[np.ndarray, float]:
    """How much each vertex belongs to the dent: 1 inside, 0 outside, a ramp in between.

    The dent's curvature anomaly (concave floor, convex flanks) is where the smoothed
    curvature of a reached vertex differs from the region's median by more than ``anomaly``
    times the seeds' median excess. That set follows the valley wherever it runs, even where
    the seeds do not cover it. It is then grown until its radius reaches ``width`` half-widths
    ``sigma`` of the dent, ``sigma`` being read off the ring profile (the seed band's
    half-width plus the rings out to the inflection, where the ring-mean curvature first
    drops to the median). For a Gaussian cross-section ``sigma`` is one standard deviation.

    Every step is continuous in the input, so the zone does not jump by a ring when the dent
    changes a little between frames (which made the fix pop: temporal jitter 10.7 on the
    triangulated sphere): the anomaly's cut is a ramp over +-0.05 of the seeds' excess, the
    band's half-width is a continuous estimate (:func:`band_half_width`), and the growth by a
    fractional number of rings ``g`` is ``floor(g)`` max-dilations of the membership and a
    last one scaled by :func:`rim_share` of ``g - floor(g)`` (so that the fill moves about
    evenly with ``g``, not steeply as that ring fills). Vertices of partial membership are
    partly held to their input in the fill (:func:`zone_hold`). The zone is one ring wider
    than the ``ceil(g)`` rings of the hard zone this replaced, with that ring partly held.

    Parameters
    ----------
    ring : (M,) int
        Ring number from the seeds, -1 unreached.
    curvature : (M,) float
        Smoothed fast curvature over the same vertices.
    adjacency : (M, M) sparse
        Umbrella graph of the same vertices.
    seeds : (S,) int
    sign : {+1, -1}
        +1 for valleys (dents), -1 for ridges (wrinkles).
    width : float
        Zone radius in half-widths; 0 takes every reached vertex.
    anomaly : float
        Fraction of the seeds' excess curvature that marks a vertex as part of the dent.
    denoised : bool
        The surface was denoised, so residual noise leaves anomaly blobs all over the region:
        the cut is ``NOISY_ANOMALY`` of the seeds' excess instead of ``anomaly``, and only the
        anomaly connected to the seeds counts.
    background_spread : float
        Standard deviation over the region of the surface's own curvature under the dent
        (the background of :func:`curvature_excess`). Where it is a large fraction of the
        seeds' excess (a wave: between the two fractions of ``VARYING_BACKGROUND``, a ramp),
        the profile may never fall back to the median, and ``sigma`` is capped at
        ``SIGMA_PER_HALF_MAX`` half-maximum radii (:func:`half_max_radius`): a zone much wider
        than the dent would replace the surface's own shape. On a uniformly curved surface a
        wide zone is filled back to it.
    half_width : float, optional
        ``sigma`` to grow the zone by instead of this frame's own reading
        (:func:`zone_half_width`): the temporal window's trend of it
        (:func:`~dentfair_usd.core.temporal.half_width_trend`). Not used where this frame
        reads none (its zone is then every reached vertex).

    Returns
    -------
    membership : (M,) float64 in [0, 1]
    sigma : float
        The half-width in rings (the reached rings' count where none is read).
    """
    reached = ring >= 0
    if width <= 0 or not reached.any():
        return reached.astype(np.float64), float(ring.max() + 1)
    sigma = zone_half_width(ring, curvature, adjacency, seeds, sign, background_spread)
    if sigma is None:
        return reached.astype(np.float64), float(ring.max() + 1)
    if half_width is not None:
        sigma = float(half_width)
    excess = sign * (curvature - np.median(curvature[reached]))
    peak = float(np.median(excess[seeds]))
    cut = NOISY_ANOMALY if denoised else anomaly
    rel = np.abs(excess) / max(peak, 1e-300)
    member = np.where(reached, np.clip((rel - (cut - 0.05)) / 0.1, 0.0, 1.0), 0.0)
    member[seeds] = 1.0
    if denoised:
        member *= _connected_to((reached & (rel > cut)) | _mask(seeds, ring.size), seeds,
                                adjacency)
    # The anomaly reaches about 2.8 sigma from the floor; grow it to width * sigma, and a ring.
    grow = max(width - 2.8, 0.0) * sigma + 1.0
    full = int(np.floor(grow))
    for _ in range(full):
        member = _dilate(member, adjacency, reached)
    return np.maximum(member, rim_share(grow - full) * _dilate(member, adjacency, reached)), sigma


def zone_half_width(
    ring: np.ndarray,
    curvature: np.ndarray,
    adjacency: sp.csr_matrix,
    seeds: np.ndarray,
    sign: int,
    background_spread: float = 0.0,
) -> float | None:
    """The dent's half-width ``sigma`` in rings, as :func:`dent_zone` reads it off the ring
    profile: the seed band's half-width (:func:`band_half_width`) less one, plus the
    interpolated ring where the ring-mean curvature excess first falls to the median, capped
    at ``SIGMA_PER_HALF_MAX`` half-maximum radii over the ramp of ``VARYING_BACKGROUND``.

    Parameters are :func:`dent_zone`'s.

    Returns
    -------
    float, in rings, or None where no vertex is reached or the profile never falls to the
    median.
    """
    reached = ring >= 0
    if not reached.any():
        return None
    excess = sign * (curvature - np.median(curvature[reached]))
    inflection = _crossing(_ring_mean(ring, excess), 0.0)
    if inflection is None:
        return None
    sigma = band_half_width(seeds, adjacency) - 1.0 + inflection
    peak = float(np.median(excess[seeds]))
    # A ramp, not a switch, so the zone does not jump between frames.
    lo, hi = VARYING_BACKGROUND
    varying = np.clip((background_spread / max(peak, 1e-300) - lo) / (hi - lo), 0.0, 1.0)
    if varying > 0:
        cap = SIGMA_PER_HALF_MAX * half_max_radius(ring, excess, seeds, adjacency)
        sigma -= varying * max(sigma - cap, 0.0)
    return float(sigma)


# dent_zone's cap on the half-width where the surface's own curvature varies. The half-width
# is 1.4-1.6 half-maximum radii on the clean cases and up to 2.7 on the noisy wide necks of the
# sweep; a runaway reading reaches 7-10. The background's spread is 0.17-0.30 of the seeds'
# excess on the noisy wave, at most 0.125 on the noisy necks and spheres; the cap comes in
# over the ramp between the two fractions.
SIGMA_PER_HALF_MAX = 3.0
VARYING_BACKGROUND = (0.13, 0.2)

# On a denoised region the direction field's pull toward the principal frame is this fraction
# of ``curvature_guidance``: the residual noise makes that frame wander from vertex to vertex
# and from frame to frame. Measured with the temporal window against 1 (the clean cases'):
# the noisy spheres 0.239/0.233 -> 0.228/0.223, with baked noise 0.307/0.242 -> 0.257/0.218
# and jitter 2.66/1.79 -> 2.13/1.59; the other noisy cases within 0.005 except wavy_quad
# 0.336 -> 0.323; the noisy sweep's necks +0.001 on average (none worse by 0.01), its sheets
# and waves -0.003 (5 better by 0.01-0.05, none worse). 0.5 and 0 were between or worse.
NOISY_GUIDANCE = 0.25

# The surface's own curvature under a dent (curvature_excess) is averaged over at least
# BACKGROUND_LENGTH rings, and over BACKGROUND_PER_WIDTH times the dent's half-maximum radius,
# away from the BACKGROUND_HOLE radii around the dent. On a denoised surface over at least
# NOISY_BACKGROUND_LENGTH rings: residual noise is correlated over a few rings and the valley is
# only a few noise spreads deep, so a shorter average follows both.
BACKGROUND_LENGTH = 6.0
NOISY_BACKGROUND_LENGTH = 15.0
BACKGROUND_PER_WIDTH = 2.5
BACKGROUND_HOLE = 3.0


def half_max_radius(
    ring: np.ndarray, excess: np.ndarray, seeds: np.ndarray, adjacency: sp.csr_matrix,
) -> float:
    """Distance in rings from a valley's centre line to where its curvature excess halves.

    The ring-mean excess is interpolated where it falls to half the seeds' median; the seed
    band's half-width (:func:`band_half_width`) less one is added. Unlike the inflection that
    :func:`dent_zone` reads, the half-maximum lies on the valley's steep inner slope, so a
    curved surface under the dent (a wave, a bend) shifts it little. For the mean curvature of
    a Gaussian cross-section it is about 0.63 standard deviations.

    Parameters
    ----------
    ring : (M,) int
        Ring number from the seeds, -1 unreached.
    excess : (M,) float
        Curvature excess, of the seeds' sign at the seeds.
    seeds : (S,) int
    adjacency : (M, M) sparse

    Returns
    -------
    float, in rings (the reached rings' count where the excess never halves).
    """
    peak = float(np.median(excess[seeds]))
    r = _crossing(_ring_mean(ring, np.sign(peak) * excess), 0.5 * abs(peak))
    if r is None:
        return float(ring.max() + 1)
    return band_half_width(seeds, adjacency) - 1.0 + r


def curvature_excess(
    curvature: np.ndarray, graph: UmbrellaGraph, smoother: GraphSmoother, seed_kwargs: dict,
    denoised: bool,
) -> np.ndarray:
    """The fast curvature less the surface's own curvature under the dent (step 2, first part).

    A dent on a wave or a bend sits on a curvature that varies over the region: measured
    against the region's median, the valley is seeded only where the surface's own curvature
    adds to it, and its profile never falls back to the median, so its width is misread (the
    wave case: 8-14 seeds on a crest and a zone over the whole region, residual 1.35). Here a
    first seed test against the median locates the valley; the background is
    :func:`~dentfair_usd.core.seeds.curvature_background` over the vertices farther than
    ``BACKGROUND_HOLE`` half-maximum radii (:func:`half_max_radius`) from those seeds, averaged
    over ``BACKGROUND_PER_WIDTH`` radii or ``BACKGROUND_LENGTH`` rings, whichever is longer (a
    shorter average follows a wide dent's own flanks). Without a vertex outside the hole, and
    on a clean surface without a first seed, it is the median, as before; on a denoised
    surface without a first seed it is the background over the whole region.

    Parameters
    ----------
    curvature : (M,) float
        Fast curvature of the region's vertices.
    graph : UmbrellaGraph
        The region's umbrella graph.
    smoother : GraphSmoother
        Of the same graph.
    seed_kwargs : dict
        Keyword arguments of the frame's :func:`~dentfair_usd.core.seeds.select_seeds` call.
    denoised : bool
        The surface was denoised (a longer average, ``NOISY_BACKGROUND_LENGTH``).

    Returns
    -------
    (M,) float64
    """
    k = np.asarray(curvature, dtype=np.float64)
    adjacency = graph.adjacency
    first, _ = select_seeds(k, graph, **seed_kwargs)
    if first.size == 0 and not denoised:
        # On a clean surface a background without a located valley invents seeds: it seeded
        # 12-525 vertices of dent-free meshes (a bent neck, the bare wave), the median none.
        return k - np.median(k)
    if first.size == 0:
        # On a denoised one the long average invents none (72 noisy dent-free runs of the
        # quality meshes), and a wrinkle on a wave may be seeded only against it.
        return k - curvature_background(k, smoother, NOISY_BACKGROUND_LENGTH)
    ring = graph_rings(adjacency, first)
    smoothed = graph_average(k, graph, seed_kwargs["smoothing"])
    r50 = half_max_radius(ring, smoothed - np.median(smoothed), first, adjacency)
    outside = np.where(ring >= 0, np.clip(ring - BACKGROUND_HOLE * r50, 0.0, 1.0), 1.0)
    if not outside.any():
        return k - np.median(k)
    length = max(NOISY_BACKGROUND_LENGTH if denoised else BACKGROUND_LENGTH,
                 BACKGROUND_PER_WIDTH * r50)
    return k - curvature_background(k, smoother, length, prior=outside)


def _ring_mean(ring: np.ndarray, values: np.ndarray) -> np.ndarray:
    """(R,) mean of ``values`` over each ring of the reached vertices (``ring >= 0``)."""
    reached = ring >= 0
    r = ring[reached]
    return np.bincount(r, weights=values[reached]) / np.maximum(np.bincount(r), 1)


def _crossing(mean: np.ndarray, level: float) -> float | None:
    """Ring, interpolated, where a ring-mean profile first falls to ``level`` after ring 0;
    ``None`` if it never does.

    The fraction is clamped to its ring pair: where the seeds' own ring is already at or
    below ``level`` (mixed valley and ridge seeds of mode ``"both"``) it is 0, not a division
    by ~0 that sent the half-width to -1e300.
    """
    below = np.flatnonzero(mean[1:] <= level)
    if below.size == 0:
        return None
    last = int(below[0])
    frac = (mean[last] - level) / max(mean[last] - mean[last + 1], 1e-300)
    return last + min(max(frac, 0.0), 1.0)


def _mask(index: np.ndarray, n: int) -> np.ndarray:
    """(n,) bool, True at ``index``."""
    out = np.zeros(n, dtype=bool)
    out[index] = True
    return out


def _dilate(values: np.ndarray, adjacency: sp.csr_matrix, keep: np.ndarray) -> np.ndarray:
    """Max over each vertex and its neighbours (a continuous dilation), zero outside ``keep``.

    ``values`` >= 0; ``adjacency`` a CSR pattern (its rows are read, not its values).
    """
    return np.where(keep, np.maximum(values, graph_row_max(values, adjacency)), 0.0)


def band_half_width(seeds: np.ndarray, adjacency: sp.csr_matrix) -> float:
    """Half-width of the seed band in rings, continuous in the band's shape.

    A band ``w`` vertices wide keeps a fraction ``s = (w - 2) / w`` of its vertices through
    one erosion, so ``1 / (1 - s) = w / 2``; plus 0.5 this follows the number of erosions the
    band survives (``ceil(w / 2)``) on average without its unit steps. ``s`` is capped at 0.9
    (half-width 10.5), which also covers a band that is a whole component and never erodes.
    """
    band = _mask(seeds, adjacency.shape[0])
    deg = np.asarray(adjacency.sum(axis=1)).ravel()
    kept = band & ((adjacency @ band.astype(np.float64)) >= deg)
    s = min(kept.sum() / max(band.sum(), 1), 0.9)
    return 1.0 / (1.0 - s) + 0.5


# A vertex of zone membership u is held toward its input by ZONE_HOLD (1 - u) / u times the
# stiffness of a smooth bump as wide as the dent (see converged_fill); held harder than
# HOLD_LIMIT it is fixed. Measured on the quality cases and the sweep: 10 keeps every clean
# quality case's jitter <= 0.69 (the triangulated sphere was 10.7 with the hard zone) and
# lowers 22 of the sweep's 48 noisy necks by > 0.01 (4 rise); 1 left the triangulated sphere
# at 0.91, 0.1 at 2.7, 3 raised 8 of the 16 sweep sheets by > 0.01 (10 raised 4, by <= 0.018).
# A limit of 100 gave the same quality-case figures within 0.002 on a zone of 8.9k instead of
# 9.7k unknowns on the speed benchmark (6 % faster), but it fixes more of the zone's rim: one
# sweep neck rose from 0.063 to 0.106 and six noisy ones by 0.02-0.09.
ZONE_HOLD = 10.0
HOLD_LIMIT = 1e3


# The zone's last, fractional ring of growth (dent_zone) is held by RIM_HOLD (1 - f) / f
# rather than ZONE_HOLD (1 - f) / f for its fraction f (rim_share). At ZONE_HOLD the fill
# hardly moves while f is small and then steeply as f nears 1: one frame of the hold-out
# sphere_tri_30f 0.051 -> 0.074 in residual over the last tenth of a ring, flat over the
# ring before, and a growth that wanders by 0.2 rings between frames (2.87-3.08 there)
# popped (jitter 15.0 frame by frame). Measured with the temporal window on the clean shots
# (hold-out shots but the ridges, the quality cases, the stages): sphere_tri_30f 1.75 ->
# 1.53, wavy_quad_30f 1.28 -> 0.79 (residual 0.055 -> 0.043), wavy_quad_10f 0.94 -> 0.14
# (0.076 -> 0.043), the quality case sphere_tri 0.79 -> 0.51, but sphere_quad 0.38 -> 0.47 and
# the necks' residuals +0.001-0.002. RIM_HOLD 10/3 (3.3): sphere_tri_30f 1.44, sphere_quad
# 0.53; 1: sphere_tri_30f 1.30, but irregular_30f 0.78 -> 1.29 and sphere_quad_30f 1.19.
RIM_HOLD = 5.0


def rim_share(fraction: float) -> float:
    """Membership scale of the zone's fractional ring of growth ``fraction`` in [0, 1]: the
    ``u`` at which :func:`zone_hold`'s ``ZONE_HOLD (1 - u) / u`` is ``RIM_HOLD (1 - f) / f``.

    0 at 0, 1 at 1, increasing; the identity where ``RIM_HOLD == ZONE_HOLD``.
    """
    z = ZONE_HOLD / RIM_HOLD
    return z * fraction / (1.0 + (z - 1.0) * fraction)


def zone_hold(membership: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The unknowns and their hold from :func:`dent_zone`'s membership.

    Returns
    -------
    free : (M,) bool
    hold : (M,) float64 >= 0
        ``ZONE_HOLD (1 - u) / u``, relative to the stiffness of a dent-wide bump (0 on fully
        free and on fixed vertices).
    """
    u = np.asarray(membership, dtype=np.float64)
    hold = np.full(u.shape, np.inf)
    np.divide(ZONE_HOLD * (1.0 - u), u, out=hold, where=u > 0)
    free = hold < HOLD_LIMIT
    return free, np.where(free, hold, 0.0)


def _connected_to(mask: np.ndarray, seeds: np.ndarray, adjacency: sp.csr_matrix) -> np.ndarray:
    """The part of ``mask`` (which holds the seeds) connected to a seed through ``mask``."""
    idx = np.flatnonzero(mask)
    _, label = connected_components(adjacency[idx][:, idx], directed=False)
    return _mask(idx[np.isin(label, label[np.searchsorted(idx, seeds)])], mask.size)


class Fill(NamedTuple):
    """A converged fill: its points and, where the choice computed them, their normals."""

    points: np.ndarray
    """(M, 3) float64"""
    normals: np.ndarray | None = None
    """(M, 3) float64 unit vertex normals of ``points`` (the evenly-curved test's), or None."""


def converged_fill(
    points: np.ndarray,
    reference: np.ndarray,
    free: np.ndarray,
    region: Region,
    tensors: np.ndarray,
    normals: np.ndarray,
    fill: str,
    hold: np.ndarray | None = None,
    length: float = 1.0,
    surface_curvature: np.ndarray | None = None,
    *,
    rings: int = 2,
) -> np.ndarray:
    """The converged fill of the free vertices by the method ``fill`` names.

    Parameters
    ----------
    points : (M, 3) float
        The region's working points (the input, or its denoised copy).
    reference : (M, 3) float
        The input points, against which ``"auto"`` bounds its candidates' moves.
    free : (M,) bool
    region : Region
    tensors : (M, 3, 3) float
        Anisotropic diffusion tensors (:func:`diffusion_tensors`).
    normals : (M, 3) float
    fill : {"auto", "biharmonic", "curvature", "chord"}
    hold : (M,) float >= 0, optional
        Relative hold of free vertices (:func:`zone_hold`): the penalty pulling vertex ``i``
        to its input is ``hold_i`` times the stiffness of a smooth bump ``length`` wide,
        ``mass_i / length^(2 order)`` for a system of order 1 or 2. Relative to the stiffness
        of a single vertex (the system's diagonal) it would pin the vertex: a kink in the
        fill wherever the input is not already smooth, which wrecked wide dents.
    length : float
        The dent's half-width.
    surface_curvature : (M,) float, optional
        The mean curvature of ``points`` by :func:`principal_curvatures` (defaults) with
        ``normals``. With it, ``"auto"`` keeps the anisotropic fill without building the
        others where it is as evenly curved as a fill can be measured to be
        (:func:`evenly_curved`), and the rest-curvature fill reads it instead of fitting
        again.
    rings : int
        The rings of that fit where ``surface_curvature`` is not given (the fill then makes
        it on the vertices it needs).

    Returns
    -------
    Fill
    """
    sub, tris, tri_w, pat = (region.topology, region.fem_triangles, region.fem_weights,
                             region.fem_pattern)
    key = region.fiedler  # a candidate banded ordering of each system's unknowns
    grads = FaceGradients(points, tris, tri_w, pat)
    stiff, mass = grads.stiffness(tensors), grads.mass
    rel = np.zeros(len(points)) if hold is None else np.asarray(hold, dtype=np.float64)
    hold1, hold2 = rel * mass / length**2, rel * mass / length**4  # for systems of order 1, 2
    if fill == "curvature":
        return Fill(curvature_fill(stiff, mass, points, free, sub, tensors, tris, tri_w,
                                   pattern=pat, hold=hold1, key=key))
    if fill != "auto":
        return Fill(solve_fairing(stiff, mass, points, free, 1, hold1, key) if fill == "chord"
                    else solve_fairing(stiff, mass, points, free, 2, hold2, key))
    candidates = [solve_fairing(stiff, mass, points, free, 2, hold2, key)]
    if surface_curvature is not None:
        # The test reads the fill's curvature off its cotangent Laplacian: a fraction of the
        # cost of the judge's quadric fit, and it separates better (see EVEN_FILL).
        fill0 = candidates[0]
        n_fill0 = vertex_normals(fill0, sub)
        h0 = cotan_mean_curvature(fill0, tris, tri_w, n_fill0)
        if evenly_curved(h0, free, sub, surface_curvature, region.n_domain):
            return Fill(fill0, n_fill0)
    iso = diffusion_tensors(np.zeros_like(normals), np.zeros(len(points)), normals, 1.0)
    k_iso = grads.stiffness(iso)
    candidates.append(solve_fairing(k_iso, mass, points, free, 2, hold2, key))
    bound = move_bound(candidates, reference, free)
    scores = fill_scores(candidates, reference, sub, free, bound)
    if scores[1] < scores[0]:
        # The curvature fill refines the isotropic one (it keeps a constant curvature where the
        # biharmonic sags). Where the anisotropic fill beats the isotropic one it never won on
        # the quality benchmark's cases (it costs ~40 % of a frame), so it is tried only here,
        # twice: carrying the operator's own curvature (exact for it on quad grids) and the
        # quadric fit's, scaled per vertex by the stencil's consistency (carrying the own
        # curvature blurs linear FEM's vertex pattern on alternating diagonals: 3.9 on the
        # triangulated sphere; the quadric one scores 0.13-0.16 unscaled, 0.090 scaled).
        coupled = np.flatnonzero(np.asarray(abs(k_iso[free]).sum(axis=0)).ravel() > 0)
        coupled = coupled[~free[coupled] | (rel[coupled] > 0)]
        fitted = np.full(len(points), np.nan)
        if surface_curvature is not None:  # that fit, already made for the whole domain
            fitted[coupled] = surface_curvature[coupled]
        else:
            k1, k2, _, _ = principal_curvatures(points, sub, normals, coupled, rings=rings)
            fitted[coupled] = 0.5 * (k1 + k2)
        candidates += [
            curvature_fill(k_iso, mass, points, free, sub, iso, tris, tri_w, pattern=pat,
                           hold=hold1, key=key),
            curvature_fill(k_iso, mass, points, free, sub, iso, tris, tri_w, pattern=pat,
                           mean_curvature=fitted, hold=hold1, key=key),
        ]
        triharmonic = None
        if np.std(fitted[coupled]) * length > VARYING_CURVATURE:
            # The curvature fills carry the surroundings' curvature harmonically; where it
            # varies around the dent (a wave) the triharmonic fill follows it better (the wave
            # case: 0.19-0.22 -> 0.04). On a constant one (a sphere) it sags where they do
            # not, yet can look as even to the judge. Its rows reach two rings past the free
            # set, complete only for free vertices whose neighbours are all in the region; the
            # others (at the region's edge, where the envelope fades) are held.
            edge = np.asarray(abs(k_iso[:, region.n_region:]).sum(axis=1)).ravel() > 0
            inner = free & ~edge
            if inner.any():
                triharmonic = len(candidates)
                candidates.append(solve_fairing(k_iso, mass, points, inner, 3,
                                                rel * mass / length**6, key))
        scores += fill_scores(candidates[2:], reference, sub, free, bound)
        if triharmonic is not None:  # it must be clearly the more even
            scores[triharmonic] *= 1.0 + HIGHER_ORDER_MARGIN
        best = int(np.argmin(scores))
        if (triharmonic is not None and best != triharmonic
                and np.isfinite(scores[triharmonic])
                and curvature_kinks(candidates[triharmonic], sub, free)
                < HIGHER_ORDER_KINKS * curvature_kinks(candidates[best], sub, free)):
            best = triharmonic
        if best in (2, 3):  # the two curvature fills: a soft choice between them
            other = 5 - best
            return Fill(soft_choice(candidates[best], candidates[other], scores[best],
                                    scores[other], CURVATURE_FILL_BAND))
        return Fill(candidates[best])
    return Fill(candidates[int(np.argmin(scores))])


def soft_choice(best: np.ndarray, other: np.ndarray, best_score: float, other_score: float,
                band: float) -> np.ndarray:
    """The better of two fills, blended with the other where their scores lie within ``band``
    of each other: half each at equal scores, all of ``best`` from a relative gap of
    ``band``, linear between. Continuous in the scores, so a choice whose scores cross
    between frames does not switch the fill in one step.

    Parameters
    ----------
    best, other : (M, 3) float
        The fills; ``best_score <= other_score``.
    best_score, other_score : float > 0
        Their :func:`fill_scores` (``other_score`` may be inf).
    band : float >= 0

    Returns
    -------
    (M, 3) float64
    """
    gap = other_score / best_score - 1.0 if np.isfinite(other_score) and best_score > 0 else np.inf
    if not gap < band:
        return np.asarray(best, dtype=np.float64)
    w = 0.5 + 0.5 * max(gap, 0.0) / band
    return w * np.asarray(best, dtype=np.float64) + (1.0 - w) * np.asarray(other)


# evenly_curved: a fill's RMS change of mean curvature across an edge (its cotan Laplacian's),
# as a fraction of the surroundings' RMS mean curvature (the quadric fit's). On the clean
# quality cases and the sweep, every frame where the judge preferred another fill had 28x this
# or more (a wave; with the quadric fit's curvature 7.6x); 23 of the 88 frames where it kept
# the anisotropic fill had less (27 with the quadric fit's), necks only; the speed benchmark's
# groove has 0.27x.
EVEN_FILL = 0.003

# The triharmonic fill is a candidate where the fitted mean curvature around the dent varies
# (standard deviation times the half-width, in radians) by more than this: 0.05-0.09 on the
# wave, at most 0.002 on the sphere and the saddle. It is kept only if its score is lower than
# the others' by HIGHER_ORDER_MARGIN: on the sweep's steep waves the fills' scores (and the
# truth's own) lie within 1-2 % of each other, whichever fill is the closer, while on `wavy`
# the triharmonic fill is 2.7-4.3 % lower on every frame.
VARYING_CURVATURE = 0.01
HIGHER_ORDER_MARGIN = 0.02
# ... or where its curvature turns at most this fraction as sharply (:func:`curvature_kinks`)
# as the chosen fill's, which the first difference misjudges on a wave (it counts the wave's
# own change of curvature). On the sweep's clean waves the order-3 fill scored 0.20-0.46 of
# the chosen fill's kinks where it was the better by 0.03-0.35 (the two quad waves at 0.168
# and 0.435 -> 0.025 and 0.082), and 0.52-1.16 wherever it was not; triangles 0.56-0.97.
HIGHER_ORDER_KINKS = 0.5

# The two curvature fills carry the same operator with two estimates of the surroundings'
# mean curvature, and on a sphere their scores lie within a fraction of a per cent of each
# other: the judge's pick flipped between frames (the hold-out sphere_quad_30f, 1.003 and
# 1.006 of the lowest crossing between frames 20 and 21: jitter 9.10 by itself, 1.65 after
# the temporal window's pop test). Within this relative band of each other's score the fill
# is their blend (soft_choice): that shot 1.65 -> 0.78, irregular_30f 0.84 -> 0.78,
# sphere_quad_10f 0.60 -> 0.59; the quality case sphere_quad 0.36 -> 0.38 with the same
# residual; the sweep's clean cases unchanged, 7 noisy sheets -0.006 to +0.001. 0.1 and 0.2
# gave 0.83 and 0.85 on sphere_quad_30f.
CURVATURE_FILL_BAND = 0.05


def _noise_state(points: np.ndarray, sub: MeshTopology, normals: np.ndarray,
                 n_region: int, options: DentFairOptions) -> tuple[float, bool]:
    """How much of the frame's fix is worked on a denoised copy of the region's ``points``,
    and whether its clean fix is averaged over frames too (:func:`noise_state`)."""
    if options.denoise != "auto":
        return 0.0, False
    return noise_state(points, sub, normals, n_region)


# The guidance's quadric fit (which also gives the seeds' directions) spans this many rings on
# a clean region, 2 (the estimator's default) on a denoised one. One ring is the more local
# fit, and on a clean surface no less accurate for the guidance: measured against 2, the clean
# sweep within -0.008/+0.006 (none by 0.01), the clean quality cases within 0.005 but for
# sphere_quad 0.064 -> 0.049 and sphere_tri 0.090 -> 0.033 (neck_quad's jitter 0.29 -> 0.55);
# the speed benchmark's frame 175 -> 161 ms (median of 32 interleaved pairs). On denoised
# regions 1 ring raised the baked-noise jitter (sphere_tri 1.59 -> 1.84).
CLEAN_GUIDANCE_RINGS = 1
NOISY_GUIDANCE_RINGS = 2


def guidance_rings(denoised: bool) -> int:
    """Rings of the guidance's quadric fit on a clean (or a denoised) region."""
    return NOISY_GUIDANCE_RINGS if denoised else CLEAN_GUIDANCE_RINGS


def dentfair_frame(
    points: np.ndarray,
    envelope: np.ndarray,
    topo: MeshTopology,
    options: DentFairOptions,
    regions: RegionCache,
    *,
    left_handed: bool = False,
    half_widths: tuple[float | None, float | None] = (None, None),
    analysis: FrameAnalysis | None = None,
    zone: Zone | None = None,
) -> tuple[np.ndarray, int, np.ndarray | None, np.ndarray | None, bool]:
    """Remove dents from one frame with the seed's method (paper steps 1-7).

    Parameters
    ----------
    points : (N, 3) float64
    envelope : (N,) float64 in [0, 1] (strength already applied)
    topo : MeshTopology
    options : DentFairOptions
    regions : RegionCache
    left_handed : bool
    half_widths : (float or None, float or None)
        The dent's half-width in rings to grow the zone by (:func:`dent_zone`) on the fix of
        the input and on that of a denoised copy, in place of the frame's own reading; None:
        the frame's own. :func:`frame_analysis` reads them.
    analysis : FrameAnalysis, optional
        :func:`frame_analysis` of the same points and envelope: its noise test and steps 1-2
        are taken instead of computed again.
    zone : Zone, optional
        The dent's zone on the fix of the input in place of the one :func:`dent_zone` would
        grow on this frame by ``half_widths[0]``: :func:`frame_zone`'s, or the temporal
        window's average of it (:func:`~dentfair_usd.core.temporal.zone_average`).

    Returns
    -------
    fixed : (N, 3) float64
        A new array; rows outside the painted region (envelope 0) are copies of ``points``,
        bit for bit.
    n_seeds : int
    fill : (N, 3) float64 or None
        On a denoised region with a dent, the part of ``fixed - points`` that fills it (the
        fill's normal move from the denoised copy, envelope-weighted), which the temporal
        window averages over frames (:mod:`~dentfair_usd.core.temporal`); on a clean region
        under measurable light noise, the whole correction (Notes); None elsewhere.
    fill_normals : (N, 3) float64 or None
        With ``fill``, or on a clean frame with a temporal window: the unit vertex normals of
        ``points`` on the region's rows (zero elsewhere), along which the window turns other
        frames' parts.
    clean : bool
        Fixed without denoising or light noise: the temporal window may average the whole
        correction where it pops between frames
        (:func:`~dentfair_usd.core.temporal.steady_share`).

    Notes
    -----
    Where the region's :func:`noise_weight` ``w`` lies strictly between 0 and 1 (light noise
    near a threshold), the frame is fixed both ways and the results blended, ``(1 - w)``
    clean and ``w`` denoised. Under measurable light noise (:func:`noise_state`) the clean
    part's whole correction is returned in ``fill`` too, with the denoised fill scaled by
    ``w``.
    """
    region = regions.get(envelope > 0)
    if analysis is None:
        p = np.asarray(points, dtype=np.float64)[region.vertices]
        normals = vertex_normals(p, region.topology, left_handed=left_handed)
        w, light = _noise_state(p, region.topology, normals, region.n_region, options)
        states: tuple[PathState | None, PathState | None] = (None, None)
    else:
        normals, (w, light) = analysis.normals, analysis.noise
        states = (analysis.clean, analysis.noisy)
    if w == 1.0:
        return (*_fix_frame(points, envelope, options, regions, left_handed, True, normals,
                            half_widths[1], states[1]), False)
    clean = _fix_frame(points, envelope, options, regions, left_handed, False, normals,
                       half_widths[0], states[0], zone)
    rows = region.vertices[:region.n_region]
    fill_normals = None  # only a temporal window turns parts along them
    if light or options.temporal_window > 0:
        fill_normals = np.zeros_like(clean[0])
        fill_normals[rows] = normals[:region.n_region]
    if not light:  # then w is 0 too: noise_state's ramps start above its floors
        return clean[0], clean[1], None, fill_normals, True
    # Under light noise the clean fix's own choices shimmer from frame to frame: all of its
    # correction goes to the temporal window, as a denoised frame's fill does.
    fill = np.zeros_like(clean[0])
    fill[rows] = (1.0 - w) * (clean[0][rows] - np.asarray(points, dtype=np.float64)[rows])
    if w == 0.0:
        return clean[0], clean[1], fill, fill_normals, False
    noisy = _fix_frame(points, envelope, options, regions, left_handed, True, normals,
                       half_widths[1], states[1])
    if noisy[2] is not None:
        fill += w * noisy[2]
    fixed = clean[0]  # blended on the painted rows only: elsewhere both are the input, and
    fixed[rows] = (1.0 - w) * fixed[rows] + w * noisy[0][rows]  # (1 - w) x + w x may not be x
    return fixed, (noisy if w >= 0.5 else clean)[1], fill, fill_normals, False


class PathState(NamedTuple):
    """Steps 1-2 of one fix of a frame (on the input or on a denoised copy), as
    :func:`frame_analysis` keeps them for the fix: region-local arrays, picklable."""

    p: np.ndarray | None
    """(M, 3) float64 the denoised copy; None on the input's path (the input's points)"""
    normals: np.ndarray | None
    """(M, 3) its unit vertex normals; None on the input's path (the input's)"""
    slide: np.ndarray | None
    """(M, 3) the tangential part of the denoising; None on the input's path (zero)"""
    k_surface: np.ndarray
    """(n_region,) fast curvature"""
    k: np.ndarray
    """(n_region,) its excess over the surface's own (:func:`curvature_excess`)"""
    h: float
    """median edge length"""
    seeds: np.ndarray
    """(S,) the valley's (or ridge's) seeds"""
    kind: np.ndarray
    """(S,) +1 valley, -1 ridge"""
    confidence: float
    """the fill's scale (below 1 for the soft seeds of a denoised frame)"""


class _Seeded(NamedTuple):
    """Steps 1-2 of one frame's fix (:func:`_seed_frame`), on the region's local vertices."""

    region: Region
    p_in: np.ndarray
    """(M, 3) the input's points"""
    e: np.ndarray
    """(M,) envelope"""
    p: np.ndarray
    """(M, 3) the points fixed: the input's or a denoised copy"""
    normals: np.ndarray
    """(M, 3) unit vertex normals of ``p``"""
    slide: np.ndarray
    """(M, 3) the tangential part of the denoising (zero on the input)"""
    found: PathState
    """the curvature and seeds, as :func:`frame_analysis` keeps them"""


class FrameAnalysis(NamedTuple):
    """What a frame's fix computes before its fill (:func:`frame_analysis`): the noise test,
    steps 1-2 of each fix the frame takes, and the dent's half-width each reads. Handed back
    to :func:`dentfair_frame` with the same points and envelope, it is not computed again."""

    normals: np.ndarray
    """(M, 3) float64 unit vertex normals of the input on the region's local vertices"""
    noise: tuple[float, bool]
    """:func:`noise_state`'s weight of the denoised fix and whether light noise was measured"""
    clean: PathState | None
    """the fix of the input, None where the frame does not take it"""
    noisy: PathState | None
    """the fix of a denoised copy, None where the frame does not take it"""
    half_widths: tuple[float | None, float | None]
    """the dent's half-width in rings each reads (:func:`zone_half_width`), None where that
    fix is not taken, finds no seeds or grows no zone"""


def _seed_frame(
    points: np.ndarray, envelope: np.ndarray, options: DentFairOptions, regions: RegionCache,
    left_handed: bool, denoised: bool, normals: np.ndarray, state: PathState | None = None,
) -> _Seeded:
    """Steps 1-2 of :func:`_fix_frame`: the region (denoised if asked), its fast curvature
    and the seeds on the valley (or ridge); taken from ``state`` where it holds them."""
    region = regions.get(envelope > 0)
    sub = region.topology
    nr = region.n_region
    p_in = np.asarray(points, dtype=np.float64)[region.vertices]
    e = envelope[region.vertices]
    p = p_in
    slide = np.zeros_like(p_in)  # the tangential part of the denoising, added to the result
    if state is not None:
        return _Seeded(region, p_in, e, p if state.p is None else state.p,
                       normals if state.normals is None else state.normals,
                       slide if state.slide is None else state.slide, state)
    if denoised:
        # Scanner-like noise hides the valley and makes every curvature estimate random: work
        # on a denoised copy of the painted region (the envelope still scales the result).
        p = denoise(p_in, sub, nr)
        # The noise is tangential too, but the umbrella's tangential pull drifts on irregular
        # and alternating-diagonal meshes: that part comes from a copy smoothed with positive
        # cotangent weights, which leave a flat grid where it is.
        even = denoise(p_in, sub, nr, cotan_average(p_in, region, normals))
        normals = vertex_normals(p, sub, left_handed=left_handed)
        slide = (even - p_in) - np.einsum("ij,ij->i", even - p_in, normals)[:, None] * normals

    # Step 2: fast curvature, seeds on the valley (or ridge).
    k_surface = fast_curvature(p, sub, normals)[:nr]
    h = median_edge_length(p, sub)
    seed_kwargs = dict(
        mode=options.mode, threshold=options.seed_threshold,
        smoothing=options.curvature_smoothing + (2 if denoised else 0),
        floor=1e-3 / max(h, 1e-300),
        # Residual noise forms small blobs; a valley is a long curve of seeds.
        min_component=NOISY_MIN_COMPONENT if denoised else 3,
    )
    k = curvature_excess(k_surface, region.graph, region.smoother, seed_kwargs, denoised)
    seeds, kind = select_seeds(k, region.graph, **seed_kwargs)
    confidence = 1.0  # the fill's scale on a denoised frame (soft seeds, below)
    if seeds.size == 0 and denoised:
        seeds, kind = select_seeds(k, region.graph,
                                   **{**seed_kwargs, "min_component": NOISY_SOFT_COMPONENT})
        confidence = seed_confidence(seeds, region.region_adjacency, NOISY_SOFT_COMPONENT,
                                     NOISY_MIN_COMPONENT)
    found = PathState(p if denoised else None, normals if denoised else None,
                      slide if denoised else None, k_surface, k, h, seeds, kind, confidence)
    return _Seeded(region, p_in, e, p, normals, slide, found)


def _zone_curvature(found: PathState, region: Region, options: DentFairOptions,
                    denoised: bool) -> tuple[np.ndarray, int, float]:
    """What :func:`dent_zone` reads besides the rings: the smoothed curvature excess, the
    valley's sign (+1) or the ridge's (-1), and the spread of the surface's own curvature."""
    ks = graph_average(found.k, region.graph,
                       options.curvature_smoothing + (NOISY_ZONE_SMOOTHING if denoised else 0))
    sign = 1 if found.kind[0] > 0 else -1
    return ks, sign, float(np.std(found.k_surface - found.k))


def _path_state(seeded: _Seeded, options: DentFairOptions, denoised: bool
                ) -> tuple[PathState, float | None]:
    """``seeded`` as kept for the fix, and the dent's half-width it reads (None without seeds
    or a zone to grow)."""
    seeds = seeded.found.seeds
    if seeds.size == 0 or options.zone_width <= 0:
        return seeded.found, None
    region = seeded.region
    sub, nr = region.topology, region.n_region
    ring = front_rings(sub.umbrella_rows, sub.umbrella_indices, region.vertices.size, seeds)
    ks, sign, spread = _zone_curvature(seeded.found, region, options, denoised)
    return seeded.found, zone_half_width(ring[:nr], ks, region.region_adjacency, seeds, sign,
                                         spread)


def frame_analysis(
    points: np.ndarray,
    envelope: np.ndarray,
    options: DentFairOptions,
    regions: RegionCache,
    *,
    left_handed: bool = False,
) -> FrameAnalysis:
    """What :func:`dentfair_frame` computes on this frame before any fill: the noise test,
    paper steps 1-2 of the fix of the input and of a denoised copy (each where the frame takes
    it), and the dent's half-width in rings each reads off its ring profile.

    Parameters are :func:`dentfair_frame`'s.

    Returns
    -------
    FrameAnalysis
    """
    region = regions.get(envelope > 0)
    p = np.asarray(points, dtype=np.float64)[region.vertices]
    normals = vertex_normals(p, region.topology, left_handed=left_handed)
    w, light = _noise_state(p, region.topology, normals, region.n_region, options)
    args = (points, envelope, options, regions, left_handed)
    clean = noisy = None
    widths: list[float | None] = [None, None]
    if w < 1.0:
        clean, widths[0] = _path_state(_seed_frame(*args, False, normals), options, False)
    if w == 1.0 or (light and w > 0.0):
        noisy, widths[1] = _path_state(_seed_frame(*args, True, normals), options, True)
    return FrameAnalysis(normals, (w, light), clean, noisy, (widths[0], widths[1]))


class Zone(NamedTuple):
    """The dent's zone of one frame's fix of the input (:func:`frame_zone`), as the temporal
    window averages it."""

    key: int
    """:attr:`Region.key` of the region it is read on: only zones of one region are averaged"""
    membership: np.ndarray
    """(n_region,) float64 in [0, 1], :func:`dent_zone`'s (or the window's average of it)"""
    sigma: float
    """:func:`dent_zone`'s half-width in rings, which also sets the fill's hold length"""


def frame_zone(
    envelope: np.ndarray, analysis: FrameAnalysis | None, half_width: float | None,
    options: DentFairOptions, regions: RegionCache,
) -> Zone | None:
    """The dent's zone that :func:`dentfair_frame`'s fix of the input grows on this frame by
    ``half_width``, from the frame's analysis (no points needed).

    Parameters
    ----------
    envelope : (N,) float in [0, 1]
        The frame's (strength applied), as analysed.
    analysis : FrameAnalysis or None
        :func:`frame_analysis` of the frame.
    half_width : float or None
        :func:`dent_zone`'s: the window's trend of the half-width, or None for the frame's
        own reading.
    options : DentFairOptions
    regions : RegionCache

    Returns
    -------
    Zone, or None where the frame has no fix of the input, finds no seeds on it or grows no
    zone (``options.zone_width`` 0).
    """
    found = None if analysis is None else analysis.clean
    if found is None or found.seeds.size == 0 or options.zone_width <= 0:
        return None
    region = regions.get(envelope > 0)
    sub, nr = region.topology, region.n_region
    ring = front_rings(sub.umbrella_rows, sub.umbrella_indices, region.vertices.size,
                       found.seeds)
    ks, sign, spread = _zone_curvature(found, region, options, False)
    membership, sigma = dent_zone(ring[:nr], ks, region.region_adjacency, found.seeds, sign,
                                  options.zone_width, background_spread=spread,
                                  half_width=half_width)
    return Zone(region.key, membership, sigma)


def _fix_frame(
    points: np.ndarray, envelope: np.ndarray, options: DentFairOptions, regions: RegionCache,
    left_handed: bool, denoised: bool, normals: np.ndarray, half_width: float | None = None,
    state: PathState | None = None, zone: Zone | None = None,
) -> tuple[np.ndarray, int, np.ndarray | None, np.ndarray | None]:
    """:func:`dentfair_frame` on the input (``denoised`` False) or on a denoised copy;
    ``normals`` are the region's unit vertex normals of ``points``; ``half_width`` is
    :func:`dent_zone`'s; ``state`` holds steps 1-2 where :func:`frame_analysis` computed them;
    ``zone`` is taken instead of :func:`dent_zone`'s (:func:`frame_zone`)."""
    input_normals = normals
    seeded = _seed_frame(points, envelope, options, regions, left_handed, denoised, normals,
                         state)
    out = np.array(points, dtype=np.float64)
    region, p_in, e, p, normals, slide, found = seeded
    h, seeds, kind, confidence = found.h, found.seeds, found.kind, found.confidence
    sub = region.topology
    nr, m = region.n_region, region.vertices.size
    if seeds.size == 0:
        if denoised:
            w = envelope_weight(e, options.envelope_sweeps)[:, None]
            moved = p_in + w * (normal_part(p - p_in, p, sub, normals) + slide)
            out[region.vertices[:nr]] = moved[:nr]
        return out, 0, None, None

    # Step 3: precise curvature at the seeds; the direction across the valley. With curvature
    # guidance the whole domain needs it anyway: fit once and read the seeds off it (each
    # vertex's fit is independent of which others are asked for).
    if options.curvature_guidance > 0:
        k1, k2, g1, g2 = principal_curvatures(p, sub, normals, rings=guidance_rings(denoised))
        d1, d2 = g1[seeds], g2[seeds]
    else:
        _, _, d1, d2 = principal_curvatures(p, sub, normals, seeds)
    seed_dirs = np.where((kind > 0)[:, None], d1, d2)

    # Steps 4-5: advancing front, then sign-invariant relaxation with the seeds locked.
    frames = TangentFrames(normals, sub.umbrella_rows, sub.umbrella_indices)
    z_seed = directions_to_field(seed_dirs, frames.b1[seeds], frames.b2[seeds])
    field, ring = propagate_directions(frames, m, seeds, z_seed)
    locked = _mask(seeds, m)
    guide = None
    if options.curvature_guidance > 0:
        spread = k1 - k2
        scale = float(np.median(spread[seeds])) or 1.0
        pull = options.curvature_guidance * (NOISY_GUIDANCE if denoised else 1.0)
        guide = (pull * np.minimum(spread / scale, 1.0)
                 * directions_to_field(g1, frames.b1, frames.b2))
    field = relax_directions(frames, field, locked, options.direction_iterations,
                             options.seed_anchor, guide)
    directions = field_to_directions(field, frames.b1, frames.b2)
    coherence = np.abs(field)

    # The unknowns: the dent's zone inside the region.
    membership = np.zeros(m)
    if zone is not None:
        membership[:nr], sigma = zone.membership, zone.sigma
    else:
        ks, sign, spread = _zone_curvature(found, region, options, denoised)
        membership[:nr], sigma = dent_zone(ring[:nr], ks, region.region_adjacency, seeds, sign,
                                           options.zone_width, denoised=denoised,
                                           background_spread=spread, half_width=half_width)
    free, hold = zone_hold(membership)

    # Step 6: anisotropic relaxation.
    fill_part = fill_normals = None
    if options.iterations > 0:
        rows, cols = sub.umbrella_rows, sub.umbrella_indices
        f = anisotropic_weights(p, normals, directions, coherence, rows, cols,
                                options.anisotropy)
        op = anisotropic_operator(f, rows, cols, m, m)
        fixed = explicit_fairing(op, p, np.where(free, e * membership, 0.0),
                                 options.iterations)
        fixed = p_in + normal_part(fixed - p_in, fixed, sub)
    else:
        tensors = diffusion_tensors(directions, coherence, normals, options.anisotropy)
        # On a denoised surface the residual noise dominates the judge of fill="auto": the
        # isotropic fill smooths it inside the zone and looks the more even while it sags
        # (noisy necks 0.36-0.45 against 0.17-0.32 with the anisotropic fill). Measured with
        # the anisotropic fill for every denoised region: noisy sweep necks 0.385 -> 0.366 on
        # average (23 lower by > 0.01, 11 higher, by up to 0.05), noisy sheets 0.594 -> 0.559
        # (12 lower, none higher); the noisy spheres, ridges and irregular sheet rise by
        # 0.005-0.034.
        fill = "biharmonic" if denoised and options.fill == "auto" else options.fill
        surface = 0.5 * (k1 + k2) if options.curvature_guidance > 0 else None
        solved, n_solved = converged_fill(p, p_in, free, region, tensors, normals, fill, hold,
                                          sigma * h, surface)
        weight = envelope_weight(e, options.envelope_sweeps)
        if denoised:
            # The denoising moves along the denoised surface's normals, as on a frame without
            # seeds, and the fill along its own: the two parts are then each steady where the
            # noise is baked into the surface (the denoising along the fill's normals turned
            # with the fill: baked jitter 0.83-13 -> 0.74-5.7 with the temporal window, noisy
            # residuals +0.000-0.004), and the temporal window averages the second alone.
            filled = (confidence * weight)[:, None] * normal_part(solved - p, solved, sub,
                                                                  n_solved)
            fixed = (p_in + weight[:, None] * (normal_part(p - p_in, p, sub, normals) + slide)
                     + filled)
            fill_part, fill_normals = np.zeros_like(out), np.zeros_like(out)
            rows = region.vertices[:nr]
            fill_part[rows] = filled[:nr]
            fill_normals[rows] = input_normals[:nr]
        else:
            fixed = p_in + weight[:, None] * normal_part(solved - p_in, solved, sub, n_solved)

    # Step 7: blend the pulled area into the rest.
    fixed = blend(fixed, sub, np.where(free, e, 0.0), options.blend_iterations, nr)
    out[region.vertices[:nr]] = fixed[:nr]
    return out, int(seeds.size), fill_part, fill_normals

"""The converged fills of a dent's zone, step 6's fixed point: the anisotropic fairing of
order 1 (the chord), 2 (the biharmonic fill, the default) or 3 (:func:`solve_fairing`), the
order-2 fill carrying the surroundings' curvature (:func:`carried_biharmonic`, a denoised
region's), the rest-curvature fill (:func:`curvature_fill`), and ``fill="auto"``'s judge
between them (:func:`converged_fill`: :func:`evenly_curved`, :func:`fill_scores`,
:func:`soft_choice`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import scipy.sparse as sp

from .curvature import principal_curvatures
from .fem import (
    FaceGradients,
    anisotropic_stiffness,
    cotan_mean_curvature,
    diffusion_tensors,
    stencil_consistency,
)
from .linalg import factor_spd
from .normals import vertex_normals
from .region import Region
from .topology import MeshTopology

__all__ = [
    "solve_fairing",
    "carried_biharmonic",
    "curvature_fill",
    "curvature_roughness",
    "smoothed_mean_curvature",
    "curvature_kinks",
    "fill_scores",
    "evenly_curved",
    "move_bound",
    "Fill",
    "converged_fill",
    "soft_choice",
]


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
    stiffness : (M, M) sparse, from :func:`.anisotropic_stiffness`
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
        A candidate banded ordering by value (:attr:`.Region.fiedler`; :func:`factor_spd`).

    Returns
    -------
    (M, 3) float64: ``points`` with the free rows replaced.
    """
    if order not in (1, 2, 3):
        raise ValueError(f"order must be 1, 2 or 3, got {order}")
    factor, b = _factored_rows(stiffness, mass, points, free, order, hold, key)
    out = np.array(points, dtype=np.float64)
    out[free] = factor.solve(b)
    return out


def _factored_rows(
    stiffness: sp.csr_matrix, mass: np.ndarray, points: np.ndarray, free: np.ndarray,
    order: int, hold: np.ndarray | None, key: np.ndarray | None,
) -> tuple:
    """:func:`solve_fairing`'s system on the unknowns ``U``: the factorization of
    ``(K (M^-1 K)^(order-1))_UU + diag(hold_U)`` (:func:`factor_spd`) and the right-hand side
    ``hold_U p_U - (K (M^-1 K)^(order-1))_UF p_F``, (|U|, 3)."""
    system = stiffness[free]
    if order > 1:
        inv = sp.diags(np.divide(1.0, mass, out=np.zeros_like(mass), where=mass > 0))
        for _ in range(order - 1):
            system = system @ inv @ stiffness
        system = system.tocsr()
    w = np.zeros(int(free.sum())) if hold is None else hold[free]
    b = w[:, None] * points[free] - system[:, ~free] @ points[~free]
    return factor_spd(system[:, free] + sp.diags(w), None if key is None else key[free]), b


def carried_biharmonic(
    stiffness: sp.csr_matrix, mass: np.ndarray, points: np.ndarray, free: np.ndarray,
    topo: MeshTopology, hold: np.ndarray | None = None, key: np.ndarray | None = None,
    normal_iterations: int = 1,
) -> np.ndarray:
    """The order-2 fill with the surroundings' curvature carried across the dent.

    :func:`solve_fairing`'s order 2 makes the operator's Laplacian ``L x = -M^-1 K x`` as small
    as it can over the free set, so on a surface curved across the dent (a sphere) it
    interpolates below the arc, the more the wider the zone. Here ``L x`` is made as close as
    it can to ``-eta n(x)``: ``eta`` is the operator's own normal curvature ``(L x) . n`` read
    on the fixed vertices and carried across the free set harmonically (through the same
    operator), ``n(x)`` the fill's normals (``normal_iterations`` re-solves from the input's).
    The fill minimises ``|K x + M eta n|^2`` in ``M^-1``, so it solves
    ``(K M^-1 K x)_U = -(K eta n)_U``: the same matrix as order 2, one more factorization
    (order 1, for the carrying; held vertices are carried to as free ones) and a few solves.
    A surface whose operator curvature is the same all over satisfies it (a sphere under the
    isotropic operator on an even grid); the anisotropic operator's varies from vertex to
    vertex, and there it sags less than order 2, not nothing. With ``eta = 0`` (a flat
    surround) it is order 2.

    Parameters
    ----------
    stiffness : (M, M) sparse, from :func:`.anisotropic_stiffness`
    mass : (M,) float
    points : (M, 3) float
    free : (M,) bool
        The unknowns; their faces and their neighbours' must be complete in the matrix.
    topo : MeshTopology
        For the normals.
    hold : (M,) float >= 0, optional
        As for :func:`solve_fairing` (order 2).
    key : (M,) float, optional
        As for :func:`solve_fairing`.
    normal_iterations : int >= 0
        Re-solves with the normals of the previous fill.

    Returns
    -------
    (M, 3) float64: ``points`` with the free rows replaced.
    """
    fixed = ~free
    inv = np.divide(1.0, mass, out=np.zeros_like(mass), where=mass > 0)
    eta = np.einsum("ij,ij->i", -(stiffness @ points) * inv[:, None], vertex_normals(points, topo))
    eta[mass <= 0] = 0.0  # rows outside the assembled faces
    k_u = stiffness[free]
    try:
        eta[free] = factor_spd(k_u[:, free], None if key is None else key[free]).solve(
            -(k_u[:, fixed] @ eta[fixed]))
    except RuntimeError:  # SuperLU: a free part with no fixed vertex around it is singular
        eta[free] = 0.0  # there are no surroundings to carry: plain order 2
    lu, b = _factored_rows(stiffness, mass, points, free, 2, hold, key)
    x = np.array(points, dtype=np.float64)
    n = vertex_normals(x, topo)
    for _ in range(int(normal_iterations) + 1):
        x[free] = lu.solve(b - k_u @ (eta[:, None] * n))
        n = vertex_normals(x, topo)
    return x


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
    stiffness : (M, M) sparse, :func:`.anisotropic_stiffness` of ``points``
    mass : (M,) float
    points : (M, 3) float
    free : (M,) bool
        The unknowns; their faces must be complete.
    topo : MeshTopology
        For the normals.
    tensors : (M, 3, 3) float
        The diffusion tensors, to rebuild the operator on the filled surface.
    triangles, tri_weights
        As for :func:`.anisotropic_stiffness`.
    normal_iterations : int
        Fixed-point iterations on the normals per pass.
    metric_passes : int
        Rebuilds of the operator on the current fill.
    smooth_rings : int
        Rings of averaging of the boundary samples over the fixed vertices.
    pattern : optional
        :func:`.fem_pattern` of ``triangles``.
    mean_curvature : (M,) float, optional
        ``(k1 + k2) / 2`` from another estimator, to carry as ``eta`` instead of the operator's
        own pointwise value wherever it is not NaN (only fixed vertices coupled to free ones
        matter). For trace-1 isotropic tensors the operator is half the Laplace-Beltrami, so
        its ``eta`` is this mean curvature times the stencil's consistency ``rho_v``
        (:func:`.stencil_consistency`, read on the input): the carried value is scaled by it at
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


def curvature_roughness(points: np.ndarray, topo: MeshTopology, free: np.ndarray,
                        smoothing: int = 0) -> float:
    """How unevenly a filled surface is curved over and around the fill: sum of squared mean
    curvature differences across the edges touching the free vertices (quadric fit).

    Used to choose between candidate fills: the surface a dent was pressed into is, over the
    dent's span, as evenly curved as its surroundings; a fill that sags, bulges or leaves
    part of the dent shows as a change of curvature.

    Parameters
    ----------
    points : (M, 3) float
    topo : MeshTopology
    free : (M,) bool
    smoothing : int
        Closed-umbrella averages of the mean curvature before its differences are taken
        (:func:`smoothed_mean_curvature`); 0 reads the fit as it is.
    """
    edges = topo.edges
    touch = free[edges[:, 0]] | free[edges[:, 1]]
    e = edges[touch]
    mean = smoothed_mean_curvature(points, topo, np.unique(e), smoothing)
    return float(np.sum((mean[e[:, 0]] - mean[e[:, 1]]) ** 2))


def smoothed_mean_curvature(points: np.ndarray, topo: MeshTopology, vertices: np.ndarray,
                            smoothing: int = 0) -> np.ndarray:
    """The quadric fit's mean curvature at ``vertices``, averaged ``smoothing`` times over
    each closed umbrella.

    The fit is made on ``vertices`` and the ``smoothing`` rings around them, and each average
    runs over the neighbours that have a value, so at ``vertices`` every average is over its
    whole umbrella.

    Parameters
    ----------
    points : (M, 3) float
    topo : MeshTopology
    vertices : (V,) int
    smoothing : int >= 0

    Returns
    -------
    (M,) float64, 0 outside ``vertices`` (and, with smoothing, the rings fitted around them)
    """
    adj = topo.adjacency
    fitted = np.asarray(vertices, dtype=np.int64)
    for _ in range(smoothing):
        fitted = np.union1d(fitted, adj[fitted].indices)
    k1, k2, _, _ = principal_curvatures(points, topo, vertex_normals(points, topo), fitted)
    mean, has = np.zeros(topo.n_vertices), np.zeros(topo.n_vertices)
    mean[fitted], has[fitted] = 0.5 * (k1 + k2), 1.0
    for _ in range(smoothing):
        total, count = mean + adj @ mean, has + adj @ has
        mean = np.divide(total, count, out=np.zeros_like(total), where=has > 0)
    return mean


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
    mean = smoothed_mean_curvature(points, topo, np.union1d(verts, adj[verts].indices))
    lap = mean[verts] - (adj[verts] @ mean) / topo.degree[verts]
    return float(np.sum(lap**2))


def fill_scores(
    candidates: list[np.ndarray], points: np.ndarray, topo: MeshTopology, free: np.ndarray,
    bound: float, smoothing: int = 0,
) -> list[float]:
    """:func:`curvature_roughness` (with ``smoothing``) of each candidate fill; ``inf`` for one
    that is not finite or moves a free vertex further than ``bound`` from ``points`` (a
    diverging fill)."""
    scores = []
    for c in candidates:
        move = np.abs(c[free] - points[free]).max() if free.any() else 0.0
        ok = bool(np.all(np.isfinite(c))) and move <= bound
        r = curvature_roughness(c, topo, free, smoothing) if ok else np.inf
        scores.append(r if np.isfinite(r) else np.inf)
    return scores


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
        The fill's mean curvature (:func:`.cotan_mean_curvature`); only the domain's is read.
    free : (M,) bool
    topo : MeshTopology
    surface_curvature : (M,) float
        The input's fitted mean curvature; its RMS is taken over the fixed vertices of the
        domain (outside the dent's zone).
    n_domain : int
        The first ``n_domain`` vertices have complete neighbourhoods (:class:`.Region`).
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
    light_noise: bool = False,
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
        Anisotropic diffusion tensors (:func:`.diffusion_tensors`).
    normals : (M, 3) float
    fill : {"auto", "biharmonic", "carried", "curvature", "chord"}
        ``"carried"`` is :func:`carried_biharmonic` (a denoised region's ``"auto"``).
    hold : (M,) float >= 0, optional
        Relative hold of free vertices (:func:`.zone_hold`): the penalty pulling vertex ``i``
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
    light_noise : bool
        ``points`` carry light noise (:func:`.noise_state`): the judge reads the candidates'
        curvature averaged over ``LIGHT_NOISE_JUDGE`` umbrellas.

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
    if fill == "carried":
        return Fill(carried_biharmonic(stiff, mass, points, free, sub, hold2, key))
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
    smoothing = LIGHT_NOISE_JUDGE if light_noise else 0
    scores = fill_scores(candidates, reference, sub, free, bound, smoothing)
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
        scores += fill_scores(candidates[2:], reference, sub, free, bound, smoothing)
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

# Under light noise (a clean fix below the denoising thresholds, noise.noise_state) the
# judge's quadric curvature reads the noise for shape: on the triangulated neck at 0.01 % of
# the size the anisotropic fill scored 4.0 (0.04 clean) against the isotropic fill's 3.6, and
# the triharmonic fill it then kept scored 0.37-0.40 where the anisotropic one gives 0.03.
# Averaged over one closed umbrella first, the judge keeps it (bench_light_noise.py, frame 5
# at 0.005-0.02 %, 3 noise draws: neck_tri 0.370/0.395/0.246 -> 0.026/0.035/0.030 at
# 0.01 %, no other of the 108 cells moved; its --sequence shots, with the window: neck_tri
# 0.114 -> 0.075, sphere_quad 0.103 -> 0.052 and 0.089 -> 0.086, sphere_tri 0.174 -> 0.049
# and 0.168 -> 0.136, none worse, jitter the same or lower). Averaging the curvature the
# curvature fill carries over 4 rings as well helped the spheres frame by frame but raised
# sphere_quad's 0.015 % shot 0.089 -> 0.103; not kept.
LIGHT_NOISE_JUDGE = 1

# The two curvature fills carry the same operator with two estimates of the surroundings'
# mean curvature, and on a sphere their scores lie within a fraction of a per cent of each
# other: the judge's pick flipped between frames (the hold-out sphere_quad_30f, 1.003 and
# 1.006 of the lowest crossing between frames 20 and 21: jitter 9.10 by itself, 1.65 after
# the temporal window's pop test). Within this relative band of each other's score the fill
# is their blend (soft_choice): that shot 1.65 -> 0.78, irregular_30f 0.84 -> 0.78,
# sphere_quad_10f 0.60 -> 0.59; the quality case sphere_quad 0.36 -> 0.38 with the same
# residual; the sweep's clean cases unchanged, 7 noisy sheets -0.006 to +0.001 (0.1 and 0.2
# gave 0.83 and 0.85 on sphere_quad_30f then). Since the zone is averaged over the window
# the two scores wander within a few per cent of each other for many frames (sphere_quad_60f:
# from frame 41 on, the gap 0-9 % and noisy), and a narrow band turns that wobble into the
# blend's weight: 2026-12-20, 0.05 -> 0.15 took the clean shots' jitter sphere_quad at 10,
# 20, 30, 40, 60 frames 0.36/0.61/0.75/0.92/1.44 -> 0.13/0.19/0.28/0.35/0.52, irregular
# 0.09/0.22/0.40/0.47/0.64 -> 0.07/0.15/0.23/0.30/0.54, no other shot moved; the quality
# case sphere_quad 0.051 -> 0.052 (jitter 0.180 -> 0.175), four clean sweep sheets -0.001
# to -0.003, nothing else. 0.1 and 0.25: sphere_quad_60f 0.69 and 0.41, the quality case
# 0.051 and 0.054.
CURVATURE_FILL_BAND = 0.15

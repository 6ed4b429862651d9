"""Scanner-like noise on the painted region: its level by two estimators
(:func:`noise_level`, :func:`fit_noise_level`), the weight between the fix of the input and
that of a denoised copy (:func:`noise_state`, :func:`noise_weight`), and the Taubin-smoothed
copy the denoised path works on (:func:`denoise`).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .curvature import quadric_residual
from .fem import anisotropic_stiffness, diffusion_tensors
from .region import Region
from .smoothing import taubin_smooth, umbrella_operator
from .topology import MeshTopology

__all__ = [
    "cotan_average",
    "median_edge_length",
    "noise_level",
    "fit_noise_level",
    "noise_weight",
    "noise_state",
    "is_noisy",
    "denoise",
]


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
# ... and at least this share of such a frame's fix comes from the denoised copy. A clean fix
# keeps all of the noise, so whatever its own choices add over the window, its jitter ratio
# (against the input's noise) is above 1: 1.00-1.02 on five of bench_light_noise.py's
# --sequence shots at 0.01-0.015 %. With a quarter of the fix denoised: 0.92-0.96 on every
# shot under light noise, residuals -0.035 to +0.017 (sphere_tri 0.042 -> 0.059, wavy_tri
# 0.196 -> 0.162); a fifth gave 0.93-0.97, a half 0.86-0.94 with ridge_quad 0.102 -> 0.161.
LIGHT_MIN_WEIGHT = 0.25
NOISE_SAMPLES = 2000
DENOISE_ITERATIONS = 30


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
    shimmers (temporal jitter 3-21), and a frame above both keeps none of it. Under
    measurable light noise (:func:`noise_state`) it is at least ``LIGHT_MIN_WEIGHT``.
    """
    return noise_state(points, topo, normals, n_rows)[0]


def noise_state(points: np.ndarray, topo: MeshTopology, normals: np.ndarray,
                n_rows: int) -> tuple[float, bool]:
    """:func:`noise_weight`, and whether the first ``n_rows`` carry measurable light noise:
    :func:`noise_level` above ``LIGHT_FLOOR`` and :func:`fit_noise_level` above ``FIT_FLOOR``
    (then a clean fix's correction is averaged by the temporal window too, and the weight is
    at least ``LIGHT_MIN_WEIGHT``)."""
    level = noise_level(points, topo, normals, n_rows)
    if level > NOISE_THRESHOLD:
        return 1.0, True
    if level <= min(LIGHT_FLOOR, LIGHT_NOISE * (1.0 - NOISE_BAND)):
        return 0.0, False
    fit = fit_noise_level(points, topo, normals, n_rows)
    w = min(_ramp(level, LIGHT_NOISE), _ramp(fit, FIT_NOISE))
    light = level > LIGHT_FLOOR and fit > FIT_FLOOR
    return (max(w, LIGHT_MIN_WEIGHT) if light else w), light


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

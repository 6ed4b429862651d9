"""Anisotropic fairing guided by the direction across the dent (paper eq. 3), per frame.

The steps of the paper, one function each: :func:`anisotropic_weights` (``f(i, j)``),
:func:`anisotropic_operator` (eq. 3's averaging), :func:`explicit_fairing` (the paper's finite
sweeps), :func:`blend` (step 7), and :func:`dentfair_frame`, which runs them all on one frame
(:func:`frame_analysis`: the noise test and steps 1-2, which a temporal window reads first;
:func:`frame_zone`: the dent's zone from that analysis). Their parts have topic modules:
:mod:`.region` (the painted region, renumbered once per mesh, so each frame's cost follows the
painted area, not the mesh), :mod:`.noise` (the noise test and the denoised copy),
:mod:`.zone` (the dent's curvature excess, half-width and zone), :mod:`.fills` (step 6's
converged fixed point, :func:`~.fills.solve_fairing`, and the judge between fills) and
:mod:`.fem` (the FEM operators they solve with).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import scipy.sparse as sp

from .curvature import fast_curvature, principal_curvatures
from .directions import (
    TangentFrames,
    directions_to_field,
    field_to_directions,
    front_rings,
    propagate_directions,
    relax_directions,
)
from .fem import diffusion_tensors
from .fills import converged_fill
from .noise import cotan_average, denoise, median_edge_length, noise_state
from .normals import vertex_normals
from .options import DentFairOptions
from .region import Region, RegionCache
from .seeds import graph_average, seed_confidence, select_seeds
from .smoothing import umbrella_operator
from .topology import MeshTopology, index_mask
from .zone import Zone, curvature_excess, dent_zone, zone_half_width, zone_hold

__all__ = [
    "anisotropic_weights",
    "anisotropic_operator",
    "explicit_fairing",
    "blend",
    "dentfair_frame",
    "frame_analysis",
    "FrameAnalysis",
    "PathState",
    "frame_zone",
    "guidance_rings",
]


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
    and ``a`` the along-valley coupling (as in :func:`.diffusion_tensors`). Squaring keeps every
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
# On a denoised frame a seed group counts from NOISY_MIN_COMPONENT vertices (3 on a clean one).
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
# 0.2467 and 2.10, at 23 of 24 draws. With a temporal window the confidence is read over it
# (temporal.confidence_at): a group that grows and shrinks under a valley that stays made
# the fill step where the window could not smooth it.
NOISY_SOFT_COMPONENT = 8
# On a denoised surface the curvature the zone is read from is averaged over 4 more rings
# (and its anomaly cut at zone.NOISY_ANOMALY), so residual noise does not break the anomaly up
# (residual -3 to -17 % on the noisy cases, 3 frames each).
NOISY_ZONE_SMOOTHING = 4

# On a denoised region the direction field's pull toward the principal frame is this fraction
# of ``curvature_guidance``: the residual noise makes that frame wander from vertex to vertex
# and from frame to frame. Measured with the temporal window against 1 (the clean cases'):
# the noisy spheres 0.239/0.233 -> 0.228/0.223, with baked noise 0.307/0.242 -> 0.257/0.218
# and jitter 2.66/1.79 -> 2.13/1.59; the other noisy cases within 0.005 except wavy_quad
# 0.336 -> 0.323; the noisy sweep's necks +0.001 on average (none worse by 0.01), its sheets
# and waves -0.003 (5 better by 0.01-0.05, none worse). 0.5 and 0 were between or worse.
NOISY_GUIDANCE = 0.25


def _noise_state(points: np.ndarray, sub: MeshTopology, normals: np.ndarray,
                 n_region: int, options: DentFairOptions) -> tuple[float, bool]:
    """How much of the frame's fix is worked on a denoised copy of the region's ``points``,
    and whether its clean fix is averaged over frames too (:func:`.noise_state`)."""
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
        The dent's half-width in rings to grow the zone by (:func:`.dent_zone`) on the fix of
        the input and on that of a denoised copy, in place of the frame's own reading; None:
        the frame's own. :func:`frame_analysis` reads them.
    analysis : FrameAnalysis, optional
        :func:`frame_analysis` of the same points and envelope: its noise test and steps 1-2
        are taken instead of computed again.
    zone : Zone, optional
        The dent's zone on the fix of the input in place of the one :func:`.dent_zone` would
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
    Where the region's :func:`.noise_weight` ``w`` lies strictly between 0 and 1 (light noise
    near a threshold), the frame is fixed both ways and the results blended, ``(1 - w)``
    clean and ``w`` denoised. Under measurable light noise (:func:`.noise_state`) the clean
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
                       half_widths[0], states[0], zone, light)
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
    """(n_region,) its excess over the surface's own (:func:`.curvature_excess`)"""
    h: float
    """median edge length"""
    seeds: np.ndarray
    """(S,) the valley's (or ridge's) seeds"""
    kind: np.ndarray
    """(S,) +1 valley, -1 ridge"""
    confidence: float
    """the fill's scale (below 1 for the soft seeds of a denoised frame)"""
    ring: np.ndarray | None = None
    """(M,) the advancing front's ring of every vertex (:func:`.front_rings`), kept for the
    zone and the fix; None where no zone is grown (no seeds, or ``zone_width`` 0)"""
    tensors: np.ndarray | None = None
    """(M, 3, 3) the fill's diffusion tensors (steps 3-5), which the fix takes instead of
    computing them: a denoised fix's own (:func:`frame_analysis`, with a temporal window),
    or their average over the window (:func:`~dentfair_usd.core.temporal.tensor_average`)"""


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
    """:func:`.noise_state`'s weight of the denoised fix and whether light noise was measured"""
    clean: PathState | None
    """the fix of the input, None where the frame does not take it"""
    noisy: PathState | None
    """the fix of a denoised copy, None where the frame does not take it"""
    half_widths: tuple[float | None, float | None]
    """the dent's half-width in rings each reads (:func:`.zone_half_width`), None where that
    fix is not taken, finds no seeds or grows no zone"""
    region_key: int | None = None
    """:attr:`.Region.key` of the region analysed: only the tensors of one region are averaged"""

    @property
    def confidence(self) -> float | None:
        """The denoised fix's seed confidence (the fill's scale, :func:`.seed_confidence`),
        None where the frame takes no such fix or it finds no seeds."""
        found = self.noisy
        return None if found is None or found.seeds.size == 0 else float(found.confidence)

    @property
    def dent_centre(self) -> tuple[np.ndarray, float] | None:
        """Where the denoised fix finds the dent and how wide it is: the centroid (3,) of its
        seeds on the denoised copy, in the points' units, and its half-width in those units
        (the rings' reading times the median edge length); None where the frame takes no
        such fix, finds no seeds or reads no half-width. What
        :func:`~dentfair_usd.core.temporal.fill_reach` reads the dent's speed from."""
        found, width = self.noisy, self.half_widths[1]
        if found is None or found.seeds.size == 0 or width is None or found.p is None:
            return None
        return found.p[found.seeds].mean(axis=0), float(width) * float(found.h)

    @property
    def tensors(self) -> np.ndarray | None:
        """The denoised fix's diffusion tensors (:attr:`PathState.tensors`), None where the
        frame takes no such fix, finds no seeds or has none computed."""
        found = self.noisy
        return None if found is None or found.seeds.size == 0 else found.tensors

    def with_tensors(self, tensors: np.ndarray | None) -> FrameAnalysis:
        """This analysis with the denoised fix's diffusion tensors replaced (the temporal
        window's average, :func:`~dentfair_usd.core.temporal.tensor_average`); unchanged where
        it has none or ``tensors`` is None."""
        if tensors is None or self.tensors is None:
            return self
        return self._replace(noisy=self.noisy._replace(tensors=tensors))

    def with_confidence(self, confidence: float | None) -> FrameAnalysis:
        """This analysis with the denoised fix's seed confidence replaced (the temporal
        window's, :func:`~dentfair_usd.core.temporal.confidence_at`); unchanged where it has
        none or ``confidence`` is None."""
        if confidence is None or self.confidence is None:
            return self
        return self._replace(noisy=self.noisy._replace(confidence=float(confidence)))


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
    """What :func:`.dent_zone` reads besides the rings: the smoothed curvature excess, the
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
    return seeded.found._replace(ring=ring), zone_half_width(
        ring[:nr], ks, region.region_adjacency, seeds, sign, spread)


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
        if (noisy.seeds.size and noisy.ring is not None and options.iterations == 0
                and options.temporal_window > 0):
            # Steps 3-5 of the denoised fix, whose tensors the temporal window averages.
            _, _, directions, coherence, _ = _frame_directions(
                noisy.p, region.topology, noisy.normals, noisy, options, True)
            noisy = noisy._replace(tensors=diffusion_tensors(directions, coherence,
                                                             noisy.normals, options.anisotropy))
    return FrameAnalysis(normals, (w, light), clean, noisy, (widths[0], widths[1]), region.key)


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
        :func:`.dent_zone`'s: the window's trend of the half-width, or None for the frame's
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
    nr = region.n_region
    ks, sign, spread = _zone_curvature(found, region, options, False)
    membership, sigma = dent_zone(found.ring[:nr], ks, region.region_adjacency, found.seeds, sign,
                                  options.zone_width, background_spread=spread,
                                  half_width=half_width)
    return Zone(region.key, membership, sigma)


def _frame_directions(
    p: np.ndarray, sub: MeshTopology, normals: np.ndarray, found: PathState,
    options: DentFairOptions, denoised: bool,
) -> tuple[np.ndarray | None, np.ndarray | None, np.ndarray, np.ndarray, np.ndarray]:
    """Steps 3-5 of a fix with seeds on the region's working points ``p``: the principal
    curvatures (with curvature guidance, over the whole region; else None), the relaxed
    direction across the valley, its coherence, and the advancing front's rings."""
    seeds, kind, m = found.seeds, found.kind, len(p)
    # Step 3: precise curvature at the seeds; the direction across the valley. With curvature
    # guidance the whole domain needs it anyway: fit once and read the seeds off it (each
    # vertex's fit is independent of which others are asked for).
    k1 = k2 = None
    if options.curvature_guidance > 0:
        k1, k2, g1, g2 = principal_curvatures(p, sub, normals, rings=guidance_rings(denoised))
        d1, d2 = g1[seeds], g2[seeds]
    else:
        _, _, d1, d2 = principal_curvatures(p, sub, normals, seeds)
    seed_dirs = np.where((kind > 0)[:, None], d1, d2)

    # Steps 4-5: advancing front, then sign-invariant relaxation with the seeds locked.
    frames = TangentFrames(normals, sub.umbrella_rows, sub.umbrella_indices)
    z_seed = directions_to_field(seed_dirs, frames.b1[seeds], frames.b2[seeds])
    field, ring = propagate_directions(frames, m, seeds, z_seed, found.ring)
    locked = index_mask(seeds, m)
    guide = None
    if options.curvature_guidance > 0:
        spread = k1 - k2
        scale = float(np.median(spread[seeds])) or 1.0
        pull = options.curvature_guidance * (NOISY_GUIDANCE if denoised else 1.0)
        guide = (pull * np.minimum(spread / scale, 1.0)
                 * directions_to_field(g1, frames.b1, frames.b2))
    field = relax_directions(frames, field, locked, options.direction_iterations,
                             options.seed_anchor, guide)
    return k1, k2, field_to_directions(field, frames.b1, frames.b2), np.abs(field), ring


def _fix_frame(
    points: np.ndarray, envelope: np.ndarray, options: DentFairOptions, regions: RegionCache,
    left_handed: bool, denoised: bool, normals: np.ndarray, half_width: float | None = None,
    state: PathState | None = None, zone: Zone | None = None, light: bool = False,
) -> tuple[np.ndarray, int, np.ndarray | None, np.ndarray | None]:
    """:func:`dentfair_frame` on the input (``denoised`` False) or on a denoised copy;
    ``normals`` are the region's unit vertex normals of ``points``; ``half_width`` is
    :func:`.dent_zone`'s; ``state`` holds steps 1-2 where :func:`frame_analysis` computed them;
    ``zone`` is taken instead of :func:`.dent_zone`'s (:func:`frame_zone`); ``light``: the
    input carries light noise (:func:`.noise_state`), which the judge of a fix of the input
    allows for (a denoised fix takes the anisotropic fill unjudged)."""
    input_normals = normals
    seeded = _seed_frame(points, envelope, options, regions, left_handed, denoised, normals,
                         state)
    out = np.array(points, dtype=np.float64)
    region, p_in, e, p, normals, slide, found = seeded
    h, seeds, confidence = found.h, found.seeds, found.confidence
    sub = region.topology
    nr, m = region.n_region, region.vertices.size
    if seeds.size == 0:
        if denoised:
            w = envelope_weight(e, options.envelope_sweeps)[:, None]
            moved = p_in + w * (normal_part(p - p_in, p, sub, normals) + slide)
            out[region.vertices[:nr]] = moved[:nr]
        return out, 0, None, None

    # With the window's tensors (a denoised frame's, frame_analysis and the temporal window)
    # and a fill that reads no surface curvature, steps 3-5 have nothing left to give.
    # A denoised region's "auto" takes the anisotropic order-2 fill unjudged (see below),
    # carrying the surroundings' curvature across the dent (fills.carried_biharmonic): the
    # plain one sags on a sphere, the noisy spheres 0.218 -> 0.194 and 0.212 -> 0.187, the
    # hold-out noisy spheres 0.30-0.40 -> 0.24-0.27; every other noisy case within 0.003.
    fill = "carried" if denoised and options.fill == "auto" else options.fill
    tensors = None if state is None else state.tensors
    if (tensors is None or options.iterations > 0 or fill in ("auto", "curvature")
            or found.ring is None):
        k1, k2, directions, coherence, ring = _frame_directions(p, sub, normals, found,
                                                                options, denoised)
    else:
        k1 = k2 = directions = coherence = None
        ring = found.ring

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
        if tensors is None:
            tensors = diffusion_tensors(directions, coherence, normals, options.anisotropy)
        # On a denoised surface the residual noise dominates the judge of fill="auto": the
        # isotropic fill smooths it inside the zone and looks the more even while it sags
        # (noisy necks 0.36-0.45 against 0.17-0.32 with the anisotropic fill). Measured with
        # the anisotropic fill for every denoised region: noisy sweep necks 0.385 -> 0.366 on
        # average (23 lower by > 0.01, 11 higher, by up to 0.05), noisy sheets 0.594 -> 0.559
        # (12 lower, none higher); the noisy spheres, ridges and irregular sheet rise by
        # 0.005-0.034.
        surface = 0.5 * (k1 + k2) if options.curvature_guidance > 0 and k1 is not None else None
        solved, n_solved = converged_fill(p, p_in, free, region, tensors, normals, fill, hold,
                                          sigma * h, surface, light_noise=light)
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

"""The dent's extent: its curvature excess over the surface's own curvature
(:func:`curvature_excess`, which the seeds are selected on), its half-width in rings
(:func:`half_max_radius`, :func:`zone_half_width`), and the zone of free vertices grown around
the seeds, continuous in its growth (:func:`dent_zone`, held by :func:`zone_hold`;
:class:`Zone`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .seeds import GraphSmoother, UmbrellaGraph, curvature_background, graph_average, select_seeds
from .topology import graph_rings, graph_row_max, index_mask

__all__ = [
    "dent_zone",
    "zone_half_width",
    "half_max_radius",
    "curvature_excess",
    "band_half_width",
    "rim_share",
    "zone_hold",
    "Zone",
]


# On a denoised surface the dent's anomaly is cut at 0.3 of the seeds' excess (0.1 when clean)
# and kept where connected to the seeds. Measured on the noisy cases (3 frames each): the
# residual drops on all of them, and the zone covers 52-72 % of the dent on the noisy neck and
# quad sphere, up from 32-56 % with the previous 3-MAD noise floor (which the dent's own flanks
# inflate). Cuts of 0.1-0.2 and 0.5-0.7 did worse on all of them, 0.4 on all but one.
NOISY_ANOMALY = 0.3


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
        member *= _connected_to((reached & (rel > cut)) | index_mask(seeds, ring.size), seeds,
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
    band = index_mask(seeds, adjacency.shape[0])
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
    return index_mask(idx[np.isin(label, label[np.searchsorted(idx, seeds)])], mask.size)


class Zone(NamedTuple):
    """The dent's zone of one frame's fix of the input (:func:`.frame_zone`), as the temporal
    window averages it."""

    key: int
    """:attr:`.Region.key` of the region it is read on: only zones of one region are averaged"""
    membership: np.ndarray
    """(n_region,) float64 in [0, 1], :func:`dent_zone`'s (or the window's average of it)"""
    sigma: float
    """:func:`dent_zone`'s half-width in rings, which also sets the fill's hold length"""

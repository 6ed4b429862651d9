"""The dent's excess, half-width and zone (:mod:`dentfair_usd.core.zone`)."""

import numpy as np
import pytest
import scipy.sparse as sp

from dentfair_usd.core.normals import vertex_normals
from dentfair_usd.core.topology import graph_rings
from dentfair_usd.core.zone import (
    _dilate,
    band_half_width,
    curvature_excess,
    dent_zone,
    half_max_radius,
    zone_half_width,
    zone_hold,
)

from .conftest import strip_graph


def test_dent_zone_grows_with_the_dent_width():
    # A 1-D ring profile: curvature concave for the first rings, then convex, then flat.
    import scipy.sparse as sp

    def zone(half):
        ring = np.arange(40)
        k = np.where(ring < half, 1.0, np.where(ring < 3 * half, -0.3, 0.0))
        adj = sp.diags([np.ones(39), np.ones(39)], [-1, 1]).tocsr()
        return dent_zone(ring, k, adj, np.array([0]), 1, 4.0)[0].sum()

    assert zone(2) < zone(4) < zone(8)


def _chain(n):
    return sp.diags([np.ones(n - 1), np.ones(n - 1)], [-1, 1]).tocsr()


def test_dent_zone_changes_continuously_with_the_dent():
    """A valley profile widened in small steps: the membership never jumps by a whole ring
    (a hard zone grows by a vertex on each side at once when the ring count ticks over)."""
    ring = np.abs(np.arange(-60, 61))
    adj = _chain(ring.size)
    seeds = np.flatnonzero(ring == 0)
    totals, prev = [], None
    for sigma in np.linspace(3.0, 5.0, 81):
        r = ring / sigma
        k = (1.0 - r * r) * np.exp(-0.5 * r * r)  # second derivative of a Gaussian dent
        u, _ = dent_zone(ring, k, adj, seeds, 1, 3.5)
        assert u.min() >= 0.0 and u.max() == 1.0
        if prev is not None:
            assert np.abs(u - prev).max() < 0.5
        prev = u
        totals.append(u.sum())
    assert totals[-1] > totals[0] + 2  # it does grow with the dent


def test_dent_zone_caps_a_runaway_width_only_on_a_varying_background():
    """A valley whose profile never falls back to the median (a wave's crest under it keeps the
    excess up): the half-width runs away to the reached rings' count. Where the surface's own
    curvature varies, it is capped at SIGMA_PER_HALF_MAX half-maximum radii, over a ramp."""
    from dentfair_usd.core.zone import SIGMA_PER_HALF_MAX, VARYING_BACKGROUND, half_max_radius

    ring = np.abs(np.arange(-60, 61))
    adj = _chain(ring.size)
    seeds = np.flatnonzero(ring == 0)
    r = ring / 3.0
    k = np.exp(-0.5 * r * r) + 0.2 * np.exp(-ring / 40.0)  # a valley on a slow crest
    excess = k - np.median(k)
    cap = SIGMA_PER_HALF_MAX * half_max_radius(ring, excess, seeds, adj)
    peak = float(np.median(excess[seeds]))
    hi = VARYING_BACKGROUND[1]
    sigmas = [dent_zone(ring, k, adj, seeds, 1, 3.5, background_spread=f * peak)[1]
              for f in np.linspace(0.0, 0.3, 61)]
    assert sigmas[0] > 2 * cap  # uniform background: the runaway reading stands
    assert sigmas[-1] == pytest.approx(cap)  # varying: capped
    assert np.all(np.diff(sigmas) <= 0) and np.abs(np.diff(sigmas)).max() < 0.2 * sigmas[0]
    # A valley that falls back (a Gaussian dent) is never capped.
    g = (1.0 - r * r) * np.exp(-0.5 * r * r)
    assert (dent_zone(ring, g, adj, seeds, 1, 3.5, background_spread=hi * 2.0)[1]
            == dent_zone(ring, g, adj, seeds, 1, 3.5)[1])


def test_zone_half_width_is_the_half_width_dent_zone_grows_by():
    ring = np.abs(np.arange(-60, 61))
    adj = _chain(ring.size)
    seeds = np.flatnonzero(ring == 0)
    for sigma in (3.0, 4.5):
        r = ring / sigma
        k = (1.0 - r * r) * np.exp(-0.5 * r * r)
        got = zone_half_width(ring, k, adj, seeds, 1)
        assert got == dent_zone(ring, k, adj, seeds, 1, 3.5)[1]
        # The inflection of a Gaussian dent, plus half of the one-vertex seed band.
        assert got == pytest.approx(sigma + 0.5, abs=0.05)
    assert zone_half_width(np.full(5, -1), np.zeros(5), _chain(5), np.array([0]), 1) is None


def test_dent_zone_grows_by_a_given_half_width_in_place_of_its_own():
    ring = np.abs(np.arange(-60, 61))
    adj = _chain(ring.size)
    seeds = np.flatnonzero(ring == 0)
    r = ring / 3.5
    k = (1.0 - r * r) * np.exp(-0.5 * r * r)
    own, sigma = dent_zone(ring, k, adj, seeds, 1, 3.5)
    same, s2 = dent_zone(ring, k, adj, seeds, 1, 3.5, half_width=sigma)
    assert s2 == sigma and np.array_equal(same, own)
    wider, s3 = dent_zone(ring, k, adj, seeds, 1, 3.5, half_width=sigma + 1.0)
    assert s3 == sigma + 1.0 and wider.sum() > own.sum() + 1.0 and np.all(wider >= own)


def test_band_half_width_follows_the_erosion_count_without_steps():
    for w, erosions in ((3, 2), (5, 3), (9, 5), (15, 8)):
        adj = _chain(60)
        seeds = np.arange(20, 20 + w)
        assert abs(band_half_width(seeds, adj) - erosions) <= 0.5
    # A band that is a whole component never erodes: capped.
    assert band_half_width(np.arange(60), _chain(60)) == pytest.approx(10.5)


def test_zone_hold_frees_full_members_and_fixes_outsiders():
    free, hold = zone_hold(np.array([0.0, 1e-3, 0.02, 0.5, 1.0]))
    assert free.tolist() == [False, False, True, True, True]
    assert hold[0] == hold[1] == hold[4] == 0.0
    assert hold[2] > hold[3] > 0.0


def test_rim_share_holds_the_fractional_ring_by_rim_hold():
    from dentfair_usd.core.zone import RIM_HOLD, ZONE_HOLD, rim_share

    assert rim_share(0.0) == 0.0 and rim_share(1.0) == 1.0
    f = np.linspace(0.05, 0.95, 19)
    u = np.array([rim_share(x) for x in f])
    assert np.all(np.diff(u) > 0)
    _, hold = zone_hold(u)
    np.testing.assert_allclose(hold, RIM_HOLD * (1.0 - f) / f)
    assert RIM_HOLD < ZONE_HOLD  # the ring is held less than its fraction alone would be


def test_dent_zone_follows_the_valley_beyond_the_seeds(neck):
    """Seeds on one side of the neck only: the zone still covers the dent all around."""
    from dentfair_usd.core.curvature import fast_curvature
    from dentfair_usd.core.seeds import graph_average

    topo = neck.topo
    n = vertex_normals(neck.dented, topo)
    k = graph_average(fast_curvature(neck.dented, topo, n), topo.adjacency, 3)
    valley = np.isclose(neck.truth[:, 2], 1.0, atol=1e-9)
    seeds = np.flatnonzero(valley & (neck.truth[:, 0] > 0.5))
    ring = topo.rings(seeds)
    zone, _ = dent_zone(ring, k, topo.adjacency, seeds, 1, 3.5)
    dented = np.linalg.norm(neck.dented - neck.truth, axis=1) > 1e-3 * 0.12
    assert (zone[dented] == 1.0).all()
    assert (zone > 0).sum() < 0.8 * len(zone)


def test_dent_zone_terminates_when_seeds_fill_a_region_component():
    """Two seeds that are a whole component of the region: nothing erodes them. (This looped
    forever, and hypothesis's scattered envelopes found it.)"""
    import signal

    adjacency = sp.csr_matrix(np.array([[0, 1, 0, 0], [1, 0, 0, 0], [0, 0, 0, 1],
                                        [0, 0, 1, 0]], dtype=float))
    ring = np.array([0, 0, 1, 2])
    curvature = np.array([1.0, 1.0, 0.2, -0.1])
    signal.signal(signal.SIGALRM, lambda *_: pytest.fail("dent_zone did not terminate"))
    signal.alarm(10)
    try:
        zone, _ = dent_zone(ring, curvature, adjacency, np.array([0, 1]), 1, 3.5)
    finally:
        signal.alarm(0)
    assert zone[0] and zone[1]


def test_half_max_radius_scales_with_the_valley_and_ignores_a_trend():
    adj, x = strip_graph(120)
    seeds = np.flatnonzero(x == 60)
    ring = graph_rings(adj, seeds)
    r = {}
    for sigma in (4.0, 8.0):
        profile = np.exp(-0.5 * ((x - 60.0) / sigma) ** 2)  # half height at 1.18 sigma
        r[sigma] = half_max_radius(ring, profile, seeds, adj)
        # Plus half a ring: a one-vertex seed band's half-width less one.
        assert abs(r[sigma] - (1.18 * sigma + 0.5)) < 0.6
        # A trend across the valley moves the half-maximum little (the inflection it would
        # move without bound once the trend keeps the profile above the median).
        tilted = half_max_radius(ring, profile + 0.01 * (x - 60.0), seeds, adj)
        assert abs(tilted - r[sigma]) < 0.15 * r[sigma]
    assert 1.8 < r[8.0] / r[4.0] < 2.2


def test_half_widths_stay_finite_when_the_seed_ring_is_below_its_median():
    """Mixed valley and ridge seeds (mode "both"): the seeds' ring mean can lie below half
    their median excess. The half-widths then start at the band instead of dividing by ~0
    (a hypothesis case read -1.5e300, and the fill's hold overflowed)."""
    adj, x = strip_graph(120)
    seeds = np.flatnonzero(np.abs(x - 60) <= 1)  # 27 vertices
    ring = graph_rings(adj, seeds)
    profile = 0.3 * np.exp(-0.5 * ((x - 60.0) / 6.0) ** 2)
    profile[seeds] = np.where(np.arange(seeds.size) < 15, 1.0, -3.0)  # median 1, mean -0.78
    bhw = band_half_width(seeds, adj)
    r = half_max_radius(ring, profile, seeds, adj)
    assert r == pytest.approx(bhw - 1.0)  # the profile is below half from the seeds on
    # The cap on a varying background reads that radius too.
    _, sigma = dent_zone(ring, profile, adj, seeds, 1, 3.5, background_spread=1.0)
    assert sigma == pytest.approx(3.0 * (bhw - 1.0))


def test_curvature_excess_seeds_a_wrinkle_along_a_wave():
    """A wrinkle across a travelling wave: against the region's median only the stretch where
    the wave's crest adds to it is seeded (8-14 seeds before); against the background the
    wrinkle is seeded along its length, and nowhere else."""
    from dentfair_usd.core.cases import ridge_sheet
    from dentfair_usd.core.curvature import fast_curvature
    from dentfair_usd.core.region import RegionCache
    from dentfair_usd.core.seeds import select_seeds

    case = ridge_sheet(wavy=True, n_frames=2)
    region = RegionCache(case.topology).get(case.envelope > 0)
    nr = region.n_region
    on = np.flatnonzero(np.linalg.norm(case.dented[1] - case.truth[1], axis=1) > 0.02)
    kw = dict(mode="wrinkle", threshold=3.0, smoothing=2, floor=1e-3 / 0.05, min_component=3)
    found = {}
    for name, pts in (("dented", case.dented[1]), ("bare wave", case.truth[1])):
        p = pts[region.vertices]
        k = fast_curvature(p, region.topology, vertex_normals(p, region.topology))[:nr]
        excess = curvature_excess(k, region.graph, region.smoother, kw, denoised=False)
        found[name] = (select_seeds(k, region.region_adjacency, **kw)[0],
                       select_seeds(excess, region.region_adjacency, **kw)[0], k, excess)
    median_seeds, seeds, _, _ = found["dented"]
    assert np.all(np.isin(region.vertices[seeds], on))
    assert seeds.size >= 3 * median_seeds.size
    # The bare wave has no first seed, so its excess is over the median, and no seed follows.
    none_, none2, k, excess = found["bare wave"]
    assert none_.size == 0 and none2.size == 0
    np.testing.assert_array_equal(excess, k - np.median(k))


def test_dilate_takes_the_neighbourhood_maximum_and_skips_isolated_vertices():
    # A path 0-1-2-3 and isolated vertices 4 and 5 (empty rows, the last one at the end).
    adj = sp.csr_matrix((np.ones(6), ([0, 1, 1, 2, 2, 3], [1, 0, 2, 1, 3, 2])), shape=(6, 6))
    values = np.array([0.0, 0.2, 0.9, 0.0, 0.5, 0.3])
    keep = np.array([True, True, True, False, True, True])
    dense = adj.toarray()
    expected = [max(values[i], *(values[dense[i] > 0]), 0.0) if keep[i] else 0.0
                for i in range(6)]
    np.testing.assert_array_equal(_dilate(values, adj, keep), expected)

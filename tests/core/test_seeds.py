import numpy as np
import pytest
import scipy.sparse as sp

from dentfair_usd.core.curvature import fast_curvature
from dentfair_usd.core.normals import vertex_normals
from dentfair_usd.core.seeds import (
    GraphSmoother,
    UmbrellaGraph,
    curvature_background,
    graph_average,
    seed_confidence,
    select_seeds,
)

from .conftest import dented_cylinder, strip_graph


def _seeds(case, mode="dent"):
    n = vertex_normals(case.dented, case.topo)
    k = fast_curvature(case.dented, case.topo, n)
    return select_seeds(k, case.topo.adjacency, mode, floor=1e-3 / 0.033)


def test_seeds_lie_on_the_valley(neck):
    seeds, kind = _seeds(neck)
    assert seeds.size >= 64  # at least one full ring around the neck
    assert np.all(kind == 1)
    # The valley floor is at z = 1; seeds stay within one dent sigma of it.
    assert np.all(np.abs(neck.dented[seeds, 2] - 1.0) < 0.12)
    # Every angle around the neck has a seed.
    ang = np.arctan2(neck.dented[seeds, 1], neck.dented[seeds, 0])
    assert np.unique(np.round(ang / (2 * np.pi / 64)).astype(int) % 64).size == 64


def test_no_seeds_on_a_clean_cylinder(neck):
    n = vertex_normals(neck.truth, neck.topo)
    k = fast_curvature(neck.truth, neck.topo, n)
    seeds, _ = select_seeds(k, neck.topo.adjacency, "dent", floor=1e-3 / 0.033)
    assert seeds.size == 0


def test_wrinkle_mode_finds_the_crest_dent_mode_does_not():
    ridge = dented_cylinder(ridge=True)
    z = ridge.dented[:, 2]
    seeds, kind = _seeds(ridge, "wrinkle")
    assert seeds.size >= 64 and np.all(kind == -1)
    assert np.all(np.abs(z[seeds] - 1.0) < 0.12)
    # The only concave parts of a ridge are its feet, beyond one sigma from the crest.
    valley, _ = _seeds(ridge, "dent")
    assert np.all(np.abs(z[valley] - 1.0) > 0.12)
    both, kinds = _seeds(ridge, "both")
    assert set(seeds) <= set(both)
    assert set(both[kinds == -1]) == set(seeds)


def test_isolated_noise_spikes_are_not_seeds(neck):
    rng = np.random.default_rng(3)
    k = rng.normal(0.0, 1.0, neck.topo.n_vertices)
    spikes = rng.choice(neck.topo.n_vertices, 5, replace=False)
    k[spikes] = 100.0  # single-vertex spikes: noise, not a valley
    seeds, _ = select_seeds(k, neck.topo.adjacency, "dent", smoothing=0, min_component=3)
    assert not set(spikes) & set(seeds)


def test_graph_average_preserves_constants(neck):
    v = np.full(neck.topo.n_vertices, 2.5)
    np.testing.assert_allclose(graph_average(v, neck.topo.adjacency, 3), 2.5)


def test_graph_smoother_keeps_constants_and_spreads_a_spike_over_its_length():
    adj, x = strip_graph()
    sm = GraphSmoother(adj, base=3.0)
    np.testing.assert_allclose(sm(np.full(adj.shape[0], 2.5), 7.0), 2.5, rtol=1e-12)
    spike = (x == 40).astype(float)
    spread = []
    for length in (3.0, 9.0):
        out = sm(spike, length)
        assert out.max() < 1.0 and out.min() >= -1e-12
        w = out / out.sum()
        spread.append(np.sqrt((w * (x - 40.0) ** 2).sum()))
    assert 2.0 * spread[0] < spread[1]  # three times the length, about three times as wide


def test_graph_smoother_is_continuous_in_length_between_grid_lengths():
    adj, x = strip_graph()
    sm = GraphSmoother(adj, base=3.0, ratio=1.5)
    v = np.sin(x / 5.0)
    on_grid = sm(v, 4.5)  # 3 * 1.5
    for eps in (1e-6, -1e-6):
        np.testing.assert_allclose(sm(v, 4.5 + eps), on_grid, atol=1e-6)
    # In between, the result lies between its two grid neighbours.
    lo, hi, mid = sm(v, 4.5), sm(v, 6.75), sm(v, 5.5)
    assert np.all(mid <= np.maximum(lo, hi) + 1e-12) and np.all(mid >= np.minimum(lo, hi) - 1e-12)


def test_curvature_background_follows_a_trend_but_not_the_valley():
    adj, x = strip_graph()
    trend = 0.02 * (x - 40.0)  # the surface's own curvature, varying over the region
    valley = 1.0 * np.exp(-0.5 * ((x - 40.0) / 2.0) ** 2)
    k = trend + valley
    b = curvature_background(k, GraphSmoother(adj, base=6.0), 6.0, prior=None)
    # Away from the valley, and from the strip's ends, where a smoother bends a trend.
    away = (np.abs(x - 40) > 12) & (np.abs(x - 40) < 28)
    assert np.abs(b - trend)[away].max() < 0.05
    # The valley's core is an outlier, so it survives nearly whole (a plain smoothing of the same
    # length keeps 0.44 of it; its tails, within the cut, leak in), where the median matches the
    # trend at the region's middle only.
    peak = (k - b)[x == 40]
    assert np.all((peak > 0.8) & (peak < 1.05))
    assert np.abs((k - np.median(k)) - valley)[away].max() > 0.2


def test_curvature_background_prior_leaves_out_vertices():
    adj, x = strip_graph()
    k = np.where(x < 40, 0.0, 1.0)
    sm = GraphSmoother(adj, base=6.0)
    b = curvature_background(k, sm, 6.0, iterations=1, cut=10.0, prior=(x < 40).astype(float))
    np.testing.assert_allclose(b, 0.0, atol=1e-12)  # only the zeros fed it


def test_umbrella_graph_caches_the_operators_the_seed_step_uses(neck):
    from scipy.sparse.csgraph import shortest_path

    adj, _ = strip_graph(12, 5)
    g = UmbrellaGraph(adj)
    np.testing.assert_allclose(np.asarray(g.average.sum(axis=1)).ravel(), 1.0)
    hops = shortest_path(adj, unweighted=True)
    np.testing.assert_array_equal(g.two_ring.toarray(), (hops <= 2).astype(float))
    assert g.average is g.average  # built once
    v = np.random.default_rng(1).normal(size=adj.shape[0])
    np.testing.assert_array_equal(graph_average(v, g, 3), graph_average(v, adj, 3))
    n = vertex_normals(neck.dented, neck.topo)
    k = fast_curvature(neck.dented, neck.topo, n)
    for a, b in zip(select_seeds(k, UmbrellaGraph(neck.topo.adjacency), floor=0.03),
                    select_seeds(k, neck.topo.adjacency, floor=0.03), strict=True):
        np.testing.assert_array_equal(a, b)


def test_seed_confidence_follows_the_largest_seed_group():
    graph = sp.diags([np.ones(29), np.ones(29)], [-1, 1], format="csr")  # a path 0-1-...-29

    def group(start, size):
        return np.arange(start, start + size)

    assert seed_confidence(group(0, 12), graph, 8, 12) == 1.0
    assert seed_confidence(group(0, 20), graph, 8, 12) == 1.0
    assert seed_confidence(group(0, 8), graph, 8, 12) == pytest.approx(0.2)
    # Two groups of 5 and 10 (a gap at 5): the larger counts.
    assert seed_confidence(np.r_[group(0, 5), group(6, 10)], graph, 8, 12) == pytest.approx(0.6)
    assert seed_confidence(group(0, 5), graph, 8, 12) == 0.0
    assert seed_confidence(np.zeros(0, dtype=int), graph, 8, 12) == 0.0
    with pytest.raises(ValueError):
        seed_confidence(group(0, 5), graph, 12, 8)

import numpy as np

from dentfair_usd.core.curvature import fast_curvature
from dentfair_usd.core.normals import vertex_normals
from dentfair_usd.core.seeds import graph_average, select_seeds

from .conftest import dented_cylinder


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

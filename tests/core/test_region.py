"""The painted region of :mod:`dentfair_usd.core.region`."""

import numpy as np

from dentfair_usd.core.region import Region
from dentfair_usd.core.topology import MeshTopology


def test_region_renumbers_region_then_rings(neck):
    mask = neck.envelope > 0
    region = Region(neck.topo, mask)
    assert region.n_region == mask.sum()
    assert set(region.vertices[: region.n_region]) == set(np.flatnonzero(mask))
    # Domain vertices have complete umbrellas in the local topology.
    dom = region.vertices[: region.n_domain]
    assert np.array_equal(region.topology.degree[: region.n_domain], neck.topo.degree[dom])


def test_region_key_names_the_painted_vertices_alike_in_every_cache(neck):
    """Zones are averaged only over one region: its key is a checksum of its vertices, the
    same in another cache (another process), another for another support."""
    import dentfair_usd.core.region as region

    topo = MeshTopology(len(neck.dented), neck.counts, neck.indices)
    mask = neck.envelope > 0
    other = mask.copy()
    other[np.flatnonzero(mask)[0]] = False
    a, b = region.RegionCache(topo), region.RegionCache(topo)
    assert a.get(mask).key == b.get(mask).key == region.Region(topo, mask).key
    assert a.get(other).key != a.get(mask).key

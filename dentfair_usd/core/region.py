"""The painted region of a mesh (:class:`Region`): its vertices, the ring around them and the
faces touching them, renumbered once per mesh and envelope (:class:`RegionCache`), with the
structures derived from its topology alone, so each frame's cost follows the painted area,
not the mesh.
"""

from __future__ import annotations

import zlib
from collections import OrderedDict
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from .fem import fem_pattern, fem_triangles
from .linalg import fiedler_vector
from .seeds import GraphSmoother, UmbrellaGraph
from .topology import MeshTopology, index_mask
from .zone import BACKGROUND_LENGTH

__all__ = [
    "Region",
    "RegionCache",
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
        domain = index_mask(np.concatenate([region, ring]), topo.n_vertices)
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
        on first use, once per region (0.05-0.51 s on the speed benchmark's 11.6k local vertices),
        and None above ``SPECTRAL_MAX_VERTICES`` (the systems go to SuperLU there anyway)."""
        t = self.topology
        if t.n_vertices > SPECTRAL_MAX_VERTICES:
            return None
        return fiedler_vector(t.adjacency)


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

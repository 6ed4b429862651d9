"""Valley (or ridge) seed selection from the fast curvature (paper section 4, first step)."""

from __future__ import annotations

from functools import cached_property

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .topology import graph_row_max

__all__ = [
    "GraphSmoother", "UmbrellaGraph", "curvature_background", "graph_average", "select_seeds",
    "seed_confidence",
]


class UmbrellaGraph:
    """An umbrella graph and the operators the seed step derives from it, each built once.

    A region's graph is fixed for all frames, so its averaging operator and two-ring mask are
    cached here rather than rebuilt on every call.

    Parameters
    ----------
    adjacency : (M, M) sparse, symmetric 0/1 umbrella graph
    """

    def __init__(self, adjacency: sp.spmatrix) -> None:
        self.adjacency = sp.csr_matrix(adjacency)

    @cached_property
    def closed(self) -> sp.csr_matrix:
        """(M, M) the umbrella with each vertex itself."""
        return (self.adjacency + sp.identity(self.adjacency.shape[0], format="csr")).tocsr()

    @cached_property
    def average(self) -> sp.csr_matrix:
        """(M, M) row-normalised :attr:`closed`: the mean over each closed umbrella."""
        inv = 1.0 / np.asarray(self.closed.sum(axis=1)).ravel()
        return (sp.diags(inv) @ self.closed).tocsr()

    @cached_property
    def two_ring(self) -> sp.csr_matrix:
        """(M, M) 0/1 mask of each vertex's closed two-ring (not path counts)."""
        two = (self.closed @ self.closed).tocsr()
        two.data[:] = 1.0
        return two


def _graph(graph: UmbrellaGraph | sp.spmatrix) -> UmbrellaGraph:
    return graph if isinstance(graph, UmbrellaGraph) else UmbrellaGraph(graph)


def graph_average(
    values: np.ndarray, graph: UmbrellaGraph | sp.spmatrix, rings: int,
) -> np.ndarray:
    """Average a per-vertex field over its closed umbrella ``rings`` times.

    Parameters
    ----------
    values : (M,) or (M, C) float
    graph : UmbrellaGraph, or its (M, M) sparse symmetric 0/1 adjacency
    rings : int >= 0

    Returns
    -------
    Same shape as ``values``, float64.
    """
    out = np.asarray(values, dtype=np.float64)
    if rings <= 0:
        return out.copy()
    avg = _graph(graph).average
    for _ in range(int(rings)):
        out = avg @ out
    return out


class GraphSmoother:
    """Screened Poisson smoothing over a graph, ``(D + 1 + L^2 (D - A)) b = (D + 1) v``.

    Its kernel decays over about ``L`` rings, and it keeps a constant ``v`` as it is. The
    system depends on the topology only: its factors are built once per length of a geometric
    grid ``base * ratio^j`` and reused for every frame; other lengths interpolate linearly
    between the two nearest grid lengths, so the result is continuous in ``L``.

    Parameters
    ----------
    adjacency : (M, M) sparse, symmetric 0/1 umbrella graph ``A`` (``D`` its degrees)
    base : float > 0
        The grid's shortest length, in rings; shorter lengths use it.
    ratio : float > 1
    """

    def __init__(self, adjacency: sp.csr_matrix, base: float = 6.0, ratio: float = 1.5) -> None:
        self.adjacency = adjacency.tocsr()
        self.base, self.ratio = float(base), float(ratio)
        self.weight = np.asarray(self.adjacency.sum(axis=1)).ravel() + 1.0  # D + 1
        self._factors: dict[int, spla.SuperLU] = {}

    def _factor(self, j: int) -> spla.SuperLU:
        if j not in self._factors:
            l2 = (self.base * self.ratio**j) ** 2
            system = sp.diags(self.weight + l2 * (self.weight - 1.0)) - l2 * self.adjacency
            self._factors[j] = spla.splu(system.tocsc(), permc_spec="MMD_AT_PLUS_A",
                                         diag_pivot_thresh=0.0, options={"SymmetricMode": True})
        return self._factors[j]

    def __call__(self, values: np.ndarray, length: float) -> np.ndarray:
        """Smooth ``values`` (M,) or (M, C) over ``length`` rings; float64, same shape."""
        v = self.weight.reshape((-1,) + (1,) * (np.ndim(values) - 1)) * values
        j = max(np.log(max(length, self.base) / self.base) / np.log(self.ratio), 0.0)
        lo = int(np.floor(j))
        t = j - lo
        out = self._factor(lo).solve(v)
        if t > 1e-12:
            out = (1.0 - t) * out + t * self._factor(lo + 1).solve(v)
        return out


def curvature_background(
    curvature: np.ndarray, smoother: GraphSmoother, length: float,
    iterations: int = 3, cut: float = 2.0, prior: np.ndarray | None = None,
) -> np.ndarray:
    """The curvature the surface has under a dent, varying slowly over the region.

    A robust local mean: the smoothed curvature of the vertices within ``cut`` robust standard
    deviations of the current estimate, normalised by the smoothed weights (normalised
    convolution), repeated from the region's median. A dent's valley is an outlier of it, so
    it neither feeds it nor is smoothed into it, while the curvature of a wave or a bend under
    the dent is followed. On a constant background (a plane, a sphere, a cylinder) it is that
    constant, the median the seed test used alone.

    Parameters
    ----------
    curvature : (M,) float
    smoother : GraphSmoother of the same vertices
    length : float
        Smoothing length in rings.
    iterations : int >= 0
    cut : float > 0
    prior : (M,) float in [0, 1], optional
        Weight of each vertex in the average (0 leaves it out, such as a located dent).

    Returns
    -------
    (M,) float64
    """
    k = np.asarray(curvature, dtype=np.float64)
    prior = np.ones_like(k) if prior is None else np.asarray(prior, dtype=np.float64)
    b = np.full_like(k, np.median(k) if k.size else 0.0)
    for _ in range(int(iterations)):
        d = k - b
        spread = 1.4826 * np.median(np.abs(d - np.median(d)))
        if spread <= 0:  # already constant up to the median: nothing to follow
            break
        w = prior * (np.abs(d) <= cut * spread)
        if not w.any():
            break
        num, den = smoother(np.stack([w * k, w], axis=1), length).T
        b = np.where(den > 1e-12, num / np.maximum(den, 1e-12), b)
    return b


def select_seeds(
    curvature: np.ndarray,
    graph: UmbrellaGraph | sp.spmatrix,
    mode: str = "dent",
    threshold: float = 3.0,
    smoothing: int = 2,
    min_component: int = 3,
    floor: float = 0.0,
    crest: float = 0.7,
) -> tuple[np.ndarray, np.ndarray]:
    """Pick the valley vertices: curvature far above the region's typical value.

    A vertex seeds when its ring-averaged curvature exceeds the region median by more than
    ``threshold`` robust standard deviations (1.4826 MAD) and by more than ``floor``, and it
    belongs to a connected group of at least ``min_component`` such vertices (isolated spikes
    are noise, a dent's valley is a curve of vertices).

    Parameters
    ----------
    curvature : (M,) float
        Fast curvature of the region's vertices (positive concave, see ``curvature``).
    graph : UmbrellaGraph, or its (M, M) sparse adjacency
        The region's umbrella graph.
    mode : {"dent", "wrinkle", "both"}
        Dents seek concave valleys (high positive curvature), wrinkles convex ridges.
    threshold : float
        Robust z-score a seed must exceed.
    smoothing : int
        Rings of averaging before thresholding.
    min_component : int
        Smallest connected seed group kept.
    floor : float >= 0
        Absolute excess (1/length) a seed must also exceed; keeps clean surfaces seedless
        where the spread is ~0.
    crest : float in [0, 1]
        A seed must also reach this fraction of the largest excess within two rings (of the
        one-ring averaged curvature): it keeps the seeds on the valley's floor line, not on its
        slopes, where the principal frame swaps and the direction across is undefined.

    Returns
    -------
    seeds : (S,) int64
        Indices into the region.
    kind : (S,) int8
        +1 for a valley (dent) seed, -1 for a ridge (wrinkle) seed.
    """
    from scipy.sparse.csgraph import connected_components

    graph = _graph(graph)
    adjacency = graph.adjacency
    k = graph_average(curvature, graph, smoothing)
    med = np.median(k)
    dev = k - med
    spread = 1.4826 * np.median(np.abs(dev))
    cut = max(threshold * spread, floor)
    signs = {"dent": (1,), "wrinkle": (-1,), "both": (1, -1)}[mode]
    local = graph_average(curvature, graph, min(smoothing, 1)) - med
    two = graph.two_ring
    seeds, kinds = [], []
    for s in signs:
        excess = np.maximum(s * local, 0.0)
        near_max = graph_row_max(excess, two)
        idx = np.flatnonzero((s * dev > cut) & (excess >= crest * near_max))
        if idx.size == 0:
            continue
        sub = adjacency[idx][:, idx]
        _, label = connected_components(sub, directed=False)
        size = np.bincount(label)
        idx = idx[size[label] >= min_component]
        seeds.append(idx)
        kinds.append(np.full(idx.size, s, dtype=np.int8))
    if not seeds:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int8)
    return np.concatenate(seeds).astype(np.int64), np.concatenate(kinds)


def seed_confidence(seeds: np.ndarray, adjacency: sp.spmatrix, soft: int, full: int) -> float:
    """How much a seed set is trusted, from its largest connected group of seeds.

    1 for a group of ``full`` vertices or more, falling by ``1 / (full - soft + 1)`` a vertex
    below that, to ``1 / (full - soft + 1)`` at ``soft``; 0 without seeds or below ``soft``.
    Scaling a fill by it makes the fix grow with the evidence instead of switching on at one
    group size.

    Parameters
    ----------
    seeds : (S,) int
        Indices into the graph (as :func:`select_seeds` returns them).
    adjacency : (M, M) sparse
        The graph's adjacency.
    soft, full : int, ``1 <= soft <= full``

    Returns
    -------
    float in [0, 1]
    """
    from scipy.sparse.csgraph import connected_components

    if not 1 <= soft <= full:
        raise ValueError(f"need 1 <= soft <= full, got soft={soft}, full={full}")
    seeds = np.asarray(seeds, dtype=np.int64)
    if seeds.size == 0:
        return 0.0
    _, label = connected_components(sp.csr_matrix(adjacency)[seeds][:, seeds], directed=False)
    largest = int(np.bincount(label).max())
    return float(np.clip((largest - soft + 1) / (full - soft + 1), 0.0, 1.0))

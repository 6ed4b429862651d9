"""Valley (or ridge) seed selection from the fast curvature (paper section 4, first step)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

__all__ = ["graph_average", "select_seeds"]


def graph_average(values: np.ndarray, adjacency: sp.csr_matrix, rings: int) -> np.ndarray:
    """Average a per-vertex field over its closed umbrella ``rings`` times.

    Parameters
    ----------
    values : (M,) or (M, C) float
    adjacency : (M, M) sparse, symmetric 0/1 umbrella graph
    rings : int >= 0

    Returns
    -------
    Same shape as ``values``, float64.
    """
    out = np.asarray(values, dtype=np.float64)
    if rings <= 0:
        return out.copy()
    closed = (adjacency + sp.identity(adjacency.shape[0], format="csr")).tocsr()
    inv = 1.0 / np.asarray(closed.sum(axis=1)).ravel()
    avg = (sp.diags(inv) @ closed).tocsr()
    for _ in range(int(rings)):
        out = avg @ out
    return out


def select_seeds(
    curvature: np.ndarray,
    adjacency: sp.csr_matrix,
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
    adjacency : (M, M) sparse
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

    k = graph_average(curvature, adjacency, smoothing)
    med = np.median(k)
    dev = k - med
    spread = 1.4826 * np.median(np.abs(dev))
    cut = max(threshold * spread, floor)
    signs = {"dent": (1,), "wrinkle": (-1,), "both": (1, -1)}[mode]
    local = graph_average(curvature, adjacency, min(smoothing, 1)) - med
    closed = (adjacency + sp.identity(adjacency.shape[0], format="csr")).tocsr()
    two = (closed @ closed).tocsr()
    two.data[:] = 1.0  # a 0/1 two-ring mask, not path counts
    seeds, kinds = [], []
    for s in signs:
        excess = np.maximum(s * local, 0.0)
        near_max = two.multiply(excess[None, :]).max(axis=1).toarray().ravel()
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

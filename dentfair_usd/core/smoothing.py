"""Classic envelope-scaled smoothing baselines: umbrella Laplacian and Taubin's lambda|mu.

Both follow eq. 2 of the paper, ``p <- p + e * step * (mean(umbrella) - p)``: the envelope
scales every step, vertices with envelope 0 never move.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .topology import MeshTopology

__all__ = ["umbrella_operator", "laplacian_smooth", "taubin_smooth"]


def umbrella_operator(topo: MeshTopology) -> sp.csr_matrix:
    """(N, N) row-normalised umbrella average ``A`` (rows of isolated vertices are zero)."""
    deg = topo.degree.astype(np.float64)
    inv = np.divide(1.0, deg, out=np.zeros_like(deg), where=deg > 0)
    return (sp.diags(inv) @ topo.adjacency).tocsr()


def _sweep(p: np.ndarray, avg: sp.csr_matrix, step: np.ndarray, active: np.ndarray) -> None:
    """One in-place step ``p[a] += step[a] * (A p - p)[a]`` on the active rows only."""
    p[active] += step[active, None] * (avg[active] @ p - p[active])


def laplacian_smooth(
    points: np.ndarray, topo: MeshTopology, envelope: np.ndarray, iterations: int = 20,
    lam: float = 1.0,
) -> np.ndarray:
    """Plain umbrella Laplacian smoothing scaled by the envelope (the paper's Figure 1b).

    Parameters
    ----------
    points : (N, 3) float
    topo : MeshTopology
    envelope : (N,) float in [0, 1]
    iterations : int
    lam : float
        Step size; 1 moves a vertex all the way to its umbrella mean.

    Returns
    -------
    (N, 3) float64
    """
    p = np.array(points, dtype=np.float64)
    active = np.flatnonzero(envelope > 0)
    avg = umbrella_operator(topo)
    step = lam * np.asarray(envelope, dtype=np.float64)
    for _ in range(int(iterations)):
        _sweep(p, avg, step, active)
    return p


def taubin_smooth(
    points: np.ndarray, topo: MeshTopology, envelope: np.ndarray, iterations: int = 20,
    lam: float = 0.5, mu: float = -0.53, operator: sp.csr_matrix | None = None,
) -> np.ndarray:
    """Taubin's lambda|mu smoothing (alternating shrink and inflate steps), envelope-scaled.

    One iteration is a lambda step followed by a mu step. ``operator`` replaces the umbrella
    average by another row-normalised (N, N) average. Returns (N, 3) float64.
    """
    p = np.array(points, dtype=np.float64)
    active = np.flatnonzero(envelope > 0)
    avg = umbrella_operator(topo) if operator is None else operator
    e = np.asarray(envelope, dtype=np.float64)
    for _ in range(int(iterations)):
        _sweep(p, avg, lam * e, active)
        _sweep(p, avg, mu * e, active)
    return p

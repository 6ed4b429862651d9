"""The direction across the dent: a line field carried from the seeds over the region.

Directions are line fields (``t`` and ``-t`` are the same), so they are stored in the
*double-angle* form: in a per-vertex tangent basis ``(b1, b2)`` a direction at angle ``phi``
is the complex number ``z = exp(2 i phi)``. Averaging ``z`` is sign-invariant, and carrying a
direction from vertex j to vertex i is a multiplication by ``exp(2 i rho_ij)``, with
``rho_ij`` the angle between the two tangent bases (a discrete connection).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .curvature import tangent_basis

__all__ = [
    "TangentFrames",
    "directions_to_field",
    "field_to_directions",
    "front_rings",
    "propagate_directions",
    "relax_directions",
]


class TangentFrames:
    """Tangent bases and the connection between neighbours, for one frame.

    Parameters
    ----------
    normals : (M, 3) float, unit
    rows, cols : (Q,) int
        Directed umbrella entries ``(i, j)`` along which directions are carried.
    """

    def __init__(self, normals: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> None:
        self.normals = normals
        self.b1, self.b2 = tangent_basis(normals)
        self.rows, self.cols = rows, cols
        # Carry b1 at j into the tangent plane at i and read its angle rho there. Its
        # projection onto that plane has the same dot products with b1 and b2 at i (both lie
        # in it), so they are read off b1 at j directly; exp(2 i rho) for rho the angle of
        # (c, s) is (c + i s)^2 / (c^2 + s^2), without trigonometry.
        bj = self.b1[cols]
        w = (np.einsum("ij,ij->i", bj, self.b1[rows])
             + 1j * np.einsum("ij,ij->i", bj, self.b2[rows]))
        w2 = w * w
        r2 = np.abs(w2)
        # (Q,) multiplies z_j to express it at i; 1 where b1 at j is normal to the plane at i
        self.transport = np.divide(w2, r2, out=np.ones_like(w2), where=r2 > 0)


def directions_to_field(dirs: np.ndarray, b1: np.ndarray, b2: np.ndarray) -> np.ndarray:
    """(M, 3) tangent directions -> (M,) complex double-angle field (modulus = |t|^2)."""
    a = np.einsum("ij,ij->i", dirs, b1)
    b = np.einsum("ij,ij->i", dirs, b2)
    return (a + 1j * b) ** 2


def field_to_directions(z: np.ndarray, b1: np.ndarray, b2: np.ndarray) -> np.ndarray:
    """(M,) complex double-angle field -> (M, 3) unit tangent directions (sign arbitrary)."""
    phi = 0.5 * np.angle(z)
    return np.cos(phi)[:, None] * b1 + np.sin(phi)[:, None] * b2


def front_rings(rows: np.ndarray, cols: np.ndarray, n: int, seeds: np.ndarray) -> np.ndarray:
    """The advancing front's ring of every vertex: hops from the seeds over the umbrella
    entries ``(rows[i], cols[i])``.

    Parameters
    ----------
    rows, cols : (E,) int
    n : int
        Number of vertices M.
    seeds : (S,) int

    Returns
    -------
    (M,) int64, -1 where unreached.
    """
    from scipy.sparse.csgraph import dijkstra

    ring = np.full(n, -1, dtype=np.int64)
    if np.asarray(seeds).size == 0:
        return ring
    graph = sp.csr_matrix((np.ones(rows.size), (rows, cols)), shape=(n, n))
    dist = dijkstra(graph, directed=True, indices=seeds, unweighted=True, min_only=True)
    reached = np.isfinite(dist)
    ring[reached] = dist[reached].astype(np.int64)
    return ring


def propagate_directions(
    frames: TangentFrames, n: int, seeds: np.ndarray, seed_field: np.ndarray,
    ring: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Advancing front (paper section 4): ring by ring, each new vertex takes the carried,
    sign-invariant mean of its neighbours on the previous ring.

    Vectorised per ring: one Python iteration per ring, none per vertex.

    Parameters
    ----------
    frames : TangentFrames
        Over the domain's umbrella entries.
    n : int
        Number of domain vertices M.
    seeds : (S,) int
        Ring-0 vertices.
    seed_field : (S,) complex
        Double-angle directions at the seeds.
    ring : (M,) int, optional
        :func:`front_rings` of ``seeds`` over ``frames``' entries, where the caller has it.

    Returns
    -------
    field : (M,) complex
        Unit-modulus field on every reached vertex, 0 on unreached ones.
    ring : (M,) int64
        Ring number of every vertex, -1 if unreached.
    """
    rows, cols = frames.rows, frames.cols
    field = np.zeros(n, dtype=np.complex128)
    if ring is None:
        ring = front_rings(rows, cols, n, seeds)
    if seeds.size == 0:
        return field, ring
    field[seeds] = seed_field / np.maximum(np.abs(seed_field), 1e-300)
    # Parent entries: (i, j) with j one ring nearer the seeds than i.
    parent = (ring[rows] > 0) & (ring[cols] == ring[rows] - 1)
    pr, pc, pt = rows[parent], cols[parent], frames.transport[parent]
    order = np.lexsort((pr, ring[pr]))
    pr, pc, pt = pr[order], pc[order], pt[order]
    level_of = ring[pr]
    bounds = np.searchsorted(level_of, np.arange(1, ring.max() + 2))
    for lo, hi in zip(bounds[:-1], bounds[1:], strict=True):
        if hi <= lo:
            continue
        r = pr[lo:hi]
        starts = np.flatnonzero(np.r_[True, r[1:] != r[:-1]])
        s = np.add.reduceat(pt[lo:hi] * field[pc[lo:hi]], starts)
        mag = np.abs(s)
        # Opposing parents cancel: fall back to the first parent's carried direction.
        first = pt[lo:hi][starts] * field[pc[lo:hi][starts]]
        s = np.where(mag > 1e-9, s, first)
        field[r[starts]] = s / np.maximum(np.abs(s), 1e-300)
    return field, ring


def relax_directions(
    frames: TangentFrames,
    field: np.ndarray,
    locked: np.ndarray,
    iterations: int,
    anchor: float = np.inf,
    guide: np.ndarray | None = None,
) -> np.ndarray:
    """Sign-invariant Laplacian relaxation of the line field, seeds held (paper section 4).

    Each sweep replaces a vertex's field by the mean of itself and its carried neighbours
    (Jacobi). Seeds are locked (``anchor=inf``, the paper's choice) or pulled back to their
    own value with weight ``anchor`` times their degree, which lets noisy seed directions
    agree with each other along the valley. The field stays linear during the sweeps and is
    normalised only at the end, so a vertex whose neighbours disagree comes out with a small
    modulus: the returned modulus in [0, 1] is the field's *coherence* there.

    Parameters
    ----------
    frames : TangentFrames
    field : (M,) complex
    locked : (M,) bool
        The seeds.
    iterations : int
    anchor : float > 0
        Seed hold strength; ``inf`` locks them.
    guide : (M,) complex, optional
        A local estimate of the *axis* (either principal direction) with its confidence as
        modulus, e.g. ``(k1 - k2) exp(2 i phi1)`` scaled. Each sweep also pulls a vertex
        toward whichever of the guide's two perpendicular axes is nearer its current field
        (``+guide`` or ``-guide``), so a propagated direction that drifted (parallel transport
        along a curved valley is not the principal frame) snaps back to the surface's own
        frame where that is well defined.

    Returns
    -------
    (M,) complex, modulus in [0, 1].
    """
    n = field.size
    rows, cols = frames.rows, frames.cols
    deg = np.bincount(rows, minlength=n).astype(np.float64) + 1.0
    carry = sp.csr_matrix((frames.transport, (rows, cols)), shape=(n, n))
    carry = (carry + sp.identity(n, format="csr")).tocsr()
    z = field.astype(np.complex128, copy=True)
    target = z[locked]
    if np.isinf(anchor):
        hold, denom = None, deg
    else:
        hold = anchor * deg[locked]
        denom = deg.copy()
        denom[locked] += hold
    g_mod = np.zeros(n) if guide is None else np.abs(guide)
    denom = denom + g_mod
    for _ in range(int(iterations)):
        s = carry @ z
        if guide is not None:
            side = np.where(np.real(guide * np.conj(s)) >= 0, 1.0, -1.0)
            s = s + side * guide
        if hold is None:
            z = s / denom
            z[locked] = target
        else:
            s[locked] += hold * target
            z = s / denom
    return np.clip(np.abs(z), 0.0, 1.0) * np.exp(1j * np.angle(z))

"""Quality metrics on cases with ground truth (``DESIGN.md``, "Measuring result quality").

Notation: ``T`` the undented truth, ``D`` the dented input, ``P`` a method's result, ``e`` the
envelope. Point arguments are one frame (N, 3) or a stack of frames (F, N, 3); a stack is pooled
(RMS or max over every frame and vertex), not averaged per frame. The envelope is (N,) for all
frames, or (F, N) per frame.

Ratios follow one rule for 0/0: 0.0 when numerator and denominator are both 0 (nothing to fix,
nothing broken), ``inf`` when only the denominator is 0 (the method moved what was already
right).
"""

from __future__ import annotations

import numpy as np

from .normals import vertex_normals
from .topology import MeshTopology

__all__ = [
    "safe_ratio",
    "normal_residuals",
    "normal_residual_ratio",
    "max_ratio",
    "tangential_drift",
    "outside_change",
    "corner_angles",
    "angle_deviation",
    "temporal_jitter_ratio",
]


def safe_ratio(num: float, den: float) -> float:
    """``num / den`` with 0/0 -> 0.0 and x/0 -> inf (x > 0)."""
    num, den = float(num), float(den)
    if den == 0.0:
        return 0.0 if num == 0.0 else float("inf")
    return num / den


def _frames(points: np.ndarray) -> np.ndarray:
    """View one frame (N, 3) or a stack (F, N, 3) as (F, N, 3) float64."""
    p = np.asarray(points, dtype=np.float64)
    if p.ndim == 2:
        p = p[None]
    if p.ndim != 3 or p.shape[2] != 3:
        raise ValueError(f"points must have shape (N, 3) or (F, N, 3), got {p.shape}")
    return p


def _mask(envelope: np.ndarray, n_frames: int, n_vertices: int, inside: bool) -> np.ndarray:
    """(F, N) bool: e > 0 (``inside``) or e == 0, broadcast over frames."""
    e = np.asarray(envelope, dtype=np.float64)
    if e.ndim == 1:
        e = np.broadcast_to(e, (n_frames, e.shape[0]))
    if e.shape != (n_frames, n_vertices):
        raise ValueError(
            f"envelope must have shape ({n_vertices},) or ({n_frames}, {n_vertices}), "
            f"got {np.shape(envelope)}"
        )
    return e > 0 if inside else e == 0


def normal_residuals(
    points: np.ndarray, truth: np.ndarray, topo: MeshTopology
) -> np.ndarray:
    """Signed offset ``(P - T) . n_T`` of every vertex along the truth's normal.

    Parameters
    ----------
    points, truth : (N, 3) or (F, N, 3) float
    topo : MeshTopology

    Returns
    -------
    (F, N) float64
        In the points' units; n_T is the area-weighted unit vertex normal of T, per frame.
    """
    p, t = _frames(points), _frames(truth)
    if p.shape != t.shape:
        raise ValueError(f"points {p.shape} and truth {t.shape} differ in shape")
    n = np.stack([vertex_normals(tf, topo) for tf in t])  # loop over frames, not vertices
    return np.einsum("fij,fij->fi", p - t, n)


def _residual_pair(
    P: np.ndarray, T: np.ndarray, D: np.ndarray, envelope: np.ndarray, topo: MeshTopology
) -> tuple[np.ndarray, np.ndarray]:
    rp = normal_residuals(P, T, topo)
    rd = normal_residuals(D, T, topo)
    m = _mask(envelope, rp.shape[0], rp.shape[1], inside=True)
    return rp[m], rd[m]


def normal_residual_ratio(
    P: np.ndarray, T: np.ndarray, D: np.ndarray, envelope: np.ndarray, topo: MeshTopology
) -> float:
    """RMS over e > 0 of ``(P - T) . n_T`` divided by the same for ``D``.

    0 is perfect, 1 means nothing was fixed, above 1 the method did harm.

    Parameters
    ----------
    P, T, D : (N, 3) or (F, N, 3) float
    envelope : (N,) or (F, N) float
    topo : MeshTopology

    Returns
    -------
    float
        Dimensionless.
    """
    rp, rd = _residual_pair(P, T, D, envelope, topo)
    rms = lambda r: float(np.sqrt(np.mean(r**2))) if r.size else 0.0  # noqa: E731
    return safe_ratio(rms(rp), rms(rd))


def max_ratio(
    P: np.ndarray, T: np.ndarray, D: np.ndarray, envelope: np.ndarray, topo: MeshTopology
) -> float:
    """Max over e > 0 of ``|(P - T) . n_T|`` divided by the same for ``D`` (dimensionless)."""
    rp, rd = _residual_pair(P, T, D, envelope, topo)
    mx = lambda r: float(np.max(np.abs(r))) if r.size else 0.0  # noqa: E731
    return safe_ratio(mx(rp), mx(rd))


def tangential_drift(
    P: np.ndarray, T: np.ndarray, envelope: np.ndarray, topo: MeshTopology
) -> float:
    """RMS over e > 0 of the part of ``P - T`` in the truth's tangent plane.

    Not a ``DESIGN.md`` metric: the normal residual is blind to vertices sliding along the
    surface, which still distorts texture and shows in the temporal jitter.

    Parameters
    ----------
    P, T : (N, 3) or (F, N, 3) float
    envelope : (N,) or (F, N) float
    topo : MeshTopology

    Returns
    -------
    float
        In the points' units; 0.0 when no vertex has e > 0.
    """
    p, t = _frames(P), _frames(T)
    if p.shape != t.shape:
        raise ValueError(f"P {p.shape} and T {t.shape} differ in shape")
    n = np.stack([vertex_normals(tf, topo) for tf in t])
    d = p - t
    tangential = d - np.einsum("fij,fij->fi", d, n)[..., None] * n
    m = _mask(envelope, p.shape[0], p.shape[1], inside=True)
    sq = np.einsum("ij,ij->i", tangential[m], tangential[m])
    return float(np.sqrt(sq.mean())) if sq.size else 0.0


def outside_change(P: np.ndarray, D: np.ndarray, envelope: np.ndarray) -> float:
    """Largest displacement ``|P - D|`` over vertices with e == 0 (must be exactly 0).

    Parameters
    ----------
    P, D : (N, 3) or (F, N, 3) float
    envelope : (N,) or (F, N) float

    Returns
    -------
    float
        In the points' units; 0.0 when no vertex has e == 0.
    """
    p, d = _frames(P), _frames(D)
    if p.shape != d.shape:
        raise ValueError(f"P {p.shape} and D {d.shape} differ in shape")
    m = _mask(envelope, p.shape[0], p.shape[1], inside=False)
    if not m.any():
        return 0.0
    return float(np.max(np.linalg.norm(p[m] - d[m], axis=-1)))


def corner_angles(points: np.ndarray, topo: MeshTopology) -> np.ndarray:
    """Interior angle at every corner of every face.

    Parameters
    ----------
    points : (N, 3) or (F, N, 3) float
    topo : MeshTopology

    Returns
    -------
    (F, K) float64
        Radians in [0, pi], K = ``len(face_vertex_indices)``; 0 where an edge has zero length.
    """
    p = _frames(points)
    idx = topo.face_vertex_indices
    here = p[:, idx]
    a = p[:, idx[topo.corner_prev]] - here
    b = p[:, idx[topo.corner_next]] - here
    # atan2 of |a x b| and a . b is accurate near 0 and pi, unlike arccos of the cosine.
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.einsum("fkc,fkc->fk", a, b))


def angle_deviation(
    P: np.ndarray, T: np.ndarray, envelope: np.ndarray, topo: MeshTopology
) -> float:
    """Mean ``|angle_P - angle_T|`` in degrees over the corners of faces touching e > 0.

    Parameters
    ----------
    P, T : (N, 3) or (F, N, 3) float
    envelope : (N,) or (F, N) float
    topo : MeshTopology

    Returns
    -------
    float
        Degrees; 0.0 when no face touches e > 0.
    """
    p, t = _frames(P), _frames(T)
    if p.shape != t.shape:
        raise ValueError(f"P {p.shape} and T {t.shape} differ in shape")
    inside = _mask(envelope, p.shape[0], p.shape[1], inside=True)  # (F, N)
    # A face touches the region if any of its corners' vertices has e > 0.
    touch = np.zeros((p.shape[0], topo.n_faces), dtype=bool)
    corner_in = inside[:, topo.face_vertex_indices]  # (F, K)
    for f in range(p.shape[0]):  # frames only
        touch[f] = np.bincount(topo.corner_face, weights=corner_in[f], minlength=topo.n_faces) > 0
    sel = touch[:, topo.corner_face]  # (F, K) corners of touching faces
    if not sel.any():
        return 0.0
    diff = np.abs(corner_angles(p, topo) - corner_angles(t, topo))
    return float(np.degrees(diff[sel].mean()))


def temporal_jitter_ratio(
    P_frames: np.ndarray, T_frames: np.ndarray, D_frames: np.ndarray, envelope: np.ndarray,
    normals: np.ndarray | None = None,
) -> float:
    """RMS over t and e > 0 of the second time difference of ``P - T``, over the same for D.

    ``d2(t) = X(t+1) - 2 X(t) + X(t-1)`` with ``X = P - T`` (or ``D - T``), RMS of its vector
    length. Above 1 means the fix pops from frame to frame. A per-frame envelope is taken at the
    middle frame t of each difference.

    Parameters
    ----------
    P_frames, T_frames, D_frames : (F, N, 3) float, F >= 3, frames equally spaced
    envelope : (N,) or (F, N) float
    normals : (F, N, 3) float, optional
        If given (unit normals of T per frame), ``X`` is first reduced to its component
        ``X . n``: the jitter of the normal residual alone, without tangential sliding.

    Returns
    -------
    float
        Dimensionless.

    Raises
    ------
    ValueError
        For fewer than 3 frames (no second difference exists).
    """
    p, t, d = (np.asarray(a, dtype=np.float64) for a in (P_frames, T_frames, D_frames))
    if p.ndim != 3 or p.shape != t.shape or p.shape != d.shape or p.shape[2] != 3:
        raise ValueError(
            f"P, T, D must share a shape (F, N, 3), got {p.shape}, {t.shape}, {d.shape}"
        )
    if p.shape[0] < 3:
        raise ValueError(f"temporal jitter needs at least 3 frames, got {p.shape[0]}")
    m = _mask(envelope, p.shape[0], p.shape[1], inside=True)[1:-1]
    if normals is not None:
        n = np.asarray(normals, dtype=np.float64)
        if n.shape != p.shape:
            raise ValueError(f"normals must have shape {p.shape}, got {n.shape}")

    def rms_d2(x: np.ndarray) -> float:
        if normals is not None:
            x = np.einsum("fnc,fnc->fn", x, n)[..., None]
        d2 = x[2:] - 2.0 * x[1:-1] + x[:-2]
        sq = np.einsum("fnc,fnc->fn", d2, d2)[m]
        return float(np.sqrt(sq.mean())) if sq.size else 0.0

    return safe_ratio(rms_d2(p - t), rms_d2(d - t))

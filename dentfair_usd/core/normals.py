"""Face areas and area-weighted vertex normals.

Orientation follows the face winding with the right-hand rule (USD's default
``orientation = "rightHanded"``): a counter-clockwise face seen from outside has an outward
normal. Callers with left-handed meshes pass ``left_handed=True``.
"""

from __future__ import annotations

import numpy as np

from .temporal import rotate_between
from .topology import MeshTopology, index_mask

__all__ = ["face_vector_areas", "face_areas", "vertex_normals", "carry_normals",
           "normals_count"]

# Interpolations of authored normals (UsdGeom) that carry_normals turns with the surface.
CARRIED_INTERPOLATIONS = ("vertex", "varying", "faceVarying", "uniform")


def face_vector_areas(points: np.ndarray, topo: MeshTopology) -> np.ndarray:
    """Vector area of every face (Newell's formula), exact for planar and robust for warped n-gons.

    Parameters
    ----------
    points : (N, 3) float
    topo : MeshTopology

    Returns
    -------
    (F, 3) float64
        Half the sum of ``p_k x p_{k+1}`` over the face's corners: its length is the area of a
        planar face, its direction the face normal. Zero for faces with fewer than 3 corners.
    """
    p = np.asarray(points, dtype=np.float64)
    idx = topo.face_vertex_indices
    cross = np.cross(p[idx], p[idx[topo.corner_next]])
    out = np.zeros((topo.n_faces, 3))
    for c in range(3):
        out[:, c] = np.bincount(topo.corner_face, weights=cross[:, c], minlength=topo.n_faces)
    return 0.5 * out


def face_areas(points: np.ndarray, topo: MeshTopology) -> np.ndarray:
    """(F,) float64 area of every face (length of its vector area)."""
    return np.linalg.norm(face_vector_areas(points, topo), axis=1)


def vertex_normals(
    points: np.ndarray, topo: MeshTopology, *, left_handed: bool = False
) -> np.ndarray:
    """Area-weighted unit vertex normals.

    Parameters
    ----------
    points : (N, 3) float
    topo : MeshTopology
    left_handed : bool
        Flip the winding convention (USD ``orientation = "leftHanded"``).

    Returns
    -------
    (N, 3) float64
        Unit normals; the zero vector for isolated vertices and vertices whose faces all have
        zero area.
    """
    fva = face_vector_areas(points, topo)
    corner_fva = fva[topo.corner_face]
    acc = np.zeros((topo.n_vertices, 3))
    for c in range(3):
        acc[:, c] = np.bincount(
            topo.face_vertex_indices, weights=corner_fva[:, c], minlength=topo.n_vertices
        )
    norm = np.linalg.norm(acc, axis=1, keepdims=True)
    out = np.divide(acc, norm, out=np.zeros_like(acc), where=norm > 0)
    return -out if left_handed else out


def normals_count(interpolation: str, n_points: int, n_faces: int,
                  n_corners: int) -> int | None:
    """How many values normals of ``interpolation`` hold on a mesh of that size; ``None``
    for an interpolation :func:`carry_normals` does not turn (``constant``)."""
    return {"vertex": n_points, "varying": n_points, "faceVarying": n_corners,
            "uniform": n_faces}.get(interpolation)


def _vector_areas_of(points: np.ndarray, topo: MeshTopology, corners: np.ndarray,
                     slot: np.ndarray, n: int) -> np.ndarray:
    """(n, 3) vector areas of some faces alone: ``corners`` are all their corners, ``slot``
    each corner's row (its face's) in the result."""
    idx = topo.face_vertex_indices
    a = np.asarray(points)[idx[corners]].astype(np.float64)
    b = np.asarray(points)[idx[topo.corner_next[corners]]].astype(np.float64)
    cross = np.cross(a, b)
    out = np.empty((n, 3))
    for c in range(3):
        out[:, c] = np.bincount(slot, weights=cross[:, c], minlength=n)
    return 0.5 * out


def _slots(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(items, slot)``: the indices where ``mask`` holds, and each one's row among them
    (-1 elsewhere)."""
    items = np.flatnonzero(mask)
    slot = np.full(mask.size, -1, dtype=np.int64)
    slot[items] = np.arange(items.size)
    return items, slot


def carry_normals(
    normals: np.ndarray,
    interpolation: str,
    before: np.ndarray,
    after: np.ndarray,
    topo: MeshTopology,
) -> np.ndarray:
    """Turn authored normals with the surface they shade, where the points moved.

    Each normal is rotated by the smallest rotation taking the area-weighted normal of
    ``before`` to that of ``after`` at its vertex (at its face for ``uniform``), so a custom
    or smoothed normal keeps its angle to the geometric one and the dent's shading goes
    with the dent (the tilt's direction may turn about the normal where the surface twists;
    a fix's turns are small). Normals the change does not reach (no moved vertex on any face around
    them) come back bit for bit; the cost follows the moved region, not the mesh.

    Parameters
    ----------
    normals : (M, 3) float
        Authored values: M = N for ``vertex``/``varying``, the corner count for
        ``faceVarying`` (faceVertexIndices order), F for ``uniform``.
    interpolation : str
        One of ``CARRIED_INTERPOLATIONS``.
    before, after : (N, 3) float
        The points the normals were authored for, and the corrected points.
    topo : MeshTopology

    Returns
    -------
    (M, 3) array of ``normals``' dtype (a copy).
    """
    if interpolation not in CARRIED_INTERPOLATIONS:
        raise ValueError(f"cannot carry {interpolation!r} normals; "
                         f"expected one of {CARRIED_INTERPOLATIONS}")
    want = normals_count(interpolation, topo.n_vertices, topo.n_faces,
                         topo.face_vertex_indices.size)
    normals = np.asarray(normals)
    if normals.shape != (want, 3):
        raise ValueError(f"{interpolation} normals need shape ({want}, 3), got {normals.shape}")
    out = normals.copy()
    idx, cface = topo.face_vertex_indices, topo.corner_face
    differs = np.asarray(before) != np.asarray(after)
    moved = differs[:, 0] | differs[:, 1] | differs[:, 2]
    if not moved.any():
        return out
    hit = index_mask(cface[moved[idx]], topo.n_faces)  # faces whose vector area changed
    if interpolation == "uniform":
        faces, fslot = _slots(hit)
        corners = np.flatnonzero(hit[cface])
        n_ab = [_unit(_vector_areas_of(pts, topo, corners, fslot[cface[corners]], faces.size))
                for pts in (before, after)]
        out[faces] = rotate_between(normals[faces], *n_ab).astype(out.dtype)
        return out
    touched = index_mask(idx[hit[cface]], topo.n_vertices)  # vertices whose normal changed
    at = np.flatnonzero(touched[idx])  # corners at them: every face around them counts
    around = index_mask(cface[at], topo.n_faces)
    faces, fslot = _slots(around)
    corners = np.flatnonzero(around[cface])
    verts, vslot = _slots(touched)
    v = vslot[idx[at]]  # each corner's vertex among the touched
    n_ab = []
    for pts in (before, after):
        fva = _vector_areas_of(pts, topo, corners, fslot[cface[corners]], faces.size)
        fva = fva[fslot[cface[at]]]
        acc = np.empty((verts.size, 3))
        for c in range(3):
            acc[:, c] = np.bincount(v, weights=fva[:, c], minlength=verts.size)
        n_ab.append(_unit(acc))
    if interpolation == "faceVarying":
        out[at] = rotate_between(normals[at], n_ab[0][v], n_ab[1][v]).astype(out.dtype)
    else:
        out[verts] = rotate_between(normals[verts], *n_ab).astype(out.dtype)
    return out


def _unit(v: np.ndarray) -> np.ndarray:
    norm = np.linalg.norm(v, axis=1, keepdims=True)
    return np.divide(v, norm, out=np.zeros_like(v), where=norm > 0)

"""Face areas and area-weighted vertex normals.

Orientation follows the face winding with the right-hand rule (USD's default
``orientation = "rightHanded"``): a counter-clockwise face seen from outside has an outward
normal. Callers with left-handed meshes pass ``left_handed=True``.
"""

from __future__ import annotations

import numpy as np

from .topology import MeshTopology

__all__ = ["face_vector_areas", "face_areas", "vertex_normals"]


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

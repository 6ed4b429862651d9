"""Analytic test surfaces as polygon meshes: plain arrays, for tests and benchmarks.

Every generator returns ``(points, face_vertex_counts, face_vertex_indices)`` with points
(N, 3) float64, counts (F,) int64 and indices (K,) int64, faces wound so that the right-hand
normal points outward (away from the axis or centre; +z for a sheet).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "grid_faces",
    "sheet",
    "cylinder",
    "sphere",
    "torus",
    "irregular_sheet",
    "triangulate",
    "height_field_curvature",
]

Mesh = tuple[np.ndarray, np.ndarray, np.ndarray]


def grid_faces(nu: int, nv: int, wrap_u: bool = False, wrap_v: bool = False) -> np.ndarray:
    """(F, 4) quads of an ``nu x nv`` vertex grid indexed ``i * nv + j``, optionally periodic.

    Winding ``(i, j) -> (i+1, j) -> (i+1, j+1) -> (i, j+1)``: the normal is ``d/du x d/dv``.
    """
    iu = np.arange(nu if wrap_u else nu - 1)
    jv = np.arange(nv if wrap_v else nv - 1)
    i, j = np.meshgrid(iu, jv, indexing="ij")
    i, j = i.ravel(), j.ravel()
    i1, j1 = (i + 1) % nu, (j + 1) % nv
    return np.stack([i * nv + j, i1 * nv + j, i1 * nv + j1, i * nv + j1], axis=1).astype(np.int64)


def _quads(points: np.ndarray, quads: np.ndarray, triangles: bool) -> Mesh:
    if triangles:
        return triangulate(points, np.full(len(quads), 4), quads.ravel())
    return points, np.full(len(quads), 4, dtype=np.int64), quads.ravel().astype(np.int64)


def triangulate(points: np.ndarray, counts: np.ndarray, indices: np.ndarray) -> Mesh:
    """Split every quad along alternating diagonals (avoids a directional bias); others kept."""
    counts = np.asarray(counts)
    if not np.all(counts == 4):
        raise ValueError("triangulate expects quads only")
    q = np.asarray(indices).reshape(-1, 4)
    flip = (np.arange(len(q)) % 2).astype(bool)
    t1 = np.where(flip[:, None], q[:, [0, 1, 3]], q[:, [0, 1, 2]])
    t2 = np.where(flip[:, None], q[:, [1, 2, 3]], q[:, [0, 2, 3]])
    tris = np.stack([t1, t2], axis=1).reshape(-1, 3)
    return points, np.full(len(tris), 3, dtype=np.int64), tris.ravel().astype(np.int64)


def sheet(
    nu: int = 41, nv: int = 41, size: float = 2.0, triangles: bool = False
) -> Mesh:
    """Flat square sheet in the xy plane centred on the origin, normal +z."""
    x = np.linspace(-size / 2, size / 2, nu)
    y = np.linspace(-size / 2, size / 2, nv)
    gx, gy = np.meshgrid(x, y, indexing="ij")
    pts = np.stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)], axis=1)
    return _quads(pts, grid_faces(nu, nv), triangles)


def cylinder(
    n_around: int = 64, n_along: int = 41, radius: float = 1.0, height: float = 2.0,
    triangles: bool = False,
) -> Mesh:
    """Open cylinder around the z axis, z in [0, height], outward normals.

    Vertex ``i * n_along + j`` is at angle ``2 pi i / n_around`` and height index ``j``.
    """
    th = np.linspace(0.0, 2 * np.pi, n_around, endpoint=False)
    z = np.linspace(0.0, height, n_along)
    t, zz = np.meshgrid(th, z, indexing="ij")
    pts = np.stack([radius * np.cos(t).ravel(), radius * np.sin(t).ravel(), zz.ravel()], axis=1)
    return _quads(pts, grid_faces(n_around, n_along, wrap_u=True), triangles)


def sphere(
    n_lat: int = 48, n_lon: int = 96, radius: float = 1.0, triangles: bool = False
) -> Mesh:
    """UV sphere without its two pole caps (latitudes strictly inside (-90, 90) degrees).

    Leaving the poles open keeps every face a proper quad; the band covers latitudes
    ``+-(90 - 90 / n_lat)`` degrees. Vertex ``i * n_lat + j``: longitude i, latitude j.
    """
    lat = np.linspace(-np.pi / 2, np.pi / 2, n_lat + 2)[1:-1]
    lon = np.linspace(0.0, 2 * np.pi, n_lon, endpoint=False)
    lo, la = np.meshgrid(lon, lat, indexing="ij")
    pts = radius * np.stack(
        [np.cos(la) * np.cos(lo), np.cos(la) * np.sin(lo), np.sin(la)], axis=-1
    ).reshape(-1, 3)
    return _quads(pts, grid_faces(n_lon, n_lat, wrap_u=True), triangles)


def torus(
    n_major: int = 150, n_minor: int = 80, major: float = 1.0, minor: float = 0.3,
    triangles: bool = False,
) -> Mesh:
    """Closed torus around the z axis, outward normals. Vertex ``i * n_minor + j``."""
    u = np.linspace(0.0, 2 * np.pi, n_major, endpoint=False)
    v = np.linspace(0.0, 2 * np.pi, n_minor, endpoint=False)
    uu, vv = np.meshgrid(u, v, indexing="ij")
    r = major + minor * np.cos(vv)
    pts = np.stack([r * np.cos(uu), r * np.sin(uu), minor * np.sin(vv)], axis=-1).reshape(-1, 3)
    return _quads(pts, grid_faces(n_major, n_minor, wrap_u=True, wrap_v=True), triangles)


def irregular_sheet(
    n_points: int = 2500, size: float = 2.0, seed: int = 0
) -> Mesh:
    """Delaunay triangulation of jittered points on a square (an irregular, scan-like mesh).

    Returns the flat sheet (z = 0, normal +z); callers displace z to make surfaces.
    """
    from scipy.spatial import Delaunay

    rng = np.random.default_rng(seed)
    n = int(np.sqrt(n_points))
    x = np.linspace(-size / 2, size / 2, n)
    gx, gy = np.meshgrid(x, x, indexing="ij")
    xy = np.stack([gx.ravel(), gy.ravel()], axis=1)
    h = size / (n - 1)
    interior = np.all(np.abs(xy) < size / 2 - 1e-9, axis=1)
    xy[interior] += rng.uniform(-0.35 * h, 0.35 * h, size=(int(interior.sum()), 2))
    tri = Delaunay(xy).simplices.astype(np.int64)
    # Delaunay returns mixed orientation: make every triangle counter-clockwise (+z normal).
    a, b, c = xy[tri[:, 0]], xy[tri[:, 1]], xy[tri[:, 2]]
    cw = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]) < 0
    tri[cw] = tri[cw][:, [0, 2, 1]]
    pts = np.concatenate([xy, np.zeros((len(xy), 1))], axis=1)
    return pts, np.full(len(tri), 3, dtype=np.int64), tri.ravel()


def height_field_curvature(
    fx: np.ndarray, fy: np.ndarray, fxx: np.ndarray, fxy: np.ndarray, fyy: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact principal curvatures of a height field ``z = f(x, y)`` from its derivatives.

    Parameters
    ----------
    fx, fy, fxx, fxy, fyy : (M,) float
        First and second partial derivatives at the sample points.

    Returns
    -------
    k1, k2 : (M,) float64
        ``k1 >= k2``, positive where the surface bends toward its +z normal (the package's
        sign convention, see ``curvature``).
    d1 : (M, 3) float64
        Unit 3-D direction of ``k1``.
    """
    e, f, g = 1 + fx * fx, fx * fy, 1 + fy * fy
    w = np.sqrt(1 + fx * fx + fy * fy)
    l_, m_, n_ = fxx / w, fxy / w, fyy / w
    det = e * g - f * f
    h = (e * n_ + g * l_ - 2 * f * m_) / (2 * det)
    disc = np.sqrt(np.maximum(h * h - (l_ * n_ - m_ * m_) / det, 0.0))
    k1, k2 = h + disc, h - disc
    va = np.stack([m_ - k1 * f, -(l_ - k1 * e)], 1)
    vb = np.stack([n_ - k1 * g, -(m_ - k1 * f)], 1)
    v = np.where(((va**2).sum(1) >= (vb**2).sum(1))[:, None], va, vb)
    t = np.stack([v[:, 0], v[:, 1], fx * v[:, 0] + fy * v[:, 1]], 1)
    return k1, k2, t / np.linalg.norm(t, axis=1, keepdims=True)

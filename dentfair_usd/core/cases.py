"""Ground-truth dent cases built in code, for tests and the quality benchmark.

Each case is an animated mesh with known truth: per frame the undented surface ``T_t``, the
dented input ``D_t = T_t + h_t * n_T`` (a displacement along the truth's analytic unit normal,
so T and D share topology), and a static painted envelope. The dent profile has compact
support, so ``D != T`` only inside the envelope's fully-1 core; the envelope then falls off
smoothly (smoothstep of rest-pose distance) to exactly 0 well inside the mesh's open borders.

Cases (``all_cases()``; names as in :data:`CASE_NAMES`):

* ``neck``: a radius-1 tube (64 around, 61 along, length 6) whose centreline bends into an arc
  of growing curvature (0 -> 0.35, i.e. 0 -> 120 degrees end to end), with a circumferential
  groove of Gaussian cross-section (sigma 0.25 = 2.5 edges) that deepens (0.10 -> 0.15) and
  migrates along the neck (s = 2.7 -> 3.3); mode ``dent``. 20 frames.
* ``ridge``: a flat 3 x 3 sheet (61 x 61), with a raised wrinkle (Gaussian across, sigma 0.15
  = 3 edges, height 0.045 -> 0.065, length 1.6 with ends tapered over 0.3) that translates 0.3
  across itself and turns 20 -> 35 degrees; mode ``wrinkle``. 16 frames.
* ``wavy``: the same wrinkle on a sheet that is a travelling, growing wave
  ``z = A_t sin(2 pi x / 3 + phi_t)`` (A 0.15 -> 0.3, phi 0 -> 0.8 rad), displaced along the
  wave's normal: the flat ``ridge`` is exactly recoverable by any fill that reproduces a plane,
  this one is not (the curvature under the wrinkle varies and changes sign). 16 frames.
* ``sphere``: a radius-1 UV sphere (48 latitudes x 96 longitudes, poles open) with a curved
  groove (sigma 2.5 edges = 0.16, depth 0.07 -> 0.10) along a 140-degree arc (ends tapered over
  25 degrees) of a small circle about a tilted axis (latitude 55, longitude 30 degrees), so the
  groove is a smile-shaped curve between latitudes ~3 and ~26 degrees, not aligned with the
  grid; the circle's angular radius grows 45 -> 52 degrees (the groove migrates); mode
  ``dent``. 16 frames.
* ``irregular``: a Delaunay triangulation of jittered points (60 x 60 on 3 x 3) lifted onto a
  saddle ``z = A_t (x^2 - y^2) / 2`` whose amplitude grows (0.1 -> 0.3), with a circular-arc
  groove about the origin (sigma 2.5 edges = 0.13, depth 0.04 -> 0.06, radius 0.5 -> 0.65,
  150-degree arc centred on 40 degrees); mode ``dent``. 16 frames.

The envelope is 1 within 1.5 edge lengths of any vertex the dent moves on any frame, then falls
off by smoothstep over 5 edge lengths (rest-pose Euclidean distance) to exactly 0.

The first four come as quads (``_quad``) and triangles (``_tri``, alternating diagonals);
every case also has a ``_noisy`` variant: isotropic Gaussian noise of sigma 0.2% of the
truth's first-frame bounding-box diagonal added to D on every vertex and frame, drawn from a
generator seeded by the case name (the same D for every method).
"""

from __future__ import annotations

import fnmatch
import zlib
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

from . import synthetic
from .normals import vertex_normals
from .temporal import rotate_between
from .topology import MeshTopology

__all__ = [
    "DentCase",
    "CASE_NAMES",
    "smoothstep",
    "bump_profile",
    "envelope_from_support",
    "bend_z",
    "dented_tube",
    "bending_neck",
    "ridge_sheet",
    "sphere_groove",
    "irregular_groove",
    "make_case",
    "all_cases",
]

NOISE_FRACTION = 0.002  # noise sigma as a fraction of the truth's bounding-box diagonal


@dataclass(frozen=True, eq=False)
class DentCase:
    """One animated ground-truth case.

    Attributes
    ----------
    name : str
    face_vertex_counts : (F,) int64
    face_vertex_indices : (K,) int64
        Topology as in ``UsdGeom.Mesh``, constant over frames, right-handed winding.
    truth : (n_frames, N, 3) float64
        Undented surface T_t.
    dented : (n_frames, N, 3) float64
        Dented input D_t (with noise for noisy cases).
    envelope : (N,) float64
        In [0, 1], static over frames; 1 on the dent's support (every frame) plus a margin.
    mode : {"dent", "wrinkle"}
    triangles, irregular, noisy : bool
        Mesh made of triangles; irregular (Delaunay) triangulation; noise added to D.
    clean_dented : (n_frames, N, 3) float64
        D before noise (equal to ``dented`` for noise-free cases).
    description : str
    """

    name: str
    face_vertex_counts: np.ndarray
    face_vertex_indices: np.ndarray
    truth: np.ndarray
    dented: np.ndarray
    envelope: np.ndarray
    mode: str
    triangles: bool
    irregular: bool
    noisy: bool
    clean_dented: np.ndarray = field(repr=False)
    description: str = ""

    @property
    def n_frames(self) -> int:
        return int(self.truth.shape[0])

    @property
    def n_vertices(self) -> int:
        return int(self.truth.shape[1])

    @cached_property
    def topology(self) -> MeshTopology:
        return MeshTopology(self.n_vertices, self.face_vertex_counts, self.face_vertex_indices)


# ---------------------------------------------------------------------------- building blocks
def smoothstep(x: np.ndarray) -> np.ndarray:
    """C1 ramp: 0 for x <= 0, ``3x^2 - 2x^3`` on [0, 1], 1 for x >= 1."""
    x = np.clip(np.asarray(x, dtype=np.float64), 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def bump_profile(x: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian cross-section with compact support.

    ``exp(-x^2 / 2 sigma^2)`` tapered by a smoothstep between 2.5 sigma and 3.5 sigma, so it is
    C1 and exactly 0 for ``|x| >= 3.5 sigma`` (the dent lies strictly inside a known band).
    """
    ax = np.abs(np.asarray(x, dtype=np.float64))
    return np.exp(-0.5 * (ax / sigma) ** 2) * (1.0 - smoothstep((ax - 2.5 * sigma) / sigma))


def _end_taper(a: np.ndarray, half_length: float, taper: float) -> np.ndarray:
    """1 along the middle of a feature of length ``2 half_length``, falling to 0 at its ends."""
    return 1.0 - smoothstep((np.abs(a) - (half_length - taper)) / taper)


def envelope_from_support(
    rest: np.ndarray, support: np.ndarray, margin: float, falloff: float
) -> np.ndarray:
    """A painted-looking envelope: 1 near the support, smoothstep falloff, 0 beyond.

    Parameters
    ----------
    rest : (N, 3) float
        Rest-pose points (where an artist paints).
    support : (N,) bool
        Vertices the dent displaces on any frame.
    margin, falloff : float
        Distance (points' units) of full weight around the support, then of the falloff.

    Returns
    -------
    (N,) float64
        Exactly 1 within ``margin`` of a support vertex, exactly 0 beyond ``margin + falloff``.
    """
    from scipy.spatial import cKDTree

    if not support.any():
        return np.zeros(len(rest))
    dist, _ = cKDTree(rest[support]).query(rest)
    return 1.0 - smoothstep((dist - margin) / falloff)


def bend_z(points: np.ndarray, kappa: float) -> np.ndarray:
    """Bend the z axis of ``points`` (N, 3) into an arc of curvature ``kappa`` in the xz plane.

    z becomes arc length along the arc; 0 leaves the points as they are (a copy).
    """
    if kappa == 0:
        return np.array(points, dtype=np.float64)
    x, y, z = np.asarray(points, dtype=np.float64).T
    rb = 1.0 / kappa
    return np.stack([rb - (rb - x) * np.cos(z * kappa), y, (rb - x) * np.sin(z * kappa)], 1)


def dented_tube(
    triangles: bool = False, kappa: float = 0.0, depth: float = 0.12, sigma: float = 0.12,
    z0: float = 1.0, ridge: bool = False,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, MeshTopology]:
    """One frame: an open tube R = 1, 64 around x 61 along, length 2, bent by ``kappa``, with a
    circumferential Gaussian dent (or ridge) of ``depth`` and ``sigma`` at height ``z0``.

    The envelope is 1 for ``|z - 1| < 0.45`` and falls by smoothstep to 0 at 0.75.

    Returns
    -------
    truth, dented : (N, 3) float64
    counts, indices : the faces
    envelope : (N,) float64
    topology : MeshTopology
    """
    p, counts, indices = synthetic.cylinder(64, 61, 1.0, 2.0, triangles=triangles)
    topo = MeshTopology(len(p), counts, indices)
    z = p[:, 2]
    envelope = smoothstep((0.75 - np.abs(z - 1.0)) / 0.3)
    truth = bend_z(p, kappa)
    bump = depth * np.exp(-0.5 * ((z - z0) / sigma) ** 2)
    dented = truth + (bump if ridge else -bump)[:, None] * vertex_normals(truth, topo)
    return truth, dented, counts, indices, envelope, topo


def _ramp(n_frames: int) -> np.ndarray:
    """(n_frames,) animation parameter 0 -> 1."""
    return np.linspace(0.0, 1.0, n_frames)


def _finish(
    name: str, counts: np.ndarray, indices: np.ndarray, truth: np.ndarray, height: np.ndarray,
    normals: np.ndarray, mode: str, *, triangles: bool, irregular: bool, noisy: bool,
    edge: float, description: str,
) -> DentCase:
    """Displace, build the envelope from the support, optionally add noise, triangulate."""
    clean = truth + height[..., None] * normals
    support = np.any(height != 0.0, axis=0)
    envelope = envelope_from_support(truth[0], support, margin=1.5 * edge, falloff=5.0 * edge)
    if triangles and not irregular:
        _, counts, indices = synthetic.triangulate(truth[0], counts, indices)
    full = name + ("_tri" if triangles and not irregular else "_quad" if not irregular else "")
    dented = clean
    if noisy:
        full += "_noisy"
        lo, hi = truth[0].min(axis=0), truth[0].max(axis=0)
        sigma = NOISE_FRACTION * float(np.linalg.norm(hi - lo))
        rng = np.random.default_rng(zlib.crc32(full.encode()))
        dented = clean + rng.normal(0.0, sigma, size=clean.shape)
    return DentCase(
        name=full, face_vertex_counts=np.asarray(counts, dtype=np.int64),
        face_vertex_indices=np.asarray(indices, dtype=np.int64), truth=truth, dented=dented,
        envelope=envelope, mode=mode, triangles=triangles or irregular, irregular=irregular,
        noisy=noisy, clean_dented=clean, description=description,
    )


# ---------------------------------------------------------------------------- the cases
def bending_neck(
    triangles: bool = False, noisy: bool = False, n_frames: int = 20,
    n_around: int = 64, n_along: int = 61,
) -> DentCase:
    """The paper's chin-on-neck case: a bending tube with a deepening, migrating ring groove."""
    length, radius = 6.0, 1.0
    u = _ramp(n_frames)
    kappa = 0.35 * u  # centreline curvature, per unit length
    depth = 0.10 + 0.05 * u
    centre = 2.7 + 0.6 * u  # arc length of the groove's centre
    sigma = 0.25
    th = np.linspace(0.0, 2 * np.pi, n_around, endpoint=False)
    s = np.linspace(0.0, length, n_along)
    tt, ss = (a.ravel() for a in np.meshgrid(th, s, indexing="ij"))  # vertex i*n_along + j
    k = kappa[:, None]
    ks = k * ss[None]
    # Centreline in the xz plane, arc length s, curvature k; limits for k -> 0 stay finite.
    safe_k = np.where(k > 0, k, 1.0)
    cx = np.where(k > 0, (1.0 - np.cos(ks)) / safe_k, 0.0)
    cz = np.where(k > 0, np.sin(ks) / safe_k, ss[None])
    n1 = np.stack([np.cos(ks), np.zeros_like(ks), -np.sin(ks)], axis=-1)  # in-plane normal
    b = np.array([0.0, 1.0, 0.0])
    normal = np.cos(tt)[None, :, None] * n1 + np.sin(tt)[None, :, None] * b
    centreline = np.stack([cx, np.zeros_like(cx), cz], axis=-1)
    truth = centreline + radius * normal
    height = -depth[:, None] * bump_profile(ss[None] - centre[:, None], sigma)
    faces = synthetic.grid_faces(n_around, n_along, wrap_u=True)
    return _finish(
        "neck", np.full(len(faces), 4), faces.ravel(), truth, height, normal, "dent",
        triangles=triangles, irregular=False, noisy=noisy, edge=length / (n_along - 1),
        description="bending tube R=1, ring groove deepening 0.10->0.15 and migrating",
    )


def ridge_sheet(
    triangles: bool = False, noisy: bool = False, n_frames: int = 16, n: int = 61,
    wavy: bool = False,
) -> DentCase:
    """A sheet with a raised wrinkle that grows, translates and turns.

    ``wavy=False``: the sheet is flat (z = 0). ``wavy=True``: it is a travelling, growing wave
    ``z = A_t sin(2 pi x / 3 + phi_t)`` (A 0.15 -> 0.3, phi 0 -> 0.8), so the curvature under
    the wrinkle varies along and across it and changes sign.
    """
    size = 3.0
    pts, counts, indices = synthetic.sheet(n, n, size=size)
    u = _ramp(n_frames)
    angle = np.radians(20.0 + 15.0 * u)
    offset = -0.15 + 0.3 * u  # across the ridge
    height_max = 0.045 + 0.02 * u
    sigma = 0.15
    x, y = pts[:, 0][None], pts[:, 1][None]
    c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
    along = c * x + s * y
    across = -s * x + c * y - offset[:, None]
    height = height_max[:, None] * bump_profile(across, sigma) * _end_taper(along, 0.8, 0.3)
    truth = np.broadcast_to(pts, (n_frames, *pts.shape)).copy()
    if wavy:
        amp, phase, k = (0.15 + 0.15 * u)[:, None], (0.8 * u)[:, None], 2 * np.pi / size
        truth[..., 2] = amp * np.sin(k * x + phase)
        grad = np.stack([-amp * k * np.cos(k * x + phase) * np.ones_like(y),
                         np.zeros_like(truth[..., 2]), np.ones_like(truth[..., 2])], axis=-1)
        normal = grad / np.linalg.norm(grad, axis=-1, keepdims=True)
    else:
        normal = np.broadcast_to([0.0, 0.0, 1.0], truth.shape)
    return _finish(
        "wavy" if wavy else "ridge", counts, indices, truth, height, normal, "wrinkle",
        triangles=triangles, irregular=False, noisy=noisy, edge=size / (n - 1),
        description=("travelling-wave" if wavy else "flat")
        + " sheet, raised wrinkle growing 0.045->0.065, translating and turning",
    )


def sphere_groove(
    triangles: bool = False, noisy: bool = False, n_frames: int = 16,
    n_lat: int = 48, n_lon: int = 96,
) -> DentCase:
    """A unit sphere with a curved groove along a small-circle arc about a tilted axis."""
    pts, counts, indices = synthetic.sphere(n_lat, n_lon)
    u = _ramp(n_frames)
    depth = 0.07 + 0.03 * u
    radius_angle = np.radians(45.0 + 7.0 * u)  # angular radius of the groove's circle
    edge = np.pi / (n_lat + 1)
    sigma = 2.5 * edge
    # Tilted axis (latitude 55 deg, longitude 30 deg); azimuth 0 is the circle's lowest point,
    # so the arc is a smile-shaped groove between latitudes ~3 and ~26 degrees.
    lat0, lon0 = np.radians(55.0), np.radians(30.0)
    axis = np.array([np.cos(lat0) * np.cos(lon0), np.cos(lat0) * np.sin(lon0), np.sin(lat0)])
    ref = np.array([0.0, 0.0, -1.0]) - axis * -axis[2]  # -z projected off the axis
    ref /= np.linalg.norm(ref)
    ref2 = np.cross(axis, ref)
    polar = np.arccos(np.clip(pts @ axis, -1.0, 1.0))  # angle from the axis, radians
    azimuth = np.arctan2(pts @ ref2, pts @ ref)  # around the axis, 0 along ref
    across = polar[None] - radius_angle[:, None]  # geodesic distance on a unit sphere
    arc_half = np.radians(70.0)
    taper = _end_taper(azimuth, arc_half, np.radians(25.0))
    height = -depth[:, None] * bump_profile(across, sigma) * taper[None]
    truth = np.broadcast_to(pts, (n_frames, *pts.shape)).copy()
    normal = truth / np.linalg.norm(truth, axis=-1, keepdims=True)
    return _finish(
        "sphere", counts, indices, truth, height, normal, "dent",
        triangles=triangles, irregular=False, noisy=noisy, edge=edge,
        description="unit sphere, 140-deg small-circle groove, deepening 0.07->0.10, migrating",
    )


def irregular_groove(noisy: bool = False, n_frames: int = 16, n_points: int = 3600) -> DentCase:
    """An irregular triangulation on a growing saddle with a migrating circular-arc groove."""
    size = 3.0
    flat, counts, indices = synthetic.irregular_sheet(n_points, size=size, seed=7)
    u = _ramp(n_frames)
    amp = (0.1 + 0.2 * u)[:, None]
    depth = 0.04 + 0.02 * u
    radius = 0.5 + 0.15 * u
    n_side = int(np.sqrt(n_points))
    edge = size / (n_side - 1)
    sigma = 2.5 * edge
    x, y = flat[:, 0][None], flat[:, 1][None]
    z = amp * 0.5 * (x**2 - y**2)
    truth = np.stack([np.broadcast_to(x, z.shape), np.broadcast_to(y, z.shape), z], axis=-1)
    grad = np.stack([-amp * x, amp * y, np.ones_like(z)], axis=-1)  # (-z_x, -z_y, 1)
    normal = grad / np.linalg.norm(grad, axis=-1, keepdims=True)
    cx, cy = 0.0, 0.0
    rho = np.hypot(x - cx, y - cy)
    phi = np.arctan2(y - cy, x - cx) - np.radians(40.0)
    phi = (phi + np.pi) % (2 * np.pi) - np.pi  # arc centred on 40 degrees
    taper = _end_taper(phi, np.radians(75.0), np.radians(25.0))
    height = -depth[:, None] * bump_profile(rho - radius[:, None], sigma) * taper
    return _finish(
        "irregular", counts, indices, truth, height, normal, "dent",
        triangles=True, irregular=True, noisy=noisy, edge=edge,
        description="Delaunay sheet on a growing saddle, 150-deg arc groove 0.04->0.06",
    )


# ---------------------------------------------------------------------------- registry
_BUILDERS = {
    "neck_quad": lambda noisy: bending_neck(False, noisy),
    "neck_tri": lambda noisy: bending_neck(True, noisy),
    "ridge_quad": lambda noisy: ridge_sheet(False, noisy),
    "ridge_tri": lambda noisy: ridge_sheet(True, noisy),
    "wavy_quad": lambda noisy: ridge_sheet(False, noisy, wavy=True),
    "wavy_tri": lambda noisy: ridge_sheet(True, noisy, wavy=True),
    "sphere_quad": lambda noisy: sphere_groove(False, noisy),
    "sphere_tri": lambda noisy: sphere_groove(True, noisy),
    "irregular": lambda noisy: irregular_groove(noisy),
}

CASE_NAMES: tuple[str, ...] = tuple(
    name for base in _BUILDERS for name in (base, base + "_noisy")
)


def make_case(name: str) -> DentCase:
    """Build one case by name (one of :data:`CASE_NAMES`)."""
    noisy = name.endswith("_noisy")
    base = name[: -len("_noisy")] if noisy else name
    if base not in _BUILDERS:
        raise ValueError(f"unknown case {name!r}; known: {', '.join(CASE_NAMES)}")
    return _BUILDERS[base](noisy)


def baked_noise(case: DentCase) -> DentCase:
    """The noisy ``case`` with its first frame's noise baked into the surface.

    A scan's noise is part of the asset: it deforms with the mesh instead of being drawn
    anew every frame, which the noisy cases do. Here frame 0's noise vector at each vertex is
    carried to every frame by the smallest rotation taking the truth's frame-0 vertex normal
    to that frame's, so it stays the same on the surface, and the input's changes over time
    are the dent's own (the temporal jitter ratio then measures the fix against those alone).

    Returns
    -------
    DentCase
        Named ``case.name + "_baked"``; ``case`` itself if it has no noise.
    """
    if not case.noisy:
        return case
    topo = case.topology
    noise = case.dented[0] - case.clean_dented[0]
    a = vertex_normals(case.truth[0], topo)
    dented = np.empty_like(case.dented)
    for t in range(case.n_frames):
        turned = rotate_between(noise, a, vertex_normals(case.truth[t], topo))
        dented[t] = case.clean_dented[t] + turned
    return replace(case, name=case.name + "_baked", dented=dented,
                   description=case.description + " (noise baked into the surface)")


def all_cases(patterns: list[str] | tuple[str, ...] | None = None) -> list[DentCase]:
    """Every case whose name matches one of the shell-style ``patterns`` (all if None)."""
    names = [
        n for n in CASE_NAMES
        if not patterns or any(fnmatch.fnmatchcase(n, p) for p in patterns)
    ]
    return [make_case(n) for n in names]

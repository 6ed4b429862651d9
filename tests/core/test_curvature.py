"""Principal curvatures on analytic surfaces, the sign convention, and degenerate input.

Tolerances are the discretisation error of the mesh used, measured once and given ~1.5-2x
margin; each is stated where it is used. The quadric's magnitude error is a bias of order
``(rho / R)^2`` (rho ~ 2 edge lengths, the fit radius: the quartic term of a circle leaks into
the fitted quadratic), its direction error is set by the tangent-plane error of the vertex
normal.
"""

from __future__ import annotations

import numpy as np
import pytest

from dentfair_usd.core import synthetic
from dentfair_usd.core.curvature import (
    METHODS,
    eig_sym2,
    face_adjacency,
    fast_curvature,
    principal_curvatures,
    ring_matrix,
    ring_samples,
    tangent_basis,
)
from dentfair_usd.core.normals import vertex_normals
from dentfair_usd.core.topology import MeshTopology


def _prep(mesh, left_handed=False):
    p, c, i = mesh
    topo = MeshTopology(len(p), c, i)
    return p, topo, vertex_normals(p, topo, left_handed=left_handed)


def _angle(a, b):
    """Sign-invariant angle between rows of a and b, degrees."""
    cos = np.abs(np.einsum("ij,ij->i", a, b))
    cos /= np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1)
    return np.degrees(np.arccos(np.clip(cos, 0.0, 1.0)))




def _jittered_torus(n_major=90, n_minor=48, major=1.0, minor=0.3, seed=0):
    """Quad-grid torus at jittered (u, v): no grid symmetry to hide direction errors."""
    rng = np.random.default_rng(seed)
    du, dv = 2 * np.pi / n_major, 2 * np.pi / n_minor
    u = np.repeat(np.arange(n_major) * du, n_minor) + rng.uniform(-0.3, 0.3, n_major * n_minor) * du
    v = np.tile(np.arange(n_minor) * dv, n_major) + rng.uniform(-0.3, 0.3, n_major * n_minor) * dv
    r = major + minor * np.cos(v)
    pts = np.stack([r * np.cos(u), r * np.sin(u), minor * np.sin(v)], axis=1)
    faces = synthetic.grid_faces(n_major, n_minor, wrap_u=True, wrap_v=True)
    return (pts, np.full(len(faces), 4), faces.ravel()), u, v


# ---------------------------------------------------------------------- sign convention
@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("triangles", [False, True])
def test_sphere_is_convex_negative(method, triangles):
    p, topo, n = _prep(synthetic.sphere(24, 48, triangles=triangles))
    k1, k2, _, _ = principal_curvatures(p, topo, n, method=method)
    # At the open pole rims the area-weighted normal tilts (faces on one side only), which
    # eq. 8 based methods read as curvature; the quadric's linear terms absorb the tilt.
    check = np.ones(len(p), bool) if method == "quadric" else ~topo.boundary_vertices
    assert k1[check].max() < 0.0 and k2[check].max() < 0.0
    assert np.all(k1 >= k2)


@pytest.mark.parametrize("method", METHODS)
def test_inside_of_cylinder_is_concave_positive(method):
    p, topo, n = _prep(synthetic.cylinder(32, 21, triangles=True), left_handed=True)
    inner = ~topo.boundary_vertices
    k1, k2, d1, _ = principal_curvatures(p, topo, n, method=method)
    assert np.all(k1[inner] > 0.5)  # 1/R = 1 around, concave seen from inside
    assert np.all(np.abs(d1[inner, 2]) < 0.05)  # ... and that direction is around the axis
    p_out, topo_out, n_out = _prep(synthetic.cylinder(32, 21, triangles=True))
    k1o, k2o, _, _ = principal_curvatures(p_out, topo_out, n_out, method=method)
    # Flipping the normals negates and swaps the principal curvatures.
    np.testing.assert_allclose(k1o, -k2, atol=1e-9)
    np.testing.assert_allclose(k2o, -k1, atol=1e-9)


def test_fast_curvature_sign_and_scale():
    p, topo, n = _prep(synthetic.sphere(48, 96))
    k = fast_curvature(p, topo, n)
    band = np.abs(p[:, 2]) < np.sin(np.radians(70))
    # Eq. 8 is exact for a circle through p_i and p_j tangent at p_i: on a sphere it is -1/R
    # up to the vertex normal's error, which grows toward the poles' skinny quads (measured
    # 0.3 % below 70 degrees latitude, 3 % on the rims).
    np.testing.assert_allclose(k[band], -1.0, atol=0.005)
    assert np.all(k < -0.95)
    p2, topo2, n2 = _prep(synthetic.cylinder(64, 41))
    inner = ~topo2.boundary_vertices
    # Quad grid: two neighbours around (k = -1), two along (k = 0): the mean is -1/2.
    np.testing.assert_allclose(fast_curvature(p2, topo2, n2)[inner], -0.5, atol=0.01)


# ---------------------------------------------------------------------- analytic magnitudes
def test_sphere_magnitude_and_orthonormal_frame():
    p, topo, n = _prep(synthetic.sphere(48, 96))
    k1, k2, d1, d2 = principal_curvatures(p, topo, n)
    lat = np.arcsin(np.clip(p[:, 2], -1, 1))
    band = np.abs(lat) < np.radians(70)  # away from the open pole rims (one-sided fits)
    # h ~ 0.065, rho ~ 0.13: measured bias 0.9 %; allow 2 %.
    np.testing.assert_allclose(k1[band], -1.0, atol=0.02)
    np.testing.assert_allclose(k2[band], -1.0, atol=0.02)
    np.testing.assert_allclose(np.linalg.norm(d1, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(d2, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("ij,ij->i", d1, n), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("ij,ij->i", d1, d2), 0.0, atol=1e-12)
    np.testing.assert_allclose(d2, np.cross(n, d1), atol=1e-12)


@pytest.mark.parametrize("triangles", [False, True])
def test_cylinder_values_and_directions(triangles):
    p, topo, n = _prep(synthetic.cylinder(64, 41, triangles=triangles))
    inner = ~topo.boundary_vertices
    k1, k2, d1, d2 = principal_curvatures(p, topo, n)
    # h = 0.098 around: measured k2 = -1.011 (quads), -1.010 (triangles); k1 ~ 1e-3.
    np.testing.assert_allclose(k2[inner], -1.0, atol=0.02)
    np.testing.assert_allclose(k1[inner], 0.0, atol=0.01)
    axis = np.tile([0.0, 0.0, 1.0], (int(inner.sum()), 1))
    # k1 (zero) along the axis, k2 (-1/R) around it; measured worst 0.12 deg on triangles.
    assert _angle(d1[inner], axis).max() < 0.5
    assert (90.0 - _angle(d2[inner], axis)).max() < 0.5
    # Also at the rims, where the fit is one-sided: direction still right, value within 5 %.
    rim = topo.boundary_vertices
    assert _angle(d1[rim], np.tile([0.0, 0.0, 1.0], (int(rim.sum()), 1))).max() < 2.0
    np.testing.assert_allclose(k2[rim], -1.0, atol=0.05)


def test_taubin_quad_bias_is_the_documented_one():
    # Eq. 6 assumes a continuum of umbrella directions; with four it maps (0, -1) to
    # (0.5, -1.5). Kept as a regression check of the baseline, not as a target.
    p, topo, n = _prep(synthetic.cylinder(64, 41))
    inner = ~topo.boundary_vertices
    k1, k2, _, _ = principal_curvatures(p, topo, n, method="taubin")
    np.testing.assert_allclose(k1[inner], 0.5, atol=0.01)
    np.testing.assert_allclose(k2[inner], -1.5, atol=0.01)


@pytest.mark.parametrize("method, tol_deg, tol_k, tol_k1", [
    # 90 x 48 jittered grid (h ~ 0.07 along the ring, 0.04 around the tube). Measured medians
    # (direction deg, relative error of k2, absolute error of k1): quadric 1.27 / 1.8 % / 0.015
    # (its direction error is mostly the tilt of the area-weighted normal), lsq 2.7 / 5.7 % /
    # 0.07, rusinkiewicz 2.2 / 6.6 % / 0.056, taubin 9.5 / 34 % / 1.1.
    ("quadric", 2.0, 0.03, 0.03),
    ("lsq", 4.0, 0.08, 0.1),
    ("rusinkiewicz", 3.5, 0.1, 0.1),
    ("taubin", 14.0, 0.5, 2.0),
])
def test_torus_direction_and_magnitude(method, tol_deg, tol_k, tol_k1):
    mesh, u, v = _jittered_torus()
    p, topo, n = _prep(mesh)
    k1, k2, d1, d2 = principal_curvatures(p, topo, n, method=method)
    t_minor = np.stack([-np.sin(v) * np.cos(u), -np.sin(v) * np.sin(u), np.cos(v)], axis=1)
    # |k| around the tube (1/r = 3.33) always exceeds |k| along the ring (<= 1/(R - r) = 1.43),
    # so the most convex direction k2/d2 is around the tube.
    assert np.median(_angle(d2, t_minor)) < tol_deg
    assert np.median(np.abs(k2 * 0.3 + 1.0)) < tol_k
    k_major = -np.cos(v) / (1.0 + 0.3 * np.cos(v))
    assert np.median(np.abs(k1 - k_major)) < tol_k1  # absolute: k_major crosses 0


@pytest.mark.parametrize("triangles", [False, True])
def test_saddle_on_sheet(triangles):
    # z = (x^2 - y^2) / 2: at the origin k1 = +1 along x (bends toward the +z normal:
    # concave), k2 = -1 along y; elsewhere compared with the exact shape operator.
    p, c, i = synthetic.sheet(41, 41, size=1.0, triangles=triangles)
    p = p.copy()
    p[:, 2] = 0.5 * (p[:, 0] ** 2 - p[:, 1] ** 2)
    p, topo, n = _prep((p, c, i))
    k1, k2, d1, _ = principal_curvatures(p, topo, n)
    x, y = p[:, 0], p[:, 1]
    ones, zeros = np.ones_like(x), np.zeros_like(x)
    tk1, tk2, td1 = synthetic.height_field_curvature(x, -y, ones, zeros, -ones)
    centre = int(np.argmin(x**2 + y**2))
    assert k1[centre] == pytest.approx(1.0, abs=0.01)
    assert k2[centre] == pytest.approx(-1.0, abs=0.01)
    assert _angle(d1[[centre]], np.array([[1.0, 0.0, 0.0]]))[0] < 0.5
    inner = np.abs(p[:, :2]).max(axis=1) < 0.4  # h = 0.025; measured errors < 0.3 % / 0.2 deg
    np.testing.assert_allclose(k1[inner], tk1[inner], rtol=0.01, atol=0.005)
    np.testing.assert_allclose(k2[inner], tk2[inner], rtol=0.01, atol=0.005)
    assert _angle(d1[inner], td1[inner]).max() < 1.0


def test_scale_and_rotation_covariance():
    mesh, _, _ = _jittered_torus(40, 24)
    p, topo, n = _prep(mesh)
    k1, k2, d1, _ = principal_curvatures(p, topo, n)
    rot, _ = np.linalg.qr(np.random.default_rng(3).normal(size=(3, 3)))
    q = 2.5 * p @ rot.T + [1.0, -2.0, 3.0]
    k1r, k2r, d1r, _ = principal_curvatures(q, topo, vertex_normals(q, topo))
    np.testing.assert_allclose(k1r, k1 / 2.5, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(k2r, k2 / 2.5, rtol=1e-6, atol=1e-9)
    assert _angle(d1r, d1 @ rot.T).max() < 1e-4


# ---------------------------------------------------------------------- subsets, options
@pytest.mark.parametrize("kw", [
    {"method": "quadric"}, {"method": "lsq"}, {"method": "taubin"}, {"method": "rusinkiewicz"},
    {"method": "quadric", "rings": 3}, {"method": "quadric", "smooth_rings": 2},
])
def test_subset_matches_full_mesh(kw):
    p, topo, n = _prep(synthetic.torus(30, 16, triangles=True))
    sub = np.array([7, 3, 200, 3, 479])  # unsorted, repeated
    full = principal_curvatures(p, topo, n, **kw)
    part = principal_curvatures(p, topo, n, vertices=sub, **kw)
    for f, s in zip(full, part, strict=True):
        np.testing.assert_allclose(s, f[sub], atol=1e-10)


def test_smoothing_reduces_noise_error():
    mesh, u, v = _jittered_torus()
    p = mesh[0] + np.random.default_rng(1).normal(0.0, 0.004, mesh[0].shape)
    p, topo, n = _prep((p,) + mesh[1:])
    t_minor = np.stack([-np.sin(v) * np.cos(u), -np.sin(v) * np.sin(u), np.cos(v)], axis=1)
    errs = [
        np.median(_angle(principal_curvatures(p, topo, n, **kw)[3], t_minor))
        for kw in ({"rings": 1}, {"rings": 2}, {"rings": 2, "smooth_rings": 1}, {"rings": 3})
    ]
    assert errs[1] < errs[0] and errs[2] < errs[1] and errs[3] < errs[1]


def test_smoothing_keeps_own_values_unless_asked():
    mesh, _, _ = _jittered_torus(40, 24)
    p, topo, n = _prep(mesh)
    k1, k2, d1, _ = principal_curvatures(p, topo, n)
    s1, s2, e1, _ = principal_curvatures(p, topo, n, smooth_rings=2)
    np.testing.assert_array_equal(s1, k1)
    np.testing.assert_array_equal(s2, k2)
    assert np.median(_angle(e1, d1)) < 2.0  # clean torus: smoothing barely turns directions
    v1, v2, f1, _ = principal_curvatures(p, topo, n, smooth_rings=2, smooth_values=True)
    assert np.all(v1 >= v2) and not np.allclose(v1, k1)
    # Neighbours' tensors projected on a tangent plane that has turned by up to ~30 degrees
    # (2 rings of this coarse tube) shrink by cos^2: measured 15 %. Same sign, smaller.
    assert 0.75 * abs(np.median(k2)) < abs(np.median(v2)) < 0.95 * abs(np.median(k2))
    np.testing.assert_allclose(f1, e1, atol=1e-12)  # same averaged tensor, same directions


def test_bad_arguments_raise():
    p, topo, n = _prep(synthetic.sheet(5, 5))
    with pytest.raises(ValueError, match="method"):
        principal_curvatures(p, topo, n, method="patch")
    with pytest.raises(ValueError, match="rings"):
        principal_curvatures(p, topo, n, rings=0)
    with pytest.raises(ValueError, match="rings"):
        principal_curvatures(p, topo, n, smooth_rings=-1)


# ---------------------------------------------------------------------- degenerate input
def _degenerate_sheet():
    """Quad sheet with collapsed quads, coincident points, a sliver and an isolated point."""
    p, c, i = synthetic.sheet(9, 9, size=1.0)
    p = p.copy()
    p[:, 2] = 0.3 * p[:, 0] ** 2
    q = i.reshape(-1, 4).copy()
    q[5, 2] = q[5, 1]  # repeated vertex: a quad collapsed to a triangle
    q[20] = [q[20, 0], q[20, 0], q[20, 0], q[20, 0]]  # fully collapsed
    p[q[30, 2]] = p[q[30, 1]]  # two points at the same place: a zero-length edge
    p[q[40, 3]] = 0.5 * (p[q[40, 0]] + p[q[40, 2]]) + 1e-13  # near-zero-area corner
    faces = np.concatenate([q.ravel(), [80, 79, 78]])  # plus a triangle repeating others
    p = np.concatenate([p, [[5.0, 5.0, 5.0]]])  # isolated vertex (index 81)
    counts = np.concatenate([np.full(len(q), 4), [3]])
    return p, counts, faces


@pytest.mark.parametrize("kw", [
    {"method": "quadric"}, {"method": "lsq"}, {"method": "taubin"}, {"method": "rusinkiewicz"},
    {"method": "quadric", "rings": 1}, {"method": "quadric", "smooth_rings": 1},
])
def test_degenerate_faces_give_finite_unit_output(kw):
    p, topo, n = _prep(_degenerate_sheet())
    assert np.all(n[81] == 0)  # isolated: zero normal, which the estimators must survive
    k1, k2, d1, d2 = principal_curvatures(p, topo, n, **kw)
    for a in (k1, k2, d1, d2):
        assert np.all(np.isfinite(a))
    assert np.all(k1 >= k2)
    np.testing.assert_allclose(np.linalg.norm(d1, axis=1), 1.0, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(d2, axis=1), 1.0, atol=1e-9)
    # The isolated vertex has no neighbourhood: flat, not a spike.
    assert abs(k1[81]) < 1e-6 and abs(k2[81]) < 1e-6


def test_degenerate_faces_do_not_disturb_far_vertices():
    p, topo, n = _prep(_degenerate_sheet())
    k1, _, d1, _ = principal_curvatures(p, topo, n)
    # z = 0.3 x^2: k1 = 0.6 along x at x = 0; vertex (4, 8) on the far edge, away from damage.
    v = 4 * 9 + 8
    assert k1[v] == pytest.approx(0.6, rel=0.02)
    assert _angle(d1[[v]], np.array([[1.0, 0.0, 0.0]]))[0] < 1.0
    assert np.all(fast_curvature(p, topo, n) < 1e9)


@pytest.mark.parametrize("triangles", [False, True])
def test_slight_crease_is_stable_and_local(triangles):
    # z = 0.1 |x|: a 11 degree valley along the y axis between two planar slopes.
    p, c, i = synthetic.sheet(31, 31, size=2.0, triangles=triangles)
    p = p.copy()
    p[:, 2] = 0.1 * np.abs(p[:, 0])
    p, topo, n = _prep((p, c, i))
    h = 2.0 / 30
    col = np.rint(p[:, 0] / h).astype(int)  # signed column from the crease
    inner = np.abs(p[:, 1]) < 1.0 - 3.5 * h
    for method in METHODS:
        k1, k2, d1, _ = principal_curvatures(p, topo, n, method=method)
        crease = inner & (col == 0)
        # Concave, of the order of the 0.2 rad turn spread over the fit (measured k1 h = 0.086
        # quadric, 0.19 lsq, 0.22..0.30 taubin) and across the crease (1.9 deg on the
        # alternating-diagonal triangles, whose crease normals tilt).
        assert np.all(k1[crease] * h > 0.05)
        assert _angle(d1[crease], np.tile([1.0, 0.0, 0.0], (int(crease.sum()), 1))).max() < 3.0
        # Slope vertices whose neighbourhood lies in one plane (the crease line belongs to both
        # planes) see no curvature: the quadric's 2-ring reaches 2 columns, the others 1.
        reach = 2 if method in ("quadric", "rusinkiewicz") else 1
        far = inner & (np.abs(col) >= reach)
        assert np.abs(k1[far]).max() < 1e-8 and np.abs(k2[far]).max() < 1e-8


# ---------------------------------------------------------------------- helpers
def test_eig_sym2_matches_numpy():
    rng = np.random.default_rng(0)
    a, b, c = rng.normal(size=(3, 50))
    lam1, lam2, v1 = eig_sym2(a, b, c)
    for m in range(50):
        w, vec = np.linalg.eigh([[a[m], b[m]], [b[m], c[m]]])
        assert lam1[m] == pytest.approx(w[1]) and lam2[m] == pytest.approx(w[0])
        assert abs(abs(v1[m] @ vec[:, 1]) - 1.0) < 1e-9


def test_tangent_basis_is_right_handed_even_for_zero_normals():
    n = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.6, 0.8, 0.0], [0.0, 0.0, 0.0]])
    b1, b2 = tangent_basis(n)
    np.testing.assert_allclose(np.linalg.norm(b1, axis=1), 1.0)
    np.testing.assert_allclose(np.linalg.norm(b2, axis=1), 1.0)
    np.testing.assert_allclose(np.cross(b1, b2)[:3], n[:3], atol=1e-12)
    np.testing.assert_allclose(np.einsum("ij,ij->i", b1, b2), 0.0, atol=1e-12)


def test_face_adjacency_adds_quad_diagonals():
    p, c, i = synthetic.sheet(4, 4)
    topo = MeshTopology(len(p), c, i)
    adj = face_adjacency(topo)
    assert face_adjacency(topo) is adj  # cached per topology
    assert sorted(adj[5].indices.tolist()) == [0, 1, 2, 4, 5, 6, 8, 9, 10]
    owner, j = ring_samples(topo, np.array([0, 5]), 2)
    assert sorted(j[owner == 0].tolist()) == [0, 1, 2, 4, 5, 6, 8, 9, 10]
    assert np.sum(owner == 1) == 16


def test_ring_matrix_is_the_face_adjacency_power_and_cached():
    p, c, i = synthetic.sheet(6, 6, triangles=True)
    topo = MeshTopology(len(p), c, i)
    two = ring_matrix(topo, 2)
    assert ring_matrix(topo, 2) is two
    adj = face_adjacency(topo)
    expect = (adj @ adj).tocsr()
    assert np.array_equal((two != 0).toarray(), (expect != 0).toarray())
    assert np.all(two.data == 1.0)
    assert np.array_equal(ring_matrix(topo, 1).toarray(), adj.toarray())


@pytest.mark.parametrize("triangles", [False, True])
def test_quadric_residual_is_zero_on_a_sphere_and_the_noise_sigma_on_a_noisy_one(triangles):
    """The same on quads and on alternating diagonals: a fit to positions does not see the
    mesh's pattern."""
    from dentfair_usd.core.curvature import quadric_residual

    p, c, i = synthetic.sphere(40, 80, 1.0, triangles=triangles)
    topo = MeshTopology(len(p), c, i)
    lat = np.arcsin(np.clip(p[:, 2], -1, 1))
    rows = np.flatnonzero(np.abs(lat) < 1.0)  # away from the poles' fans
    clean = quadric_residual(p, topo, vertex_normals(p, topo), rows)
    assert np.median(clean) < 1e-4
    sigma = 1e-3
    noisy = p + np.random.default_rng(0).normal(0.0, sigma, p.shape)
    res = quadric_residual(noisy, topo, vertex_normals(noisy, topo), rows)
    # Only the normal component counts, and the fit takes some of it: 0.6-1.2 sigma.
    assert 0.6 * sigma < np.median(res) < 1.2 * sigma

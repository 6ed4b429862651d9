"""The FEM operators of :mod:`dentfair_usd.core.fem`."""

import numpy as np
import pytest

from dentfair_usd.core import synthetic
from dentfair_usd.core.fem import (
    FaceGradients,
    anisotropic_stiffness,
    diffusion_tensors,
    fem_triangles,
    nondegenerate,
)
from dentfair_usd.core.normals import vertex_normals
from dentfair_usd.core.topology import MeshTopology

from .conftest import flat_sheet


def _uneven_sheet_tensors(seed, direction):
    """A non-planar, uneven triangulated sheet, its FEM triangles, and anisotropic (along
    ``direction``) and isotropic diffusion tensors on it."""
    p, topo = flat_sheet(triangles=True)
    p = p + 0.01 * np.random.default_rng(seed).normal(size=p.shape)
    n = vertex_normals(p, topo)
    tris, w = fem_triangles(topo)
    aniso = diffusion_tensors(np.tile(direction, (len(p), 1)), np.ones(len(p)), n, 0.1)
    iso = diffusion_tensors(np.zeros_like(p), np.zeros(len(p)), n, 1.0)
    return p, tris, w, aniso, iso


def test_face_gradients_match_one_assembly_per_tensor_field():
    p, tris, w, aniso, iso = _uneven_sheet_tensors(3, [1.0, 0.0, 0.0])
    grads = FaceGradients(p, tris, w)
    ka, ki, mass = grads.stiffness(aniso), grads.stiffness(iso), grads.mass
    for k, tensors in ((ka, aniso), (ki, iso)):
        alone, m_alone = anisotropic_stiffness(p, tris, w, tensors)
        assert abs(k - alone).max() < 1e-12 * abs(alone).max()
        np.testing.assert_array_equal(mass, m_alone)
    assert abs(ka - ki).max() > 0.1 * abs(ki).max()  # the fields really differ


def test_nondegenerate_drops_slivers_and_caps_only():
    a = np.array([[0.0, 0.0, 0.0]] * 5)
    b = np.array([[1.0, 0, 0], [1e-9, 0, 0], [1.0, 0, 0], [0.0, 0, 0], [1e-3, 0, 0]])
    c = np.array([[0.0, 1, 0], [0.0, 1, 0], [2.0, 1e-8, 0], [0.0, 1, 0], [0.0, 1, 0]])
    area2 = np.linalg.norm(np.cross(b - a, c - a), axis=1)
    # A right triangle; a needle (two corners 1e-9 apart); a cap (corners nearly in a
    # line); an exact collapse; a thin but sound triangle (an angle of 0.06 degrees).
    assert nondegenerate(area2, a, b, c).tolist() == [True, False, False, False, True]


def test_face_gradients_assemble_later_the_same_matrices():
    """``fill="auto"`` assembles the isotropic matrix only when it needs it: bit for bit the
    matrix of an assembly in the other order."""
    p, tris, w, aniso, iso = _uneven_sheet_tensors(4, [0.0, 1.0, 0.0])
    first = FaceGradients(p, tris, w)
    ka, ki, mass = first.stiffness(aniso), first.stiffness(iso), first.mass
    grads = FaceGradients(p, tris, w)
    later_i, later_a = grads.stiffness(iso), grads.stiffness(aniso)
    for joint, later in ((ka, later_a), (ki, later_i)):
        np.testing.assert_array_equal(joint.toarray(), later.toarray())
    np.testing.assert_array_equal(grads.mass, mass)
    assert abs(later_i @ np.ones(len(p))).max() < 1e-12  # constants are in its null space


def test_fem_triangles_split_quads_both_ways():
    p, topo = flat_sheet()
    tris, w = fem_triangles(topo)
    assert len(tris) == 4 * topo.n_faces and np.allclose(w, 0.5)
    # Weighted triangle area equals the polygon area.
    a = 0.5 * np.linalg.norm(np.cross(p[tris[:, 1]] - p[tris[:, 0]], p[tris[:, 2]] - p[tris[:, 0]]),
                             axis=1)
    assert np.isclose((w * a).sum(), 4.0)


@pytest.mark.parametrize("triangles", [False, True])
def test_stiffness_annihilates_linear_functions_and_is_symmetric(triangles):
    p, topo = flat_sheet(triangles)
    n = vertex_normals(p, topo)
    rng = np.random.default_rng(0)
    t = rng.normal(size=p.shape)
    t -= np.einsum("ij,ij->i", t, n)[:, None] * n
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    tris, w = fem_triangles(topo)
    k, mass = anisotropic_stiffness(p, tris, w, diffusion_tensors(t, np.ones(len(p)), n, 0.01))
    assert abs(k - k.T).max() < 1e-12
    np.testing.assert_allclose(k @ np.ones(len(p)), 0.0, atol=1e-12)  # constants: any field
    assert np.isclose(mass.sum(), 4.0)
    # With a constant tensor, linear functions are harmonic at interior vertices.
    x_dir = np.tile([1.0, 0.0, 0.0], (len(p), 1))
    k, _ = anisotropic_stiffness(p, tris, w, diffusion_tensors(x_dir, np.ones(len(p)), n, 0.01))
    lin = p @ np.array([0.3, -1.2, 0.0]) + 0.7
    interior = ~topo.boundary_vertices
    np.testing.assert_allclose((k @ lin)[interior], 0.0, atol=1e-12)


def test_diffusion_tensor_is_anisotropic_and_tangent():
    n = np.array([[0.0, 0.0, 1.0]])
    t = np.array([[1.0, 0.0, 0.0]])
    d = diffusion_tensors(t, np.ones(1), n, 0.01)[0]
    assert np.isclose(np.trace(d), 1.0)
    assert np.allclose(d @ n[0], 0.0)
    assert d[0, 0] / d[1, 1] > 50  # across the dent >> along it
    iso = diffusion_tensors(t, np.zeros(1), n, 0.01)[0]  # no coherence: isotropic
    assert np.isclose(iso[0, 0], iso[1, 1])


@pytest.mark.parametrize("triangles", [False, True])
def test_stencil_consistency_explains_the_vertex_pattern(triangles):
    """On a UV sphere the operator's normal curvature is rho_v times the mean curvature: a
    pattern of 0.74-1.50 on alternating diagonals, within 1 % of 1 with quads split both
    ways; a flat regular grid gives exactly 1."""
    from dentfair_usd.core.fem import stencil_consistency

    p, c, i = synthetic.sphere(24, 48, 1.0, triangles=triangles)
    topo = MeshTopology(len(p), c, i)
    n = vertex_normals(p, topo)
    tris, w = fem_triangles(topo)
    k, mass = anisotropic_stiffness(p, tris, w, diffusion_tensors(np.zeros_like(p),
                                                                   np.zeros(len(p)), n, 1.0))
    rho = stencil_consistency(k, mass, p, n)
    eta = np.einsum("ij,ij->i", -(k @ p) / mass[:, None], n)
    inner = np.abs(np.arcsin(np.clip(p[:, 2], -1, 1))) < 1.2  # away from the open poles
    np.testing.assert_allclose(eta[inner] / rho[inner], -1.0, rtol=0.005)
    spread = rho[inner].max() - rho[inner].min()
    assert spread > 0.5 if triangles else spread < 0.01
    q, c, i = synthetic.sheet(9, 9, 2.0)
    flat = MeshTopology(len(q), c, i)
    nq = vertex_normals(q, flat)
    tris, w = fem_triangles(flat)
    kq, mq = anisotropic_stiffness(q, tris, w, diffusion_tensors(np.zeros_like(q),
                                                                 np.zeros(len(q)), nq, 1.0))
    inside = np.abs(q[:, :2]).max(axis=1) < 0.9
    np.testing.assert_allclose(stencil_consistency(kq, mq, q, nq)[inside], 1.0, atol=1e-12)


@pytest.mark.parametrize("triangles", [False, True])
def test_cotan_mean_curvature_on_a_cylinder(triangles):
    """-1/(2R) with outward normals (convex: negative), like the quadric fit's mean curvature,
    and the isotropic FEM stiffness's own (``-(K x / M) . n``, tensors P/2) to 1 % (their
    vertex-normal projection costs it 0.4 % here, 48 edges around)."""
    from dentfair_usd.core.curvature import principal_curvatures
    from dentfair_usd.core.fem import FaceGradients, cotan_mean_curvature

    p, c, i = synthetic.cylinder(48, 31, 1.0, 2.0, triangles=triangles)
    topo = MeshTopology(len(p), c, i)
    n = vertex_normals(p, topo)
    tris, w = fem_triangles(topo)
    h = cotan_mean_curvature(p, tris, w, n)
    inner = np.abs(p[:, 2] - 1.0) < 0.8  # away from the open ends' incomplete rows
    expect = -0.5 if not triangles else np.median(h[inner])  # (a vertex pattern on triangles)
    np.testing.assert_allclose(h[inner], expect, rtol=0.01 if triangles else 1e-9)
    assert abs(np.median(h[inner]) + 0.5) < 0.04
    k1, k2, _, _ = principal_curvatures(p, topo, n)  # the same sign and scale (the 2-ring
    np.testing.assert_allclose(h[inner], 0.5 * (k1 + k2)[inner], rtol=0.05)  # fit: 2 % high)
    grads = FaceGradients(p, tris, w)
    k = grads.stiffness(diffusion_tensors(np.zeros_like(p), np.zeros(len(p)), n, 1.0))
    fem = -np.einsum("ij,ij->i", (k @ p) / grads.mass[:, None], n)
    np.testing.assert_allclose(h[inner], fem[inner], rtol=0.01)

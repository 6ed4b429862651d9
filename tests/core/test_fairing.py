import numpy as np
import pytest
import scipy.sparse as sp

from dentfair_usd.core import synthetic
from dentfair_usd.core.fairing import (
    FaceGradients,
    Region,
    _dilate,
    anisotropic_operator,
    anisotropic_stiffness,
    anisotropic_weights,
    band_half_width,
    blend,
    curvature_excess,
    dent_zone,
    diffusion_tensors,
    evenly_curved,
    explicit_fairing,
    fem_triangles,
    half_max_radius,
    nondegenerate,
    solve_fairing,
    zone_half_width,
    zone_hold,
)
from dentfair_usd.core.linalg import factor_spd
from dentfair_usd.core.normals import vertex_normals
from dentfair_usd.core.pipeline import remove_dents
from dentfair_usd.core.topology import MeshTopology, graph_rings

from .conftest import dented_cylinder, strip_graph


def _sheet(triangles=False):
    p, c, i = synthetic.sheet(21, 21, 2.0, triangles=triangles)
    return p, MeshTopology(len(p), c, i)


def _uneven_sheet_tensors(seed, direction):
    """A non-planar, uneven triangulated sheet, its FEM triangles, and anisotropic (along
    ``direction``) and isotropic diffusion tensors on it."""
    p, topo = _sheet(triangles=True)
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


def test_a_nearly_collapsed_edge_is_fixed_like_a_collapsed_one():
    """Two vertices of the neck 1e-11 apart: the sliver's stiffness (~1e10, squared in the
    order-2 system) moved vertices a ring away by 0.58 against an exact collapse's fix."""
    from dentfair_usd.core import cases

    case = cases.make_case("neck_quad")
    p = case.dented[5]
    a, b = 1968, 2029  # neighbours along the neck, in the painted band
    out = []
    for gap in (0.0, 1e-11):
        q = p.copy()
        q[b] = q[a] + gap * (p[b] - p[a]) / np.linalg.norm(p[b] - p[a])
        out.append(remove_dents(q, case.face_vertex_counts, case.face_vertex_indices,
                                case.envelope))
    assert case.envelope[[a, b]].min() > 0.5
    assert np.abs(out[1] - out[0]).max() < 0.01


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
    p, topo = _sheet()
    tris, w = fem_triangles(topo)
    assert len(tris) == 4 * topo.n_faces and np.allclose(w, 0.5)
    # Weighted triangle area equals the polygon area.
    a = 0.5 * np.linalg.norm(np.cross(p[tris[:, 1]] - p[tris[:, 0]], p[tris[:, 2]] - p[tris[:, 0]]),
                             axis=1)
    assert np.isclose((w * a).sum(), 4.0)


@pytest.mark.parametrize("triangles", [False, True])
def test_stiffness_annihilates_linear_functions_and_is_symmetric(triangles):
    p, topo = _sheet(triangles)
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


def test_umbrella_weights_favour_edges_across_the_dent():
    p, topo = _sheet()
    n = vertex_normals(p, topo)
    t = np.tile([1.0, 0.0, 0.0], (len(p), 1))
    rows, cols = topo.umbrella_rows, topo.umbrella_indices
    f = anisotropic_weights(p, n, t, np.ones(len(p)), rows, cols, 0.01)
    along_x = np.abs(p[cols, 0] - p[rows, 0]) > 1e-9
    assert f.min() > 0
    assert f[along_x].min() > 50 * f[~along_x].max()
    op = anisotropic_operator(f, rows, cols, len(p), len(p))
    np.testing.assert_allclose(op @ np.ones(len(p)), 0.0, atol=1e-12)  # rows sum to zero


def _trench(order):
    """A sheet with a straight trench along y: the fill must restore the plane."""
    p, topo = _sheet()
    d = p.copy()
    d[:, 2] -= 0.1 * np.exp(-0.5 * (p[:, 0] / 0.15) ** 2)
    n = vertex_normals(d, topo)
    t = np.tile([1.0, 0.0, 0.0], (len(p), 1))
    tris, w = fem_triangles(topo)
    k, mass = anisotropic_stiffness(d, tris, w, diffusion_tensors(t, np.ones(len(p)), n, 0.01))
    free = (np.abs(p[:, 0]) < 0.7) & (np.abs(p[:, 1]) < 0.9)
    return solve_fairing(k, mass, d, free, order), d, free


def test_factor_spd_solves_a_biharmonic_system_like_a_dense_solve():
    p, topo = _sheet(triangles=True)
    tris, w = fem_triangles(topo)
    k, mass = anisotropic_stiffness(p, tris, w, diffusion_tensors(
        np.zeros_like(p), np.zeros(len(p)), vertex_normals(p, topo), 1.0))
    free = (np.abs(p[:, 0]) < 0.7) & (np.abs(p[:, 1]) < 0.7)
    a = (k[free] @ sp.diags(1.0 / mass) @ k)[:, free]
    b = np.random.default_rng(0).normal(size=(int(free.sum()), 3))
    x = factor_spd(a).solve(b)
    np.testing.assert_allclose(x, np.linalg.solve(np.asarray(a.todense()), b), rtol=1e-8,
                               atol=1e-10 * np.abs(x).max())


@pytest.mark.parametrize("order", [1, 2, 3])
def test_solve_fairing_restores_a_plane_and_keeps_fixed_vertices(order):
    x, d, free = _trench(order)
    # Away from the trench's ends (which run into fixed, dented vertices) the plane is back.
    middle = free & (np.abs(d[:, 1]) < 0.5)
    assert np.abs(x[middle, 2]).max() < 1e-3 * 0.1
    assert np.array_equal(x[~free], d[~free])


def test_solve_fairing_rejects_an_unknown_order():
    p, topo = _sheet()
    tris, w = fem_triangles(topo)
    k, mass = anisotropic_stiffness(p, tris, w, diffusion_tensors(
        np.zeros_like(p), np.zeros(len(p)), vertex_normals(p, topo), 1.0))
    with pytest.raises(ValueError, match="order"):
        solve_fairing(k, mass, p, np.abs(p[:, 0]) < 0.5, 4)


@pytest.mark.parametrize("triangles", [False, True])
def test_order_three_follows_a_wave_where_order_two_bends(triangles):
    """A shallow trench across a wave whose curvature changes sign over the fill: order 2
    bends to a cubic across it, order 3 also matches the change of curvature on both sides
    (error 4.4x smaller here). Shallow, because both operators are built on the dented surface:
    for a trench 0.05 deep its metric, not the order, limits the fill (0.016 and 0.019)."""
    p, c, i = synthetic.sheet(41, 41, 2.0, triangles=triangles)
    topo = MeshTopology(len(p), c, i)
    truth = p.copy()
    truth[:, 2] = 0.1 * np.sin(2.5 * p[:, 0] + 0.4)
    n0 = vertex_normals(truth, topo)
    d = truth - (0.002 * np.exp(-0.5 * (p[:, 0] / 0.12) ** 2))[:, None] * n0
    tris, w = fem_triangles(topo)
    k, mass = anisotropic_stiffness(d, tris, w, diffusion_tensors(
        np.zeros_like(p), np.zeros(len(p)), vertex_normals(d, topo), 1.0))
    free = (np.abs(p[:, 0]) < 0.45) & (np.abs(p[:, 1]) < 0.8)
    middle = free & (np.abs(p[:, 1]) < 0.4)  # away from the trench's dented ends
    err = {o: np.abs(np.einsum("ij,ij->i", solve_fairing(k, mass, d, free, o)[middle]
                               - truth[middle], n0[middle])).max() for o in (2, 3)}
    assert err[3] < 0.5 * err[2]


def test_order_two_fills_a_curved_surface_better_than_the_chord():
    p, c, i = synthetic.cylinder(64, 41, 1.0, 2.0)
    topo = MeshTopology(len(p), c, i)
    n0 = vertex_normals(p, topo)
    # A dent running along the axis: the fill must follow the circle, not its chord.
    ang = np.arctan2(p[:, 1], p[:, 0])
    d = p - (0.1 * np.exp(-0.5 * (ang / 0.15) ** 2))[:, None] * n0
    n = vertex_normals(d, topo)
    t = np.cross(n, np.tile([0.0, 0.0, 1.0], (len(p), 1)))
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    tris, w = fem_triangles(topo)
    k, mass = anisotropic_stiffness(d, tris, w, diffusion_tensors(t, np.ones(len(p)), n, 0.01))
    free = (np.abs(ang) < 0.5) & (p[:, 2] > 0.2) & (p[:, 2] < 1.8)
    middle = free & (p[:, 2] > 0.5) & (p[:, 2] < 1.5)  # away from the dented ends
    err = {o: np.abs(np.linalg.norm(solve_fairing(k, mass, d, free, o)[middle, :2], axis=1) - 1)
           for o in (1, 2)}
    assert err[2].max() < 0.2 * err[1].max()
    assert err[2].max() < 0.01


def test_explicit_fairing_moves_only_enveloped_vertices():
    p, topo = _sheet()
    d = p.copy()
    d[:, 2] -= 0.1 * np.exp(-0.5 * (p[:, 0] / 0.15) ** 2)
    n = vertex_normals(d, topo)
    t = np.tile([1.0, 0.0, 0.0], (len(p), 1))
    rows, cols = topo.umbrella_rows, topo.umbrella_indices
    op = anisotropic_operator(anisotropic_weights(d, n, t, np.ones(len(p)), rows, cols),
                              rows, cols, len(p), len(p))
    env = np.where(np.abs(p[:, 0]) < 0.5, 1.0, 0.0)
    x = explicit_fairing(op, d, env, 50)
    assert np.array_equal(x[env == 0], d[env == 0])
    assert np.abs(x[env > 0, 2]).max() < np.abs(d[env > 0, 2]).max()


def test_blend_leaves_envelope_zero_alone():
    p, topo = _sheet()
    rng = np.random.default_rng(2)
    d = p + 0.01 * rng.normal(size=p.shape)
    env = np.where(p[:, 0] > 0, 0.5, 0.0)
    x = blend(d, topo, env, 3, len(p))
    assert np.array_equal(x[env == 0], d[env == 0])
    assert not np.array_equal(x[env > 0], d[env > 0])


def test_region_renumbers_region_then_rings(neck):
    mask = neck.envelope > 0
    region = Region(neck.topo, mask)
    assert region.n_region == mask.sum()
    assert set(region.vertices[: region.n_region]) == set(np.flatnonzero(mask))
    # Domain vertices have complete umbrellas in the local topology.
    dom = region.vertices[: region.n_domain]
    assert np.array_equal(region.topology.degree[: region.n_domain], neck.topo.degree[dom])


def test_dent_zone_grows_with_the_dent_width():
    # A 1-D ring profile: curvature concave for the first rings, then convex, then flat.
    import scipy.sparse as sp

    def zone(half):
        ring = np.arange(40)
        k = np.where(ring < half, 1.0, np.where(ring < 3 * half, -0.3, 0.0))
        adj = sp.diags([np.ones(39), np.ones(39)], [-1, 1]).tocsr()
        return dent_zone(ring, k, adj, np.array([0]), 1, 4.0)[0].sum()

    assert zone(2) < zone(4) < zone(8)


def _chain(n):
    return sp.diags([np.ones(n - 1), np.ones(n - 1)], [-1, 1]).tocsr()


def test_dent_zone_changes_continuously_with_the_dent():
    """A valley profile widened in small steps: the membership never jumps by a whole ring
    (a hard zone grows by a vertex on each side at once when the ring count ticks over)."""
    ring = np.abs(np.arange(-60, 61))
    adj = _chain(ring.size)
    seeds = np.flatnonzero(ring == 0)
    totals, prev = [], None
    for sigma in np.linspace(3.0, 5.0, 81):
        r = ring / sigma
        k = (1.0 - r * r) * np.exp(-0.5 * r * r)  # second derivative of a Gaussian dent
        u, _ = dent_zone(ring, k, adj, seeds, 1, 3.5)
        assert u.min() >= 0.0 and u.max() == 1.0
        if prev is not None:
            assert np.abs(u - prev).max() < 0.5
        prev = u
        totals.append(u.sum())
    assert totals[-1] > totals[0] + 2  # it does grow with the dent


def test_dent_zone_caps_a_runaway_width_only_on_a_varying_background():
    """A valley whose profile never falls back to the median (a wave's crest under it keeps the
    excess up): the half-width runs away to the reached rings' count. Where the surface's own
    curvature varies, it is capped at SIGMA_PER_HALF_MAX half-maximum radii, over a ramp."""
    from dentfair_usd.core.fairing import SIGMA_PER_HALF_MAX, VARYING_BACKGROUND, half_max_radius

    ring = np.abs(np.arange(-60, 61))
    adj = _chain(ring.size)
    seeds = np.flatnonzero(ring == 0)
    r = ring / 3.0
    k = np.exp(-0.5 * r * r) + 0.2 * np.exp(-ring / 40.0)  # a valley on a slow crest
    excess = k - np.median(k)
    cap = SIGMA_PER_HALF_MAX * half_max_radius(ring, excess, seeds, adj)
    peak = float(np.median(excess[seeds]))
    hi = VARYING_BACKGROUND[1]
    sigmas = [dent_zone(ring, k, adj, seeds, 1, 3.5, background_spread=f * peak)[1]
              for f in np.linspace(0.0, 0.3, 61)]
    assert sigmas[0] > 2 * cap  # uniform background: the runaway reading stands
    assert sigmas[-1] == pytest.approx(cap)  # varying: capped
    assert np.all(np.diff(sigmas) <= 0) and np.abs(np.diff(sigmas)).max() < 0.2 * sigmas[0]
    # A valley that falls back (a Gaussian dent) is never capped.
    g = (1.0 - r * r) * np.exp(-0.5 * r * r)
    assert (dent_zone(ring, g, adj, seeds, 1, 3.5, background_spread=hi * 2.0)[1]
            == dent_zone(ring, g, adj, seeds, 1, 3.5)[1])


def test_zone_half_width_is_the_half_width_dent_zone_grows_by():
    ring = np.abs(np.arange(-60, 61))
    adj = _chain(ring.size)
    seeds = np.flatnonzero(ring == 0)
    for sigma in (3.0, 4.5):
        r = ring / sigma
        k = (1.0 - r * r) * np.exp(-0.5 * r * r)
        got = zone_half_width(ring, k, adj, seeds, 1)
        assert got == dent_zone(ring, k, adj, seeds, 1, 3.5)[1]
        # The inflection of a Gaussian dent, plus half of the one-vertex seed band.
        assert got == pytest.approx(sigma + 0.5, abs=0.05)
    assert zone_half_width(np.full(5, -1), np.zeros(5), _chain(5), np.array([0]), 1) is None


def test_dent_zone_grows_by_a_given_half_width_in_place_of_its_own():
    ring = np.abs(np.arange(-60, 61))
    adj = _chain(ring.size)
    seeds = np.flatnonzero(ring == 0)
    r = ring / 3.5
    k = (1.0 - r * r) * np.exp(-0.5 * r * r)
    own, sigma = dent_zone(ring, k, adj, seeds, 1, 3.5)
    same, s2 = dent_zone(ring, k, adj, seeds, 1, 3.5, half_width=sigma)
    assert s2 == sigma and np.array_equal(same, own)
    wider, s3 = dent_zone(ring, k, adj, seeds, 1, 3.5, half_width=sigma + 1.0)
    assert s3 == sigma + 1.0 and wider.sum() > own.sum() + 1.0 and np.all(wider >= own)


@pytest.mark.parametrize("state", [(0.0, False), (1.0, False), (0.3, True)])
def test_frame_half_widths_read_what_the_fix_grows_its_zone_by(neck, monkeypatch, state):
    """On each path of dentfair_frame (clean, denoised, both blended under light noise), the
    fix given the frame's own readings is the fix, bit for bit; another half-width moves it."""
    import dentfair_usd.core.fairing as fairing
    from dentfair_usd.core.options import DentFairOptions
    from dentfair_usd.core.pipeline import DentFairer

    monkeypatch.setattr(fairing, "noise_state", lambda *a, **k: state)
    fairer = DentFairer(neck.counts, neck.indices, len(neck.dented),
                        DentFairOptions(temporal_window=5))
    points = neck.dented + 2e-4 * np.random.default_rng(7).normal(size=neck.dented.shape)
    widths = fairer.half_widths(points, neck.envelope)
    w, light = state
    assert (widths[0] is not None) == (w < 1.0)
    assert (widths[1] is not None) == (w == 1.0 or (light and w > 0.0))
    own = fairer.fix(points, neck.envelope)
    assert np.array_equal(fairer.fix(points, neck.envelope, widths).points, own.points)
    # The analysis handed back is the fix's own steps 1-2: the same bits, and picklable.
    import pickle

    analysis = pickle.loads(pickle.dumps(fairer.analyse(points, neck.envelope)))
    assert analysis.half_widths == widths
    reused = fairer.fix(points, neck.envelope, widths, analysis)
    assert np.array_equal(reused.points, own.points)
    assert (reused.fill is None) == (own.fill is None)
    assert reused.fill is None or np.array_equal(reused.fill, own.fill)
    moved = tuple(None if v is None else 1.3 * v for v in widths)
    assert not np.array_equal(fairer.fix(points, neck.envelope, moved).points, own.points)


def test_frame_zone_grows_with_the_half_width_and_needs_a_fix_of_the_input(neck, monkeypatch):
    """frame_zone reads the fix of the input's zone off the analysis: wider for a wider
    half-width, and none where the frame is only fixed on a denoised copy."""
    import dentfair_usd.core.fairing as fairing
    from dentfair_usd.core.options import DentFairOptions

    options = DentFairOptions(temporal_window=5)
    regions = fairing.RegionCache(MeshTopology(len(neck.dented), neck.counts, neck.indices))
    analysis = fairing.frame_analysis(neck.dented, neck.envelope, options, regions)
    hw = analysis.half_widths[0]
    zone = fairing.frame_zone(neck.envelope, analysis, hw, options, regions)
    wide = fairing.frame_zone(neck.envelope, analysis, 1.5 * hw, options, regions)
    assert zone.key == wide.key == regions.get(neck.envelope > 0).key
    assert zone.membership.shape == (int((neck.envelope > 0).sum()),)
    assert np.all(wide.membership >= zone.membership) and wide.membership.sum() > \
        zone.membership.sum() + 1.0
    monkeypatch.setattr(fairing, "noise_state", lambda *a, **k: (1.0, False))
    noisy = fairing.frame_analysis(neck.dented, neck.envelope, options, regions)
    assert noisy.clean is None
    assert fairing.frame_zone(neck.envelope, noisy, hw, options, regions) is None


def test_region_key_names_the_painted_vertices_alike_in_every_cache(neck):
    """Zones are averaged only over one region: its key is a checksum of its vertices, the
    same in another cache (another process), another for another support."""
    import dentfair_usd.core.fairing as fairing

    topo = MeshTopology(len(neck.dented), neck.counts, neck.indices)
    mask = neck.envelope > 0
    other = mask.copy()
    other[np.flatnonzero(mask)[0]] = False
    a, b = fairing.RegionCache(topo), fairing.RegionCache(topo)
    assert a.get(mask).key == b.get(mask).key == fairing.Region(topo, mask).key
    assert a.get(other).key != a.get(mask).key


def test_band_half_width_follows_the_erosion_count_without_steps():
    for w, erosions in ((3, 2), (5, 3), (9, 5), (15, 8)):
        adj = _chain(60)
        seeds = np.arange(20, 20 + w)
        assert abs(band_half_width(seeds, adj) - erosions) <= 0.5
    # A band that is a whole component never erodes: capped.
    assert band_half_width(np.arange(60), _chain(60)) == pytest.approx(10.5)


def test_zone_hold_frees_full_members_and_fixes_outsiders():
    free, hold = zone_hold(np.array([0.0, 1e-3, 0.02, 0.5, 1.0]))
    assert free.tolist() == [False, False, True, True, True]
    assert hold[0] == hold[1] == hold[4] == 0.0
    assert hold[2] > hold[3] > 0.0


def test_rim_share_holds_the_fractional_ring_by_rim_hold():
    from dentfair_usd.core.fairing import RIM_HOLD, ZONE_HOLD, rim_share

    assert rim_share(0.0) == 0.0 and rim_share(1.0) == 1.0
    f = np.linspace(0.05, 0.95, 19)
    u = np.array([rim_share(x) for x in f])
    assert np.all(np.diff(u) > 0)
    _, hold = zone_hold(u)
    np.testing.assert_allclose(hold, RIM_HOLD * (1.0 - f) / f)
    assert RIM_HOLD < ZONE_HOLD  # the ring is held less than its fraction alone would be


def test_solve_fairing_hold_moves_between_free_and_fixed():
    x_free, d, free = _trench(2)
    p, topo = _sheet()
    n = vertex_normals(d, topo)
    t = np.tile([1.0, 0.0, 0.0], (len(p), 1))
    tris, w = fem_triangles(topo)
    k, mass = anisotropic_stiffness(d, tris, w, diffusion_tensors(t, np.ones(len(p)), n, 0.01))
    moves = []
    for h in (0.0, 0.1, 10.0, 1e9):
        x = solve_fairing(k, mass, d, free, 2, np.where(free, h, 0.0))
        moves.append(np.abs(x - d).max())
    np.testing.assert_allclose(solve_fairing(k, mass, d, free, 2, np.zeros(len(d))), x_free)
    assert moves[0] > moves[1] > moves[2] > moves[3]
    assert moves[0] == pytest.approx(np.abs(x_free - d).max())
    assert moves[3] < 1e-6 * moves[0]


def _sphere_patch(triangles=False):
    from dentfair_usd.core.fairing import fem_triangles

    p, c, i = synthetic.sphere(48, 96, triangles=triangles)
    topo = MeshTopology(len(p), c, i)
    n = vertex_normals(p, topo)
    lat, lon = np.arcsin(p[:, 2]), np.arctan2(p[:, 1], p[:, 0])
    free = (np.abs(lat - 0.3) < 0.4) & (np.abs(lon) < 0.8)
    d = p - (0.07 * np.exp(-0.5 * ((lat - 0.3) / 0.16) ** 2) * (np.abs(lon) < 0.5))[:, None] * n
    tris, w = fem_triangles(topo)
    iso = diffusion_tensors(np.zeros_like(p), np.zeros(len(p)), n, 1.0)
    return p, d, topo, free, tris, w, iso


def test_curvature_fill_is_exact_on_a_clean_sphere_and_fills_a_dent():
    from dentfair_usd.core.fairing import curvature_fill

    p, d, topo, free, tris, w, iso = _sphere_patch()
    k, mass = anisotropic_stiffness(p, tris, w, iso)
    clean = curvature_fill(k, mass, p, free, topo, iso, tris, w)
    assert np.abs(np.linalg.norm(clean[free], axis=1) - 1).max() < 1e-3
    kd, md = anisotropic_stiffness(d, tris, w, iso)
    x = curvature_fill(kd, md, d, free, topo, iso, tris, w)
    before = np.abs(np.linalg.norm(d[free], axis=1) - 1).max()
    assert np.abs(np.linalg.norm(x[free], axis=1) - 1).max() < 0.5 * before


def test_curvature_fill_hold_moves_between_free_and_fixed():
    from dentfair_usd.core.fairing import curvature_fill

    p, d, topo, free, tris, w, iso = _sphere_patch()
    kd, md = anisotropic_stiffness(d, tris, w, iso)
    x_free = curvature_fill(kd, md, d, free, topo, iso, tris, w)
    np.testing.assert_array_equal(
        curvature_fill(kd, md, d, free, topo, iso, tris, w, hold=np.zeros(len(d))), x_free)
    moves = [np.abs(curvature_fill(kd, md, d, free, topo, iso, tris, w,
                                   hold=np.where(free, h, 0.0)) - d).max()
             for h in (1.0, 1e3, 1e12)]
    free_move = np.abs(x_free - d).max()
    assert free_move > moves[0] > moves[1] > moves[2]
    assert moves[2] < 1e-6 * free_move


def test_curvature_kinks_spare_a_steady_change_of_curvature():
    """A fill's curvature that changes steadily (as a wave's does) has large first differences
    but no second ones; a step of curvature (a fill that stops following it) has both."""
    from dentfair_usd.core.fairing import curvature_kinks, curvature_roughness

    p, c, i = synthetic.sheet(41, 41, 2.0)
    topo = MeshTopology(len(p), c, i)
    x = p[:, 0]
    free = np.abs(x) < 0.3
    steady, step = p.copy(), p.copy()
    steady[:, 2] = 0.3 * x**3  # mean curvature linear in x
    step[:, 2] = 0.15 * np.maximum(x, 0.0) ** 2  # mean curvature 0, then 0.15
    assert curvature_roughness(steady, topo, free) > 2.0 * curvature_roughness(step, topo, free)
    assert curvature_kinks(steady, topo, free) < 0.01 * curvature_kinks(step, topo, free)
    assert curvature_kinks(p, topo, free) == pytest.approx(0.0, abs=1e-20)


def test_fill_scores_prefer_the_even_fill_and_drop_diverging_ones():
    from dentfair_usd.core.fairing import fill_scores, move_bound

    def pick_smoothest(candidates, points, topo, free):  # what converged_fill does
        bound = move_bound(candidates[:2], points, free)
        return candidates[int(np.argmin(fill_scores(candidates, points, topo, free, bound)))]

    p, d, topo, free, tris, w, iso = _sphere_patch()
    flat = d.copy()
    flat[free] = d[free] * 0.98  # an uneven candidate: a shrunk patch
    exploded = d.copy()
    exploded[free] *= 50.0
    chosen = pick_smoothest([flat, p, exploded], d, topo, free)
    assert chosen is p
    chosen = pick_smoothest([flat, d, np.full_like(d, np.nan)], d, topo, free)
    assert chosen is not None and np.all(np.isfinite(chosen))


def test_noise_level_separates_clean_from_noisy(neck):
    from dentfair_usd.core.fairing import NOISE_THRESHOLD, noise_level

    n = vertex_normals(neck.dented, neck.topo)
    assert noise_level(neck.dented, neck.topo, n, len(n)) < 0.1 * NOISE_THRESHOLD
    rng = np.random.default_rng(0)
    # sigma = 0.2 % of the neck's bounding-box diagonal (3.5), 0.2 of its shortest edge.
    noisy = neck.dented + rng.normal(0, 0.007, neck.dented.shape)
    n = vertex_normals(noisy, neck.topo)
    assert noise_level(noisy, neck.topo, n, len(n)) > 2 * NOISE_THRESHOLD


def test_light_noise_is_noisy_by_both_estimators_and_a_mesh_pattern_is_not():
    """Light noise (0.05 % of the size) is below NOISE_THRESHOLD; it takes both estimators to
    call it noise, since the umbrella stencil also sees the clean alternating-diagonal sphere's
    pattern, which the quadric fit does not."""
    from dentfair_usd.core import cases
    from dentfair_usd.core.fairing import (
        FIT_NOISE,
        LIGHT_NOISE,
        NOISE_THRESHOLD,
        fit_noise_level,
        is_noisy,
        noise_level,
    )

    def levels(p, topo):
        n = vertex_normals(p, topo)
        return (noise_level(p, topo, n, len(p)), fit_noise_level(p, topo, n, len(p)),
                is_noisy(p, topo, n, len(p)))

    sphere = cases.make_case("sphere_tri")
    umbrella, fit, noisy = levels(sphere.dented[5], sphere.topology)
    assert umbrella > LIGHT_NOISE and fit < 0.1 * FIT_NOISE and not noisy
    neck = cases.make_case("neck_tri")
    p = neck.dented[5]
    light = p + np.random.default_rng(3).normal(0.0, 5e-4 * np.ptp(p, axis=0).max(), p.shape)
    umbrella, fit, noisy = levels(light, neck.topology)
    assert LIGHT_NOISE < umbrella < NOISE_THRESHOLD and fit > FIT_NOISE and noisy


def test_light_noise_floors_lie_below_the_ramps():
    """dentfair_frame returns a clean frame unblended where noise_state finds no light noise:
    a frame is blended (weight > 0) only above both floors."""
    from dentfair_usd.core import fairing

    assert fairing.LIGHT_NOISE * (1.0 - fairing.NOISE_BAND) >= fairing.LIGHT_FLOOR
    assert fairing.FIT_NOISE * (1.0 - fairing.NOISE_BAND) >= fairing.FIT_FLOOR


def test_a_blended_frame_leaves_unpainted_rows_bit_for_bit(neck, monkeypatch):
    """A frame under light noise near a threshold is fixed both ways and blended; rows
    outside the painted region are the input's in every part of the result."""
    import dentfair_usd.core.fairing as fairing
    from dentfair_usd.core.options import DentFairOptions
    from dentfair_usd.core.pipeline import DentFairer

    monkeypatch.setattr(fairing, "noise_state", lambda *a, **k: (0.3, True))
    fairer = DentFairer(neck.counts, neck.indices, len(neck.dented),
                        DentFairOptions(temporal_window=5))
    points = neck.dented + 1e-3 * np.random.default_rng(7).normal(size=neck.dented.shape)
    res = fairer.fix(points, neck.envelope)
    fixed, n_seeds, fill, _, clean = fairing.dentfair_frame(
        points, neck.envelope, fairer.topology, fairer.options, fairer._regions)
    assert n_seeds > 0 and fill is not None and not clean
    outside = neck.envelope <= 0
    assert np.array_equal(fixed[outside], points[outside])
    assert np.array_equal(res.points[outside], points[outside])
    assert not np.allclose(fixed[~outside], points[~outside])


@pytest.mark.parametrize("umbrella, fit, weight, light", [
    (0.2, None, 1.0, True),  # heavy noise: the first estimator alone
    (0.005, None, 0.0, False),  # clean by the first: the second is not asked
    (0.016, 0.0004, 0.0, False),  # a clean alternating-diagonal sphere
    (0.016, 0.009, 1.0, True),  # light noise, above both thresholds
    (0.0105, 0.009, 0.5, True),  # halfway up the first ramp (0.009 to 0.012)
    (0.016, 0.0065, 0.25, True),  # a quarter up the second (0.006 to 0.008)
    (0.008, 0.004, 0.0, True),  # below the ramps, over both floors: averaged in a shot
    (0.008, 0.002, 0.0, False),  # the fit under its floor
])
def test_noise_weight_ramps_up_to_the_light_noise_thresholds(monkeypatch, umbrella, fit, weight,
                                                             light):
    from dentfair_usd.core import fairing

    asked = []
    monkeypatch.setattr(fairing, "noise_level", lambda *a: umbrella)
    monkeypatch.setattr(fairing, "fit_noise_level", lambda *a: asked.append(1) or fit)
    p, topo = _sheet()
    w = fairing.noise_weight(p, topo, vertex_normals(p, topo), len(p))
    assert w == pytest.approx(weight)
    assert bool(asked) == (fit is not None)
    assert fairing.is_noisy(p, topo, vertex_normals(p, topo), len(p)) == (weight == 1.0)
    state = fairing.noise_state(p, topo, vertex_normals(p, topo), len(p))
    assert state[0] == pytest.approx(weight) and state[1] == light


def test_a_frame_of_partial_noise_weight_blends_the_two_fixes(monkeypatch):
    """Light noise near a threshold: (1 - w) of the clean fix and w of the denoised one. The
    fill for the temporal window is the clean part's whole correction plus the denoised fill,
    each scaled alike; a clean frame under measurable light noise gives its correction too,
    and one without keeps none."""
    from dentfair_usd.core import cases, fairing

    case = cases.make_case("neck_tri")
    p = case.dented[5] + np.random.default_rng(3).normal(0.0, 1e-3, case.dented[5].shape)
    regions = fairing.RegionCache(case.topology)
    args = (p, case.envelope, case.topology, fairing.DentFairOptions(), regions)
    got = {}
    for w, light in ((0.0, False), (0.0, True), (1.0, True), (0.3, True)):
        monkeypatch.setattr(fairing, "_noise_state", lambda *a, s=(w, light): s)
        got[w, light] = fairing.dentfair_frame(*args)
    clean, noisy = got[0.0, False], got[1.0, True]
    assert clean[2] is None and noisy[2] is not None
    np.testing.assert_array_equal(got[0.0, True][0], clean[0])
    np.testing.assert_allclose(got[0.0, True][2], clean[0] - p, atol=1e-12)
    np.testing.assert_allclose(got[0.3, True][0], 0.7 * clean[0] + 0.3 * noisy[0], atol=1e-12)
    np.testing.assert_allclose(got[0.3, True][2], 0.7 * (clean[0] - p) + 0.3 * noisy[2],
                               atol=1e-12)
    np.testing.assert_array_equal(got[0.3, True][3], noisy[3])
    assert not np.allclose(clean[0], noisy[0])


def test_dent_zone_follows_the_valley_beyond_the_seeds(neck):
    """Seeds on one side of the neck only: the zone still covers the dent all around."""
    from dentfair_usd.core.curvature import fast_curvature
    from dentfair_usd.core.seeds import graph_average

    topo = neck.topo
    n = vertex_normals(neck.dented, topo)
    k = graph_average(fast_curvature(neck.dented, topo, n), topo.adjacency, 3)
    valley = np.isclose(neck.truth[:, 2], 1.0, atol=1e-9)
    seeds = np.flatnonzero(valley & (neck.truth[:, 0] > 0.5))
    ring = topo.rings(seeds)
    zone, _ = dent_zone(ring, k, topo.adjacency, seeds, 1, 3.5)
    dented = np.linalg.norm(neck.dented - neck.truth, axis=1) > 1e-3 * 0.12
    assert (zone[dented] == 1.0).all()
    assert (zone > 0).sum() < 0.8 * len(zone)


def test_envelope_weight_is_the_paper_step_over_n_sweeps():
    from dentfair_usd.core.fairing import envelope_weight

    e = np.array([0.0, 0.25, 0.5, 1.0])
    np.testing.assert_array_equal(envelope_weight(e, 1), e)
    w4 = envelope_weight(e, 4)
    assert w4[0] == 0.0 and w4[-1] == 1.0
    np.testing.assert_allclose(w4[2], 1 - 0.5**4)
    assert np.all(w4[1:-1] > e[1:-1])


@pytest.mark.parametrize("triangles", [False, True])
def test_noisy_dent_is_mostly_removed(triangles):
    """Noise of 0.2 % of the size on a dented neck: the zone must still cover the dent.

    With the earlier 3-MAD noise floor (which the dent's own flanks inflate) the zone covered
    a third to a half of the dent and this ratio was 0.53 (quads) and 0.62 (triangles).
    """
    case = dented_cylinder(triangles=triangles)
    noisy = case.dented + np.random.default_rng(1).normal(0.0, 0.007, case.dented.shape)
    fixed = remove_dents(noisy, case.counts, case.indices, case.envelope)
    n = vertex_normals(case.truth, case.topo)
    depth = np.einsum("ij,ij->i", case.dented - case.truth, n)
    dent = np.abs(depth) > 0.1 * np.abs(depth).max()
    left = np.einsum("ij,ij->i", fixed - case.truth, n)[dent]
    assert np.sqrt(np.mean(left**2)) < 0.48 * np.sqrt(np.mean(depth[dent] ** 2))


def test_auto_fill_builds_the_curvature_fill_only_when_the_isotropic_fill_wins(neck, monkeypatch):
    import dentfair_usd.core.fairing as fairing

    calls = []
    real = fairing.curvature_fill
    monkeypatch.setattr(fairing, "curvature_fill", lambda *a, **k: calls.append(1) or real(*a, **k))
    scores = []
    real_scores = fairing.fill_scores
    monkeypatch.setattr(fairing, "fill_scores",
                        lambda *a, **k: scores.append(real_scores(*a, **k)) or scores[-1])
    remove_dents(neck.dented, neck.counts, neck.indices, neck.envelope, curvature_guidance=0.0)
    # A neck: the anisotropic fill is the smoother one, so no curvature fill is built. (Without
    # the guidance fit there is no surface curvature, so the isotropic fill is always judged.)
    assert len(scores) == 1 and scores[0][0] < scores[0][1]  # one call: both linear fills
    assert calls == []
    # Forcing the isotropic fill to look smoother brings both curvature fills in (the
    # operator's own curvature and the quadric fit's).
    answers = iter([[1.0, 0.0], [0.5, 0.6]])
    monkeypatch.setattr(fairing, "fill_scores", lambda *a, **k: next(answers))
    remove_dents(neck.dented, neck.counts, neck.indices, neck.envelope, curvature_guidance=0.0)
    assert calls == [1, 1]


def test_soft_choice_blends_two_fills_continuously_in_their_scores():
    from dentfair_usd.core.fairing import soft_choice

    a, b = np.zeros((4, 3)), np.ones((4, 3))
    assert np.array_equal(soft_choice(a, b, 1.0, 1.0, 0.05), np.full((4, 3), 0.5))
    assert np.array_equal(soft_choice(a, b, 1.0, 1.05, 0.05), a)  # the band's edge: the best
    assert np.array_equal(soft_choice(a, b, 1.0, np.inf, 0.05), a)
    assert np.array_equal(soft_choice(a, b, 1.0, 1.0, 0.0), a)  # no band: a hard choice
    # Continuous as the scores cross: just either side of equal, nearly the same blend.
    near = soft_choice(a, b, 1.0, 1.0 + 1e-9, 0.05)
    np.testing.assert_allclose(near, soft_choice(b, a, 1.0, 1.0 + 1e-9, 0.05), atol=1e-7)
    np.testing.assert_allclose(soft_choice(a, b, 1.0, 1.025, 0.05), np.full((4, 3), 0.25))


@pytest.mark.parametrize("triangles", [False, True])
def test_curvature_fill_keeps_a_sphere_with_either_curvature(triangles):
    """The fill of an undisturbed cap must give the sphere back. With quads split both ways the
    operator's own curvature is exact; with alternating diagonals it has a vertex pattern that
    the fill carries in, and the quadric fit's mean curvature does better."""
    from dentfair_usd.core.curvature import principal_curvatures
    from dentfair_usd.core.fairing import curvature_fill

    p, c, i = synthetic.sphere(24, 48, 1.0, triangles=triangles)
    topo = MeshTopology(len(p), c, i)
    n = vertex_normals(p, topo)
    lat, lon = np.arcsin(np.clip(p[:, 2], -1, 1)), np.arctan2(p[:, 1], p[:, 0])
    free = np.hypot(lat, lon * np.cos(lat)) < 0.4
    tris, w = fem_triangles(topo)
    iso = diffusion_tensors(np.zeros_like(p), np.zeros(len(p)), n, 1.0)
    k, mass = anisotropic_stiffness(p, tris, w, iso)
    coupled = np.flatnonzero(np.asarray(abs(k[free]).sum(axis=0)).ravel() > 0)
    coupled = coupled[~free[coupled]]
    fitted = np.full(len(p), np.nan)
    k1, k2, _, _ = principal_curvatures(p, topo, n, coupled)
    fitted[coupled] = 0.5 * (k1 + k2)
    err = {}
    truth = np.where(np.isnan(fitted), np.nan, -1.0)  # outward normals: convex, -1/R
    for name, mc in (("own", None), ("fitted", fitted), ("true", truth)):
        x = curvature_fill(k, mass, p, free, topo, iso, tris, w, mean_curvature=mc)
        err[name] = np.abs(np.linalg.norm(x[free], axis=1) - 1.0).max()
    if triangles:
        assert err["fitted"] < 0.5 * err["own"] and err["fitted"] < 0.01
    else:
        assert err["own"] < 1e-4 and err["fitted"] < 0.01
    # Given the true curvature, the fill keeps the operator's vertex pattern (stencil
    # consistency): 4.1e-4 on triangles, where imposing the curvature itself left 2.5e-3.
    assert err["true"] < 1e-3


@pytest.mark.parametrize("triangles", [False, True])
def test_stencil_consistency_explains_the_vertex_pattern(triangles):
    """On a UV sphere the operator's normal curvature is rho_v times the mean curvature: a
    pattern of 0.74-1.50 on alternating diagonals, within 1 % of 1 with quads split both
    ways; a flat regular grid gives exactly 1."""
    from dentfair_usd.core.fairing import stencil_consistency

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
def test_cotan_average_keeps_a_flat_grid_where_it_is(triangles):
    from dentfair_usd.core.fairing import cotan_average

    p, c, i = synthetic.sheet(9, 9, 2.0, triangles=triangles)
    topo = MeshTopology(len(p), c, i)
    region = Region(topo, np.abs(p[:, :2]).max(axis=1) < 0.6)
    q = p[region.vertices]
    a = cotan_average(q, region, vertex_normals(q, region.topology))
    assert a.data.min() > 0
    rows = np.arange(region.n_region)
    np.testing.assert_allclose(np.asarray(a[rows].sum(axis=1)).ravel(), 1.0)
    np.testing.assert_allclose(a[rows] @ q, q[rows], atol=1e-12)  # no slide on a flat grid
    assert np.all(np.diff(a[rows].indptr) == 4)  # the diagonals of the grid get weight 0


def test_dent_zone_terminates_when_seeds_fill_a_region_component():
    """Two seeds that are a whole component of the region: nothing erodes them. (This looped
    forever, and hypothesis's scattered envelopes found it.)"""
    import signal

    adjacency = sp.csr_matrix(np.array([[0, 1, 0, 0], [1, 0, 0, 0], [0, 0, 0, 1],
                                        [0, 0, 1, 0]], dtype=float))
    ring = np.array([0, 0, 1, 2])
    curvature = np.array([1.0, 1.0, 0.2, -0.1])
    signal.signal(signal.SIGALRM, lambda *_: pytest.fail("dent_zone did not terminate"))
    signal.alarm(10)
    try:
        zone, _ = dent_zone(ring, curvature, adjacency, np.array([0, 1]), 1, 3.5)
    finally:
        signal.alarm(0)
    assert zone[0] and zone[1]


def test_is_noisy_and_denoise_only_the_given_rows(neck):
    from dentfair_usd.core.fairing import denoise, is_noisy

    noisy = neck.dented + np.random.default_rng(0).normal(0.0, 0.007, neck.dented.shape)
    n = len(noisy)
    assert not is_noisy(neck.dented, neck.topo, vertex_normals(neck.dented, neck.topo), n)
    assert is_noisy(noisy, neck.topo, vertex_normals(noisy, neck.topo), n)
    half = n // 2
    smooth = denoise(noisy, neck.topo, half)
    assert np.array_equal(smooth[half:], noisy[half:])
    rough = lambda p: is_noisy(p, neck.topo, vertex_normals(p, neck.topo), half)  # noqa: E731
    assert not rough(smooth)


def test_half_max_radius_scales_with_the_valley_and_ignores_a_trend():
    adj, x = strip_graph(120)
    seeds = np.flatnonzero(x == 60)
    ring = graph_rings(adj, seeds)
    r = {}
    for sigma in (4.0, 8.0):
        profile = np.exp(-0.5 * ((x - 60.0) / sigma) ** 2)  # half height at 1.18 sigma
        r[sigma] = half_max_radius(ring, profile, seeds, adj)
        # Plus half a ring: a one-vertex seed band's half-width less one.
        assert abs(r[sigma] - (1.18 * sigma + 0.5)) < 0.6
        # A trend across the valley moves the half-maximum little (the inflection it would
        # move without bound once the trend keeps the profile above the median).
        tilted = half_max_radius(ring, profile + 0.01 * (x - 60.0), seeds, adj)
        assert abs(tilted - r[sigma]) < 0.15 * r[sigma]
    assert 1.8 < r[8.0] / r[4.0] < 2.2


def test_half_widths_stay_finite_when_the_seed_ring_is_below_its_median():
    """Mixed valley and ridge seeds (mode "both"): the seeds' ring mean can lie below half
    their median excess. The half-widths then start at the band instead of dividing by ~0
    (a hypothesis case read -1.5e300, and the fill's hold overflowed)."""
    adj, x = strip_graph(120)
    seeds = np.flatnonzero(np.abs(x - 60) <= 1)  # 27 vertices
    ring = graph_rings(adj, seeds)
    profile = 0.3 * np.exp(-0.5 * ((x - 60.0) / 6.0) ** 2)
    profile[seeds] = np.where(np.arange(seeds.size) < 15, 1.0, -3.0)  # median 1, mean -0.78
    bhw = band_half_width(seeds, adj)
    r = half_max_radius(ring, profile, seeds, adj)
    assert r == pytest.approx(bhw - 1.0)  # the profile is below half from the seeds on
    # The cap on a varying background reads that radius too.
    _, sigma = dent_zone(ring, profile, adj, seeds, 1, 3.5, background_spread=1.0)
    assert sigma == pytest.approx(3.0 * (bhw - 1.0))


def test_curvature_excess_seeds_a_wrinkle_along_a_wave():
    """A wrinkle across a travelling wave: against the region's median only the stretch where
    the wave's crest adds to it is seeded (8-14 seeds before); against the background the
    wrinkle is seeded along its length, and nowhere else."""
    from dentfair_usd.core.cases import ridge_sheet
    from dentfair_usd.core.curvature import fast_curvature
    from dentfair_usd.core.fairing import RegionCache
    from dentfair_usd.core.seeds import select_seeds

    case = ridge_sheet(wavy=True, n_frames=2)
    region = RegionCache(case.topology).get(case.envelope > 0)
    nr = region.n_region
    on = np.flatnonzero(np.linalg.norm(case.dented[1] - case.truth[1], axis=1) > 0.02)
    kw = dict(mode="wrinkle", threshold=3.0, smoothing=2, floor=1e-3 / 0.05, min_component=3)
    found = {}
    for name, pts in (("dented", case.dented[1]), ("bare wave", case.truth[1])):
        p = pts[region.vertices]
        k = fast_curvature(p, region.topology, vertex_normals(p, region.topology))[:nr]
        excess = curvature_excess(k, region.graph, region.smoother, kw, denoised=False)
        found[name] = (select_seeds(k, region.region_adjacency, **kw)[0],
                       select_seeds(excess, region.region_adjacency, **kw)[0], k, excess)
    median_seeds, seeds, _, _ = found["dented"]
    assert np.all(np.isin(region.vertices[seeds], on))
    assert seeds.size >= 3 * median_seeds.size
    # The bare wave has no first seed, so its excess is over the median, and no seed follows.
    none_, none2, k, excess = found["bare wave"]
    assert none_.size == 0 and none2.size == 0
    np.testing.assert_array_equal(excess, k - np.median(k))


@pytest.mark.parametrize("case_name, built", [("wavy_quad", True), ("sphere_quad", False)])
def test_auto_builds_the_triharmonic_fill_only_where_the_curvature_varies(
        monkeypatch, case_name, built):
    """On the wave the fitted curvature around the wrinkle varies and the order-3 fill is a
    candidate; on the sphere it is constant and the order-3 fill (which sags there yet can look
    as even to the judge) is not built."""
    from dentfair_usd.core import cases
    from dentfair_usd.core import fairing as fairing_module
    from dentfair_usd.core.options import DentFairOptions
    from dentfair_usd.core.pipeline import DentFairer

    orders = []
    original = fairing_module.solve_fairing

    def recording(stiffness, mass, points, free, order=2, hold=None, key=None):
        orders.append(order)
        return original(stiffness, mass, points, free, order, hold, key)

    monkeypatch.setattr(fairing_module, "solve_fairing", recording)
    case = cases.make_case(case_name)
    fairer = DentFairer(case.face_vertex_counts, case.face_vertex_indices, case.n_vertices,
                        DentFairOptions(mode=case.mode))
    fairer.fix(case.dented[8], case.envelope)
    assert orders[:2] == [2, 2]  # the anisotropic and isotropic biharmonic fills
    assert (3 in orders) is built


def test_evenly_curved_compares_the_fill_with_the_surroundings_curvature():
    from dentfair_usd.core.fairing import EVEN_FILL

    p, topo = _sheet()
    free = np.abs(p[:, 0]) < 0.3
    h = np.full(len(p), -0.5)  # the surroundings' mean curvature, as on a unit cylinder
    # A fill whose curvature steps by s across every edge in x: RMS change s * sqrt(share).
    e = topo.edges
    touch = free[e[:, 0]] | free[e[:, 1]]
    across = np.abs(p[e[touch, 0], 0] - p[e[touch, 1], 0]) > 1e-9
    step = EVEN_FILL * 0.5 / np.sqrt(across.mean())  # the RMS change at the threshold
    ix = np.rint((p[:, 0] + 1.0) * 10).astype(int)  # column index, 21 columns
    assert evenly_curved(h + 0.5 * step * ix, free, topo, h, len(p))
    assert not evenly_curved(h + 2.0 * step * ix, free, topo, h, len(p))
    # Only the fixed vertices count: a dent's own curvature does not raise the bar.
    assert not evenly_curved(h + 2.0 * step * ix, free, topo, np.where(free, 100.0, -0.5),
                             len(p))
    # Only the domain's edges count: incomplete rows beyond it are ignored.
    wild = np.where(np.arange(len(p)) >= len(p) - 21, 1e6, h + 0.5 * step * ix)
    assert evenly_curved(wild, free | (np.arange(len(p)) >= len(p) - 42), topo, h,
                         len(p) - 21)
    # Nothing to compare with (a plane, or no fixed vertex): the full judge decides.
    assert not evenly_curved(h, free, topo, np.zeros(len(p)), len(p))
    assert not evenly_curved(h, np.ones(len(p), bool), topo, h, len(p))


@pytest.mark.parametrize("triangles", [False, True])
def test_cotan_mean_curvature_on_a_cylinder(triangles):
    """-1/(2R) with outward normals (convex: negative), like the quadric fit's mean curvature,
    and the isotropic FEM stiffness's own (``-(K x / M) . n``, tensors P/2) to 1 % (their
    vertex-normal projection costs it 0.4 % here, 48 edges around)."""
    from dentfair_usd.core.curvature import principal_curvatures
    from dentfair_usd.core.fairing import FaceGradients, cotan_mean_curvature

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


def test_auto_keeps_an_evenly_curved_anisotropic_fill_as_the_judge_would(monkeypatch):
    """A ring dent on a cylinder: the anisotropic fill is as evenly curved as the cylinder, so
    fill="auto" builds no other fill, and returns exactly what the full judge returns."""
    from dentfair_usd.core import fairing as fairing_module
    from dentfair_usd.core.pipeline import DentFairer

    p, c, i = synthetic.cylinder(96, 61, 1.0, 2.0)
    topo = MeshTopology(len(p), c, i)
    z, h = p[:, 2], 2.0 / 60
    envelope = np.clip((12.5 * h - np.abs(z - 1.0)) / (4 * h), 0.0, 1.0)
    dented = p - (0.05 * np.exp(-0.5 * ((z - 1.0) / (2.5 * h)) ** 2))[:, None] * \
        vertex_normals(p, topo)
    calls, orders = [], []
    fill, solve = fairing_module.converged_fill, fairing_module.solve_fairing

    def recording_fill(*args):
        calls.append(args)
        return fill(*args)

    def recording_solve(stiffness, mass, points, free, order=2, hold=None, key=None):
        orders.append(order)
        return solve(stiffness, mass, points, free, order, hold, key)

    monkeypatch.setattr(fairing_module, "converged_fill", recording_fill)
    monkeypatch.setattr(fairing_module, "solve_fairing", recording_solve)
    DentFairer(c, i, len(p)).fix(dented, envelope)
    assert orders == [2]  # the anisotropic biharmonic fill only
    args = calls[0]
    assert args[-1] is not None  # the surface's curvature was passed
    orders.clear()
    judged = fill(*args[:-1], None)
    assert orders == [2, 2]  # the full judge builds the isotropic fill too, and keeps this one
    np.testing.assert_array_equal(fill(*args).points, judged.points)


def test_auto_reads_the_surface_curvature_as_its_own_fit_would(monkeypatch):
    """A judged sphere frame (the rest-curvature fill wins): reading the guidance fit's mean
    curvature instead of fitting the coupled vertices again, over the same rings, changes no
    bit."""
    from dentfair_usd.core import cases
    from dentfair_usd.core import fairing as fairing_module
    from dentfair_usd.core.options import DentFairOptions
    from dentfair_usd.core.pipeline import DentFairer

    calls, fill = [], fairing_module.converged_fill
    monkeypatch.setattr(fairing_module, "converged_fill",
                        lambda *a: calls.append(a) or fill(*a))
    case = cases.make_case("sphere_quad")
    DentFairer(case.face_vertex_counts, case.face_vertex_indices, case.n_vertices,
               DentFairOptions(mode=case.mode)).fix(case.dented[4], case.envelope)
    args = calls[0]
    built = []
    real = fairing_module.curvature_fill
    monkeypatch.setattr(fairing_module, "curvature_fill",
                        lambda *a, **k: built.append(k.get("mean_curvature")) or real(*a, **k))
    with_surface = fill(*args).points
    assert len(built) == 2 and built[1] is not None  # the judge did build the curvature fills
    again = fill(*args[:-1], None, rings=fairing_module.CLEAN_GUIDANCE_RINGS).points
    np.testing.assert_array_equal(with_surface, again)


@pytest.mark.parametrize("tri_score, tri_kinks, kept", [
    (0.495, 1.0, "isotropic"), (0.48, 1.0, "triharmonic"),
    (0.495, 0.45, "triharmonic"), (0.495, 0.55, "isotropic"),
])
def test_auto_keeps_the_triharmonic_fill_only_when_clearly_more_even(monkeypatch, tri_score,
                                                                       tri_kinks, kept):
    """Scores within HIGHER_ORDER_MARGIN (1 % lower here) keep the lower-order fill; 4 % lower
    takes the triharmonic one. So do kinks below HIGHER_ORDER_KINKS (0.5) of the kept fill's,
    whatever the scores; 0.55 of them do not."""
    from dentfair_usd.core import cases
    from dentfair_usd.core import fairing as fairing_module
    from dentfair_usd.core.options import DentFairOptions
    from dentfair_usd.core.pipeline import DentFairer

    fills, kept_fill = {}, []
    solve, fill = fairing_module.solve_fairing, fairing_module.converged_fill

    def recording_solve(stiffness, mass, points, free, order=2, hold=None, key=None):
        out = solve(stiffness, mass, points, free, order, hold, key)
        fills["triharmonic" if order == 3 else
              "isotropic" if "anisotropic" in fills else "anisotropic"] = out
        return out

    answers = iter([[1.0, 0.5], [0.6, 0.6, tri_score]])
    monkeypatch.setattr(fairing_module, "solve_fairing", recording_solve)
    monkeypatch.setattr(fairing_module, "fill_scores", lambda *a, **k: next(answers))
    monkeypatch.setattr(fairing_module, "curvature_kinks",
                        lambda points, *a: tri_kinks if points is fills["triharmonic"] else 1.0)
    monkeypatch.setattr(fairing_module, "converged_fill",
                        lambda *a: kept_fill.append(fill(*a)) or kept_fill[-1])
    case = cases.make_case("wavy_quad")
    DentFairer(case.face_vertex_counts, case.face_vertex_indices, case.n_vertices,
               DentFairOptions(mode=case.mode)).fix(case.dented[8], case.envelope)
    assert set(fills) == {"anisotropic", "isotropic", "triharmonic"}
    np.testing.assert_array_equal(kept_fill[0].points, fills[kept])


def test_dilate_takes_the_neighbourhood_maximum_and_skips_isolated_vertices():
    # A path 0-1-2-3 and isolated vertices 4 and 5 (empty rows, the last one at the end).
    adj = sp.csr_matrix((np.ones(6), ([0, 1, 1, 2, 2, 3], [1, 0, 2, 1, 3, 2])), shape=(6, 6))
    values = np.array([0.0, 0.2, 0.9, 0.0, 0.5, 0.3])
    keep = np.array([True, True, True, False, True, True])
    dense = adj.toarray()
    expected = [max(values[i], *(values[dense[i] > 0]), 0.0) if keep[i] else 0.0
                for i in range(6)]
    np.testing.assert_array_equal(_dilate(values, adj, keep), expected)


def test_guidance_fit_spans_one_ring_on_clean_regions_and_two_on_denoised(monkeypatch):
    """The guidance's whole-domain quadric fit: CLEAN_GUIDANCE_RINGS on a clean frame, the
    estimator's 2 rings on a denoised one (noise needs the wider patch)."""
    from dentfair_usd.core import cases
    from dentfair_usd.core import fairing as fairing_module
    from dentfair_usd.core.options import DentFairOptions
    from dentfair_usd.core.pipeline import DentFairer

    assert fairing_module.CLEAN_GUIDANCE_RINGS == 1
    real, rings = fairing_module.principal_curvatures, []

    def recording(points, topo, normals, vertices=None, *a, **k):
        if vertices is None:  # the whole-domain fit
            rings.append(k.get("rings", 2))
        return real(points, topo, normals, vertices, *a, **k)

    monkeypatch.setattr(fairing_module, "principal_curvatures", recording)
    for name, expected in (("neck_quad", 1), ("neck_quad_noisy", 2)):
        case = cases.make_case(name)
        rings.clear()
        result = DentFairer(case.face_vertex_counts, case.face_vertex_indices, case.n_vertices,
                            DentFairOptions(mode=case.mode)).fix(case.dented[0], case.envelope)
        assert result.n_seeds > 0
        assert rings == [expected], name

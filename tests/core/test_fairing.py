import numpy as np
import pytest

from dentfair_usd.core.fairing import (
    anisotropic_operator,
    anisotropic_weights,
    blend,
    explicit_fairing,
)
from dentfair_usd.core.normals import vertex_normals
from dentfair_usd.core.pipeline import remove_dents
from dentfair_usd.core.topology import MeshTopology

from .conftest import dented_cylinder, flat_sheet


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


def test_umbrella_weights_favour_edges_across_the_dent():
    p, topo = flat_sheet()
    n = vertex_normals(p, topo)
    t = np.tile([1.0, 0.0, 0.0], (len(p), 1))
    rows, cols = topo.umbrella_rows, topo.umbrella_indices
    f = anisotropic_weights(p, n, t, np.ones(len(p)), rows, cols, 0.01)
    along_x = np.abs(p[cols, 0] - p[rows, 0]) > 1e-9
    assert f.min() > 0
    assert f[along_x].min() > 50 * f[~along_x].max()
    op = anisotropic_operator(f, rows, cols, len(p), len(p))
    np.testing.assert_allclose(op @ np.ones(len(p)), 0.0, atol=1e-12)  # rows sum to zero


def test_explicit_fairing_moves_only_enveloped_vertices():
    p, topo = flat_sheet()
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
    p, topo = flat_sheet()
    rng = np.random.default_rng(2)
    d = p + 0.01 * rng.normal(size=p.shape)
    env = np.where(p[:, 0] > 0, 0.5, 0.0)
    x = blend(d, topo, env, 3, len(p))
    assert np.array_equal(x[env == 0], d[env == 0])
    assert not np.array_equal(x[env > 0], d[env > 0])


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


def test_the_analysis_confidence_scales_the_denoised_fill(neck, monkeypatch):
    """A denoised frame's analysis gives its seed confidence, and the fix scales the fill by
    the one the analysis carries (the temporal window's, with_confidence); a frame without a
    denoised fix has none, and with_confidence leaves it as it is."""
    import dentfair_usd.core.fairing as fairing
    from dentfair_usd.core.options import DentFairOptions

    options = DentFairOptions(temporal_window=5)
    regions = fairing.RegionCache(MeshTopology(len(neck.dented), neck.counts, neck.indices))
    clean = fairing.frame_analysis(neck.dented, neck.envelope, options, regions)
    assert clean.confidence is None and clean.with_confidence(0.5) is clean
    monkeypatch.setattr(fairing, "noise_state", lambda *a, **k: (1.0, False))
    noisy = fairing.frame_analysis(neck.dented, neck.envelope, options, regions)
    assert noisy.noisy.seeds.size > 0 and noisy.confidence == 1.0
    assert noisy.with_confidence(None) is noisy
    half = noisy.with_confidence(0.5)
    assert half.confidence == 0.5 and noisy.confidence == 1.0

    def fill(analysis):
        return fairing.dentfair_frame(neck.dented, neck.envelope, regions.topo, options,
                                      regions, half_widths=analysis.half_widths,
                                      analysis=analysis)[2]

    full = fill(noisy)
    assert np.abs(full).max() > 1e-3
    np.testing.assert_allclose(fill(half), 0.5 * full, rtol=1e-12, atol=1e-15)


def test_the_analysis_keeps_the_fronts_rings_for_the_zone_and_the_fix(neck, monkeypatch):
    """The analysis's advancing-front rings are the seeds' front_rings; frame_zone and the fix
    read them instead of computing them again."""
    import dentfair_usd.core.directions as directions
    import dentfair_usd.core.fairing as fairing
    from dentfair_usd.core.options import DentFairOptions

    options = DentFairOptions(temporal_window=5)
    regions = fairing.RegionCache(MeshTopology(len(neck.dented), neck.counts, neck.indices))
    analysis = fairing.frame_analysis(neck.dented, neck.envelope, options, regions)
    region, found = regions.get(neck.envelope > 0), analysis.clean
    sub = region.topology
    np.testing.assert_array_equal(found.ring, directions.front_rings(
        sub.umbrella_rows, sub.umbrella_indices, region.vertices.size, found.seeds))
    assert found.ring.max() > 3
    hw = analysis.half_widths[0]
    expected = fairing.frame_zone(neck.envelope, analysis, hw, options, regions)
    calls = []
    original = directions.front_rings
    monkeypatch.setattr(directions, "front_rings", lambda *a: calls.append(1) or original(*a))
    monkeypatch.setattr(fairing, "front_rings", directions.front_rings)
    zone = fairing.frame_zone(neck.envelope, analysis, hw, options, regions)
    np.testing.assert_array_equal(zone.membership, expected.membership)
    fairing.dentfair_frame(neck.dented, neck.envelope, regions.topo, options, regions,
                           half_widths=analysis.half_widths, analysis=analysis, zone=zone)
    assert calls == []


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


def test_a_frame_of_partial_noise_weight_blends_the_two_fixes(monkeypatch):
    """Light noise near a threshold: (1 - w) of the clean fix and w of the denoised one. The
    fill for the temporal window is the clean part's whole correction plus the denoised fill,
    each scaled alike; a clean frame under measurable light noise gives its correction too,
    and one without keeps none. Under light noise the clean fix differs from the plain one
    only by its fill's judge (``fills.LIGHT_NOISE_JUDGE``)."""
    from dentfair_usd.core import cases, fairing, fills

    case = cases.make_case("neck_tri")
    p = case.dented[5] + np.random.default_rng(3).normal(0.0, 1e-3, case.dented[5].shape)
    regions = fairing.RegionCache(case.topology)
    args = (p, case.envelope, case.topology, fairing.DentFairOptions(), regions)
    got = {}
    for w, light in ((0.0, False), (0.0, True), (1.0, True), (0.3, True)):
        monkeypatch.setattr(fairing, "_noise_state", lambda *a, s=(w, light): s)
        got[w, light] = fairing.dentfair_frame(*args)
    clean, lit, noisy = got[0.0, False], got[0.0, True], got[1.0, True]
    assert clean[2] is None and noisy[2] is not None
    np.testing.assert_allclose(lit[2], lit[0] - p, atol=1e-12)
    np.testing.assert_allclose(got[0.3, True][0], 0.7 * lit[0] + 0.3 * noisy[0], atol=1e-12)
    np.testing.assert_allclose(got[0.3, True][2], 0.7 * (lit[0] - p) + 0.3 * noisy[2],
                               atol=1e-12)
    monkeypatch.setattr(fills, "LIGHT_NOISE_JUDGE", 0)
    monkeypatch.setattr(fairing, "_noise_state", lambda *a: (0.0, True))
    np.testing.assert_array_equal(fairing.dentfair_frame(*args)[0], clean[0])
    np.testing.assert_array_equal(got[0.3, True][3], noisy[3])
    assert not np.allclose(clean[0], noisy[0])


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

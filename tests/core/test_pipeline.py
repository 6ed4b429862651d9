import numpy as np
import pytest

from dentfair_usd import DentFairer, remove_dents
from dentfair_usd.core.normals import vertex_normals
from dentfair_usd.core.options import DentFairOptions

from .conftest import dented_cylinder, normal_residual_ratio


@pytest.mark.parametrize("triangles", [False, True])
def test_dentfair_removes_a_dent(triangles):
    case = dented_cylinder(triangles=triangles)
    out = remove_dents(case.dented, case.counts, case.indices, case.envelope)
    assert normal_residual_ratio(case, out) < 0.05


def test_wrinkle_mode_removes_a_ridge():
    case = dented_cylinder(ridge=True)
    out = remove_dents(case.dented, case.counts, case.indices, case.envelope, mode="wrinkle")
    assert normal_residual_ratio(case, out) < 0.05


def test_laplacian_shrinks_the_band_and_dentfair_does_not(neck):
    """The paper's Figure 1b: plain smoothing shrinks the painted band of a neck."""
    away = (neck.envelope > 0.5) & (np.abs(neck.truth[:, 2] - 1.0) > 0.4)  # no dent here
    radius = {}
    for method in ("laplacian", "dentfair"):
        out = remove_dents(neck.dented, neck.counts, neck.indices, neck.envelope, method=method)
        radius[method] = np.linalg.norm(out[away, :2], axis=1)
    assert radius["laplacian"].max() < 1.0 - 0.005  # shrunk by more than 0.5 %
    assert np.abs(radius["dentfair"] - 1.0).max() < 1e-3
    assert normal_residual_ratio(neck, remove_dents(
        neck.dented, neck.counts, neck.indices, neck.envelope, method="laplacian")) > 1.0


@pytest.mark.parametrize("method", ["dentfair", "laplacian", "taubin"])
def test_envelope_zero_is_bit_for_bit_and_output_is_new_float64(neck, method):
    pts = neck.dented.astype(np.float32)
    out = remove_dents(pts, neck.counts, neck.indices, neck.envelope, method=method)
    assert out.dtype == np.float64 and out is not pts
    zero = neck.envelope == 0
    assert np.array_equal(out[zero], pts[zero].astype(np.float64))
    assert not np.array_equal(out[~zero], pts[~zero].astype(np.float64))


def test_empty_region_returns_the_input(neck):
    out = remove_dents(neck.dented, neck.counts, neck.indices, np.zeros(len(neck.dented)))
    assert np.array_equal(out, neck.dented)


def test_clean_surface_is_left_alone(neck):
    out = remove_dents(neck.truth, neck.counts, neck.indices, neck.envelope)
    assert np.array_equal(out, neck.truth)


def test_strength_scales_the_correction(neck):
    full = remove_dents(neck.dented, neck.counts, neck.indices, neck.envelope)
    half = remove_dents(neck.dented, neck.counts, neck.indices, neck.envelope, strength=0.5)
    np.testing.assert_allclose(half - neck.dented, 0.5 * (full - neck.dented), atol=1e-12)


def test_paper_finite_iterations_option_improves_the_dent(neck):
    out = remove_dents(neck.dented, neck.counts, neck.indices, neck.envelope, iterations=200)
    assert normal_residual_ratio(neck, out) < 0.9


def test_fairer_reuses_topology_across_frames(neck):
    fairer = DentFairer(neck.counts, neck.indices, len(neck.dented))
    a = fairer.fix(neck.dented, neck.envelope)
    b = fairer.fix(neck.dented, neck.envelope)
    assert np.array_equal(a.points, b.points)
    assert a.n_seeds > 0 and a.max_correction > 0.05
    assert len(fairer._regions._cache) == 1


def test_left_handed_flips_the_meaning_of_dent(neck):
    # With the winding read as left-handed the dent is a ridge: dent mode leaves the crest.
    out = remove_dents(neck.dented, neck.counts, neck.indices, neck.envelope, left_handed=True)
    normal = remove_dents(neck.dented, neck.counts, neck.indices, neck.envelope)
    assert not np.allclose(out, normal)


BAD = [
    (dict(points=np.zeros((5, 2))), "shape"),
    (dict(points="abc"), "shape"),
    (dict(counts=np.array([4.0])), "integers"),
    (dict(indices=np.array([0, 1, 2, 99])), "outside"),
    (dict(counts=np.array([3])), "sums to"),
    (dict(nan=True), "NaN"),
    (dict(envelope=np.ones(3)), "envelope"),
    (dict(envelope=np.full(4, 1.5)), r"\[0, 1\]"),
    (dict(envelope=np.full(4, np.nan)), "NaN"),
    (dict(mode="dents"), "mode"),
    (dict(method="smooth"), "method"),
    (dict(bogus=1), "unknown option"),
]


@pytest.mark.parametrize(("change", "message"), BAD)
def test_bad_input_raises_a_clear_value_error(change, message):
    pts = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
    args = dict(points=pts, counts=np.array([4]), indices=np.array([0, 1, 2, 3]),
                envelope=np.ones(4), mode="dent")
    extra = {}
    for key, value in change.items():
        if key == "nan":
            args["points"] = pts.copy()
            args["points"][2, 1] = np.nan
        elif key in ("method", "bogus"):
            extra[key] = value
        else:
            args[key] = value
    with pytest.raises(ValueError, match=message):
        remove_dents(args["points"], args["counts"], args["indices"], args["envelope"],
                     mode=args["mode"], **extra)


@pytest.mark.parametrize("fill", ["auto", "biharmonic", "carried", "curvature", "chord"])
def test_every_fill_improves_the_straight_neck(neck, fill):
    out = remove_dents(neck.dented, neck.counts, neck.indices, neck.envelope, fill=fill)
    assert normal_residual_ratio(neck, out) < (0.3 if fill == "chord" else 0.05)


def test_noise_is_not_taken_for_valleys(neck):
    """Scanner-like noise on a clean neck, eight draws: denoised, and where residual noise
    passes the seed test (it does on most draws: the test is at the noise's level, see
    NOISY_SOFT_COMPONENT) the fill stays within 1.5 noise sigmas and leaves the band as close
    to the cylinder as the denoising alone does; no draw is pushed off it."""
    sigma = 0.007
    fairer = DentFairer(neck.counts, neck.indices, len(neck.truth))
    seedless = DentFairer(neck.counts, neck.indices, len(neck.truth),
                          DentFairOptions(seed_threshold=1e9))
    away = neck.envelope == 1

    def off_cylinder(points):
        return np.abs(np.linalg.norm(points[away, :2], axis=1) - 1).mean()

    kept = []
    for draw in range(8):
        rng = np.random.default_rng(draw)
        noisy = neck.truth + rng.normal(0.0, sigma, neck.truth.shape) * (neck.envelope > 0)[:, None]
        result, bare = fairer.fix(noisy, neck.envelope), seedless.fix(noisy, neck.envelope)
        assert bare.n_seeds == 0
        if result.fill is not None:
            assert np.linalg.norm(result.fill, axis=1).max() < 1.5 * sigma
        assert off_cylinder(result.points) < 1.03 * off_cylinder(bare.points)
        kept.append(off_cylinder(result.points) / off_cylinder(noisy))
    # The band is smoothed toward the cylinder (0.42-0.50 of the noise's distance by draw).
    assert max(kept) < 0.55 and np.mean(kept) < 0.5


def test_auto_fill_on_a_denoised_region_is_the_carried_anisotropic_fill(neck):
    """Residual noise misleads the judge of fill="auto" (it picked the sagging isotropic fill
    on noisy necks): on a denoised region auto is the anisotropic biharmonic fill carrying the
    surroundings' curvature, which differs from the plain one on the tube."""
    rng = np.random.default_rng(7)
    noisy = neck.dented + rng.normal(0.0, 0.007, neck.dented.shape) * (neck.envelope > 0)[:, None]
    auto = remove_dents(noisy, neck.counts, neck.indices, neck.envelope)
    carried = remove_dents(noisy, neck.counts, neck.indices, neck.envelope, fill="carried")
    plain = remove_dents(noisy, neck.counts, neck.indices, neck.envelope, fill="biharmonic")
    np.testing.assert_array_equal(auto, carried)
    assert np.abs(auto - plain).max() > 1e-6
    assert normal_residual_ratio(neck, auto) < 0.5


@pytest.mark.parametrize("triangles", [False, True])
def test_noisy_result_keeps_corner_angles_closer_to_the_truth_than_the_input(triangles):
    """Noise moves vertices along the surface too; the result must not keep (or add to) that."""
    from dentfair_usd.core.metrics import angle_deviation, tangential_drift
    from dentfair_usd.core.topology import MeshTopology

    case = dented_cylinder(triangles=triangles)
    painted = (case.envelope > 0)[:, None]
    noisy = case.dented + np.random.default_rng(2).normal(0.0, 0.007, case.dented.shape) * painted
    out = remove_dents(noisy, case.counts, case.indices, case.envelope)
    topo = MeshTopology(len(noisy), case.counts, case.indices)
    before = angle_deviation(noisy[None], case.truth[None], case.envelope, topo)
    after = angle_deviation(out[None], case.truth[None], case.envelope, topo)
    assert after < 0.95 * before
    assert (tangential_drift(out[None], case.truth[None], case.envelope, topo)
            < tangential_drift(noisy[None], case.truth[None], case.envelope, topo))


def test_denoise_off_leaves_a_clean_looking_region_alone(neck):
    rng = np.random.default_rng(5)
    noisy = neck.truth + rng.normal(0.0, 0.007, neck.truth.shape) * (neck.envelope > 0)[:, None]
    out = remove_dents(noisy, neck.counts, neck.indices, neck.envelope, denoise="off")
    assert np.array_equal(out, noisy)


def test_normals_of_the_result_are_finite(neck):
    out = remove_dents(neck.dented, neck.counts, neck.indices, neck.envelope)
    assert np.all(np.isfinite(vertex_normals(out, neck.topo)))


@pytest.mark.parametrize("name", ["sphere_tri", "sphere_quad"])
def test_a_migrating_dent_does_not_pop(name):
    """Issue 4's temporal coherence: the fix of a dent that deepens and migrates over the
    frames must not jump from frame to frame (jitter ratio <= 1). The hard dent zone, which
    grew in whole rings, scored 10.7 on the triangulated sphere."""
    from dentfair_usd.core import metrics
    from dentfair_usd.core.cases import make_case

    case = make_case(name)
    fairer = DentFairer(case.face_vertex_counts, case.face_vertex_indices, case.n_vertices)
    fixed = np.stack([fairer.fix(d, case.envelope).points for d in case.dented])
    assert metrics.temporal_jitter_ratio(fixed, case.truth, case.dented, case.envelope) <= 1.0
    assert metrics.normal_residual_ratio(fixed, case.truth, case.dented, case.envelope,
                                         case.topology) < 0.2


@pytest.mark.parametrize("triangles", [False, True])
def test_a_wrinkle_on_a_wave_is_removed_and_the_wave_kept(triangles):
    """Issue 4's wavy case: a wrinkle across a travelling wave. Against the region's median
    only the crest's stretch of it was seeded and the zone took the whole region, flattening
    the wave: residual 1.41, worse than the input. Against the background curvature: 0.19-0.23;
    with the triharmonic fill where the curvature around the wrinkle varies: 0.042-0.046."""
    from dentfair_usd.core import metrics
    from dentfair_usd.core.cases import ridge_sheet

    case = ridge_sheet(triangles=triangles, wavy=True, n_frames=4)
    fairer = DentFairer(case.face_vertex_counts, case.face_vertex_indices, case.n_vertices,
                        DentFairOptions(mode="wrinkle"))
    fixed = np.stack([fairer.fix(d, case.envelope).points for d in case.dented])
    assert metrics.normal_residual_ratio(fixed, case.truth, case.dented, case.envelope,
                                         case.topology) < 0.1
    assert metrics.temporal_jitter_ratio(fixed, case.truth, case.dented, case.envelope) <= 1.0


@pytest.mark.parametrize("triangles", [False, True])
def test_a_wrinkle_on_a_noisy_wave_is_seeded_against_the_background(triangles):
    """With noise, some frames of the wave get no seed against the median; on a denoised
    surface the background is then taken over the whole region (4 frames, triangles: 0.752
    without it, 1.086 before the background, 0.306 with it). On quads the dent's half-width
    ran away on one frame (the profile never fell back over the wave's crest) and the zone
    took the whole region: 0.809 before the cap on a varying background, 0.320 with it."""
    from dentfair_usd.core import metrics
    from dentfair_usd.core.cases import ridge_sheet

    case = ridge_sheet(triangles=triangles, wavy=True, n_frames=4, noisy=True)
    fairer = DentFairer(case.face_vertex_counts, case.face_vertex_indices, case.n_vertices,
                        DentFairOptions(mode="wrinkle"))
    fixed = np.stack([fairer.fix(d, case.envelope).points for d in case.dented])
    assert metrics.normal_residual_ratio(fixed, case.truth, case.dented, case.envelope,
                                         case.topology) < 0.5


def test_window_parts_of_noisy_and_clean_frames():
    from dentfair_usd.core import cases

    noisy = cases.make_case("neck_tri_noisy")
    fairer = DentFairer(noisy.face_vertex_counts, noisy.face_vertex_indices, noisy.n_vertices,
                        DentFairOptions(mode=noisy.mode))
    res = fairer.fix(noisy.dented[0], noisy.envelope)
    assert fairer.windowed(noisy.envelope)
    assert res.n_seeds > 0 and res.fill is not None and res.steady is None
    painted = noisy.envelope > 0
    assert np.abs(res.fill[painted]).max() > 0 and not res.fill[~painted].any()
    # The fill is part of the correction, and the normals are the input's, unit, painted only.
    assert np.abs(res.fill).max() <= np.abs(res.points - noisy.dented[0]).max() * 1.5
    n = np.linalg.norm(res.fill_normals, axis=1)
    assert np.allclose(n[painted], 1.0) and not n[~painted].any()
    half = DentFairer(noisy.face_vertex_counts, noisy.face_vertex_indices, noisy.n_vertices,
                      DentFairOptions(mode=noisy.mode, strength=0.5))
    assert np.allclose(half.fix(noisy.dented[0], noisy.envelope).fill, 0.5 * res.fill)

    clean = cases.make_case("neck_tri")
    fairer = DentFairer(clean.face_vertex_counts, clean.face_vertex_indices, clean.n_vertices,
                        DentFairOptions(mode=clean.mode))
    res = fairer.fix(clean.dented[0], clean.envelope)
    # A clean frame: no fill, its whole correction for the window's pop test, the normals.
    assert res.n_seeds > 0 and res.fill is None and fairer.windowed(clean.envelope)
    np.testing.assert_array_equal(res.steady, res.points - clean.dented[0])
    n = np.linalg.norm(res.fill_normals, axis=1)
    assert np.allclose(n[clean.envelope > 0], 1.0) and not n[clean.envelope <= 0].any()
    explicit = DentFairer(noisy.face_vertex_counts, noisy.face_vertex_indices,
                          noisy.n_vertices, DentFairOptions(mode=noisy.mode, iterations=5))
    assert not explicit.windowed(noisy.envelope)
    got = explicit.fix(noisy.dented[0], noisy.envelope)
    assert got.fill is None and got.steady is None and got.fill_normals is None
    unwindowed = DentFairer(clean.face_vertex_counts, clean.face_vertex_indices,
                            clean.n_vertices, DentFairOptions(mode=clean.mode, temporal_window=0))
    assert not unwindowed.windowed(clean.envelope)
    assert unwindowed.fix(clean.dented[0], clean.envelope).steady is None


def test_a_denoised_frame_is_its_seedless_denoising_plus_its_fill():
    """The fill is the only part that depends on the seeds: what the temporal window leaves
    each frame (points - fill) is what the frame writes without any seed."""
    from dentfair_usd.core import cases

    case = cases.make_case("sphere_quad_noisy")
    kw = dict(mode=case.mode)
    seeded = DentFairer(case.face_vertex_counts, case.face_vertex_indices, case.n_vertices,
                        DentFairOptions(**kw))
    seedless = DentFairer(case.face_vertex_counts, case.face_vertex_indices, case.n_vertices,
                          DentFairOptions(seed_threshold=1e9, **kw))
    d = case.dented[3]
    res, bare = seeded.fix(d, case.envelope), seedless.fix(d, case.envelope)
    assert res.n_seeds > 0 and bare.n_seeds == 0 and bare.fill is None
    assert np.abs(res.fill).max() > 0.1 * np.abs(res.points - d).max()
    assert np.allclose(res.points - res.fill, bare.points, atol=1e-12)


def test_read_over_window_reads_the_confidences_and_the_half_widths_over_the_window():
    """Each analysis comes back with its soft seeds' confidence read over the window and the
    half-widths' trend beside it; samples without an analysis stay None."""
    from dentfair_usd.core.fairing import FrameAnalysis, PathState
    from dentfair_usd.core.pipeline import read_over_window
    from dentfair_usd.core.temporal import confidence_at, half_width_trends

    def analysis(confidence, seeded=True, width=3.0):
        state = PathState(None, None, None, np.zeros(2), np.zeros(2), 1.0,
                          np.array([0] if seeded else [], dtype=np.int64), np.ones(1), confidence)
        return FrameAnalysis(np.zeros((2, 3)), (1.0, False), None, state, (None, width))

    own = [analysis(0.6, width=3.0), analysis(1.0, width=3.2), None,
           analysis(0.4, seeded=False, width=3.1), analysis(0.2, width=3.6)]
    read, widths = read_over_window(own, 2)
    measured = [None if a is None else a.confidence for a in own]
    assert measured == [0.6, 1.0, None, None, 0.2]
    assert [None if a is None else a.confidence for a in read] == [
        confidence_at(measured, t, 2) for t in range(5)]
    assert read[0].confidence == pytest.approx((3 * 0.6 + 2 * 1.0) / 5)
    assert read[2] is None and read[3] is own[3]  # no seeds: nothing to read
    assert widths == half_width_trends(
        [(None, None) if a is None else a.half_widths for a in own], 2)
    assert [None if a is None else a.confidence for a in read_over_window(own, 0)[0]] == measured


def test_dent_centre_is_the_denoised_seeds_centroid_and_the_half_width_in_length():
    """What fill_reach reads: on a denoised frame, the seeds' centroid on the denoised copy and
    the half-width in rings times the edge length; None without a denoised fix or seeds."""
    from dentfair_usd.core.fairing import FrameAnalysis, PathState

    p = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 4.0, 0.0]])

    def analysis(seeds, width, denoised=True):
        state = PathState(p if denoised else None, None, None, np.zeros(3), np.zeros(3), 0.5,
                          np.array(seeds, dtype=np.int64), np.ones(len(seeds)), 1.0)
        return FrameAnalysis(np.zeros((3, 3)), (1.0, False), None if denoised else state,
                             state if denoised else None, (None, width))

    centre, size = analysis([0, 1, 2], 3.0).dent_centre
    np.testing.assert_allclose(centre, [2.0 / 3.0, 4.0 / 3.0, 0.0])
    assert size == pytest.approx(1.5)
    assert analysis([], 3.0).dent_centre is None
    assert analysis([0, 1], None).dent_centre is None
    assert analysis([0, 1], 3.0, denoised=False).dent_centre is None
    # On a real noisy neck the centroid lies on the groove's ring, near the tube's axis.
    from dentfair_usd.core import cases

    case = cases.bending_neck(noisy=True, n_frames=4)
    fairer = DentFairer(case.face_vertex_counts, case.face_vertex_indices, case.n_vertices)
    centre, size = fairer.analyse(case.dented[0], case.envelope).dent_centre
    groove = case.clean_dented[0] - case.truth[0]
    deep = np.linalg.norm(groove, axis=1) > 0.5 * np.linalg.norm(groove, axis=1).max()
    assert np.linalg.norm(centre - case.truth[0][deep].mean(axis=0)) < 0.3
    assert 0.05 < size < 1.0


def test_fix_sequence_is_the_per_frame_fix_through_the_temporal_window():
    """Each frame fixed with the dent's half-width, its soft seeds' confidence and its
    denoised fix's diffusion tensors read over the window (read_over_window), then
    filtered."""
    from dentfair_usd.core import cases
    from dentfair_usd.core.pipeline import read_over_window
    from dentfair_usd.core.temporal import filter_results, half_width_trends

    case = cases.baked_noise(cases.make_case("neck_tri_noisy"))
    frames = case.dented[:5]
    fairer = DentFairer(case.face_vertex_counts, case.face_vertex_indices, case.n_vertices,
                        DentFairOptions(mode=case.mode, temporal_window=2))
    got = fairer.fix_sequence(frames, case.envelope)
    analyses, widths = read_over_window([fairer.analyse(d, case.envelope) for d in frames], 2)
    assert widths == half_width_trends([fairer.half_widths(d, case.envelope) for d in frames],
                                       2)
    assert all(w[1] is not None for w in widths)  # the denoised fixes read one
    assert all(a.tensors is not None for a in analyses)
    per_frame = [fairer.fix(d, case.envelope, w, a)
                 for d, w, a in zip(frames, widths, analyses, strict=True)]
    assert np.array_equal(got, filter_results(per_frame, 2))
    # Read over the window, the tensors change the fix; a frame's own reproduce its fix.
    alone = [fairer.fix(d, case.envelope, w) for d, w in zip(frames, widths, strict=True)]
    assert not np.array_equal(got, filter_results(alone, 2))
    own_tensors = [fairer.fix(d, case.envelope, w, fairer.analyse(d, case.envelope)
                              .with_confidence(a.confidence))
                   for d, w, a in zip(frames, widths, analyses, strict=True)]
    assert all(np.array_equal(x.points, y.points) for x, y in zip(own_tensors, alone,
                                                                  strict=True))
    own = [fairer.fix(d, case.envelope) for d in frames]
    assert not np.array_equal(got, filter_results(own, 2))
    assert not np.array_equal(got, np.stack([r.points for r in per_frame]))
    off = DentFairer(case.face_vertex_counts, case.face_vertex_indices, case.n_vertices,
                     DentFairOptions(mode=case.mode, temporal_window=0))
    assert np.array_equal(off.fix_sequence(frames, case.envelope),
                          np.stack([r.points for r in own]))


def test_fix_sequence_averages_a_clean_frame_s_zone_over_the_window():
    """On a clean shot each frame is fixed with its zone averaged over the window, each
    sample's zone grown by its own half-width trend (DentFairer.zone, zone_average)."""
    from dentfair_usd.core import cases
    from dentfair_usd.core.temporal import (
        filter_results,
        half_width_trends,
        zone_average,
        zone_window,
    )

    case = cases.make_case("sphere_tri")
    frames = case.dented[:7]
    fairer = DentFairer(case.face_vertex_counts, case.face_vertex_indices, case.n_vertices,
                        DentFairOptions(mode=case.mode, temporal_window=3))
    got = fairer.fix_sequence(frames, case.envelope)
    analyses = [fairer.analyse(d, case.envelope) for d in frames]
    widths = half_width_trends([a.half_widths for a in analyses], 3)
    zones = [fairer.zone(case.envelope, a, w) for a, w in zip(analyses, widths, strict=True)]
    assert all(z is not None for z in zones) and zone_window(3) == 3
    mean = [zone_average(zones, t, 3) for t in range(len(frames))]
    per_frame = [fairer.fix(d, case.envelope, w, a, z)
                 for d, w, a, z in zip(frames, widths, analyses, mean, strict=True)]
    assert np.array_equal(got, filter_results(per_frame, 3))
    # The frame's own zone handed back is its own fix; the average moves it.
    own = [fairer.fix(d, case.envelope, w, a, z)
           for d, w, a, z in zip(frames, widths, analyses, zones, strict=True)]
    assert all(np.array_equal(o.points, fairer.fix(d, case.envelope, w).points)
               for o, d, w in zip(own, frames, widths, strict=True))
    assert not np.array_equal(got, filter_results(own, 3))


def test_soft_seeds_scale_the_fill_by_their_confidence(monkeypatch):
    """A denoised frame whose largest seed group is below NOISY_MIN_COMPONENT takes the
    groups down to NOISY_SOFT_COMPONENT, its fill scaled by their confidence."""
    from dentfair_usd.core import cases, fairing

    case = cases.baked_noise(cases.make_case("irregular_noisy"))
    d = case.dented[0]  # its valley's seed group has 10 vertices: confidence 3/5

    def fixed(**constants):
        for name, value in constants.items():
            monkeypatch.setattr(fairing, name, value)
        return DentFairer(case.face_vertex_counts, case.face_vertex_indices, case.n_vertices,
                          DentFairOptions(mode=case.mode)).fix(d, case.envelope)

    soft = fixed()
    hard = fixed(NOISY_SOFT_COMPONENT=fairing.NOISY_MIN_COMPONENT)
    full = fixed(NOISY_SOFT_COMPONENT=8, seed_confidence=lambda *args: 1.0)
    assert hard.n_seeds == 0 and hard.fill is None
    assert soft.n_seeds == full.n_seeds > 0
    np.testing.assert_allclose(soft.fill, 0.6 * full.fill, atol=1e-12)
    # What the fill does not move is the seedless frame's denoising.
    np.testing.assert_allclose(soft.points - soft.fill, hard.points, atol=1e-12)


@pytest.mark.parametrize("strength", [1.0, 0.5])
def test_unpainted_rows_keep_their_bits_even_negative_zero(neck, strength):
    """Envelope-0 rows come back bit for bit, the sign of a -0.0 included, at any strength."""
    points = neck.dented.copy()
    outside = np.flatnonzero(neck.envelope <= 0)
    points[outside[:5], 0] = -0.0
    fairer = DentFairer(neck.counts, neck.indices, len(points), DentFairOptions(strength=strength))
    res = fairer.fix(points, neck.envelope)
    assert res.n_seeds > 0
    assert np.array_equal(res.points[outside].view(np.uint64), points[outside].view(np.uint64))


def test_light_noise_does_not_turn_the_clean_fill_s_judge(monkeypatch):
    """The triangulated neck under noise of 0.01 % of its size is fixed mostly on the clean
    path (below the denoising thresholds; a quarter denoised). The judge read the noise for
    shape and kept the triharmonic fill (residual 0.29 with the quarter, 0.37 before it);
    reading the candidates' curvature averaged over an umbrella it keeps the anisotropic
    fill, as on the clean frame (0.022)."""
    from dentfair_usd.core import cases, fairing, fills, metrics

    case = cases.make_case("neck_tri")
    dented, truth = case.dented[5], case.truth[5]
    size = float(np.ptp(truth, axis=0).max())
    noisy = dented + np.random.default_rng(3).normal(0.0, 1e-4 * size, dented.shape) * (
        case.envelope > 0)[:, None]
    states = []
    real = fairing._noise_state
    monkeypatch.setattr(fairing, "_noise_state", lambda *a: states.append(real(*a)) or
                        states[-1])

    def residual() -> float:
        out = remove_dents(noisy, case.face_vertex_counts, case.face_vertex_indices,
                           case.envelope)
        return metrics.normal_residual_ratio(out[None], truth[None], noisy[None],
                                             case.envelope, case.topology)

    assert residual() < 0.05
    assert states[0][0] < 1.0 and states[0][1]  # the clean fix, under light noise
    monkeypatch.setattr(fills, "LIGHT_NOISE_JUDGE", 0)
    assert residual() > 0.2


def test_a_sphere_s_two_curvature_fills_blend_without_popping(monkeypatch):
    """On a clean quad sphere the two curvature fills' scores wander within a few per cent of
    each other over many frames; blended over a band of 5 % the blend's weight followed that
    wobble (jitter 0.61 over 20 frames), over 15 % it does not (0.19)."""
    from dentfair_usd.core import cases, fills, metrics

    case = cases.sphere_groove(False, n_frames=20, n_lat=40, n_lon=80)  # the hold-out's sphere

    def jitter() -> float:
        fairer = DentFairer(case.face_vertex_counts, case.face_vertex_indices, case.n_vertices,
                            DentFairOptions(mode=case.mode))
        out = np.asarray(fairer.fix_sequence(list(case.dented), case.envelope))
        return metrics.temporal_jitter_ratio(out, case.truth, case.dented, case.envelope)

    assert jitter() < 0.3
    monkeypatch.setattr(fills, "CURVATURE_FILL_BAND", 0.05)
    assert jitter() > 0.5

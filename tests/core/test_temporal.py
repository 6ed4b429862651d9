import numpy as np
import pytest

from dentfair_usd.core import temporal
from dentfair_usd.core.temporal import (
    TemporalWindow,
    confidence_at,
    end_weights,
    fill_reach,
    filter_results,
    filter_sequence,
    half_width_trend,
    half_width_trends,
    half_widths_at,
    pop_ratio,
    rotate_between,
    steadied_weights,
    steady_share,
    tensor_average,
    trend_weights,
    window_weights,
)


def _unit(v):
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def test_rotate_between_takes_a_to_b_and_keeps_lengths_and_angles():
    rng = np.random.default_rng(0)
    a, b = _unit(rng.normal(size=(50, 3))), _unit(rng.normal(size=(50, 3)))
    b[0] = a[0]  # the identity
    v = rng.normal(size=(50, 3))
    assert np.allclose(rotate_between(a, a, b), b)
    r = rotate_between(v, a, b)
    assert np.allclose(np.linalg.norm(r, axis=1), np.linalg.norm(v, axis=1))
    assert np.allclose(np.einsum("ij,ij->i", r, b), np.einsum("ij,ij->i", v, a))
    assert np.array_equal(rotate_between(v[:1], a[:1], a[:1]), v[:1])
    assert np.array_equal(rotate_between(np.zeros((3, 3)), a[:3], b[:3]), np.zeros((3, 3)))


def test_window_weights_are_triangular_and_renormalised_at_the_ends():
    assert np.allclose(window_weights(np.arange(-2, 3), 2), np.array([1, 2, 3, 2, 1]) / 9)
    assert np.allclose(window_weights(np.arange(0, 3), 2), np.array([3, 2, 1]) / 6)
    assert np.allclose(window_weights(np.array([0]), 0), [1.0])
    with pytest.raises(ValueError, match="within"):
        window_weights(np.array([-3, 0]), 2)
    # A reach narrows the triangle, continuously: 2 is the window's own, 0.5 reaches 1 sample.
    j = np.arange(-2, 3)
    assert np.allclose(window_weights(j, 2, 2.0), window_weights(j, 2))
    assert np.allclose(window_weights(j, 2, 0.5), np.array([0, 0.5, 1.5, 0.5, 0]) / 2.5)


def _shot(frames=9, n=40, seed=1):
    """Per-frame fixes, a part of them that pops from frame to frame, and flat normals."""
    rng = np.random.default_rng(seed)
    fixed = rng.normal(size=(frames, n, 3))
    part = np.zeros_like(fixed)
    part[:, : n // 2] = rng.normal(size=(frames, n // 2, 3))  # the other half: no part
    normals = np.broadcast_to(np.array([0.0, 0.0, 1.0]), (frames, n, 3)).copy()
    return fixed, part, normals


def test_end_weights_blend_a_linear_fit_with_the_cut_triangle():
    j = np.arange(-2, 3)
    assert np.allclose(end_weights(j, 0, 2), window_weights(j, 2))  # no shift: the triangle
    for at in (-2, -1, 1, 2):
        fit, cut = end_weights(j, at, 2, fit=1.0), end_weights(j, at, 2, fit=0.0)
        assert np.isclose(fit.sum(), 1.0) and np.isclose(fit @ j, at)  # a line, exactly
        assert np.allclose(cut[np.abs(j - at) <= 2], window_weights(j[np.abs(j - at) <= 2] - at,
                                                                     2))
        assert np.allclose(end_weights(j, at, 2), 0.5 * fit + 0.5 * cut)
    assert np.allclose(end_weights(j, -2, 2, fit=0.0), [3 / 6, 2 / 6, 1 / 6, 0.0, 0.0])
    with pytest.raises(ValueError, match="within"):
        end_weights(j, 3, 2)


def test_a_shots_ends_use_the_shifted_window():
    """Within K of an end a frame takes the 2 K + 1 samples there, weighted by end_weights;
    a part that changes linearly in time comes out closer to itself than the cut triangle
    leaves it (which lags it toward the middle)."""
    fixed, part, normals = _shot(frames=9)
    out = filter_sequence(fixed, part, normals, 2)
    for t, mid in ((0, 2), (1, 2), (7, 6), (8, 6)):
        w = end_weights(np.arange(-2, 3), t - mid, 2)
        expect = fixed[t] - part[t] + np.tensordot(w, part[mid - 2: mid + 3], axes=1)
        assert np.allclose(out[t], expect, atol=1e-6)
    ramp = np.linspace(0.0, 1.0, 9)[:, None, None] * np.ones((1, 4, 3))
    nz = np.tile([0.0, 0.0, 1.0], (9, 4, 1))
    got = filter_sequence(ramp, ramp, nz, 2)
    cut = np.array([window_weights(np.arange(-min(t, 2), 1 + min(8 - t, 2)), 2)
                    @ ramp[max(0, t - 2): t + 3, 0, 0] for t in range(9)])
    assert np.all(np.abs(got[:, 0, 0] - ramp[:, 0, 0]) <= np.abs(cut - ramp[:, 0, 0]) + 1e-12)
    assert np.abs(got[0, 0, 0] - ramp[0, 0, 0]) < 0.6 * np.abs(cut[0] - ramp[0, 0, 0])


def test_a_chunk_at_a_shots_end_with_its_context_matches_the_whole_shot():
    fixed, part, normals = _shot(frames=10)
    whole = filter_sequence(fixed, part, normals, 2)
    for times, keep in (([5, 6, 7, 8, 9], [8, 9]), ([0, 1, 2, 3, 4], [0])):
        win = TemporalWindow(times, keep, 2)
        got = {}
        for t in times:
            for i, pts, _ in win.push(t, fixed[t] if t in keep else None, part[t], normals[t]):
                got[i] = pts
        assert sorted(got) == keep
        assert all(np.array_equal(got[i], whole[i]) for i in got)


def test_half_width_zero_writes_the_per_frame_fix():
    fixed, part, normals = _shot()
    assert np.array_equal(filter_sequence(fixed, part, normals, 0), fixed)


def test_rows_without_a_part_stay_bit_for_bit_and_a_steady_part_is_kept():
    fixed, part, normals = _shot()
    out = filter_sequence(fixed, part, normals, 3)
    assert np.array_equal(out[:, 20:], fixed[:, 20:])
    steady = np.broadcast_to(np.array([0.1, -0.2, 0.3], dtype=np.float32), fixed.shape)
    assert np.allclose(filter_sequence(fixed, steady, normals, 3), fixed)
    assert np.array_equal(filter_sequence(fixed, np.zeros_like(fixed), normals, 3), fixed)


def test_the_part_is_triangle_weighted_and_stops_popping():
    fixed, part, normals = _shot(frames=12)
    out = filter_sequence(fixed, part, normals, 2)
    w = np.array([1, 2, 3, 2, 1]) / 9
    t = 5
    expect = fixed[t] - part[t] + np.tensordot(w, part[t - 2 : t + 3], axes=1)
    assert np.allclose(out[t], expect, atol=1e-6)

    def accel(x):
        return np.sqrt(np.mean((x[2:] - 2 * x[1:-1] + x[:-2]) ** 2))

    base = fixed - part
    assert accel(out - base) < 0.3 * accel(part)


def test_parts_are_turned_with_the_surface():
    """A part along the normal of a turning surface stays along its normal."""
    angles = np.linspace(0.0, 0.6, 5)
    normals = np.stack([np.array([[np.sin(a), 0.0, np.cos(a)]]) for a in angles])
    part = 0.1 * normals
    out = filter_sequence(part, part, normals, 2)
    assert np.allclose(out, part, atol=1e-6)


def test_chunk_with_its_context_matches_the_whole_shot():
    fixed, part, normals = _shot(frames=10)
    whole = filter_sequence(fixed, part, normals, 2)
    # Frames 4 and 5 kept, 2-3 and 6-7 pushed for context only (no points, as the runner does).
    win = TemporalWindow([2, 3, 4, 5, 6, 7], [4, 5], 2)
    got = {}
    for t in range(2, 8):
        for i, pts, changed in win.push(t, fixed[t] if t in (4, 5) else None, part[t],
                                        normals[t]):
            assert changed
            got[i] = pts
    assert sorted(got) == [4, 5]
    assert all(np.array_equal(got[i], whole[i]) for i in got)


def test_frames_without_a_part_count_as_zero():
    fixed, part, normals = _shot(frames=5)
    win = TemporalWindow(range(5), range(5), 1)
    got = {}
    for t in range(5):
        for i, pts, _ in win.push(t, fixed[t], part[t] if t != 2 else None, normals[t]):
            got[i] = pts
    zero = part.copy()
    zero[2] = 0.0
    assert all(np.array_equal(got[i], r) for i, r in enumerate(filter_sequence(fixed, zero,
                                                                                 normals, 1)))


def test_a_clean_frame_among_frames_with_parts_takes_part_with_its_correction():
    """The noise test's decision changes within the window: frames 0-3 give their whole
    correction as the part to average (light noise), frames 4-7 are clean and give it as
    their steady correction. With one correction on every frame, every frame's written
    correction is that one (counting the clean frames as zero halved it next to them and
    doubled theirs); with corrections that differ, it is what all given as parts give."""
    rng = np.random.default_rng(2)
    n, frames, k = 20, 8, 2
    source = rng.normal(size=(frames, n, 3))
    normals = np.tile([0.0, 0.0, 1.0], (n, 1))
    one = rng.normal(size=(n, 3))

    def run(corr):
        win = TemporalWindow(range(frames), range(frames), k)
        got = {}
        for t in range(frames):
            light = t < 4
            for i, pts, changed in win.push(t, source[t] + corr[t],
                                            corr[t] if light else None, normals,
                                            steady=None if light else corr[t]):
                assert changed
                got[i] = pts
        return np.stack([got[t] for t in range(frames)])

    same = run(np.broadcast_to(one, (frames, n, 3)))
    np.testing.assert_allclose(same - source, np.broadcast_to(one, same.shape), atol=1e-5)
    varying = one + 0.1 * rng.normal(size=(frames, n, 3))
    every = filter_sequence(source + varying, varying, np.broadcast_to(normals, varying.shape),
                            k)
    np.testing.assert_allclose(run(varying), every, atol=1e-5)


def test_a_window_without_parts_passes_the_fix_through_and_says_so():
    fixed, _, _ = _shot(frames=4)
    win = TemporalWindow(range(4), range(4), 2)
    got = [x for t in range(4) for x in win.push(t, fixed[t], None, None)]
    assert [c for _, _, c in got] == [False] * 4
    assert all(np.array_equal(p, fixed[i]) for i, p, _ in got)


def test_a_centre_without_normals_takes_its_neighbours_parts_unturned():
    """A frame without a fill of its own (not denoised) has no normals to turn toward."""
    angles = np.linspace(0.0, 0.6, 3)
    normals = np.stack([np.array([[np.sin(a), 0.0, np.cos(a)]]) for a in angles])
    part = 0.1 * normals
    fixed = np.zeros((3, 1, 3))
    win = TemporalWindow(range(3), [1], 1)
    out = [x for t in range(3)
           for x in win.push(t, fixed[t], None if t == 1 else part[t],
                             None if t == 1 else normals[t])]
    ((_, pts, changed),) = out
    assert changed
    assert np.allclose(pts, 0.25 * (part[0] + part[2]), atol=1e-6)


def test_frames_come_out_once_in_order_and_hold_a_bounded_window():
    fixed, part, normals = _shot(frames=30)
    win = TemporalWindow(range(30), range(30), 3)
    order = []
    for t in range(30):
        order += [i for i, _, _ in win.push(t, fixed[t], part[t], normals[t])]
        assert len(win._held) <= 2 * 3 + 1
    assert order == list(range(30))


def test_out_of_order_pushes_and_bad_settings_are_refused():
    fixed, part, normals = _shot(frames=3)
    win = TemporalWindow([0, 1, 2], [0, 1, 2], 1)
    with pytest.raises(ValueError, match="out of order"):
        list(win.push(1, fixed[1], part[1], normals[1]))
    with pytest.raises(ValueError, match="ascending"):
        TemporalWindow([0, 2, 1], [0], 1)
    with pytest.raises(ValueError, match="whole number"):
        TemporalWindow([0, 1], [0], -1)
    win = TemporalWindow([0], [0], 0)
    with pytest.raises(ValueError, match="without its points"):
        list(win.push(0, None, None, None))


def test_parts_on_their_rows_give_what_full_parts_give():
    fixed, part, _ = _shot(frames=7, n=40)
    rng = np.random.default_rng(3)
    normals = rng.normal(size=fixed.shape)
    normals /= np.linalg.norm(normals, axis=2, keepdims=True)
    rows = np.arange(20)  # where the parts are
    dense = filter_sequence(fixed, part, normals, 2)
    win = TemporalWindow(range(7), range(7), 2)
    got = {}
    for t in range(7):
        for i, pts, _ in win.push(t, fixed[t], part[t, rows], normals[t, rows], rows):
            got[i] = pts
    assert all(np.allclose(got[i], dense[i], atol=1e-6) for i in range(7))
    assert all(np.array_equal(got[i][20:], fixed[i][20:]) for i in range(7))


def test_filter_results_takes_frame_results_with_or_without_a_fill():
    from types import SimpleNamespace

    fixed, part, normals = _shot(frames=6)
    results = [SimpleNamespace(points=fixed[t], fill=None if t == 2 else part[t],
                               fill_normals=None if t == 2 else normals[t]) for t in range(6)]
    zero = part.copy()
    zero[2] = 0.0
    n = normals.copy()
    n[2] = 0.0
    assert np.array_equal(filter_results(results, 2), filter_sequence(fixed, zero, n, 2))


def test_steady_share_is_zero_along_a_smooth_trend_and_one_at_a_step():
    rng = np.random.default_rng(4)
    shape = rng.normal(size=(30, 3))
    j = np.arange(-5, 6)
    smooth = (1.0 + 0.1 * j + 0.02 * j**2)[:, None, None] * shape  # a dent growing smoothly
    assert steady_share(smooth, j) == 0.0
    step = smooth + np.where(j >= 1, 0.2, 0.0)[:, None, None] * shape[::-1]  # a switch
    assert steady_share(step, j) == 1.0
    assert steady_share(np.zeros((11, 30, 3)), j) == 0.0
    still = np.broadcast_to(shape, (11, 30, 3)).copy()
    still[5] += 1e-3 * shape  # one frame off a constant correction: no trend to follow
    assert steady_share(still, j) == 1.0


def test_pop_ratio_compares_the_sharpest_change_with_the_quadratic_trend():
    j = np.arange(-5, 6)
    shape = np.ones((1, 1, 3))
    quadratic = (0.3 * j**2)[:, None, None] * shape  # second difference 0.6 = its trend's
    assert pop_ratio(quadratic, j) == pytest.approx(1.0)
    kink = quadratic.copy()
    kink[5] -= 1.0  # one frame off: a second difference of 2.6 (the fitted trend moves a little)
    assert 3.5 < pop_ratio(kink, j) < 5.0
    assert pop_ratio(np.zeros((11, 1, 3)), j) == 0.0
    assert pop_ratio(np.ones((11, 1, 3)), j) == 0.0  # constant: nothing changes
    assert pop_ratio(np.ones((11, 1, 3)) + (j == 0)[:, None, None], j) > 40.0


@pytest.mark.parametrize("at", [0, 2, -4])
def test_trend_weights_reproduce_a_quadratic_in_time_at_the_frame(at):
    j = np.arange(-4, 5)
    w = trend_weights(j, at, 4)
    assert w.sum() == pytest.approx(1.0)
    q = 1.0 - 0.5 * j + 0.25 * j**2
    assert w @ q == pytest.approx(1.0 - 0.5 * at + 0.25 * at**2)
    if at != 0:  # off the centre a cubic is not reproduced: a fit, not an interpolation
        assert w @ j**3 != pytest.approx(at**3)
    with pytest.raises(ValueError, match="within"):
        trend_weights(j, 0, 3)


def test_steadied_weights_move_from_the_trend_to_the_triangle_over_their_ramp():
    j = np.arange(-5, 6)
    tri, trend = window_weights(j, 5), trend_weights(j, 0, 5)
    lo, hi = temporal.TRIANGLE_RAMP
    assert np.array_equal(steadied_weights(tri, trend, lo), trend)
    assert np.array_equal(steadied_weights(tri, trend, hi), tri)
    np.testing.assert_allclose(steadied_weights(tri, trend, 0.5 * (lo + hi)),
                               0.5 * (tri + trend))
    assert np.array_equal(steadied_weights(tri, trend, np.inf), tri)


def test_a_clean_window_averages_the_corrections_only_where_they_pop():
    rng = np.random.default_rng(5)
    n, k, frames = 30, 2, 9
    shape, normals = rng.normal(size=(n, 3)), np.tile([0.0, 0.0, 1.0], (n, 1))
    t = np.arange(frames)

    def run(parts, window=k):
        source = rng.normal(size=(n, 3))
        win = TemporalWindow(range(frames), range(frames), window)
        out = {}
        for i in range(frames):
            for time, pts, changed in win.push(i, source + parts[i], None, normals,
                                               steady=parts[i]):
                out[time] = (pts, changed, source + parts[time])
        return out

    smooth = (0.5 + 0.05 * t + 0.01 * t**2)[:, None, None] * shape
    for pts, changed, fixed in run(smooth).values():
        assert not changed and np.array_equal(pts, fixed)
    popped = smooth + np.where(t >= 4, 0.2, 0.0)[:, None, None] * shape[::-1]
    out = run(popped)
    assert out[4][1] and not np.allclose(out[4][0], out[4][2])
    # The frame moves toward its window's average: the triangle's, the trend's, or a blend,
    # by how sharply the corrections pop.
    j = np.arange(-k, k + 1)
    w = steadied_weights(window_weights(j, k), trend_weights(j, 0, k), pop_ratio(popped[2:7], j))
    avg = np.tensordot(w, popped[2:7], axes=1)
    share = steady_share(popped[2:7], j)
    assert 0.0 < share
    np.testing.assert_allclose(out[4][0], out[4][2] + share * (avg - popped[4]), atol=1e-5)
    # A shot shorter than 2 K + 1 samples is tested over the widest window it holds (9 of
    # them: K = 4), whatever K.
    short, four = run(popped, window=5), run(popped, window=4)
    assert any(changed for _, changed, _ in short.values())
    for t in short:
        np.testing.assert_allclose(short[t][0] - short[t][2], four[t][0] - four[t][2],
                                   atol=1e-6)


def test_half_width_trend_follows_a_line_and_ignores_a_few_readings_off_it():
    offsets = np.arange(-5, 6)
    line = 3.0 + 0.02 * offsets
    assert half_width_trend(list(line), offsets) == pytest.approx(3.0, abs=1e-12)
    # The frame at the window's first sample: the line there, not at the window's middle.
    assert half_width_trend(list(line), offsets + 5) == pytest.approx(2.9, abs=1e-12)
    off = line.copy()
    off[[1, 7]] += (0.3, -0.25)  # two frames whose seed sets changed
    assert half_width_trend(list(off), offsets) == pytest.approx(3.0, abs=1e-12)
    mean = np.average(off, weights=6 - np.abs(offsets))  # a weighted mean is pulled off it
    assert abs(mean - 3.0) > 0.01


def test_half_width_trend_stays_within_the_readings_and_skips_frames_without_one():
    assert half_width_trend([None, None], [-1, 0]) is None
    assert half_width_trend([None, 2.5, None], [-1, 0, 1]) == 2.5
    # Two readings: their line at the frame; extrapolated past them it is held at their range.
    assert half_width_trend([2.0, None, 3.0], [-1, 0, 1]) == pytest.approx(2.5)
    assert half_width_trend([2.0, 2.5, None, None], [-3, -2, -1, 0]) == 2.5
    with pytest.raises(ValueError):
        half_width_trend([1.0, 2.0], [0])


def test_half_width_trends_cut_the_window_at_the_run_s_ends_and_keep_each_path_apart():
    clean = [2.0 + 0.1 * t for t in range(8)]
    measured = [(c, None if t < 3 else 4.0) for t, c in enumerate(clean)]
    got = half_width_trends(measured, 2)
    assert len(got) == 8
    assert [g[0] for g in got] == pytest.approx(clean)  # a line is kept, ends included
    assert [g[1] for g in got] == [None, 4.0, 4.0, 4.0, 4.0, 4.0, 4.0, 4.0]
    # Each sample reads only its own window: a reading 3 samples away does not reach it.
    bumped = [(c + (1.0 if t == 7 else 0.0), d) for t, (c, d) in enumerate(measured)]
    assert half_width_trends(bumped, 2)[:5] == got[:5]
    assert half_width_trends(measured, 0) == measured
    # One sample's, read off only its window's readings (what the job's first pass holds).
    assert half_widths_at(measured[1:6], 2, 2) == got[3]
    assert half_widths_at(measured, 7, 2) == got[7]


def test_confidence_at_is_the_triangle_mean_of_the_seeded_samples_of_its_window():
    measured = [0.6, 0.6, 0.8, 1.0, None, 1.0, 1.0, 0.2, 1.0]
    # Sample 7's soft group, read over +-2: samples 5, 6, 7, 8 (weights 1, 2, 3, 2).
    assert confidence_at(measured, 7, 2) == pytest.approx((1.0 + 2.0 + 0.6 + 2.0) / 8.0)
    # A sample without seeds has none, and counts for nothing in its neighbours' windows.
    assert confidence_at(measured, 4, 2) is None
    assert confidence_at(measured, 3, 2) == pytest.approx((0.6 + 1.6 + 3.0 + 1.0) / 7.0)
    # Cut at the run's ends; a window of 0, or of one seeded sample, is the sample's own.
    assert confidence_at(measured, 0, 2) == pytest.approx((1.8 + 1.2 + 0.8) / 6.0)
    assert [confidence_at(measured, t, 0) for t in range(9)] == measured
    assert confidence_at([None, 0.4, None], 1, 1) == 0.4
    # Only the window is read (what the job's first pass holds about a sample).
    assert confidence_at(measured[5:9], 2, 2) == confidence_at(measured, 7, 2)


def test_fill_reach_reads_the_dent_s_speed_over_the_window():
    """The seeds' centroid moving ``v`` half-widths a sample: the window's fill reaches
    ``WINDOW_TRAVEL / v`` samples, all of it (None) where that is ``K`` or more, where the
    frame has no dent or too few samples of the window have one."""
    k = 5

    def moving(v, n=11, width=0.2):
        return [(np.array([v * width * t, 1.0, 0.0]), width) for t in range(n)]

    travel = temporal.WINDOW_TRAVEL
    assert fill_reach(moving(travel / 2.0), 5, k) == pytest.approx(2.0)
    assert fill_reach(moving(travel / 2.0), 0, k) == pytest.approx(2.0)  # at the run's start
    assert fill_reach(moving(travel / (k + 1)), 5, k) is None  # slow enough for all of it
    assert fill_reach(moving(0.0), 5, k) is None
    assert fill_reach(moving(100.0), 5, k) == temporal.MIN_REACH
    # A noisy centroid: the least-squares line of the seeded samples, gaps skipped.
    rng = np.random.default_rng(3)
    noisy = [(c + rng.normal(0.0, 0.02, 3), w) for c, w in moving(travel / 3.0)]
    noisy[4] = noisy[7] = None
    assert fill_reach(noisy, 5, k) == pytest.approx(3.0, rel=0.15)
    assert fill_reach(noisy, 4, k) is None  # no dent on the frame itself
    sparse = [None] * 11
    sparse[4:7] = moving(2.0)[4:7]
    assert fill_reach(sparse, 5, k) is None  # 3 seeded samples: fewer than SPEED_SAMPLES
    # Only the window is read (what the job's first pass holds about a sample).
    long = moving(travel / 2.0, n=30)
    assert fill_reach(long[10:21], 5, k) == fill_reach(long, 15, k)


def test_a_reach_moves_the_fill_average_toward_its_narrower_triangle():
    """A kept frame pushed with a reach: its parts' weights are the window's moved toward the
    reach's triangle by (K - reach) / (K - MIN_REACH), in the middle of a shot and at its
    end; K itself (or no reach) is the window as it was."""
    fixed, part, normals = _shot()
    k = 2

    def run(reach):
        win = TemporalWindow(range(9), range(9), k)
        out = {}
        for t in range(9):
            for i, pts, _ in win.push(t, fixed[t], part[t], normals[t], reach=reach.get(t)):
                out[i] = pts
        return out

    plain = run({})
    same = run({4: float(k), 8: float(k)})
    assert all(np.array_equal(same[t], plain[t]) for t in range(9))
    narrow = run({4: 1.5, 8: 1.5})
    share = (k - 1.5) / (k - temporal.MIN_REACH)
    for t, base in ((4, window_weights(np.arange(-2, 3), k)),
                    (8, end_weights(np.arange(-2, 3), 2, k))):  # the last 5 samples, at +2
        offsets = np.arange(-2, 3) if t == 4 else np.arange(-4, 1)
        w = (1 - share) * base + share * window_weights(offsets, 4, 1.5)
        lo = t - 2 if t == 4 else 4
        want = fixed[t] - part[t] + np.tensordot(w, part[lo:lo + 5], axes=1)
        np.testing.assert_allclose(narrow[t], want, atol=1e-6)  # the parts held in float32
    assert all(np.array_equal(narrow[t], plain[t]) for t in range(9) if t not in (4, 8))


def test_tensor_average_is_the_triangle_mean_on_the_frame_s_tangent_planes():
    from dentfair_usd.core.fem import diffusion_tensors

    z = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    x, y = np.array([[1.0, 0.0, 0.0]] * 2), np.array([[0.0, 1.0, 0.0]] * 2)
    across_x = diffusion_tensors(x, np.ones(2), z, 0.0)  # x x^T on the plane z = 0
    across_y = diffusion_tensors(y, np.ones(2), z, 0.0)
    tensors = [across_x, across_x, across_y, None, across_y]
    # Sample 1 over +-1: samples 0, 1, 2 with weights 1, 2, 1 (trace 1 already).
    got = tensor_average(tensors, 1, 1, z)
    np.testing.assert_allclose(got, 0.75 * across_x + 0.25 * across_y, atol=1e-15)
    # A sample without tensors has none and counts for nothing; alone, a sample's own.
    assert tensor_average(tensors, 3, 1, z) is None
    assert tensor_average(tensors, 4, 1, z) is across_y
    assert tensor_average(tensors, 2, 0, z) is across_y
    # Projected on the frame's tangent planes and scaled back to trace 1.
    tilted = np.array([[0.0, 0.6, 0.8], [0.0, 0.6, 0.8]])
    avg = tensor_average(tensors, 1, 1, tilted)
    np.testing.assert_allclose(np.einsum("mij,mj->mi", avg, tilted), 0.0, atol=1e-15)
    np.testing.assert_allclose(np.trace(avg, axis1=1, axis2=2), 1.0)
    # Only the window is read, and of it only the samples on the frame's region.
    np.testing.assert_array_equal(tensor_average(tensors[:3], 1, 1, z), got)
    np.testing.assert_allclose(tensor_average(tensors, 1, 1, z, keys=[7, 7, 8, None, 8]),
                               across_x, atol=1e-15)


def test_zone_average_weights_the_window_by_a_triangle_over_one_region():
    from dentfair_usd.core.zone import Zone

    m = [np.full(3, v) for v in (0.0, 1.0, 2.0, 3.0, 4.0)]
    zones = [Zone(7, m[0], 2.0), Zone(7, m[1], 2.1), Zone(7, m[2], 2.2), Zone(8, m[3], 2.3),
             None]
    # Weights 2, 3, 2 at t = 2 with half-width 2 (1 at the ends): sample 3 is another region,
    # sample 4 has none; the others renormalised. The rest of the zone is the sample's own.
    mean = temporal.zone_average(zones, 2, 2)
    assert np.allclose(mean.membership, (1 * 0 + 2 * 1 + 3 * 2) / 6)
    assert mean.key == 7 and mean.sigma == pytest.approx(2.2)  # on their line, as its own
    assert np.allclose(temporal.zone_average(zones, 0, 1).membership, (2 * 0 + 1 * 1) / 3)
    assert np.array_equal(temporal.zone_average(zones, 1, 0).membership, m[1])
    assert temporal.zone_average(zones, 4, 2) is None
    assert np.array_equal(temporal.zone_average(zones, 3, 2).membership, m[3])  # alone
    assert temporal.zone_window(5) == temporal.ZONE_WINDOW and temporal.zone_window(2) == 2
    assert temporal.zone_window(0) == 0


def test_zone_average_fits_the_hold_length_by_a_weighted_line():
    from dentfair_usd.core.zone import Zone

    def zones(sigmas):
        return [Zone(1, np.zeros(2), s) for s in sigmas]

    steady = zones([2.0 + 0.1 * j for j in range(9)])
    # A steadily widening dent keeps its own sigma wherever the window is cut (a mean of the
    # window would lag it toward the middle at the ends).
    for t in (0, 1, 4, 8):
        assert temporal.zone_average(steady, t, 4).sigma == pytest.approx(2.0 + 0.1 * t)
    # A step of the half-width trend is spread over the window instead of taken at once,
    # without overshooting it.
    step = [temporal.zone_average(zones([2.0] * 5 + [2.3] * 5), t, 4).sigma for t in range(10)]
    assert all(2.0 - 1e-12 <= s <= 2.3 + 1e-12 for s in step)
    assert 2.0 < step[3] < step[4] < step[5] < step[6] < 2.3
    assert np.max(np.abs(np.diff(step))) < 0.5 * 0.3
    # Only the zones of the sample's own region count, as for the membership.
    other = zones([2.0, 2.0, 2.0])
    other[0] = Zone(2, np.zeros(2), 9.0)
    assert temporal.zone_average(other, 1, 1).sigma == pytest.approx(2.0)

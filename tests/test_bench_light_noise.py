"""scripts/bench_light_noise.py: one cell of the light-noise table, and its rendering."""

from __future__ import annotations

import numpy as np

from ._scripts import load_script


def test_light_noise_is_denoised_and_fixed():
    """The triangulated neck with noise of 0.05 % of its size: below the first noise test, it
    used to take the clean path, whose fill judge read the noise for shape (1.751, worse than
    the input); both estimators now call it noise and it is fixed on a denoised copy."""
    with load_script("bench_light_noise") as bench:
        ratio, denoised = bench.score("neck_tri", 0.0005)
        assert denoised and ratio < 0.1
        clean, denoised = bench.score("neck_tri", 0.0)
        assert not denoised and clean < 0.02
        rows = {"neck_tri": [(0.01, 0.0)] * (len(bench.LEVELS) - 2) + [(0.1, 0.5), (0.2, 1.0)]}
        text = bench.render(rows, "t", markdown=True)
        assert "| neck_tri | 0.010 |" in text and "0.100 ~ | 0.200 D |" in text
        assert "| worst | 0.010 |" in text and np.isfinite(ratio)


def test_a_lightly_noisy_shot_is_denoised_on_every_frame():
    with load_script("bench_light_noise") as bench:
        ratio, jitter, denoised, blended, averaged, frames = bench.sequence("irregular", 0.0005)
        assert denoised == frames == 16 and blended == averaged == 0
        assert ratio < 0.1 and jitter < 1.0


def test_a_shot_under_the_lightest_noise_does_not_shimmer():
    """The triangulated sphere with noise of 0.01 % of its size on every frame: below both
    ramps, its clean fix followed the noise (jitter 12.97); measurable light noise now sends
    every frame's correction through the temporal window (1.02), and a quarter of every
    frame's fix comes from the denoised copy (0.96)."""
    with load_script("bench_light_noise") as bench:
        ratio, jitter, denoised, blended, averaged, frames = bench.sequence("sphere_tri", 0.0001)
        assert blended == frames == 16 and denoised == averaged == 0
        assert jitter < 1.0 and ratio < 0.1


def test_a_shot_far_from_the_origin_is_fixed_through_its_float32_steps():
    """The quad neck 3e4 from the origin, in float32 (steps of 2 % of an edge): the noise test
    calls 14 of its 20 frames lightly noisy and 6 clean. Its window counted the clean frames'
    corrections as zero beside the others' (residual 0.196, jitter 9.18); they now take part."""
    with load_script("bench_light_noise") as bench:
        ratio, jitter, floor, floor_jitter = bench.far("neck_quad", 3e4)
        assert ratio < 0.1 and jitter < 1.3
        assert 0.0 < floor < 0.02 and floor_jitter < 1.0

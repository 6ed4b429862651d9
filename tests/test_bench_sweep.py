"""scripts/bench_sweep.py: the generated family of cases and the scoring of one."""

from __future__ import annotations

import numpy as np
import pytest

from ._scripts import load_script


@pytest.fixture(scope="module")
def bench():
    with load_script("bench_sweep") as mod:
        yield mod


def test_sweep_has_every_case_once_and_noise_only_where_painted(bench):
    names = [name for name, _ in bench.sweep(only="sheet", noisy=True)]
    assert len(names) == 32 and len(set(names)) == 32
    cases = dict(bench.sweep(only="sheet", noisy=True))
    clean, noisy = cases["sheet d0.03 s0.06 a0.0 quad"], cases["sheet d0.03 s0.06 a0.0 quad noisy"]
    painted = clean["envelope"] > 0
    assert np.array_equal(noisy["dented"][~painted], clean["dented"][~painted])
    noise = noisy["dented"][painted] - clean["dented"][painted]
    assert np.sqrt(np.mean(noise**2)) == pytest.approx(bench.NOISE, rel=0.05)
    assert sum(1 for _ in bench.sweep(only="neck")) == 48


def test_score_of_a_bent_neck(bench):
    case = bench.neck(triangles=True, kappa=0.4, depth=0.12, sigma=0.12, z0=1.0)
    r = bench.score(case)
    # The Gaussian's far tail reaches the falloff, so even the truth misses a trace there.
    assert r["ideal"] < 1e-4 and r["outside"] == 0.0
    assert r["dentfair"] < 0.1 < r["taubin"] < r["laplacian"]


def test_wave_cases_keep_the_wrinkle_inside_the_envelope(bench):
    assert sum(1 for _ in bench.sweep(only="wave")) == 32
    case = bench.wave(triangles=False, wavelength=1.5, curvature=1.5, sigma=0.06, angle=1.0)
    moved = np.linalg.norm(case["dented"] - case["truth"], axis=1) > 0
    assert moved.any() and case["envelope"][moved].min() == 1.0
    # The truth is the wave: its height changes sign across the sheet.
    assert case["truth"][:, 2].min() < 0.0 < case["truth"][:, 2].max()
    r = bench.score(case)
    assert r["ideal"] < 1e-12 and r["outside"] == 0.0
    assert r["dentfair"] < 0.1 < r["laplacian"] < r["taubin"]


@pytest.mark.parametrize("curvature", [0.5, 1.5])
def test_a_wrinkle_across_a_steep_wave_takes_the_fill_that_follows_its_curvature(bench,
                                                                                  curvature):
    """On these two quad waves the first-difference judge preferred the biharmonic fill
    (0.168 and 0.435); the order-3 fill turns its curvature far less sharply at the fill's
    edge and is kept (curvature_kinks)."""
    case = bench.wave(triangles=False, wavelength=1.5, curvature=curvature, sigma=0.12,
                      angle=1.0)
    assert bench.score(case)["dentfair"] < 0.1

"""The noise test and the denoised copy (:mod:`dentfair_usd.core.noise`)."""

import numpy as np
import pytest

from dentfair_usd.core import synthetic
from dentfair_usd.core.normals import vertex_normals
from dentfair_usd.core.region import Region
from dentfair_usd.core.topology import MeshTopology

from .conftest import flat_sheet


def test_noise_level_separates_clean_from_noisy(neck):
    from dentfair_usd.core.noise import NOISE_THRESHOLD, noise_level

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
    from dentfair_usd.core.noise import (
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
    from dentfair_usd.core import noise

    assert noise.LIGHT_NOISE * (1.0 - noise.NOISE_BAND) >= noise.LIGHT_FLOOR
    assert noise.FIT_NOISE * (1.0 - noise.NOISE_BAND) >= noise.FIT_FLOOR


@pytest.mark.parametrize("umbrella, fit, weight, light", [
    (0.2, None, 1.0, True),  # heavy noise: the first estimator alone
    (0.005, None, 0.0, False),  # clean by the first: the second is not asked
    (0.016, 0.0004, 0.0, False),  # a clean alternating-diagonal sphere
    (0.016, 0.009, 1.0, True),  # light noise, above both thresholds
    (0.0105, 0.009, 0.5, True),  # halfway up the first ramp (0.009 to 0.012)
    (0.016, 0.0065, 0.25, True),  # a quarter up the second (0.006 to 0.008)
    (0.008, 0.004, 0.25, True),  # below the ramps, over both floors: a quarter denoised
    (0.0095, 0.0061, 0.25, True),  # a little up both ramps (0.17, 0.05): still a quarter
    (0.008, 0.002, 0.0, False),  # the fit under its floor
])
def test_noise_weight_ramps_up_to_the_light_noise_thresholds(monkeypatch, umbrella, fit, weight,
                                                             light):
    from dentfair_usd.core import noise

    asked = []
    monkeypatch.setattr(noise, "noise_level", lambda *a: umbrella)
    monkeypatch.setattr(noise, "fit_noise_level", lambda *a: asked.append(1) or fit)
    p, topo = flat_sheet()
    w = noise.noise_weight(p, topo, vertex_normals(p, topo), len(p))
    assert w == pytest.approx(weight)
    assert bool(asked) == (fit is not None)
    assert noise.is_noisy(p, topo, vertex_normals(p, topo), len(p)) == (weight == 1.0)
    state = noise.noise_state(p, topo, vertex_normals(p, topo), len(p))
    assert state[0] == pytest.approx(weight) and state[1] == light


@pytest.mark.parametrize("triangles", [False, True])
def test_cotan_average_keeps_a_flat_grid_where_it_is(triangles):
    from dentfair_usd.core.noise import cotan_average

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


def test_is_noisy_and_denoise_only_the_given_rows(neck):
    from dentfair_usd.core.noise import denoise, is_noisy

    noisy = neck.dented + np.random.default_rng(0).normal(0.0, 0.007, neck.dented.shape)
    n = len(noisy)
    assert not is_noisy(neck.dented, neck.topo, vertex_normals(neck.dented, neck.topo), n)
    assert is_noisy(noisy, neck.topo, vertex_normals(noisy, neck.topo), n)
    half = n // 2
    smooth = denoise(noisy, neck.topo, half)
    assert np.array_equal(smooth[half:], noisy[half:])
    rough = lambda p: is_noisy(p, neck.topo, vertex_normals(p, neck.topo), half)  # noqa: E731
    assert not rough(smooth)

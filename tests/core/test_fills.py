"""The converged fills of :mod:`dentfair_usd.core.fills` and ``fill="auto"``'s judge."""

import numpy as np
import pytest
import scipy.sparse as sp

from dentfair_usd.core import synthetic
from dentfair_usd.core.fem import (
    anisotropic_stiffness,
    diffusion_tensors,
    fem_triangles,
)
from dentfair_usd.core.fills import carried_biharmonic, evenly_curved, solve_fairing
from dentfair_usd.core.linalg import factor_spd
from dentfair_usd.core.normals import vertex_normals
from dentfair_usd.core.pipeline import remove_dents
from dentfair_usd.core.topology import MeshTopology

from .conftest import flat_sheet


def _trench(order):
    """A sheet with a straight trench along y: the fill must restore the plane."""
    p, topo = flat_sheet()
    d = p.copy()
    d[:, 2] -= 0.1 * np.exp(-0.5 * (p[:, 0] / 0.15) ** 2)
    n = vertex_normals(d, topo)
    t = np.tile([1.0, 0.0, 0.0], (len(p), 1))
    tris, w = fem_triangles(topo)
    k, mass = anisotropic_stiffness(d, tris, w, diffusion_tensors(t, np.ones(len(p)), n, 0.01))
    free = (np.abs(p[:, 0]) < 0.7) & (np.abs(p[:, 1]) < 0.9)
    return solve_fairing(k, mass, d, free, order), d, free


def test_factor_spd_solves_a_biharmonic_system_like_a_dense_solve():
    p, topo = flat_sheet(triangles=True)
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
    p, topo = flat_sheet()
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


def test_solve_fairing_hold_moves_between_free_and_fixed():
    x_free, d, free = _trench(2)
    p, topo = flat_sheet()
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
    from dentfair_usd.core.fem import fem_triangles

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
    from dentfair_usd.core.fills import curvature_fill

    p, d, topo, free, tris, w, iso = _sphere_patch()
    k, mass = anisotropic_stiffness(p, tris, w, iso)
    clean = curvature_fill(k, mass, p, free, topo, iso, tris, w)
    assert np.abs(np.linalg.norm(clean[free], axis=1) - 1).max() < 1e-3
    kd, md = anisotropic_stiffness(d, tris, w, iso)
    x = curvature_fill(kd, md, d, free, topo, iso, tris, w)
    before = np.abs(np.linalg.norm(d[free], axis=1) - 1).max()
    assert np.abs(np.linalg.norm(x[free], axis=1) - 1).max() < 0.5 * before


def test_curvature_fill_hold_moves_between_free_and_fixed():
    from dentfair_usd.core.fills import curvature_fill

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


def _across_latitude(p, n):
    """Diffusion tensors across the sphere patch's east-west groove (along the meridians)."""
    east = np.cross(np.tile([0.0, 0.0, 1.0], (len(p), 1)), p)
    north = np.cross(p, east / np.linalg.norm(east, axis=1, keepdims=True))
    return diffusion_tensors(north / np.linalg.norm(north, axis=1, keepdims=True),
                             np.ones(len(p)), n, 0.01)


def _off_sphere(x, free):
    return np.abs(np.linalg.norm(x[free], axis=1) - 1.0).max()


@pytest.mark.parametrize("anisotropic", [False, True])
def test_carried_biharmonic_keeps_a_sphere_where_order_two_sags(anisotropic):
    """Order 2 interpolates below a sphere's arc; carrying the surroundings' curvature keeps
    it (exactly with the isotropic operator on quads; with the anisotropic one, whose own
    curvature varies from vertex to vertex, with about 30 % less sag), and fills a dent
    closer to the sphere."""
    p, d, topo, free, tris, w, iso = _sphere_patch()
    tensors = _across_latitude(p, vertex_normals(p, topo)) if anisotropic else iso
    err = {}
    for name, src in (("clean", p), ("dented", d)):
        k, mass = anisotropic_stiffness(src, tris, w, tensors)
        err[name] = (_off_sphere(solve_fairing(k, mass, src, free, 2), free),
                     _off_sphere(carried_biharmonic(k, mass, src, free, topo), free))
    for plain, carried in err.values():
        assert carried < 0.8 * plain
    if not anisotropic:
        assert err["clean"][1] < 1e-4 < 1e-3 < err["clean"][0]
        assert err["dented"][1] < 0.3 * err["dented"][0]
    assert err["dented"][1] < 0.15 * _off_sphere(d, free)


def test_carried_biharmonic_is_order_two_where_the_surroundings_are_flat():
    """A dent of compact support inside the free set of a flat sheet: nothing to carry."""
    p, topo = flat_sheet()
    r2 = (p[:, 0] ** 2 + p[:, 1] ** 2) / 0.4**2
    d = p.copy()
    d[:, 2] -= 0.1 * np.clip(1.0 - r2, 0.0, None) ** 3
    t = np.tile([1.0, 0.0, 0.0], (len(p), 1))
    tris, w = fem_triangles(topo)
    up = np.tile([0.0, 0.0, 1.0], (len(p), 1))
    k, mass = anisotropic_stiffness(d, tris, w, diffusion_tensors(t, np.ones(len(p)), up, 0.1))
    free = (np.abs(p[:, 0]) < 0.7) & (np.abs(p[:, 1]) < 0.7)
    hold = np.where(free, 0.5, 0.0)
    plain = solve_fairing(k, mass, d, free, 2, hold)
    np.testing.assert_allclose(carried_biharmonic(k, mass, d, free, topo, hold), plain,
                               atol=1e-12)
    assert np.abs(plain[:, 2]).max() < 0.5 * np.abs(d[:, 2]).max()


def test_carried_biharmonic_without_surroundings_is_order_two():
    """A closed mesh free all over (held, so order 2 is regular) has nothing to carry from:
    the order-1 carrying system is singular, and the fill is plain order 2, finite."""
    p, c, i = synthetic.sphere(24, 48)
    topo = MeshTopology(len(p), c, i)
    tris, w = fem_triangles(topo)
    iso = diffusion_tensors(np.zeros_like(p), np.zeros(len(p)), vertex_normals(p, topo), 1.0)
    k, mass = anisotropic_stiffness(p, tris, w, iso)
    free, hold = np.ones(len(p), dtype=bool), np.full(len(p), 0.1)
    x = carried_biharmonic(k, mass, p, free, topo, hold)
    assert np.all(np.isfinite(x))
    np.testing.assert_allclose(x, solve_fairing(k, mass, p, free, 2, hold), atol=1e-12)


def test_carried_biharmonic_hold_moves_between_free_and_fixed():
    p, d, topo, free, tris, w, iso = _sphere_patch()
    k, mass = anisotropic_stiffness(d, tris, w, iso)
    free_move = np.abs(carried_biharmonic(k, mass, d, free, topo) - d).max()
    moves = [np.abs(carried_biharmonic(k, mass, d, free, topo, np.where(free, h, 0.0)) - d).max()
             for h in (1e3, 1e6, 1e12)]
    assert free_move > moves[0] > moves[1] > moves[2]
    assert moves[2] < 1e-6 * free_move


def test_curvature_kinks_spare_a_steady_change_of_curvature():
    """A fill's curvature that changes steadily (as a wave's does) has large first differences
    but no second ones; a step of curvature (a fill that stops following it) has both."""
    from dentfair_usd.core.fills import curvature_kinks, curvature_roughness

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


def test_smoothed_mean_curvature_averages_whole_umbrellas():
    """On a sphere the smoothed mean curvature is the fit's (a constant averages to itself);
    on a noisy sheet one umbrella average takes the curvature's spread down (the 2-ring fit's
    own estimates are correlated: by a third), and at the asked vertices it is exactly the
    mean of the fit over each closed umbrella."""
    from dentfair_usd.core.curvature import principal_curvatures
    from dentfair_usd.core.fills import smoothed_mean_curvature

    p, c, i = synthetic.sphere(24, 48, 1.0)
    topo = MeshTopology(len(p), c, i)
    band = np.flatnonzero(np.abs(p[:, 2]) < 0.5)
    h0 = smoothed_mean_curvature(p, topo, band)
    h1 = smoothed_mean_curvature(p, topo, band, 1)
    np.testing.assert_allclose(h1[band], h0[band], rtol=1e-3)
    assert np.all(h1[np.setdiff1d(np.arange(len(p)), topo.adjacency[band].indices)] == 0.0)

    q, topo = flat_sheet()
    q = q + np.random.default_rng(0).normal(0.0, 0.002, q.shape) * [0.0, 0.0, 1.0]
    inner = np.flatnonzero(np.abs(q[:, :2]).max(axis=1) < 0.6)
    rough, smooth = (smoothed_mean_curvature(q, topo, inner, s)[inner] for s in (0, 1))
    assert np.std(smooth) < 0.8 * np.std(rough)
    k1, k2, _, _ = principal_curvatures(q, topo, vertex_normals(q, topo), np.arange(len(q)))
    umbrella = topo.adjacency[inner] + sp.csr_matrix(
        (np.ones(inner.size), (np.arange(inner.size), inner)), shape=(inner.size, len(q)))
    np.testing.assert_allclose(smooth, umbrella @ (0.5 * (k1 + k2)) / umbrella.sum(axis=1).A1,
                               rtol=1e-9, atol=1e-12)


def test_curvature_roughness_with_smoothing_reads_shape_through_light_noise():
    """A sagging fill against an even one, both under the same noise of a twentieth of the
    sag: averaged over an umbrella first, the judge tells them apart by far more than as
    fitted, where the noise's roughness swamps the sag's; without smoothing it is the
    unsmoothed score."""
    from dentfair_usd.core.fills import curvature_roughness

    p, c, i = synthetic.sheet(41, 41, 2.0)
    topo = MeshTopology(len(p), c, i)
    r = np.linalg.norm(p[:, :2], axis=1)
    free = r < 0.5
    sag = p.copy()
    sag[:, 2] = -0.01 * np.clip(1.0 - (r / 0.5) ** 2, 0.0, None) ** 2
    noise = np.random.default_rng(1).normal(0.0, 0.0005, len(p))
    noisy_even, noisy_sag = p.copy(), sag.copy()
    noisy_even[:, 2] += noise
    noisy_sag[:, 2] += noise
    for s in (0, 1):
        assert curvature_roughness(noisy_sag, topo, free, s) > curvature_roughness(
            noisy_even, topo, free, s)
    gain = [curvature_roughness(noisy_sag, topo, free, s) / curvature_roughness(
        noisy_even, topo, free, s) for s in (0, 1)]
    assert gain[1] > 1.5 * gain[0]
    assert curvature_roughness(sag, topo, free, 0) == curvature_roughness(sag, topo, free)


def test_fill_scores_prefer_the_even_fill_and_drop_diverging_ones():
    from dentfair_usd.core.fills import fill_scores, move_bound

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


def test_auto_fill_builds_the_curvature_fill_only_when_the_isotropic_fill_wins(neck, monkeypatch):
    import dentfair_usd.core.fills as fills  # where converged_fill looks them up

    calls = []
    real = fills.curvature_fill
    monkeypatch.setattr(fills, "curvature_fill", lambda *a, **k: calls.append(1) or real(*a, **k))
    scores = []
    real_scores = fills.fill_scores
    monkeypatch.setattr(fills, "fill_scores",
                        lambda *a, **k: scores.append(real_scores(*a, **k)) or scores[-1])
    remove_dents(neck.dented, neck.counts, neck.indices, neck.envelope, curvature_guidance=0.0)
    # A neck: the anisotropic fill is the smoother one, so no curvature fill is built. (Without
    # the guidance fit there is no surface curvature, so the isotropic fill is always judged.)
    assert len(scores) == 1 and scores[0][0] < scores[0][1]  # one call: both linear fills
    assert calls == []
    # Forcing the isotropic fill to look smoother brings both curvature fills in (the
    # operator's own curvature and the quadric fit's).
    answers = iter([[1.0, 0.0], [0.5, 0.6]])
    monkeypatch.setattr(fills, "fill_scores", lambda *a, **k: next(answers))
    remove_dents(neck.dented, neck.counts, neck.indices, neck.envelope, curvature_guidance=0.0)
    assert calls == [1, 1]


def test_soft_choice_blends_two_fills_continuously_in_their_scores():
    from dentfair_usd.core.fills import soft_choice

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
    from dentfair_usd.core.fills import curvature_fill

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


@pytest.mark.parametrize("case_name, built", [("wavy_quad", True), ("sphere_quad", False)])
def test_auto_builds_the_triharmonic_fill_only_where_the_curvature_varies(
        monkeypatch, case_name, built):
    """On the wave the fitted curvature around the wrinkle varies and the order-3 fill is a
    candidate; on the sphere it is constant and the order-3 fill (which sags there yet can look
    as even to the judge) is not built."""
    from dentfair_usd.core import cases, fills
    from dentfair_usd.core.options import DentFairOptions
    from dentfair_usd.core.pipeline import DentFairer

    orders = []
    original = fills.solve_fairing

    def recording(stiffness, mass, points, free, order=2, hold=None, key=None):
        orders.append(order)
        return original(stiffness, mass, points, free, order, hold, key)

    monkeypatch.setattr(fills, "solve_fairing", recording)
    case = cases.make_case(case_name)
    fairer = DentFairer(case.face_vertex_counts, case.face_vertex_indices, case.n_vertices,
                        DentFairOptions(mode=case.mode))
    fairer.fix(case.dented[8], case.envelope)
    assert orders[:2] == [2, 2]  # the anisotropic and isotropic biharmonic fills
    assert (3 in orders) is built


def test_evenly_curved_compares_the_fill_with_the_surroundings_curvature():
    from dentfair_usd.core.fills import EVEN_FILL

    p, topo = flat_sheet()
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


def test_auto_keeps_an_evenly_curved_anisotropic_fill_as_the_judge_would(monkeypatch):
    """A ring dent on a cylinder: the anisotropic fill is as evenly curved as the cylinder, so
    fill="auto" builds no other fill, and returns exactly what the full judge returns."""
    from dentfair_usd.core import fairing, fills
    from dentfair_usd.core.pipeline import DentFairer

    p, c, i = synthetic.cylinder(96, 61, 1.0, 2.0)
    topo = MeshTopology(len(p), c, i)
    z, h = p[:, 2], 2.0 / 60
    envelope = np.clip((12.5 * h - np.abs(z - 1.0)) / (4 * h), 0.0, 1.0)
    dented = p - (0.05 * np.exp(-0.5 * ((z - 1.0) / (2.5 * h)) ** 2))[:, None] * \
        vertex_normals(p, topo)
    calls, orders = [], []
    fill, solve = fills.converged_fill, fills.solve_fairing

    def recording_fill(*args, **kwargs):
        calls.append(args)
        return fill(*args, **kwargs)

    def recording_solve(stiffness, mass, points, free, order=2, hold=None, key=None):
        orders.append(order)
        return solve(stiffness, mass, points, free, order, hold, key)

    monkeypatch.setattr(fairing, "converged_fill", recording_fill)
    monkeypatch.setattr(fills, "solve_fairing", recording_solve)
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
    from dentfair_usd.core import cases, fairing, fills
    from dentfair_usd.core.options import DentFairOptions
    from dentfair_usd.core.pipeline import DentFairer

    calls, fill = [], fills.converged_fill
    monkeypatch.setattr(fairing, "converged_fill",
                        lambda *a, **k: calls.append(a) or fill(*a, **k))
    case = cases.make_case("sphere_quad")
    DentFairer(case.face_vertex_counts, case.face_vertex_indices, case.n_vertices,
               DentFairOptions(mode=case.mode)).fix(case.dented[4], case.envelope)
    args = calls[0]
    built = []
    real = fills.curvature_fill
    monkeypatch.setattr(fills, "curvature_fill",
                        lambda *a, **k: built.append(k.get("mean_curvature")) or real(*a, **k))
    with_surface = fill(*args).points
    assert len(built) == 2 and built[1] is not None  # the judge did build the curvature fills
    again = fill(*args[:-1], None, rings=fairing.CLEAN_GUIDANCE_RINGS).points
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
    from dentfair_usd.core import cases, fairing
    from dentfair_usd.core import fills as fills_module
    from dentfair_usd.core.options import DentFairOptions
    from dentfair_usd.core.pipeline import DentFairer

    fills, kept_fill = {}, []
    solve, fill = fills_module.solve_fairing, fills_module.converged_fill

    def recording_solve(stiffness, mass, points, free, order=2, hold=None, key=None):
        out = solve(stiffness, mass, points, free, order, hold, key)
        fills["triharmonic" if order == 3 else
              "isotropic" if "anisotropic" in fills else "anisotropic"] = out
        return out

    answers = iter([[1.0, 0.5], [0.6, 0.6, tri_score]])
    monkeypatch.setattr(fills_module, "solve_fairing", recording_solve)
    monkeypatch.setattr(fills_module, "fill_scores", lambda *a, **k: next(answers))
    monkeypatch.setattr(fills_module, "curvature_kinks",
                        lambda points, *a: tri_kinks if points is fills["triharmonic"] else 1.0)
    monkeypatch.setattr(fairing, "converged_fill",
                        lambda *a, **k: kept_fill.append(fill(*a, **k)) or kept_fill[-1])
    case = cases.make_case("wavy_quad")
    DentFairer(case.face_vertex_counts, case.face_vertex_indices, case.n_vertices,
               DentFairOptions(mode=case.mode)).fix(case.dented[8], case.envelope)
    assert set(fills) == {"anisotropic", "isotropic", "triharmonic"}
    np.testing.assert_array_equal(kept_fill[0].points, fills[kept])

"""Ground-truth dent cases: valid meshes, a real dent inside the envelope's core."""

from __future__ import annotations

import numpy as np
import pytest

from dentfair_usd.core import cases
from dentfair_usd.core.normals import face_areas, vertex_normals


@pytest.fixture(scope="module")
def all_cases() -> dict[str, cases.DentCase]:
    return {c.name: c for c in cases.all_cases()}


def test_registry_names(all_cases):
    assert set(all_cases) == set(cases.CASE_NAMES)
    assert len(cases.CASE_NAMES) == len(set(cases.CASE_NAMES)) == 18
    for base in ("neck", "ridge", "wavy", "sphere"):
        for kind in ("quad", "tri"):
            assert f"{base}_{kind}" in all_cases and f"{base}_{kind}_noisy" in all_cases
    assert "irregular" in all_cases and "irregular_noisy" in all_cases
    assert [c.name for c in cases.all_cases(["neck_*", "irr*noisy"])] == [
        "neck_quad", "neck_quad_noisy", "neck_tri", "neck_tri_noisy", "irregular_noisy"
    ]
    with pytest.raises(ValueError, match="unknown case"):
        cases.make_case("teapot")


def test_shapes_sizes_and_flags(all_cases):
    for c in all_cases.values():
        assert 10 <= c.n_frames <= 30, c.name
        assert 1000 <= c.n_vertices <= 6000, c.name
        assert c.truth.shape == c.dented.shape == c.clean_dented.shape == (
            c.n_frames, c.n_vertices, 3
        )
        assert c.envelope.shape == (c.n_vertices,)
        assert np.all(np.isfinite(c.truth)) and np.all(np.isfinite(c.dented))
        assert c.noisy == c.name.endswith("_noisy")
        assert c.mode == ("wrinkle" if c.name.startswith(("ridge", "wavy")) else "dent")
        counts = set(np.unique(c.face_vertex_counts).tolist())
        assert counts == ({3} if c.triangles else {4}), c.name
        assert c.triangles == ("_tri" in c.name or c.irregular)


def test_topology_is_a_valid_oriented_manifold(all_cases):
    for c in all_cases.values():
        topo = c.topology
        assert c.face_vertex_indices.min() >= 0
        assert c.face_vertex_indices.max() < c.n_vertices
        assert np.all(np.bincount(c.face_vertex_indices, minlength=c.n_vertices) > 0)
        # Every undirected edge is used by one or two faces, each direction at most once:
        # a manifold with consistent winding.
        a = c.face_vertex_indices
        b = a[topo.corner_next]
        directed = np.unique(a * c.n_vertices + b, return_counts=True)[1]
        assert directed.max() == 1, c.name
        uses = np.bincount(topo.corner_edge, minlength=topo.n_edges)
        assert uses.min() >= 1 and uses.max() <= 2, c.name
        assert face_areas(c.truth[0], topo).min() > 1e-6, c.name


def test_envelope_range_core_and_zero_far_away(all_cases):
    for c in all_cases.values():
        e = c.envelope
        assert e.min() >= 0.0 and e.max() <= 1.0
        assert 0.1 < np.mean(e == 0.0) < 0.9, c.name  # much of the mesh unpainted
        assert np.mean(e == 1.0) > 0.05, c.name
        # Open borders are never painted (where every smoother is at its worst).
        assert np.all(e[c.topology.boundary_vertices] == 0.0), c.name
        # A smooth falloff: some vertices strictly between 0 and 1.
        assert np.mean((e > 0) & (e < 1)) > 0.05, c.name


def test_dent_lies_inside_the_envelope_core(all_cases):
    for c in all_cases.values():
        moved = np.any(np.linalg.norm(c.clean_dented - c.truth, axis=-1) > 0, axis=0)
        assert moved.any(), c.name
        assert np.all(c.envelope[moved] == 1.0), c.name
        if not c.noisy:
            np.testing.assert_array_equal(c.dented, c.clean_dented)


def test_displacement_along_truth_normal_with_the_mode_sign(all_cases):
    for c in all_cases.values():
        for f in (0, c.n_frames - 1):
            d = c.clean_dented[f] - c.truth[f]
            n = vertex_normals(c.truth[f], c.topology)
            h = np.einsum("ij,ij->i", d, n)
            big = np.linalg.norm(d, axis=1) > 0.2 * np.abs(h).max()
            # Parallel to the mesh's own vertex normal: winding agrees with the analytic normal.
            cos = h[big] / np.linalg.norm(d[big], axis=1)
            sign = 1.0 if c.mode == "wrinkle" else -1.0
            assert np.all(sign * cos > 0.995), (c.name, f, cos.min(), cos.max())


def test_dent_deepens_and_migrates(all_cases):
    for name in ("neck_quad", "ridge_quad", "wavy_tri", "sphere_quad", "irregular"):
        c = all_cases[name]
        h = np.linalg.norm(c.clean_dented - c.truth, axis=-1)
        assert h[-1].max() > 1.3 * h[0].max(), name
        first, last = h[0].argmax(), h[-1].argmax()
        edge = np.linalg.norm(c.truth[0][c.topology.edges[:, 0]]
                              - c.truth[0][c.topology.edges[:, 1]], axis=1).mean()
        assert np.linalg.norm(c.truth[0][first] - c.truth[0][last]) > 2 * edge, name
        # Frame to frame the dent moves a fraction of its width, not jumps.
        assert np.abs(np.diff(h, axis=0)).max() < 0.5 * h.max(), name


def test_neck_is_a_unit_tube_that_bends_progressively(all_cases):
    c = all_cases["neck_quad"]
    t0 = c.truth[0]
    np.testing.assert_allclose(np.hypot(t0[:, 0], t0[:, 1]), 1.0, atol=1e-12)
    np.testing.assert_allclose([t0[:, 2].min(), t0[:, 2].max()], [0.0, 6.0], atol=1e-12)
    # Far end ring (arc length 6): its centroid follows the arc of curvature kappa.
    n_along = 61
    for f, kappa in ((c.n_frames // 2, 0.35 * (c.n_frames // 2) / (c.n_frames - 1)),
                     (c.n_frames - 1, 0.35)):
        ring = c.truth[f][n_along - 1 :: n_along]
        expect = [(1 - np.cos(6 * kappa)) / kappa, 0.0, np.sin(6 * kappa) / kappa]
        np.testing.assert_allclose(ring.mean(axis=0), expect, atol=1e-9)
        # Cross-sections stay unit circles (rigid rings).
        np.testing.assert_allclose(np.linalg.norm(ring - ring.mean(axis=0), axis=1), 1.0,
                                   atol=1e-9)
    quad, tri = all_cases["neck_quad"], all_cases["neck_tri"]
    np.testing.assert_array_equal(quad.truth, tri.truth)
    np.testing.assert_array_equal(quad.dented, tri.dented)


def test_surfaces_lie_on_their_analytic_truth(all_cases):
    s = all_cases["sphere_tri"].truth
    np.testing.assert_allclose(np.linalg.norm(s, axis=-1), 1.0, atol=1e-12)
    r = all_cases["ridge_quad"].truth
    assert np.all(r[..., 2] == 0.0)
    w = all_cases["wavy_quad"].truth
    np.testing.assert_array_equal(w[..., :2], r[..., :2])
    u = np.linspace(0.0, 1.0, len(w))[:, None]
    np.testing.assert_allclose(
        w[..., 2], (0.15 + 0.15 * u) * np.sin(2 * np.pi / 3 * w[..., 0] + 0.8 * u), atol=1e-12
    )
    ir = all_cases["irregular"].truth
    amp = np.linspace(0.1, 0.3, len(ir))[:, None]
    np.testing.assert_allclose(ir[..., 2], amp * 0.5 * (ir[..., 0] ** 2 - ir[..., 1] ** 2),
                               atol=1e-12)


def test_noise_level_and_reproducibility(all_cases):
    for name, c in all_cases.items():
        if not c.noisy:
            continue
        lo, hi = c.truth[0].min(axis=0), c.truth[0].max(axis=0)
        sigma = 0.002 * np.linalg.norm(hi - lo)
        noise = c.dented - c.clean_dented
        assert np.std(noise) == pytest.approx(sigma, rel=0.03), name
        assert abs(noise.mean()) < 0.05 * sigma, name
        again = cases.make_case(name)
        np.testing.assert_array_equal(again.dented, c.dented)
        np.testing.assert_array_equal(again.clean_dented, all_cases[name[:-6]].dented)
    a = all_cases["neck_quad_noisy"].dented - all_cases["neck_quad"].dented
    b = all_cases["neck_tri_noisy"].dented - all_cases["neck_tri"].dented
    assert not np.array_equal(a, b)  # each case its own realisation


def test_bump_profile_is_compact_smooth_gaussian():
    sigma = 0.3
    x = np.linspace(-2.0, 2.0, 4001)
    g = cases.bump_profile(x, sigma)
    assert cases.bump_profile(np.array([0.0]), sigma)[0] == 1.0
    assert np.all(g[np.abs(x) >= 3.5 * sigma] == 0.0)
    assert np.all(g[np.abs(x) < 3.5 * sigma - 1e-9] > 0.0)
    core = np.abs(x) <= 2.5 * sigma
    np.testing.assert_allclose(g[core], np.exp(-0.5 * (x[core] / sigma) ** 2), atol=1e-15)
    slope = np.diff(g) / np.diff(x)
    assert np.abs(np.diff(slope)).max() < 0.02  # no kink (C1)


def test_envelope_from_support_exact_core_and_zero():
    rest = np.stack([np.linspace(0.0, 10.0, 101), np.zeros(101), np.zeros(101)], axis=1)
    support = rest[:, 0] <= 2.0
    e = cases.envelope_from_support(rest, support, margin=1.0, falloff=2.0)
    x = rest[:, 0]
    assert np.all(e[x <= 3.0 + 1e-9] == 1.0)
    assert np.all(e[x >= 5.0 - 1e-9] == 0.0)
    mid = (x > 3.05) & (x < 4.95)
    assert np.all((e[mid] > 0) & (e[mid] < 1))
    assert np.all(np.diff(e) <= 0.0)
    assert np.all(cases.envelope_from_support(rest, np.zeros(101, bool), 1.0, 2.0) == 0.0)


def test_bend_z_maps_the_axis_onto_an_arc():
    from dentfair_usd.core.cases import bend_z

    pts = np.stack([np.zeros(5), np.zeros(5), np.linspace(0.0, 2.0, 5)], axis=1)
    assert np.array_equal(bend_z(pts, 0.0), pts)
    bent = bend_z(pts, 0.5)
    np.testing.assert_allclose(np.linalg.norm(bent - [2.0, 0.0, 0.0], axis=1), 2.0)
    steps = np.linalg.norm(np.diff(bent, axis=0), axis=1)  # chords of equal arcs
    np.testing.assert_allclose(steps, steps[0])


def test_dented_tube_dents_inside_the_envelope_only():
    from dentfair_usd.core.cases import dented_tube

    truth, dented, counts, indices, env, topo = dented_tube(kappa=0.4, depth=0.1, sigma=0.1)
    assert topo.n_vertices == len(truth) == 64 * 61
    moved = np.linalg.norm(dented - truth, axis=1)
    assert moved.max() == pytest.approx(0.1, rel=1e-6)
    assert moved[env == 0].max() < 1e-6 * moved.max() and env.max() == 1.0
    straight = {ridge: dented_tube(depth=0.1, ridge=ridge)[1] for ridge in (False, True)}
    radius = {k: np.linalg.norm(v[:, :2], axis=1).round(9) for k, v in straight.items()}
    assert radius[False].min() == pytest.approx(0.9) and radius[True].max() == pytest.approx(1.1)


def test_baked_noise_is_carried_by_the_surface(all_cases):
    """Frame 0's noise on every frame, turned with the truth's normal: its normal part and
    length per vertex stay the same, and the clean input and the truth are untouched."""
    case = all_cases["neck_quad_noisy"]  # a bending neck: the normals turn over the shot
    baked = cases.baked_noise(case)
    assert baked.name == "neck_quad_noisy_baked" and baked.noisy
    assert baked.truth is case.truth and baked.clean_dented is case.clean_dented
    noise = baked.dented - baked.clean_dented
    np.testing.assert_allclose(noise[0], case.dented[0] - case.clean_dented[0], atol=1e-15)
    normal_part = [np.einsum("ij,ij->i", noise[t], vertex_normals(case.truth[t],
                                                                case.topology))
                   for t in range(case.n_frames)]
    turned = np.abs(case.truth[-1] - case.truth[0]).max() > 0.05
    assert turned
    for t in range(1, case.n_frames):
        np.testing.assert_allclose(np.linalg.norm(noise[t], axis=1),
                                   np.linalg.norm(noise[0], axis=1), atol=1e-12)
        np.testing.assert_allclose(normal_part[t], normal_part[0], atol=1e-12)
    # drawn anew every frame, the noisy case's own noise differs from frame to frame
    assert np.abs((case.dented[1] - case.clean_dented[1]) - noise[0]).max() > 1e-3
    assert cases.baked_noise(all_cases["neck_quad"]) is all_cases["neck_quad"]

"""Quality metrics on tiny hand-made cases with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dentfair_usd.core import cases, metrics, synthetic
from dentfair_usd.core.smoothing import laplacian_smooth
from dentfair_usd.core.topology import MeshTopology


def flat_sheet(nu: int = 3, nv: int = 3):
    """A flat quad sheet (normal +z) and its topology."""
    pts, counts, idx = synthetic.sheet(nu, nv)
    return pts, MeshTopology(len(pts), counts, idx)


def lifted(points: np.ndarray, heights: dict[int, float]) -> np.ndarray:
    out = points.copy()
    for i, h in heights.items():
        out[i, 2] += h
    return out


# ------------------------------------------------------------------ safe_ratio
def test_safe_ratio_zero_over_zero_is_zero_and_x_over_zero_is_inf():
    assert metrics.safe_ratio(0.0, 0.0) == 0.0
    assert metrics.safe_ratio(1e-30, 0.0) == math.inf
    assert metrics.safe_ratio(1.0, 4.0) == 0.25


# ------------------------------------------------------------------ normal residual, max ratio
def test_normal_residual_ratio_half_fixed_dent():
    T, topo = flat_sheet()
    D = lifted(T, {4: -0.2})
    P = lifted(T, {4: -0.1})
    e = np.ones(len(T))
    assert metrics.normal_residual_ratio(P, T, D, e, topo) == pytest.approx(0.5, abs=1e-12)
    assert metrics.max_ratio(P, T, D, e, topo) == pytest.approx(0.5, abs=1e-12)


def test_normal_residual_ignores_tangential_motion_and_sign():
    T, topo = flat_sheet()
    D = lifted(T, {4: -0.2})
    P = lifted(T, {4: 0.1})
    P[4, :2] += [0.3, -0.2]  # sliding in the tangent plane is not a normal residual
    e = np.ones(len(T))
    assert metrics.normal_residual_ratio(P, T, D, e, topo) == pytest.approx(0.5, abs=1e-12)


def test_rms_and_max_ratio_differ_on_uneven_residuals():
    T, topo = flat_sheet()
    D = lifted(T, {3: 0.2, 4: 0.2})
    P = lifted(T, {3: 0.1})
    e = np.ones(len(T))
    # RMS: sqrt(0.01) / sqrt(0.08); max: 0.1 / 0.2.
    assert metrics.normal_residual_ratio(P, T, D, e, topo) == pytest.approx(
        math.sqrt(1 / 8), abs=1e-12
    )
    assert metrics.max_ratio(P, T, D, e, topo) == pytest.approx(0.5, abs=1e-12)


def test_residual_counts_only_envelope_positive_vertices():
    T, topo = flat_sheet()
    D = lifted(T, {4: 0.2, 0: 0.5})
    P = lifted(T, {4: 0.1, 0: 5.0})  # vertex 0 is outside the envelope: ignored
    e = np.zeros(len(T))
    e[4] = 0.3
    assert metrics.normal_residual_ratio(P, T, D, e, topo) == pytest.approx(0.5, abs=1e-12)


def test_residual_ratio_zero_denominator():
    T, topo = flat_sheet()
    e = np.ones(len(T))
    assert metrics.normal_residual_ratio(T, T, T, e, topo) == 0.0
    assert metrics.max_ratio(T, T, T, e, topo) == 0.0
    P = lifted(T, {4: 0.01})
    assert metrics.normal_residual_ratio(P, T, T, e, topo) == math.inf
    assert metrics.max_ratio(P, T, T, e, topo) == math.inf


def test_residual_uses_truth_normal_on_a_curved_surface():
    pts, counts, idx = synthetic.cylinder(16, 5)
    topo = MeshTopology(len(pts), counts, idx)
    radial = pts * [1.0, 1.0, 0.0]
    D = pts - 0.2 * radial
    P = pts - 0.05 * radial + [0.0, 0.0, 0.3]  # axial slide is tangential: not counted
    e = np.ones(len(pts))
    assert metrics.normal_residual_ratio(P, pts, D, e, topo) == pytest.approx(0.25, abs=1e-9)


def test_frame_stacks_are_pooled_not_averaged():
    T, topo = flat_sheet()
    D = np.stack([lifted(T, {4: 0.2}), lifted(T, {4: 0.2})])
    P = np.stack([lifted(T, {4: 0.2}), T])  # frame 0 unfixed, frame 1 perfect
    e = np.ones(len(T))
    TT = np.stack([T, T])
    assert metrics.normal_residual_ratio(P, TT, D, e, topo) == pytest.approx(
        math.sqrt(0.5), abs=1e-12
    )
    assert metrics.max_ratio(P, TT, D, e, topo) == pytest.approx(1.0, abs=1e-12)


def test_per_frame_envelope_and_shape_errors():
    T, topo = flat_sheet()
    D = np.stack([lifted(T, {4: 0.2}), lifted(T, {4: 0.2})])
    P = np.stack([lifted(T, {4: 0.2}), T])
    TT = np.stack([T, T])
    e = np.ones((2, len(T)))
    e[0] = 0.0  # only frame 1 is painted, and it is perfect
    assert metrics.normal_residual_ratio(P, TT, D, e, topo) == 0.0
    with pytest.raises(ValueError, match="envelope"):
        metrics.normal_residual_ratio(P, TT, D, np.ones(3), topo)
    with pytest.raises(ValueError, match="shape"):
        metrics.normal_residual_ratio(P[0], TT, D, np.ones(len(T)), topo)


# ------------------------------------------------------------------ tangential drift
def test_tangential_drift_is_rms_of_the_in_plane_part():
    T, topo = flat_sheet()
    P = T.copy()
    P[4] += [0.3, 0.4, 0.1]
    e = np.ones(len(T))
    assert metrics.tangential_drift(P, T, e, topo) == pytest.approx(
        math.sqrt(0.25 / 9), abs=1e-12
    )
    assert metrics.tangential_drift(P, T, np.zeros(len(T)), topo) == 0.0


# ------------------------------------------------------------------ outside change
def test_outside_change_is_max_displacement_where_envelope_is_zero():
    T, _ = flat_sheet()
    e = np.ones(len(T))
    e[[0, 8]] = 0.0
    P = T.copy()
    assert metrics.outside_change(P, T, e) == 0.0
    P[8] += [3e-3, 4e-3, 0.0]
    P[0] += [1e-3, 0.0, 0.0]
    P[4] += [9.0, 9.0, 9.0]  # inside the envelope: not an outside change
    assert metrics.outside_change(P, T, e) == pytest.approx(5e-3, abs=1e-15)
    assert metrics.outside_change(P, T, np.ones(len(T))) == 0.0  # no envelope-0 vertex


def test_outside_change_sees_the_smallest_float_change():
    T, _ = flat_sheet()
    P = T.copy()
    P[0, 0] = np.nextafter(P[0, 0], 1.0)
    assert metrics.outside_change(P, T, np.zeros(len(T))) > 0.0


# ------------------------------------------------------------------ angles
def test_corner_angles_square_and_right_triangle():
    square = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=float)
    topo = MeshTopology(4, np.array([4]), np.arange(4))
    np.testing.assert_allclose(metrics.corner_angles(square, topo)[0], np.pi / 2, atol=1e-15)
    tri = MeshTopology(3, np.array([3]), np.arange(3))
    np.testing.assert_allclose(
        metrics.corner_angles(square[:3], tri)[0], [np.pi / 4, np.pi / 2, np.pi / 4], atol=1e-15
    )


def test_angle_deviation_square_to_parallelogram_is_45_degrees():
    T = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=float)
    P = np.array([[0, 0, 0], [1, 0, 0], [2, 1, 0], [1, 1, 0]], dtype=float)
    topo = MeshTopology(4, np.array([4]), np.arange(4))
    assert metrics.angle_deviation(P, T, np.ones(4), topo) == pytest.approx(45.0, abs=1e-12)
    assert metrics.angle_deviation(T, T, np.ones(4), topo) == 0.0


def test_angle_deviation_counts_only_faces_touching_the_envelope():
    # Two quads side by side: vertices i*2 + j of a 3 x 2 grid; face 0 = (0,2,3,1), face 1 =
    # (2,4,5,3). Vertex 5 belongs to face 1 only; vertex 0 to face 0 only.
    T, topo = flat_sheet(3, 2)
    e = np.zeros(len(T))
    e[0] = 0.5
    P = T.copy()
    P[5] += [0.2, 0.3, 0.0]
    assert metrics.angle_deviation(P, T, e, topo) == 0.0
    P[0] += [0.2, 0.0, 0.0]
    dev = metrics.angle_deviation(P, T, e, topo)
    expect = np.degrees(
        np.abs(metrics.corner_angles(P, topo)[0, :4] - np.pi / 2).mean()
    )
    assert dev == pytest.approx(expect, abs=1e-12) and dev > 1.0
    assert metrics.angle_deviation(P, T, np.zeros(len(T)), topo) == 0.0


# ------------------------------------------------------------------ temporal jitter
def _one_vertex(xs: list[float]) -> np.ndarray:
    return np.array([[[x, 0.0, 0.0]] for x in xs])


def test_temporal_jitter_hand_values():
    T = _one_vertex([0, 0, 0])
    D = _one_vertex([0, 1, 0])  # second difference -2
    P = _one_vertex([0, 0.5, 0])  # second difference -1
    e = np.ones(1)
    assert metrics.temporal_jitter_ratio(P, T, D, e) == pytest.approx(0.5, abs=1e-15)
    # Motion linear in time has no second difference: perfectly smooth.
    assert metrics.temporal_jitter_ratio(_one_vertex([0, 1, 2]), T, D, e) == 0.0
    lin = _one_vertex([0, 1, 2])
    assert metrics.temporal_jitter_ratio(lin, T, lin, e) == 0.0  # 0 / 0
    assert metrics.temporal_jitter_ratio(P, T, lin, e) == math.inf


def test_temporal_jitter_is_relative_to_truth_and_masked():
    # The truth itself moves non-linearly: only P - T counts.
    T = np.array([[[0.0, 0, 0], [0, 0, 0]], [[1, 0, 0], [0, 0, 0]], [[4, 0, 0], [0, 0, 0]]])
    D = T.copy()
    D[1, 0, 0] += 0.2
    D[:, 1, 0] += [0.0, 7.0, 0.0]  # vertex 1 jitters but lies outside the envelope
    P = T.copy()
    e = np.array([1.0, 0.0])
    assert metrics.temporal_jitter_ratio(P, T, D, e) == 0.0
    P[1, 0, 0] += 0.1
    assert metrics.temporal_jitter_ratio(P, T, D, e) == pytest.approx(0.5, abs=1e-12)


def test_temporal_jitter_normal_component_ignores_sliding():
    T = _one_vertex([0, 0, 0])
    D = np.zeros((3, 1, 3))
    D[1, 0, 2] = -0.2  # a dent along the normal (+z) appearing for one frame
    P = np.zeros((3, 1, 3))
    P[1, 0] = [0.7, 0.0, -0.1]  # half the normal residual, plus a large slide
    n = np.broadcast_to([0.0, 0.0, 1.0], P.shape)
    assert metrics.temporal_jitter_ratio(P, T, D, np.ones(1), normals=n) == pytest.approx(0.5)
    assert metrics.temporal_jitter_ratio(P, T, D, np.ones(1)) > 3.0
    with pytest.raises(ValueError, match="normals"):
        metrics.temporal_jitter_ratio(P, T, D, np.ones(1), normals=n[:2])


def test_temporal_jitter_needs_three_frames():
    two = _one_vertex([0, 1])
    with pytest.raises(ValueError, match="3 frames"):
        metrics.temporal_jitter_ratio(two, two, two, np.ones(1))


# ------------------------------------------------------------------ on a real case
def test_metrics_tell_laplacian_harm_on_the_bending_neck():
    case = cases.make_case("neck_quad")
    T, D, e, topo = case.truth, case.dented, case.envelope, case.topology
    assert metrics.normal_residual_ratio(D, T, D, e, topo) == 1.0
    assert metrics.normal_residual_ratio(T, T, D, e, topo) == 0.0
    P = np.stack([laplacian_smooth(d, topo, e, 20) for d in D[[0, -1]]])
    # Plain Laplacian shrinks the painted part of a curved tube by more than the dent.
    assert metrics.normal_residual_ratio(P, T[[0, -1]], D[[0, -1]], e, topo) > 1.2
    assert metrics.outside_change(P, D[[0, -1]], e) == 0.0

"""Property tests (hypothesis): invariants of remove_dents over random dents and envelopes."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from dentfair_usd import remove_dents
from dentfair_usd.core import synthetic
from dentfair_usd.core.normals import vertex_normals
from dentfair_usd.core.topology import MeshTopology

_P, _C, _I = synthetic.cylinder(32, 25, 1.0, 2.0)
_TOPO = MeshTopology(len(_P), _C, _I)
_N = vertex_normals(_P, _TOPO)


@settings(max_examples=25, deadline=None)
@given(
    depth=st.floats(0.0, 0.2),
    centre=st.floats(0.5, 1.5),
    sigma=st.floats(0.06, 0.3),
    seed=st.integers(0, 2**16),
    mode=st.sampled_from(["dent", "wrinkle", "both"]),
    method=st.sampled_from(["dentfair", "laplacian", "taubin"]),
)
def test_envelope_zero_is_exact_and_output_finite(depth, centre, sigma, seed, mode, method):
    rng = np.random.default_rng(seed)
    z = _P[:, 2]
    dented = _P - (depth * np.exp(-0.5 * ((z - centre) / sigma) ** 2))[:, None] * _N
    env = np.clip(rng.uniform(-0.5, 1.2, len(_P)), 0.0, 1.0)  # many exact zeros and ones
    out = remove_dents(dented, _C, _I, env, mode=mode, method=method)
    assert out.dtype == np.float64 and out.shape == dented.shape
    assert np.all(np.isfinite(out))
    zero = env == 0
    assert np.array_equal(out[zero], dented[zero])


@settings(max_examples=15, deadline=None)
@given(strength=st.floats(0.0, 1.0), depth=st.floats(0.02, 0.15))
def test_strength_scales_the_dentfair_correction_linearly(strength, depth):
    z = _P[:, 2]
    dented = _P - (depth * np.exp(-0.5 * ((z - 1.0) / 0.12) ** 2))[:, None] * _N
    env = np.clip((0.8 - np.abs(z - 1.0)) / 0.3, 0.0, 1.0)
    full = remove_dents(dented, _C, _I, env)
    part = remove_dents(dented, _C, _I, env, strength=strength)
    np.testing.assert_allclose(part - dented, strength * (full - dented), atol=1e-12)


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    a = axis / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


@settings(max_examples=25, deadline=None)
@given(
    axis=st.tuples(*[st.floats(-1, 1)] * 3).filter(lambda v: np.linalg.norm(v) > 0.1),
    angle=st.floats(-3.0, 3.0),
    tilt=st.floats(-0.5, 0.5),
    interpolation=st.sampled_from(["vertex", "faceVarying", "uniform"]),
)
def test_carry_normals_turns_with_a_rigid_turn(axis, angle, tilt, interpolation):
    """Turning the whole surface rigidly by R: the geometric normals come out as R times
    themselves, and a custom normal (tilted off the geometric one) keeps its angle to the
    turned geometric normal. (The smallest rotation between the two geometric normals is
    not R itself where R twists about them, so a tilt's direction may turn about the normal;
    a fix's turns are small.)"""
    from dentfair_usd.core.normals import carry_normals, face_vector_areas

    rot = _rotation(np.asarray(axis), angle)
    geo = {"vertex": _N, "faceVarying": _N[_I],
           "uniform": face_vector_areas(_P, _TOPO)}[interpolation]
    geo = geo / np.linalg.norm(geo, axis=1, keepdims=True)
    turned = _P @ rot.T
    np.testing.assert_allclose(carry_normals(geo, interpolation, _P, turned, _TOPO),
                               geo @ rot.T, atol=1e-9)
    custom = geo @ _rotation(np.array([1.0, 0.3, 0.0]), tilt).T
    out = carry_normals(custom, interpolation, _P, turned, _TOPO)
    np.testing.assert_allclose(np.sum(out * (geo @ rot.T), axis=1), np.sum(custom * geo, axis=1),
                               atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), 1.0, atol=1e-12)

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

import numpy as np
import scipy.sparse as sp

from dentfair_usd.core import synthetic
from dentfair_usd.core.smoothing import laplacian_smooth, taubin_smooth, umbrella_operator
from dentfair_usd.core.topology import MeshTopology


def _bumpy_sheet():
    p, c, i = synthetic.sheet(11, 11, 2.0)
    topo = MeshTopology(len(p), c, i)
    q = p.copy()
    q[:, 2] = np.random.default_rng(0).normal(0.0, 0.05, len(p))
    env = (np.abs(p[:, :2]).max(axis=1) < 0.7).astype(float)
    return q, topo, env


def test_umbrella_operator_rows_average_the_neighbours():
    q, topo, _ = _bumpy_sheet()
    a = umbrella_operator(topo)
    np.testing.assert_allclose(np.asarray(a.sum(axis=1)).ravel(), 1.0)
    assert a[60].nnz == 4  # an interior vertex of a quad grid


def test_smoothing_moves_only_enveloped_vertices_and_flattens_them():
    q, topo, env = _bumpy_sheet()
    for out in (laplacian_smooth(q, topo, env, 10), taubin_smooth(q, topo, env, 10)):
        assert np.array_equal(out[env == 0], q[env == 0])
        assert np.abs(out[env == 1, 2]).mean() < 0.7 * np.abs(q[env == 1, 2]).mean()


def test_taubin_takes_another_average_operator():
    q, topo, env = _bumpy_sheet()
    default = taubin_smooth(q, topo, env, 5)
    assert np.array_equal(taubin_smooth(q, topo, env, 5, operator=umbrella_operator(topo)),
                          default)
    identity = sp.identity(len(q), format="csr")
    assert np.array_equal(taubin_smooth(q, topo, env, 5, operator=identity), q)

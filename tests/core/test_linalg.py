import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from dentfair_usd.core.linalg import (
    BandedCholesky,
    banded_cholesky,
    factor_spd,
    fiedler_vector,
    solve_spd_batch,
)


def _grid_bilaplacian(w: int, h: int, periodic: bool = False) -> sp.csr_matrix:
    """``L^2 + 1e-3 I`` for a 9-point Laplacian of a ``w x h`` grid (a quad mesh's FEM pattern,
    diagonals included; SPD, like an order-2 fairing system), its rows shuffled so the
    ordering has work to do."""
    def lap(n: int, wrap: bool) -> sp.lil_matrix:
        m = sp.diags([-1.0, 2.0, -1.0], [-1, 0, 1], shape=(n, n)).tolil()
        if wrap:
            m[0, n - 1] = m[n - 1, 0] = -1.0
        return m
    lap2 = sp.kron(lap(w, periodic), sp.eye(h)) + sp.kron(sp.eye(w), lap(h, False))
    diag = sp.kron(abs(lap(w, periodic)) - 2 * sp.eye(w), abs(lap(h, False)) - 2 * sp.eye(h))
    lap2 = lap2 + 0.2 * (sp.diags(np.asarray(diag.sum(axis=1)).ravel()) - diag)
    a = (lap2 @ lap2 + 1e-3 * sp.eye(w * h)).tocsr()
    shuffle = np.random.default_rng(1).permutation(w * h)
    return a[shuffle][:, shuffle].tocsr()


def _dense_solve(a: sp.spmatrix, b: np.ndarray) -> np.ndarray:
    return np.linalg.solve(a.toarray(), b)


@pytest.mark.parametrize("rhs_shape", [(), (3,)])
def test_banded_cholesky_solves_like_a_dense_solve(rhs_shape):
    a = _grid_bilaplacian(30, 8, periodic=True)
    b = np.random.default_rng(0).normal(size=(a.shape[0], *rhs_shape))
    f = banded_cholesky(a)
    assert f.factor.shape[0] - 1 < 70  # the ordering found the band (shuffled: ~240 wide)
    x = f.solve(b)
    assert x.shape == b.shape
    np.testing.assert_allclose(x, _dense_solve(a, b), rtol=1e-9, atol=1e-12 * np.abs(x).max())


def test_banded_cholesky_rejects_an_indefinite_matrix():
    with pytest.raises(np.linalg.LinAlgError):
        banded_cholesky(sp.diags([1.0, -1.0, 2.0]))


@pytest.mark.parametrize(("w", "h", "banded"), [(400, 12, True), (110, 110, False)])
def test_factor_spd_bands_a_long_strip_and_not_a_square_patch(w, h, banded):
    # Strip: bw ~ 4 h = 48, 48^2 < 1500 sqrt(4800). Patch: bw ~ 4 w = 440 > 1500 sqrt(12100).
    a = _grid_bilaplacian(w, h)
    f = factor_spd(a)
    assert isinstance(f, BandedCholesky) == banded
    assert isinstance(f, spla.SuperLU) != banded
    b = np.random.default_rng(2).normal(size=(a.shape[0], 3))
    x = f.solve(b)
    np.testing.assert_allclose(x, spla.spsolve(a.tocsc(), b), rtol=1e-8,
                               atol=1e-11 * np.abs(x).max())


def test_factor_spd_falls_back_to_superlu_where_the_band_is_not_positive_definite():
    # Narrow enough to be banded, but indefinite: SuperLU still solves it without pivoting
    # (its diagonal is nonzero).
    a = sp.diags([np.r_[np.ones(50), -np.ones(50)], np.full(99, 0.1), np.full(99, 0.1)],
                 [0, -1, 1], format="csr")
    f = factor_spd(a)
    assert isinstance(f, spla.SuperLU)
    b = np.arange(100.0)
    np.testing.assert_allclose(f.solve(b), _dense_solve(a, b), rtol=1e-9)


def test_banded_solves_do_not_depend_on_the_callers_blas_threads():
    # On this size OpenBLAS's threaded band factorization rounds differently on two threads
    # than on one; the output must not depend on the worker count (children have one).
    from threadpoolctl import threadpool_limits

    a = _grid_bilaplacian(200, 12, periodic=True)
    b = np.random.default_rng(3).normal(size=(a.shape[0], 3))
    solutions = []
    for threads in (1, 2):
        with threadpool_limits(threads, user_api="blas"):
            f = factor_spd(a)
            assert isinstance(f, BandedCholesky)
            solutions.append(f.solve(b))
    np.testing.assert_array_equal(solutions[0], solutions[1])


@pytest.mark.parametrize("n", [0, 1])
def test_factor_spd_takes_empty_and_single_unknown_systems(n):
    f = factor_spd(sp.diags(np.full(n, 4.0), format="csr"))
    np.testing.assert_allclose(f.solve(np.ones((n, 3))), np.full((n, 3), 0.25))


def test_solve_spd_batch_matches_numpy_solve():
    rng = np.random.default_rng(3)
    for k in (1, 3, 6):
        g = rng.normal(size=(50, k, k))
        a = g @ g.transpose(0, 2, 1) + 1e-3 * np.eye(k)  # (m, k, k) SPD, some ill-conditioned
        b = rng.normal(size=(50, k))
        x = solve_spd_batch(a.transpose(1, 2, 0), b.T)
        assert x.shape == (k, 50)
        np.testing.assert_allclose(x.T, np.linalg.solve(a, b[..., None])[..., 0],
                                   rtol=1e-8, atol=1e-10)


def test_solve_spd_batch_reads_the_lower_triangle_and_flags_indefinite_systems():
    a = np.array([[4.0, 99.0], [2.0, 3.0]])  # the upper 99 is ignored: [[4, 2], [2, 3]]
    batch = np.stack([a, np.array([[1.0, 0.0], [2.0, 1.0]])], axis=-1)  # second: eigen -1, 3
    x = solve_spd_batch(batch, np.array([[1.0, 1.0], [2.0, 1.0]]))
    np.testing.assert_allclose(x[:, 0], np.linalg.solve([[4.0, 2.0], [2.0, 3.0]], [1.0, 2.0]))
    assert np.isnan(x[:, 1]).all()
    with pytest.raises(ValueError, match="must be"):
        solve_spd_batch(np.zeros((2, 3, 4)), np.zeros((2, 4)))


def test_banded_cholesky_sums_duplicate_entries():
    """A CSR matrix with repeated (row, column) entries, as sums of sparse products can leave
    them: the factorization is that of their sums."""
    a = sp.csr_matrix(_grid_bilaplacian(12, 9))
    a.sort_indices()
    counts = np.diff(a.indptr)
    # Every row's entries twice, each with half its value.
    rows = np.repeat(np.arange(a.shape[0]), counts)
    order = np.argsort(np.concatenate([rows, rows]), kind="stable")
    indices = np.concatenate([a.indices, a.indices])[order]
    data = np.concatenate([0.5 * a.data, 0.5 * a.data])[order]
    dup = sp.csr_matrix((data, indices, np.concatenate([[0], np.cumsum(2 * counts)])),
                        shape=a.shape)
    assert dup.nnz == 2 * a.nnz
    b = np.random.default_rng(4).random(a.shape[0])
    np.testing.assert_allclose(banded_cholesky(dup).solve(b), spla.spsolve(a.tocsc(), b),
                               rtol=1e-9, atol=1e-12)


def test_a_fiedler_key_narrows_the_band_of_a_strip_that_wraps_around():
    """On a periodic strip (a band around a cylinder) reverse Cuthill-McKee's fronts hold two
    cross-sections; the Fiedler vector's order runs along the strip: a narrower band, the
    same solution. A key whose order is worse is not taken."""
    from scipy.sparse.csgraph import reverse_cuthill_mckee

    a = _grid_bilaplacian(120, 8, periodic=True)
    before = a.copy()
    key = fiedler_vector(a)
    assert key is not None and key.shape == (a.shape[0],)
    assert (a != before).nnz == 0  # only the pattern is read

    def bandwidth(order):
        pos = np.empty(a.shape[0], dtype=np.int64)
        pos[order] = np.arange(a.shape[0])
        c = a.tocoo()
        return int(np.abs(pos[c.row] - pos[c.col]).max())

    rcm = bandwidth(reverse_cuthill_mckee(a, symmetric_mode=True))
    assert bandwidth(np.argsort(key, kind="stable")) < 0.8 * rcm
    b = np.random.default_rng(3).normal(size=(a.shape[0], 3))
    with_key, plain = factor_spd(a, key), factor_spd(a)
    assert isinstance(with_key, BandedCholesky) and with_key.factor.shape[0] - 1 < 0.8 * rcm
    assert plain.factor.shape[0] - 1 == rcm
    assert np.allclose(with_key.solve(b), plain.solve(b), rtol=1e-9, atol=1e-12)
    worse = factor_spd(a, np.random.default_rng(4).normal(size=a.shape[0]))
    assert worse.factor.shape[0] - 1 == rcm and np.array_equal(worse.solve(b), plain.solve(b))
    # The same vector in every call (a fixed start vector), none for a graph too small.
    assert np.array_equal(fiedler_vector(a), key)
    assert fiedler_vector(sp.eye(2, format="csr")) is None

"""Symmetric positive definite solves: the fairing systems' sparse factorizations, and
batches of small dense systems (:func:`solve_spd_batch`, the curvature fits' normal equations).

The fairing's systems change every frame (their values with the points, their pattern with
the zone), so nothing here is cached: each call orders and factors afresh (the caller may
hand in a per-region key whose order is a second candidate ordering: the region's
:func:`fiedler_vector`, computed once). Two factorizations, chosen by the matrix's shape after
a reverse Cuthill-McKee ordering (or the key's, where its band is narrower):

- a dense banded Cholesky (LAPACK ``pbtrf`` through :func:`scipy.linalg.cholesky_banded`)
  where the ordered bandwidth is narrow for the size, as on a dent's zone, a band or patch
  much longer than wide: blocked dense kernels beat a supernodal sparse code there;
- SuperLU in symmetric mode otherwise (a wide, roughly square patch), whose minimum-degree
  ordering fills in less.

The banded kernels run on one BLAS thread: OpenBLAS's threaded ones round differently with
the thread count, and the output must not depend on it (on the speed benchmark, a 2-worker
run whose parent factored on two threads and whose child on one was not bit-identical to a
1-worker run).
"""

from __future__ import annotations

from functools import cache

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.sparse.csgraph import reverse_cuthill_mckee
from threadpoolctl import ThreadpoolController

__all__ = ["BandedCholesky", "banded_cholesky", "factor_spd", "fiedler_vector",
           "solve_spd_batch"]

# A banded factorization costs about ``n bw^2`` against about ``n^1.5`` for a 2-D pattern's
# nested ordering; measured on order-2 fairing systems of 0.9k-20k unknowns (grids of aspect
# 1:1 to 16:1, periodic bands, the quality cases' and the speed benchmark's zones), the banded
# one was faster wherever bw^2 < ~1600 sqrt(n) (speed zone: bw 184, n 9.6k, 33 ms against
# 55 ms; a 100 x 100 patch: bw 396, 83 ms against 92 ms; 141 x 141: 302 ms against 240 ms).
BANDED_LIMIT = 1500.0
# The band is stored dense, (bw + 1) n float64: cap it, whatever the speed.
BANDED_MAX_BYTES = 256 * 2**20


@cache
def _blas() -> ThreadpoolController:
    """The process's BLAS libraries (scipy's LAPACK among them), found once (about 1 ms);
    limiting them for one call through it then costs about 20 us."""
    return ThreadpoolController()


class BandedCholesky:
    """``A = P^T L L^T P`` with ``L`` banded: the factorization :func:`banded_cholesky` makes.

    Parameters
    ----------
    factor : (bw + 1, n) float64
        ``L`` in LAPACK's lower banded storage.
    perm : (n,) int
        The ordering: row ``k`` of the banded system is row ``perm[k]`` of ``A``.
    """

    def __init__(self, factor: np.ndarray, perm: np.ndarray) -> None:
        self.factor, self.perm = factor, perm
        self.shape = (perm.size, perm.size)

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """``A^-1 rhs`` for ``rhs`` of shape (n,) or (n, k); float64, same shape."""
        x = np.empty(np.shape(rhs), dtype=np.float64)
        if self.perm.size == 0:
            return x
        with _blas().limit(limits=1, user_api="blas"):
            x[self.perm] = sla.cho_solve_banded((self.factor, True), np.asarray(rhs)[self.perm],
                                                check_finite=False)
        return x


def _ordered_band(matrix: sp.csr_matrix, perm: np.ndarray | None = None
                  ) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray, np.ndarray], int]:
    """The reverse Cuthill-McKee ordering (or ``perm``), the lower triangle's entries
    renumbered by it (rows, columns, values), and its bandwidth.

    The entries are renumbered rather than the matrix permuted twice and cut, and a matrix
    that goes to SuperLU is not permuted at all. On the speed benchmark's order-2 systems
    (non-canonical CSR, 9.6k unknowns) this and the band's assembly by one ``bincount``:
    ``factor_spd`` 29.9 → 28.2 ms, the same bits. Duplicate entries are summed.
    """
    n = matrix.shape[0]
    if n == 0:  # RCM needs a vertex
        empty = np.zeros(0, dtype=np.int64)
        return np.zeros(0, dtype=np.int32), (empty, empty, np.zeros(0)), 0
    if perm is None:
        perm = reverse_cuthill_mckee(matrix, symmetric_mode=True)
    pos = np.empty(n, dtype=np.int64)
    pos[perm] = np.arange(n)
    coo = matrix.tocoo()
    rows, cols = pos[coo.row], pos[coo.col]
    low = rows >= cols
    rows, cols = rows[low], cols[low]
    return perm, (rows, cols, coo.data[low]), int((rows - cols).max(initial=0))


def banded_cholesky(matrix: sp.spmatrix) -> BandedCholesky:
    """Cholesky factorization of a sparse SPD matrix in a bandwidth-reducing order.

    Parameters
    ----------
    matrix : (n, n) sparse, symmetric positive definite (only its lower triangle is read)

    Returns
    -------
    BandedCholesky

    Raises
    ------
    numpy.linalg.LinAlgError
        If the matrix is not positive definite.
    """
    perm, lower, bw = _ordered_band(sp.csr_matrix(matrix))
    return _factor_band(perm, lower, bw)


def _factor_band(perm: np.ndarray, lower: tuple[np.ndarray, np.ndarray, np.ndarray],
                 bw: int) -> BandedCholesky:
    n = perm.size
    if n == 0:
        return BandedCholesky(np.zeros((1, 0)), perm)
    rows, cols, values = lower
    # LAPACK's lower band: band[i - j, j] = a[i, j], summed over duplicate entries.
    band = np.bincount((rows - cols) * n + cols, weights=values,
                       minlength=(bw + 1) * n).reshape(bw + 1, n)
    with _blas().limit(limits=1, user_api="blas"):
        factor = sla.cholesky_banded(band, lower=True, check_finite=False)
    return BandedCholesky(factor, perm)


def factor_spd(matrix: sp.spmatrix, key: np.ndarray | None = None
               ) -> BandedCholesky | spla.SuperLU:
    """Factor a sparse symmetric positive definite matrix, by the cheaper method for its shape.

    A banded Cholesky where the bandwidth ``bw`` of the reverse Cuthill-McKee ordering, or of
    the order of ``key`` where that is narrower, is below
    ``sqrt(BANDED_LIMIT) n^(1/4)`` (and the band fits in ``BANDED_MAX_BYTES``); otherwise
    SuperLU in symmetric mode: minimum degree on ``A + A^T`` and the diagonal as pivots (an SPD
    matrix needs no pivoting; on the speed benchmark's zone that factors in 37-65 ms against
    57-101 ms with MMD on ``A^T A`` and partial pivoting, and COLAMD is 2-5x slower). A matrix
    the banded Cholesky finds not positive definite (rounding, on a nearly singular system)
    goes to SuperLU too.

    Parameters
    ----------
    matrix : (n, n) sparse, symmetric positive definite
    key : (n,) float, optional
        A value per unknown whose order is a candidate banded ordering, e.g. the region's
        :func:`fiedler_vector` on the unknowns.

    Returns
    -------
    BandedCholesky or scipy.sparse.linalg.SuperLU
        Either has ``solve(rhs)`` for ``rhs`` of shape (n,) or (n, k).
    """
    csr = sp.csr_matrix(matrix)
    n = csr.shape[0]
    perm, lower, bw = _ordered_band(csr)
    if key is not None and n > 0:
        other = _ordered_band(csr, np.argsort(key, kind="stable"))
        if other[2] < bw:
            perm, lower, bw = other
    if bw * bw <= BANDED_LIMIT * np.sqrt(n) and (bw + 1) * n * 8 <= BANDED_MAX_BYTES:
        try:
            return _factor_band(perm, lower, bw)
        except np.linalg.LinAlgError:
            pass
    return spla.splu(csr.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                     options={"SymmetricMode": True})


def fiedler_vector(adjacency: sp.spmatrix) -> np.ndarray | None:
    """The eigenvector of the graph Laplacian's second smallest eigenvalue (the Fiedler
    vector): sorted by it, a band's or a patch's vertices run along its length, so the order
    is a narrower band than reverse Cuthill-McKee's where the graph wraps around (the speed
    benchmark's zone: 114 against 184) or its fronts run diagonally.

    Computed by shift-invert Lanczos from a fixed start vector on one BLAS thread, so it is
    the same in every process; None where it does not converge.

    Parameters
    ----------
    adjacency : (m, m) sparse, symmetric pattern (values ignored)

    Returns
    -------
    (m,) float64 or None
    """
    m = adjacency.shape[0]
    if m < 3:
        return None
    g = sp.csr_matrix(adjacency, dtype=np.float64, copy=True)  # the caller's values stay
    g.data[:] = 1.0
    g = ((g + g.T) > 0).astype(np.float64)
    lap = (sp.diags(np.asarray(g.sum(axis=1)).ravel()) - g).tocsc()
    try:
        with _blas().limit(limits=1, user_api="blas"):
            # Shifted below the spectrum (the Laplacian is singular): a well-posed factor.
            w, v = spla.eigsh(lap, k=2, sigma=-1e-6, which="LM",
                              v0=np.linspace(-1.0, 1.0, m))
    except (spla.ArpackNoConvergence, RuntimeError):
        return None
    return v[:, int(np.argmax(w))]


def solve_spd_batch(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve ``a[:, :, i] x[:, i] = b[:, i]`` for a batch of small SPD matrices, by Cholesky.

    Vectorised over the batch, the last axis: a Python loop runs over the ``k (k + 1) / 2``
    entries of the factor only, each step one array operation over every system. For 11.6k
    systems of order 6 that is about 1 ms against 12 ms for ``numpy.linalg.solve``, which calls
    LAPACK once per system.

    Parameters
    ----------
    a : (k, k, m) float
        Symmetric positive definite per system; only the lower triangle is read.
    b : (k, m) float

    Returns
    -------
    (k, m) float64
        Not finite for a system whose matrix is not numerically positive definite.
    """
    k = a.shape[0]
    if a.shape[:2] != (k, k) or b.shape[0] != k or a.shape[2:] != b.shape[1:]:
        raise ValueError(f"a must be (k, k, m) and b (k, m), got {a.shape} and {b.shape}")
    low: list[list[np.ndarray]] = [[] for _ in range(k)]  # low[i][j], j <= i
    # A non-positive pivot: NaN (or inf, for a zero one) for that system only.
    with np.errstate(invalid="ignore", divide="ignore"):
        for j in range(k):
            d = np.array(a[j, j], dtype=np.float64)
            for p in range(j):
                d -= low[j][p] * low[j][p]
            d = np.sqrt(d)
            low[j].append(d)
            inv = 1.0 / d
            for i in range(j + 1, k):
                t = np.array(a[i, j], dtype=np.float64)
                for p in range(j):
                    t -= low[i][p] * low[j][p]
                low[i].append(t * inv)
        y: list[np.ndarray] = []
        for i in range(k):  # L y = b
            t = np.array(b[i], dtype=np.float64)
            for p in range(i):
                t -= low[i][p] * y[p]
            y.append(t / low[i][i])
        x: list[np.ndarray] = [np.empty(0)] * k
        for i in reversed(range(k)):  # L^T x = y
            t = y[i]
            for p in range(i + 1, k):
                t = t - low[p][i] * x[p]
            x[i] = t / low[i][i]
    return np.stack(x)

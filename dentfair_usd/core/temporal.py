"""Temporal window: each frame's correction averaged with its neighbours' (opt-in).

The per-frame fix makes discrete choices (the seeds, the dent's half-width, the zone), and on
a surface with noise baked into it they change from frame to frame while the input barely
does: the fix shimmers (temporal jitter ratio 4-140 on the quality benchmark's noisy cases
with their noise baked in). With ``temporal_window = K`` the correction written at a frame is
the average of the per-frame corrections of the ``K`` authored samples on each side and its
own, with triangular weights ``K + 1 - |j|``, each carried to this frame's surface by the
rotation between the input's vertex normals. A frame depends only on those ``2 K + 1``
samples, so a farm chunk computes the ``K`` samples past each end and writes the same
points as one run over the whole shot.

Everything here is plain arrays: ``(N, 3)`` float points and normals of one mesh, one frame at
a time.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator, Sequence

import numpy as np

__all__ = ["rotate_between", "window_weights", "TemporalWindow", "filter_sequence"]


def rotate_between(vectors: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotate each row of ``vectors`` by the smallest rotation taking unit ``a`` to unit ``b``.

    Rodrigues' formula with ``w = a x b``: ``v + w x v + w x (w x v) / (1 + a . b)``. Rows
    where ``a`` and ``b`` are opposite (no unique smallest rotation) or zero come back as
    they are turned by the formula's limit, which is finite (the denominator is floored).

    Parameters
    ----------
    vectors, a, b : (M, 3) float

    Returns
    -------
    (M, 3) float64
    """
    v = np.asarray(vectors, dtype=np.float64)
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    w = np.cross(a, b)
    c = np.einsum("ij,ij->i", a, b)[:, None]
    wv = np.cross(w, v)
    return v + wv + np.cross(w, wv) / np.maximum(1.0 + c, 1e-12)


def window_weights(offsets: np.ndarray, half_width: int) -> np.ndarray:
    """Triangular weights ``half_width + 1 - |j|`` of the sample offsets ``j``, summing to 1.

    Parameters
    ----------
    offsets : (W,) int
        Positions of the window's samples relative to the centre, ``|j| <= half_width``
        (fewer than ``2 half_width + 1`` at the ends of a shot).
    half_width : int >= 0

    Returns
    -------
    (W,) float64
    """
    j = np.abs(np.asarray(offsets, dtype=np.int64))
    if half_width < 0 or (j > half_width).any():
        raise ValueError(f"offsets must lie within +-{half_width}, got {offsets}")
    w = (half_width + 1 - j).astype(np.float64)
    return w / w.sum()


class TemporalWindow:
    """Streaming temporal window over one mesh's frames.

    Frames are pushed in time order with their input, their per-frame fix and the input's
    vertex normals; a kept frame's filtered points come out as soon as the ``half_width``
    samples after it have been pushed (or the sequence has ended). At most
    ``2 half_width + 1`` frames are held, whatever the length of the shot.

    Parameters
    ----------
    times : sequence of float
        Every time the window will be pushed, ascending: the kept ones and the context
        samples around them (consecutive authored samples of the mesh).
    keep : collection of float
        The times whose filtered points are wanted.
    half_width : int >= 0
        ``K``: samples on each side.
    """

    def __init__(self, times: Sequence[float], keep: Sequence[float], half_width: int) -> None:
        if int(half_width) != half_width or half_width < 0:
            raise ValueError(f"half_width must be a whole number >= 0, got {half_width}")
        self.times = list(times)
        if any(t1 <= t0 for t0, t1 in zip(self.times, self.times[1:], strict=False)):
            raise ValueError("times must be strictly ascending")
        self.keep = set(keep)
        self.k = int(half_width)
        self._held: deque = deque()  # (index, source, correction, normals)
        self._next = 0  # index of the next time to be pushed
        self._emit = 0  # index of the next time to be filtered

    def push(self, time: float, source: np.ndarray, fixed: np.ndarray,
             normals: np.ndarray) -> Iterator[tuple[float, np.ndarray, np.ndarray]]:
        """Add one frame; yield ``(time, points, source)`` for each kept frame now complete.

        Parameters
        ----------
        time : float
            Must be the next of ``times``.
        source, fixed : (N, 3) float
            The input points and the per-frame fix.
        normals : (N, 3) float
            Unit vertex normals of ``source``.

        Yields
        ------
        time : float
        points : (N, 3) float64
            ``source + sum_j w_j R_j (fixed_j - source_j)`` at that time, ``R_j`` the rotation
            from sample ``j``'s normals to this one's. Rows every sample left unchanged come
            back bit-for-bit as ``source``.
        source : (N, 3) float64
            That frame's input.
        """
        if self._next >= len(self.times) or time != self.times[self._next]:
            expected = self.times[self._next] if self._next < len(self.times) else "none"
            raise ValueError(f"frame {time} pushed out of order (expected {expected})")
        # The input as given (the runner's is float32), the correction in float64 (K = 0 is
        # the per-frame fix exactly), the normals in float32: 48 bytes a vertex a frame for a
        # float32 input, for 2 K + 1 frames.
        src = np.asarray(source)
        corr = np.asarray(fixed, dtype=np.float64) - src
        self._held.append((self._next, src, corr, np.asarray(normals, dtype=np.float32)))
        self._next += 1
        yield from self._ready(self._next - 1)

    def _ready(self, last: int) -> Iterator[tuple[float, np.ndarray, np.ndarray]]:
        end = last == len(self.times) - 1
        while self._emit < len(self.times) and (self._emit + self.k <= last or end):
            centre = self._emit
            self._emit += 1
            while self._held and self._held[0][0] < centre - self.k:
                self._held.popleft()
            if self.times[centre] not in self.keep:
                continue
            yield (self.times[centre], *self._filtered(centre))

    def _filtered(self, centre: int) -> tuple[np.ndarray, np.ndarray]:
        window = [h for h in self._held if abs(h[0] - centre) <= self.k]
        here = next(h for h in window if h[0] == centre)
        src, n0 = np.asarray(here[1], dtype=np.float64), here[3]
        w = window_weights(np.array([h[0] - centre for h in window]), self.k)
        total = np.zeros_like(src)
        for wj, (j, _, corr, nj) in zip(w, window, strict=True):
            total += wj * (corr if j == centre else rotate_between(corr, nj, n0))
        # A row no sample moved gets exactly 0 added: it stays bit-for-bit as it is.
        return src + total, src


def filter_sequence(sources: np.ndarray, fixed: np.ndarray, normals: np.ndarray,
                    half_width: int) -> np.ndarray:
    """:class:`TemporalWindow` over a whole shot held in memory (benchmarks, scripts).

    Parameters
    ----------
    sources, fixed, normals : (F, N, 3) float
        Per frame: input points, per-frame fix, unit vertex normals of the input.
    half_width : int >= 0

    Returns
    -------
    (F, N, 3) float64
    """
    n = len(sources)
    win = TemporalWindow(range(n), range(n), half_width)
    out = np.empty(np.shape(sources), dtype=np.float64)
    for t in range(n):
        for i, pts, _ in win.push(t, sources[t], fixed[t], normals[t]):
            out[i] = pts
    return out

"""Temporal window: the dent's fill on a noisy surface averaged over neighbouring frames.

The per-frame fix makes discrete choices (the seeds, the dent's half-width, the zone). On a
surface with noise baked into it they change from frame to frame while the input barely
does, and the fill shimmers (temporal jitter ratio 4-140 on the quality benchmark's noisy
cases with their noise baked in). With ``temporal_window = K`` the fill written at a frame is
the average of the fills of the ``K`` authored samples on each side and its own, with
triangular weights ``K + 1 - |j|``, each carried to this frame's surface by the rotation
between the input's vertex normals. Only the fill of a denoised region is averaged
(:attr:`~dentfair_usd.core.pipeline.FrameResult.fill`): the denoising stays each frame's own
(averaging it would add the neighbours' noise where noise is drawn anew every frame), and a
clean region's fix is written as it is, except under noise too light to denoise but
measurable, where the clean fix's whole correction is averaged (its choices follow the
noise), and where a clean fix's corrections pop between frames (a choice of fill or of
the dent's width that changes hands): :func:`steady_share` compares them with their
smooth trend over the window and moves the frame's correction by as much toward the
window's average (:func:`steadied_weights`: its least-squares quadratic in time, which keeps
a moving dent, or for a sharp pop the triangle average, which smooths the step more).
Within ``K`` samples of a shot's end (its first or last authored sample, or a change of
topology) the window is cut short there, so it is shifted inward to the ``2 K + 1`` samples
at that end and weighted half by a linear fit evaluated at the frame (:func:`end_weights`),
which follows a moving dent where a cut triangle lags it. A frame depends only on its
window's ``2 K + 1`` samples, so a farm chunk also computes the ``K`` samples past each end
(up to ``2 K`` toward the middle near a shot's end) and writes the same points as one run
over the whole shot. Before any of that, each frame's fix grows the dent's zone by the
half-width read over the same window (:func:`half_width_trend` of every sample's reading, a
first pass), so a chunk reads the half-widths of ``K`` samples more past those; a denoised
frame's soft seeds' confidence, which scales its fill, and its diffusion tensors, which
steer it, are read over the window too (:func:`confidence_at`, :func:`tensor_average`), and so
is the dent's speed: where it travels more than a half-width over ``K`` samples, the fill's
average moves toward the narrower triangle of the samples it takes to travel one
(:func:`fill_reach`), so a fast dent is not blurred.

Everything here is plain arrays: ``(N, 3)`` float points and normals of one mesh, one frame at
a time.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator, Sequence
from typing import NamedTuple

import numpy as np

__all__ = ["rotate_between", "window_weights", "end_weights", "trend_weights", "pop_ratio",
           "steady_share", "steadied_weights", "half_width_trend", "half_widths_at",
           "half_width_trends", "confidence_at", "fill_reach", "tensor_average", "zone_window",
           "zone_average", "TemporalWindow", "filter_sequence", "filter_results"]

# At a shot's ends the window is shifted inward to its full 2 K + 1 samples and its weights
# are this share of a weighted linear fit evaluated at the frame, the rest the cut triangle.
# Measured on the quality benchmark's noisy cases with their noise baked in (16 frames: 10 of
# their 14 second differences involve a frame within 5 samples of an end): jitter sphere_quad
# 2.13 -> 1.67, sphere_tri 1.59 -> 1.23, irregular 2.26 -> 1.76, the other six within +0.05;
# the noisy cases' mean residual 0.2472 -> 0.2440. The fit alone (1) took ridge_quad from 0.94
# to 1.07; the shifted window alone (0), which lags the dent, gave 1.9-5.8.
END_FIT = 0.5

# A clean frame's correction is averaged by steady_share: by 0 where the largest second
# difference in time of the window's corrections is at most POP_RAMP[0] times their smooth
# trend's (a least-squares quadratic in time over the window), by 1 from POP_RAMP[1] times.
# A dent moving smoothly but fast reads up to 2.19 (the sample stages, 24 frames); a decision
# switching between two frames reads more. The average it moves toward is the window's
# quadratic trend at the frame (trend_weights) up to TRIANGLE_RAMP[0] times, the triangle
# average from TRIANGLE_RAMP[1] times, blended between (steadied_weights): the triangle
# smooths a step the more (its second differences 0.10 of the step's against the trend's
# 0.21) but blurs a moving dent, and where the average switched on at a window's edge that
# blur popped in turn. Measured on the clean shots of 10, 16, 20 and 30 frames (the hold-out
# shots of bench_holdout.py and the quality cases), jitter > 1 on 3 shots instead of 8:
# neck_quad_30 1.36 -> 0.67, neck_tri_30 1.27 -> 0.63, irregular_30 1.27 -> 0.84,
# wavy_quad_10 1.28 -> 0.94 (residual 0.102 -> 0.076), sphere_tri_10 1.10 -> 0.53, but
# sphere_tri_30 1.65 -> 1.75 and wavy_quad_30 1.07 -> 1.28; the sample stages within 0.001.
# Before the trend, with the triangle alone: a ramp from 1.5 to 3 took the stages' smooth
# motion for pops (neck.usda 0.072 -> 0.120); the trend alone at every share (no triangle)
# sphere_tri_30 2.65 and wavy_quad_30 2.18.
POP_RAMP = (2.0, 4.0)
TRIANGLE_RAMP = (4.5, 9.0)

# A clean frame's dent zone (its membership, which the fill holds to) is the triangle-weighted
# average of the zones of the ZONE_WINDOW samples on each side and its own, each grown by that
# sample's half-width trend (zone_average). Traced on the triangulated sphere's shot of 40
# frames (jitter 1.63): with a frame's own zone imposed on the frames before and after it,
# the RMS second difference in time of the raw correction fell from 6.4 to 0.36 times the
# input's; the zone, not the seeds' directions or the choice of fill, was what popped.
# Measured on the clean hold-out shapes at 10, 20, 30 and 40 frames and the quality cases
# (37 shots): jitter > 1 on 4 shots -> none (at most 1.63 -> 0.93, mean 0.58 -> 0.36),
# residuals within -0.006 to +0.006 (mean 0.0371 -> 0.0368). 2 and 3 samples: at most 1.24
# and 1.10; 5: wavy_quad_10 0.043 -> 0.183 (the wave moves fast over 10 frames, and a wide
# average holds the dent's own vertices); the zone of each sample grown by its own
# half-width instead of its trend: at most 1.34. The zones of denoised regions are not
# averaged (their fills are, over the whole window): on four baked-noise cases it moved the
# jitter by -0.13 to +0.00 at residuals -0.01 to +0.03.
# Its sigma, the length the fill's hold scales with, is the weighted line through the
# window's at the frame (zone_average). With the membership averaged and the sigma each
# frame's own, imposing a frame's sigma on its neighbours as well took the raw correction's
# second difference on the triangulated sphere's shot of 60 frames from 1.03 to 0.14 times
# the input's. Measured on the 37 clean shots above: jitter mean 0.360 -> 0.350, at most
# 0.934 -> 0.918 (sphere_tri_40 0.934 -> 0.840, wavy_quad_30 0.481 -> 0.422; sphere_quad_30
# 0.720 -> 0.747, 4 higher by more than 0.005 and 12 lower), residuals within 0.0001; the
# seven shapes at 60 frames: sphere_tri 1.50 -> 1.41, sphere_quad 1.49 -> 1.44, irregular
# 0.80 -> 0.64, the rest within +0.003/-0.07. The window's weighted mean instead: wavy_quad
# at 60 frames 0.72 -> 1.54 (not traced; a mean is biased on a steady trend where the window
# is cut at a shot's end, a line is not); the line over 8 or 12 samples on each side: no
# better on the spheres (1.36-1.43).
ZONE_WINDOW = 4

# A denoised frame's fill is averaged over no more samples on each side than the dent takes to
# travel this many of its half-widths (fill_reach), K at most, its weights moved toward the
# narrower triangle by how much narrower it is (continuous in the reach, at a shot's end too).
# Measured on the noisy quality cases, their baked twins and the noisy hold-out shots: 1
# took the 10-frame necks 0.277 / 0.257 -> 0.223 / 0.206, the baked jitter to 0.71-1.43 (the
# necks and waves lower, the saddle 1.41 -> 1.43) and every other residual within 0.003; 0.7
# and 0.5 took the saddle's jitter to 1.96 and 2.66.
# Switching to the narrower triangle outright popped where the reach came near K at a shot's
# end (where the window's own weights are end_weights'): the baked triangulated neck 0.78 -> 2.0.
WINDOW_TRAVEL = 1.0
MIN_REACH = 1.0  # the least reach
SPEED_SAMPLES = 4  # the seeded samples the dent's speed is read from, at least


def rotate_between(vectors: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotate each row of ``vectors`` by the smallest rotation taking unit ``a`` to unit ``b``.

    Rodrigues' formula with ``w = a x b``: ``v + w x v + w x (w x v) / (1 + a . b)``. A zero
    ``a`` or ``b`` leaves its row as it is; opposite ones (no unique smallest rotation) get
    the formula with its denominator floored, finite.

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


def window_weights(offsets: np.ndarray, half_width: int, reach: float | None = None
                   ) -> np.ndarray:
    """Triangular weights ``half_width + 1 - |j|`` of the sample offsets ``j``, summing to 1.

    Parameters
    ----------
    offsets : (W,) int
        Positions of the window's samples relative to the centre, ``|j| <= half_width``
        (fewer than ``2 half_width + 1`` at the ends of a shot).
    half_width : int >= 0
    reach : float in [0, half_width], optional
        A narrower triangle, ``max(reach + 1 - |j|, 0)`` (:func:`fill_reach`); None is
        ``half_width``.

    Returns
    -------
    (W,) float64
    """
    j = np.abs(np.asarray(offsets, dtype=np.int64))
    if half_width < 0 or (j > half_width).any():
        raise ValueError(f"offsets must lie within +-{half_width}, got {offsets}")
    if reach is None:
        w = (half_width + 1 - j).astype(np.float64)
    else:
        w = np.maximum(min(float(reach), half_width) + 1.0 - j, 0.0)
    return w / w.sum()


def pop_ratio(parts: np.ndarray, offsets: np.ndarray) -> float:
    """How much more sharply a window's corrections change between frames than their smooth
    trend does.

    Parameters
    ----------
    parts : (W, R, 3) float, W >= 5
        The window's corrections on the same rows, in time order.
    offsets : (W,) int
        Their sample offsets from the centre.

    Returns
    -------
    float >= 0, or inf
        The largest second difference in time (norm over the rows) over twice the norm of the
        least-squares quadratic's second-order coefficient; 0 where every second difference
        is 0, inf where the fitted quadratic is a line.
    """
    c = np.asarray(parts, dtype=np.float64)
    x = np.asarray(offsets, dtype=np.float64)
    basis = np.stack([np.ones_like(x), x, x * x], axis=1)
    curve = np.einsum("w,wrc->rc", np.linalg.pinv(basis)[2], c)
    trend = 2.0 * float(np.sqrt(np.sum(curve**2)))
    d2 = c[2:] - 2.0 * c[1:-1] + c[:-2]
    pops = float(np.sqrt(np.max(np.sum(d2**2, axis=(1, 2)))))
    if pops == 0.0:
        return 0.0
    return pops / trend if trend > 0.0 else np.inf


def _ramp(x: float, ramp: tuple[float, float]) -> float:
    lo, hi = ramp
    return float(np.clip((x - lo) / (hi - lo), 0.0, 1.0))


def steady_share(parts: np.ndarray, offsets: np.ndarray) -> float:
    """How much of a clean frame's correction the window replaces by its average: a ramp over
    ``POP_RAMP`` of :func:`pop_ratio`.

    A correction that follows a moving dent changes smoothly in time, and averaging it over
    frames would blur the dent; one whose decisions (which fill, how wide a zone) change
    between two frames pops, and the average smooths the step over the window.

    Parameters are :func:`pop_ratio`'s.

    Returns
    -------
    float in [0, 1]
        0 up to a ratio of ``POP_RAMP[0]``, 1 from ``POP_RAMP[1]``.
    """
    return _ramp(pop_ratio(parts, offsets), POP_RAMP)


def trend_weights(offsets: np.ndarray, at: int, half_width: int) -> np.ndarray:
    """Weights of the least-squares quadratic in time through the samples, with triangular
    weights ``half_width + 1 - |j|``, evaluated at offset ``at``.

    They sum to 1 and reproduce any quadratic in time exactly: a correction that follows a
    dent moving smoothly is kept where the triangle average would blur it.

    Parameters
    ----------
    offsets : (W,) int, W >= 3
        The samples relative to the window's centre, ``|j| <= half_width``.
    at : int
        The frame's offset.
    half_width : int >= 1

    Returns
    -------
    (W,) float64 (some may be negative)
    """
    x = np.asarray(offsets, dtype=np.float64)
    if half_width < 1 or (np.abs(x) > half_width).any():
        raise ValueError(f"offsets must lie within +-{half_width}, got {offsets}")
    basis = np.stack([np.ones_like(x), x, x * x], axis=1)
    k = half_width + 1 - np.abs(x)
    gram = basis.T @ (k[:, None] * basis)
    return np.array([1.0, at, at * at]) @ np.linalg.solve(gram, basis.T * k)


def steadied_weights(triangle: np.ndarray, trend: np.ndarray, ratio: float) -> np.ndarray:
    """The weights of the average a popping clean correction moves toward: the window's
    ``trend`` (:func:`trend_weights`) up to a :func:`pop_ratio` of ``TRIANGLE_RAMP[0]``, its
    ``triangle`` (:func:`window_weights` or :func:`end_weights`) from ``TRIANGLE_RAMP[1]``,
    blended linearly between.

    Parameters
    ----------
    triangle, trend : (W,) float
    ratio : float

    Returns
    -------
    (W,) float64
    """
    b = _ramp(ratio, TRIANGLE_RAMP)
    return b * np.asarray(triangle, dtype=np.float64) + (1.0 - b) * np.asarray(trend)


def _window(n: int, t: int, half_width: int) -> range:
    """The samples of sample ``t``'s window in a run of ``n``: those within ``half_width``."""
    return range(max(0, t - half_width), min(n, t + half_width + 1))


def end_weights(offsets: np.ndarray, at: int, half_width: int, fit: float = END_FIT
                ) -> np.ndarray:
    """Weights of a window shifted inward at a shot's end, summing to 1.

    ``fit`` times the weights of a least-squares line through the samples with triangular
    weights ``half_width + 1 - |j|``, evaluated at offset ``at``; ``1 - fit`` times the
    triangle centred at ``at`` (:func:`window_weights` of the offsets within ``half_width``
    of it). At ``at = 0`` both are the plain triangle.

    Parameters
    ----------
    offsets : (2 K + 1,) int
        ``-K .. K``: the samples relative to the shifted window's centre.
    at : int
        The frame's offset, ``|at| <= K``.
    half_width : int >= 1
    fit : float in [0, 1]

    Returns
    -------
    (2 K + 1,) float64 (the line's weights may be negative)
    """
    j = np.asarray(offsets, dtype=np.int64)
    if half_width < 1 or abs(at) > half_width or (np.abs(j) > half_width).any():
        raise ValueError(f"offsets and at must lie within +-{half_width}, got {offsets}, {at}")
    x = j.astype(np.float64)
    k = half_width + 1 - np.abs(x)
    line = k / k.sum() + k * x * at / np.sum(k * x * x)
    near = np.abs(j - at) <= half_width
    tri = np.zeros_like(x)
    tri[near] = window_weights(j[near] - at, half_width)
    return fit * line + (1.0 - fit) * tri


class TemporalWindow:
    """Streaming temporal window over one mesh's frames.

    Each frame is pushed in time order with its per-frame fix, the part of that fix the
    window averages (the dent's fill, :attr:`~dentfair_usd.core.pipeline.FrameResult.fill`)
    and the input's vertex normals. A kept frame comes out as soon as the ``half_width``
    samples after it have been pushed (or the last one has): its fix with its own part
    replaced by the weighted average of the window's parts. At most ``2 half_width + 1``
    frames are held, whatever the length of the shot.

    Parameters
    ----------
    times : sequence of float
        Every time that will be pushed, ascending: the kept ones and the context samples
        around them (consecutive authored samples of the mesh).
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
        self._held: deque = deque()  # (index, points, part, normals, rows, steady)
        self._reaches: dict[int, float] = {}  # a kept frame's fill_reach, where it has one
        self._next = 0  # index of the next time to be pushed
        self._emit = 0  # index of the next time to be filtered

    def push(self, time: float, points: np.ndarray | None, part: np.ndarray | None,
             normals: np.ndarray | None, rows: np.ndarray | None = None,
             steady: np.ndarray | None = None, reach: float | None = None,
             ) -> Iterator[tuple[float, np.ndarray, bool]]:
        """Add one frame; yield each kept frame it completes.

        Parameters
        ----------
        time : float
            Must be the next of ``times``.
        points : (N, 3) float, or None for a time that is not kept
            The per-frame fix.
        part : (N, 3) float, or (R, 3) with ``rows``; None for none
            The part of the fix to average.
        normals : (N, 3) float, or (R, 3) with ``rows``; or None
            Unit vertex normals of the input, at least where ``part`` is not zero; with them
            at the centre, the other frames' parts are turned by the rotation between their
            normals and these (a frame without a part has none: its neighbours' parts are
            then averaged unturned).
        rows : (R,) int, optional
            The rows ``part`` and ``normals`` give (distinct; the others' part is zero), so a
            frame holds only its painted rows.
        steady : (N, 3) float, or (R, 3) with ``rows``; None for none
            A clean frame's whole correction (with ``part`` None). Where every sample of a
            full window (``2 K + 1``, or on a shot of fewer samples the widest full window it
            holds) has one, on the same rows, and none has a ``part``, the kept frame's
            correction moves toward their average (:func:`steadied_weights`) by
            :func:`steady_share`. In a window where other frames have a ``part``, it is this
            frame's part.
        reach : float, optional
            This frame's :func:`fill_reach`: its parts' weights move toward the triangle of
            that reach around it (``max(reach + 1 - |j|, 0)``) by ``(K - reach) / (K -
            MIN_REACH)``.

        Yields
        ------
        time : float
        points : (N, 3) float64
            ``points - part + sum_j w_j R_j part_j`` at that time, with the triangular weights
            ``w_j`` of :func:`window_weights` and ``R_j`` the rotation from sample ``j``'s
            normals to this one's. Where no part of the window moves a row, it is the
            per-frame fix bit for bit. Where the window has no part at all, the points as
            pushed.
        changed : bool
            Whether any frame of the window had a part (else ``points`` is the fix as pushed).
        """
        if self._next >= len(self.times) or time != self.times[self._next]:
            expected = self.times[self._next] if self._next < len(self.times) else "none"
            raise ValueError(f"frame {time} pushed out of order (expected {expected})")
        # The fix as given (the runner's is float32), the part and normals in float32 on their
        # rows: 12 bytes a vertex a frame for a float32 fix, and 24 a painted row with a part
        # or a steady correction (a frame has one or the other).
        self._held.append((self._next, None if points is None else np.asarray(points),
                           _f32(part), _f32(normals),
                           None if rows is None else np.asarray(rows, dtype=np.int64),
                           _f32(steady)))
        if reach is not None:
            self._reaches[self._next] = float(reach)
        self._next += 1
        yield from self._ready(self._next - 1)

    def _span(self, centre: int, k: int | None = None) -> tuple[int, int, int]:
        """First and last sample of ``centre``'s window of half-width ``k`` (default ``K``),
        and the window's own centre.

        Fewer than ``k`` samples on one side means a shot's end there (a chunk's context
        reaches ``K`` samples past it otherwise): the window is then the ``2 k + 1`` samples
        at that end, if there are as many.
        """
        n = len(self.times)
        k = self.k if k is None else k
        if n >= 2 * k + 1 and not k <= centre <= n - 1 - k:
            mid = min(max(centre, k), n - 1 - k)
            return mid - k, mid + k, mid
        return max(0, centre - k), min(n - 1, centre + k), centre

    def _steady_k(self) -> int:
        """The pop test's half-width: ``K``, or on a shot of fewer than ``2 K + 1`` samples
        the largest whose window fits in it (a chunk of such a shot holds all of it)."""
        return min(self.k, (len(self.times) - 1) // 2)

    def _reach(self, centre: int) -> tuple[int, int]:
        """First and last sample the kept frame ``centre`` reads: its window's, and the pop
        test's where that is narrower and shifted inside a short shot."""
        first, final, _ = self._span(centre)
        k = self._steady_k()
        if k < self.k:
            lo, hi, _ = self._span(centre, k)
            first, final = min(first, lo), max(final, hi)
        return first, final

    def _ready(self, last: int) -> Iterator[tuple[float, np.ndarray, bool]]:
        end = last == len(self.times) - 1
        while self._emit < len(self.times):
            centre = self._emit
            first, final = self._reach(centre)
            if final > last and not end:
                break
            self._emit += 1
            while self._held and self._held[0][0] < first:
                self._held.popleft()
            if self.times[centre] in self.keep:
                yield (self.times[centre], *self._filtered(centre))
            self._reaches.pop(centre, None)

    def _filtered(self, centre: int) -> tuple[np.ndarray, bool]:
        first, final, _ = self._span(centre)
        window = [h for h in self._held if first <= h[0] <= final]
        _, points, own, n0, own_rows, own_steady = next(h for h in window if h[0] == centre)
        if points is None:
            raise ValueError(f"kept frame {self.times[centre]} was pushed without its points")
        if all(h[2] is None for h in window):
            k = self._steady_k()
            if k < self.k:  # a short shot: the pop test's own, full window
                lo, hi, _ = self._span(centre, k)
                window = [h for h in self._held if lo <= h[0] <= hi]
                if any(h[2] is not None for h in window):
                    return points, False
            return self._steadied(centre, window, k)
        out = np.array(points, dtype=np.float64)
        target = None
        if n0 is not None:  # the centre's normals on every row (zero where it has none)
            target = np.zeros(out.shape, dtype=np.float32)
            target[slice(None) if own_rows is None else own_rows] = n0
        w = self._weights(centre, window)
        # The change: the average less this frame's own part; exactly 0 where no part moves
        # a row, and for K = 0. A clean frame among frames with parts (the noise test's
        # decision changing within the window) takes part with its whole correction, the
        # part it would have under light noise: counted as zero, it halved the correction
        # of its neighbours and doubled its own.
        if own is None:
            own = own_steady
        delta = np.zeros_like(out)
        for wj, (j, _, part, nj, rows, steady) in zip(w, window, strict=True):
            part = steady if part is None else part
            if part is None:
                continue
            at = slice(None) if rows is None else rows
            turn = j != centre and target is not None and nj is not None
            delta[at] += wj * (rotate_between(part, nj, target[at]) if turn else part)
        if own is not None:
            delta[slice(None) if own_rows is None else own_rows] -= own
        return out + delta, True

    def _weights(self, centre: int, window: list, k: int | None = None) -> np.ndarray:
        reach = self._reaches.get(centre) if k is None else None
        k = self.k if k is None else k
        _, _, mid = self._span(centre, k)
        if mid == centre:
            w = window_weights(np.array([h[0] - centre for h in window]), k)
        else:
            w = end_weights(np.array([h[0] - mid for h in window]), centre - mid, k)
        if reach is None or k <= MIN_REACH:
            return w
        # A fast dent's fill: toward the triangle of its reach around the frame, by how much
        # narrower that is, so the weights are continuous in the reach (at a shot's end too,
        # where the window's own are end_weights').
        share = float(np.clip((k - reach) / (k - MIN_REACH), 0.0, 1.0))
        offsets = np.array([h[0] - centre for h in window])
        return (1.0 - share) * w + share * window_weights(offsets, int(np.abs(offsets).max()),
                                                          reach)

    def _steadied(self, centre: int, window: list, k: int) -> tuple[np.ndarray, bool]:
        """A window of half-width ``k`` without fills: the kept frame's own fix, or its
        correction moved toward the window's average (:func:`steadied_weights`) where the
        corrections pop (:func:`steady_share`)."""
        own = next(h for h in window if h[0] == centre)
        points, n0, rows = own[1], own[3], own[4]
        if (len(window) != 2 * k + 1 or k < 2 or n0 is None
                or any(h[5] is None or h[3] is None for h in window)
                or any(not _same_rows(h[4], rows) for h in window)):
            return points, False
        offsets = np.array([h[0] - centre for h in window])
        ratio = pop_ratio(np.stack([h[5] for h in window]), offsets)
        share = _ramp(ratio, POP_RAMP)
        if share == 0.0:
            return points, False
        at = slice(None) if rows is None else rows
        _, _, mid = self._span(centre, k)
        w = steadied_weights(self._weights(centre, window, k),
                             trend_weights(offsets + centre - mid, centre - mid, k), ratio)
        average = np.zeros(n0.shape)
        for wj, h in zip(w, window, strict=True):
            average += wj * (h[5] if h[0] == centre else rotate_between(h[5], h[3], n0))
        out = np.array(points, dtype=np.float64)
        out[at] += share * (average - own[5])
        return out, True


def half_width_trend(values: Sequence[float | None], offsets: Sequence[int]) -> float | None:
    """A dent's half-width at a frame read over its window: the Theil-Sen line through the
    window's per-frame readings, at the frame, kept within their range.

    Each frame reads the half-width off its own ring profile (the dent's zone grows with it,
    :func:`~dentfair_usd.core.zone.dent_zone`), and that reading moves by about 1.5 % from
    frame to frame as the seed set changes, which made the fix pop (the triangulated sphere's
    hold-out shot of 30 frames: jitter 1.53, 0.64 with the half-width fixed). The median of
    the pairwise slopes and then of the intercepts follows a dent that widens or narrows
    steadily, which the window's median did not (a wave of 10 frames: residual 0.043 ->
    0.078), and ignores the readings of a few frames off the line.

    Parameters
    ----------
    values : (W,) float or None
        The window's readings in time order; None where a frame reads none.
    offsets : (W,) int
        Their sample offsets from the frame.

    Returns
    -------
    float, or None where no frame of the window reads one.
    """
    have = [(float(j), float(v)) for j, v in zip(offsets, values, strict=True) if v is not None]
    if not have:
        return None
    x, y = (np.array(a) for a in zip(*have, strict=True))
    i, j = np.triu_indices(x.size, 1)
    slope = float(np.median((y[j] - y[i]) / (x[j] - x[i]))) if i.size else 0.0
    return float(np.clip(np.median(y - slope * x), y.min(), y.max()))


def half_widths_at(measured: Sequence[tuple[float | None, ...]], t: int, half_width: int,
                   ) -> tuple[float | None, ...]:
    """:func:`half_width_trend` at sample ``t`` of a run of consecutive samples, over the
    ``half_width`` samples on each side (fewer within that of the run's ends), each entry
    of the tuples (the fix of the input, of a denoised copy) on its own.

    Parameters
    ----------
    measured : (F,) tuples of float or None
        Per sample, e.g. :attr:`~dentfair_usd.core.fairing.FrameAnalysis.half_widths`; only
        those within ``half_width`` of ``t`` are read.
    t : int
    half_width : int >= 0

    Returns
    -------
    tuple of float or None
    """
    near = _window(len(measured), t, half_width)
    offsets = range(near.start - t, near.stop - t)
    return tuple(half_width_trend([m[e] for m in measured[near.start:near.stop]], offsets)
                 for e in range(len(measured[t])))


def half_width_trends(measured: Sequence[tuple[float | None, ...]], half_width: int,
                      ) -> list[tuple[float | None, ...]]:
    """:func:`half_widths_at` at every sample of a run of consecutive samples.

    Returns
    -------
    (F,) tuples of float or None
    """
    return [half_widths_at(measured, t, half_width) for t in range(len(measured))]


def confidence_at(measured: Sequence[float | None], t: int, half_width: int) -> float | None:
    """A denoised frame's seed confidence read over its window: the mean of the confidences
    of the samples within ``half_width`` of sample ``t`` that have seeds, with the triangular
    weights of :func:`window_weights`.

    A faint valley found by a group of 8-11 seeds gets a confidence of 0.2-0.8 on that frame
    (:func:`~dentfair_usd.core.seeds.seed_confidence`), and the group grows and shrinks from
    frame to frame while the valley stays: the fill scaled by it stepped where the window
    could not smooth it (baked noise, the irregular saddle: confidences 0.6, 0.6, 0.8, 1, ...,
    1, 0.6, 1). Read over the window, a frame's soft group counts for as much as the valley's
    evidence around it. A sample without seeds does not count: it has no fill to scale.

    Parameters
    ----------
    measured : (F,) float or None
        Per sample of a run of consecutive samples,
        :attr:`~dentfair_usd.core.fairing.FrameAnalysis.confidence`; only those within
        ``half_width`` of ``t`` are read.
    t : int
    half_width : int >= 0

    Returns
    -------
    float in [0, 1], or None where sample ``t`` has none; exactly the sample's own where the
    window's agree.
    """
    if measured[t] is None:
        return None
    have = [(j - t, float(measured[j])) for j in _window(len(measured), t, half_width)
            if measured[j] is not None]
    offsets, values = (np.array(a) for a in zip(*have, strict=True))
    if np.all(values == values[0]):  # exactly the frame's own (a window of full groups: 1)
        return float(values[0])
    w = window_weights(offsets, half_width)
    return float(w @ values / w.sum())


def fill_reach(centres: Sequence[tuple[np.ndarray, float] | None], t: int, half_width: int
               ) -> float | None:
    """How far a denoised frame's fill average reaches: the samples on each side within which
    the dent travels ``WINDOW_TRAVEL`` of its half-widths, read from its speed over the window.

    The window blurs a dent that moves far between samples (the 10-frame noisy hold-out
    shots: a window of 3 samples a side instead of 5 took the necks 0.277 → 0.216), while a
    slow one needs the whole window against the noise baked into the surface. The speed is
    the least-squares line of the seeds' centroid against the sample offset over the seeded
    samples within ``half_width`` of ``t``, over their median half-width.

    Parameters
    ----------
    centres : (F,) tuples (centroid (3,) float, half-width float > 0) or None
        Per sample of a run of consecutive samples,
        :attr:`~dentfair_usd.core.fairing.FrameAnalysis.dent_centre`; only those within
        ``half_width`` of ``t`` are read.
    t : int
    half_width : int >= 0

    Returns
    -------
    float in [MIN_REACH, half_width), or None for the whole window: where sample ``t`` has no
    dent, fewer than ``SPEED_SAMPLES`` samples have one, or the dent is slow enough.
    """
    if centres[t] is None:
        return None
    have = [(j - t, *centres[j]) for j in _window(len(centres), t, half_width)
            if centres[j] is not None]
    if len(have) < SPEED_SAMPLES:
        return None
    x = np.array([h[0] for h in have], dtype=np.float64)
    c = np.array([h[1] for h in have], dtype=np.float64)
    size = float(np.median([h[2] for h in have]))
    x -= x.mean()
    slope = (x @ (c - c.mean(axis=0))) / (x @ x)
    speed = float(np.linalg.norm(slope)) / max(size, 1e-300)
    if speed * half_width <= WINDOW_TRAVEL:
        return None
    return max(WINDOW_TRAVEL / speed, MIN_REACH)


def tensor_average(tensors: Sequence[np.ndarray | None], t: int, half_width: int,
                   normals: np.ndarray, keys: Sequence[object] | None = None
                   ) -> np.ndarray | None:
    """A denoised frame's diffusion tensors read over its window: the triangle-weighted
    average (:func:`window_weights`) of the tensors of the samples within ``half_width`` of
    sample ``t`` that have them (on its region), projected on the frame's tangent planes
    and scaled back to trace 1.

    The directions across the dent are decided anew on every frame from its seeds on the
    denoised copy, and a short seed set on a long valley carries them far (the hold-out
    sphere's frames of 13 seeds filled worse than their input). Averaged over the window, each
    frame's fill is guided by its neighbours' directions too.

    Parameters
    ----------
    tensors : (F,) (M, 3, 3) float or None
        Per sample of a run of consecutive samples,
        :attr:`~dentfair_usd.core.fairing.FrameAnalysis.tensors`; only those within
        ``half_width`` of ``t`` are read.
    t : int
    half_width : int >= 0
    normals : (M, 3) float
        Sample ``t``'s unit normals (of its denoised copy), whose tangent planes the average
        is projected on.
    keys : (F,) optional
        Each sample's region (:attr:`~dentfair_usd.core.fairing.FrameAnalysis.region_key`):
        only the samples on sample ``t``'s are averaged.

    Returns
    -------
    (M, 3, 3) float64, or None where sample ``t`` has none.
    """
    own = tensors[t]
    if own is None:
        return None
    have = [j for j in _window(len(tensors), t, half_width) if tensors[j] is not None
            and np.shape(tensors[j]) == np.shape(own)
            and (keys is None or keys[j] == keys[t])]
    if have == [t]:
        return own
    w = window_weights(np.array(have) - t, half_width)
    total = np.zeros(np.shape(own))
    for wj, j in zip(w, have, strict=True):
        total += wj * np.asarray(tensors[j], dtype=np.float64)
    n = np.asarray(normals, dtype=np.float64)
    proj = np.eye(3)[None] - n[:, :, None] * n[:, None, :]
    total = proj @ total @ proj
    trace = np.trace(total, axis1=1, axis2=2)[:, None, None]
    return np.divide(total, trace, out=np.array(own, dtype=np.float64), where=trace > 1e-12)


def zone_window(half_width: int) -> int:
    """The half-width in samples over which a frame's dent zone is averaged
    (:func:`zone_average`): ``ZONE_WINDOW``, or the temporal window's ``half_width`` if that
    is less (0: none)."""
    return min(ZONE_WINDOW, int(half_width))


def zone_average(zones: Sequence, t: int, half_width: int):  # noqa: ANN201 (zones[t]'s type)
    """The dent's zone at sample ``t`` of a run of consecutive samples: its own, with its
    membership replaced by the triangle-weighted average (weights ``half_width + 1 - |j|``,
    renormalised over the samples that have one) of the memberships of the zones within
    ``half_width`` of it that were read on the same region as its own, and its ``sigma`` (the
    fill's hold length) by the line through theirs fitted with the same weights, at ``t``
    (kept within their range).

    Each frame's zone (the membership of :func:`~dentfair_usd.core.zone.dent_zone`) is
    continuous in the input, but steep: it follows the mesh's pattern under the curvature as
    the dent moves across it, and the fill follows the zone (see ``ZONE_WINDOW``). Its
    ``sigma`` (each sample's half-width trend) steps where that trend's median slope changes,
    and the hold, which scales with a power of it, with it; a line keeps a steadily
    widening dent's own value, where an average would lag it at a shot's ends.

    Parameters
    ----------
    zones : (F,) sequence of named tuples with ``key``, ``membership`` and ``sigma``, or None
        Per sample, e.g. :func:`~dentfair_usd.core.fairing.frame_zone`: a key naming the
        region, the (R,) membership and the half-width; only those within ``half_width`` of
        ``t`` are read.
    t : int
    half_width : int >= 0

    Returns
    -------
    ``zones[t]`` with the (R,) float64 average as its membership and the fitted ``sigma``, or
    None where sample ``t`` has no zone.
    """
    own = zones[t]
    if own is None:
        return None
    mine = own.membership
    total = np.zeros(np.shape(mine), dtype=np.float64)
    offsets, sigmas, weights = [], [], []
    for j in _window(len(zones), t, half_width):
        z = zones[j]
        if z is not None and z.key == own.key and np.shape(z.membership) == np.shape(mine):
            w = float(half_width + 1 - abs(j - t))
            total += w * np.asarray(z.membership, dtype=np.float64)
            offsets.append(float(j - t))
            sigmas.append(float(z.sigma))
            weights.append(w)
    x, y, w = np.array(offsets), np.array(sigmas), np.array(weights)
    mx, my = w @ x / w.sum(), w @ y / w.sum()
    sxx = w @ (x - mx) ** 2
    slope = float(w @ ((x - mx) * (y - my)) / sxx) if sxx > 0 else 0.0
    sigma = float(np.clip(my - slope * mx, y.min(), y.max()))  # a line overshoots a step
    return own._replace(membership=total / w.sum(), sigma=sigma)


def _same_rows(a: np.ndarray | None, b: np.ndarray | None) -> bool:
    return a is b or (a is not None and b is not None and np.array_equal(a, b))


def _f32(a: np.ndarray | None) -> np.ndarray | None:
    return None if a is None else np.asarray(a, dtype=np.float32)


def filter_results(results: Sequence, half_width: int,
                   reaches: Sequence[float | None] | None = None) -> np.ndarray:
    """:class:`TemporalWindow` over a whole shot held in memory: its
    :class:`~dentfair_usd.core.pipeline.FrameResult` list in time order (anything with
    ``points``, ``fill`` and ``fill_normals``, and optionally ``steady``; a frame with
    neither a fill nor a steady correction counts as zero), with each frame's
    :func:`fill_reach` from ``reaches`` (None: the whole window).

    Returns
    -------
    (F, N, 3) float64
    """
    n = len(results)
    win = TemporalWindow(range(n), range(n), half_width)
    out = np.empty((n, *np.shape(results[0].points)), dtype=np.float64) if n else np.empty(0)
    for t, r in enumerate(results):
        for i, pts, _ in win.push(t, r.points, r.fill, r.fill_normals,
                                  steady=getattr(r, "steady", None),
                                  reach=None if reaches is None else reaches[t]):
            out[i] = pts
    return out


class _Frame(NamedTuple):
    points: np.ndarray
    fill: np.ndarray
    fill_normals: np.ndarray


def filter_sequence(points: np.ndarray, parts: np.ndarray, normals: np.ndarray,
                    half_width: int) -> np.ndarray:
    """:func:`filter_results` on arrays.

    Parameters
    ----------
    points, parts, normals : (F, N, 3) float
        Per frame: the per-frame fix, its part to average (zeros for none), the unit vertex
        normals of the input.
    half_width : int >= 0

    Returns
    -------
    (F, N, 3) float64
    """
    return filter_results([_Frame(*f) for f in zip(points, parts, normals, strict=True)],
                          half_width)

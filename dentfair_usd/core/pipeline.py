"""One frame of dent removal: validation, then the paper's steps in order.

:class:`DentFairer` holds what depends only on the mesh (topology and its derived structures)
so that every frame of a cache reuses it; :func:`remove_dents` is the one-call entry point of
``DESIGN.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .fairing import FrameAnalysis, dentfair_frame, frame_analysis, frame_zone
from .options import DentFairOptions
from .region import RegionCache
from .smoothing import laplacian_smooth, taubin_smooth
from .topology import MeshTopology
from .zone import Zone

__all__ = ["FrameResult", "DentFairer", "read_over_window", "fill_reaches", "remove_dents",
           "validate_points", "validate_envelope"]


@dataclass(frozen=True)
class FrameResult:
    """The outcome of one frame.

    Attributes
    ----------
    points : (N, 3) float64
        Corrected points; rows with envelope 0 are bit-for-bit the input's.
    n_seeds : int
        Valley (or ridge) vertices selected on this frame (0 for the baselines).
    max_correction : float
        Largest displacement, in the points' units.
    fill : (N, 3) float64 or None
        Where the painted region was denoised and a dent found: the part of ``points -
        input`` that fills the dent; where it was fixed clean under measurable light noise
        (:func:`~dentfair_usd.core.noise.noise_state`): the whole correction. The part
        ``temporal_window`` averages over frames
        (:class:`~dentfair_usd.core.temporal.TemporalWindow`); None otherwise.
    fill_normals : (N, 3) float64 or None
        With ``fill`` or ``steady``: the input's unit vertex normals on the painted rows, zero
        elsewhere.
    steady : (N, 3) float64 or None
        On a clean frame of the converged dentfair path with a temporal window: ``points -
        input``, the whole correction, which the window averages only where it pops between
        frames (:func:`~dentfair_usd.core.temporal.steady_share`); None otherwise.
    """

    points: np.ndarray
    n_seeds: int
    max_correction: float
    fill: np.ndarray | None = None
    fill_normals: np.ndarray | None = None
    steady: np.ndarray | None = None


def validate_points(points: object, n_vertices: int | None = None) -> np.ndarray:
    """Check ``points`` is a finite (N, 3) real array; return it as an array (no copy)."""
    p = np.asarray(points)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {p.shape}")
    if not (np.issubdtype(p.dtype, np.floating) or np.issubdtype(p.dtype, np.integer)):
        raise ValueError(f"points must be real numbers, got dtype {p.dtype}")
    if n_vertices is not None and p.shape[0] != n_vertices:
        raise ValueError(f"points has {p.shape[0]} rows but the mesh has {n_vertices} points")
    if not np.all(np.isfinite(p)):
        bad = int(np.flatnonzero(~np.all(np.isfinite(p), axis=1))[0])
        raise ValueError(f"points hold NaN or inf (first at point {bad})")
    return p


def validate_envelope(envelope: object, n_vertices: int) -> np.ndarray:
    """Check ``envelope`` is a finite (N,) array in [0, 1]; return it as float64."""
    e = np.asarray(envelope)
    if e.ndim != 1 or e.shape[0] != n_vertices:
        raise ValueError(f"envelope must have shape ({n_vertices},), got {e.shape}")
    if not (np.issubdtype(e.dtype, np.floating) or np.issubdtype(e.dtype, np.integer)):
        raise ValueError(f"envelope must be real numbers, got dtype {e.dtype}")
    e = e.astype(np.float64, copy=False)
    if not np.all(np.isfinite(e)):
        raise ValueError("envelope holds NaN or inf")
    if e.size and (e.min() < 0.0 or e.max() > 1.0):
        raise ValueError(
            f"envelope must lie in [0, 1], got values in [{e.min():g}, {e.max():g}]"
        )
    return e


class DentFairer:
    """Dent removal for one mesh, reused across the frames of a cache.

    Parameters
    ----------
    face_vertex_counts, face_vertex_indices : int arrays
        Topology as in ``UsdGeom.Mesh``.
    n_points : int
        Number of points N.
    options : DentFairOptions, optional
    left_handed : bool
        The mesh's ``orientation`` is ``leftHanded`` (normals flip).
    """

    def __init__(
        self,
        face_vertex_counts: np.ndarray,
        face_vertex_indices: np.ndarray,
        n_points: int,
        options: DentFairOptions | None = None,
        *,
        left_handed: bool = False,
    ) -> None:
        self.topology = MeshTopology(n_points, face_vertex_counts, face_vertex_indices)
        self.options = options or DentFairOptions()
        self.left_handed = left_handed
        self._regions = RegionCache(self.topology)

    def fix(self, points: np.ndarray, envelope: np.ndarray,
            half_widths: tuple[float | None, float | None] = (None, None),
            analysis: FrameAnalysis | None = None,
            zone: Zone | None = None) -> FrameResult:
        """Remove dents from one frame.

        Parameters
        ----------
        points : (N, 3) float
        envelope : (N,) float in [0, 1]
        half_widths : (float or None, float or None)
            The dent's half-width to grow its zone by, on the fix of the input and of a
            denoised copy, in place of this frame's own reading (None): the temporal window's
            trend of :meth:`half_widths` (:func:`~dentfair_usd.core.temporal.half_width_trends`).
        analysis : FrameAnalysis, optional
            :meth:`analyse` of the same points and envelope, whose steps it does not repeat.
        zone : Zone, optional
            The dent's zone on the fix of the input in place of the one it would grow with
            ``half_widths``: :meth:`zone`'s, or the temporal window's average of it
            (:func:`~dentfair_usd.core.temporal.zone_average`).

        Returns
        -------
        FrameResult
        """
        n = self.topology.n_vertices
        p_in = validate_points(points, n)
        opt = self.options
        strength = float(opt.strength)
        e = validate_envelope(envelope, n)
        out = p_in.astype(np.float64)  # always a new float64 array
        painted = np.flatnonzero(e > 0)
        if painted.size == 0 or strength == 0.0:
            return FrameResult(out, 0, 0.0)
        if opt.method != "dentfair":
            e = e * strength  # the baselines: strength scales every step (eq. 2)
        n_seeds, fill, fill_normals, clean = 0, None, None, False
        if opt.method == "laplacian":
            fixed = laplacian_smooth(out, self.topology, e, opt.baseline_iterations)
        elif opt.method == "taubin":
            fixed = taubin_smooth(out, self.topology, e, opt.baseline_iterations)
        else:
            fixed, n_seeds, fill, fill_normals, clean = dentfair_frame(
                out, e, self.topology, opt, self._regions, left_handed=self.left_handed,
                half_widths=half_widths, analysis=analysis, zone=zone,
            )
            if strength != 1.0:  # the fraction of the converged correction, on the painted rows
                # (elsewhere x + s (x - x) is not x where x is -0.0)
                fixed[painted] = out[painted] + strength * (fixed[painted] - out[painted])
                fill = None if fill is None else strength * fill
        if opt.method != "dentfair":
            # Envelope-0 rows are copied back so they are bit-for-bit the input (float64 of
            # it); dentfair_frame writes only the painted rows (a whole-mesh copy-back was
            # 4 ms of the speed benchmark's frame).
            frozen = e <= 0
            fixed[frozen] = out[frozen]
        change = fixed - out
        delta = np.linalg.norm(change[painted], axis=1)
        steady = None
        if clean and opt.temporal_window > 0 and opt.iterations == 0:
            steady = change
        elif fill is None:
            fill_normals = None
        return FrameResult(fixed, n_seeds, float(delta.max()) if delta.size else 0.0, fill,
                           fill_normals, steady)

    def fix_sequence(self, frames: np.ndarray, envelope: np.ndarray) -> np.ndarray:
        """Remove dents from every frame of a shot held in memory, with the temporal window
        of ``options.temporal_window`` as ``dentfair fix`` applies it.

        Parameters
        ----------
        frames : (F, N, 3) float
            Consecutive samples of the points.
        envelope : (N,) float in [0, 1]

        Returns
        -------
        (F, N, 3) float64
        """
        from .temporal import filter_results, zone_average, zone_window

        k = self.options.temporal_window
        if not self.reads_half_widths(envelope):
            return filter_results([self.fix(p, envelope) for p in frames], k)
        analyses, widths = read_over_window([self.analyse(p, envelope) for p in frames], k)
        zones = [self.zone(envelope, a, w) for a, w in zip(analyses, widths, strict=True)]
        kz = zone_window(k)
        return filter_results([self.fix(p, envelope, w, a, zone_average(zones, t, kz))
                               for t, (p, w, a) in enumerate(zip(frames, widths, analyses,
                                                                 strict=True))], k,
                              fill_reaches(analyses, k))

    def reads_half_widths(self, envelope: np.ndarray) -> bool:
        """Whether a shot's frames are fixed with the dent's half-width read over the
        temporal window (:meth:`half_widths` first, on every frame of the window): the
        dentfair method with a window, painted vertices and a strength."""
        opt = self.options
        e = validate_envelope(envelope, self.topology.n_vertices)
        return (opt.method == "dentfair" and opt.temporal_window > 0
                and bool(np.any(e > 0)) and float(opt.strength) != 0.0)

    def half_widths(self, points: np.ndarray, envelope: np.ndarray
                    ) -> tuple[float | None, float | None]:
        """The dent's half-width in rings as :meth:`fix` reads it on this frame, on the fix of
        the input and on that of a denoised copy (None where the frame takes no such path,
        finds no dent, or the method is not dentfair): ``analyse(points, envelope).half_widths``,
        parameters as :meth:`analyse`'s."""
        a = self.analyse(points, envelope)
        return (None, None) if a is None else a.half_widths

    def analyse(self, points: np.ndarray, envelope: np.ndarray) -> FrameAnalysis | None:
        """What :meth:`fix` computes on this frame before the fill
        (:func:`~dentfair_usd.core.fairing.frame_analysis`: the noise test, steps 1-2 and the
        half-widths), to hand back to :meth:`fix` with the same points and envelope; None
        where :meth:`reads_half_widths` is false.

        Parameters
        ----------
        points : (N, 3) float
        envelope : (N,) float in [0, 1]

        Returns
        -------
        FrameAnalysis or None
        """
        n = self.topology.n_vertices
        p = validate_points(points, n).astype(np.float64)
        e = validate_envelope(envelope, n)
        if not self.reads_half_widths(e):
            return None
        return frame_analysis(p, e, self.options, self._regions, left_handed=self.left_handed)

    def zone(self, envelope: np.ndarray, analysis: FrameAnalysis | None,
             half_widths: tuple[float | None, float | None] = (None, None)) -> Zone | None:
        """The dent's zone that :meth:`fix` grows on the fix of the input with ``half_widths``
        (:func:`~dentfair_usd.core.fairing.frame_zone`), from the frame's :meth:`analyse`
        alone: what the temporal window averages into :meth:`fix`'s ``zone``.

        Parameters
        ----------
        envelope : (N,) float in [0, 1]
            As analysed.
        analysis : FrameAnalysis or None
        half_widths : (float or None, float or None)
            As for :meth:`fix`.

        Returns
        -------
        Zone or None
            None where the frame has no fix of the input with a dent (or no analysis).
        """
        if analysis is None:
            return None
        e = validate_envelope(envelope, self.topology.n_vertices)
        return frame_zone(e, analysis, half_widths[0], self.options, self._regions)

    def windowed(self, envelope: np.ndarray) -> bool:
        """Whether :meth:`fix` gives every frame with this envelope a part for the temporal
        window (a ``fill`` or a ``steady`` correction): the converged dentfair path with a
        window, painted vertices and a strength. A farm chunk's context samples are fixed
        only then (the explicit sweeps and the baselines never give one)."""
        opt = self.options
        e = validate_envelope(envelope, self.topology.n_vertices)
        return (opt.method == "dentfair" and opt.iterations == 0 and opt.temporal_window > 0
                and bool(np.any(e > 0)) and float(opt.strength) != 0.0)


def read_over_window(analyses: list[FrameAnalysis | None], half_width: int
                     ) -> tuple[list[FrameAnalysis | None], list[tuple[float | None, ...]]]:
    """What the first pass of a temporal window reads over it, for a run of consecutive
    samples: each sample's analysis with its soft seeds' confidence and its denoised fix's
    diffusion tensors read over the window (:func:`~.temporal.confidence_at`,
    :func:`~.temporal.tensor_average`), and the dent's half-widths' trend at each sample
    (:func:`~.temporal.half_width_trends`), which its zone grows by.

    Parameters
    ----------
    analyses : (F,) FrameAnalysis or None
        :meth:`DentFairer.analyse` of each sample.
    half_width : int >= 0
        The window's ``K``.

    Returns
    -------
    analyses : (F,) FrameAnalysis or None
    half_widths : (F,) tuples of float or None
    """
    from .temporal import confidence_at, half_width_trends, tensor_average

    confidences = [None if a is None else a.confidence for a in analyses]
    tensors = [None if a is None else a.tensors for a in analyses]
    keys = [None if a is None else a.region_key for a in analyses]
    read = [a if a is None else
            a.with_confidence(confidence_at(confidences, t, half_width)).with_tensors(
                None if a.tensors is None else
                tensor_average(tensors, t, half_width, a.noisy.normals, keys))
            for t, a in enumerate(analyses)]
    widths = half_width_trends([(None, None) if a is None else a.half_widths for a in read],
                               half_width)
    return read, widths


def fill_reaches(analyses: list[FrameAnalysis | None], half_width: int) -> list[float | None]:
    """Each sample's :func:`~.temporal.fill_reach` over the window of a run of consecutive
    samples, from their :attr:`~.fairing.FrameAnalysis.dent_centre`.

    Parameters
    ----------
    analyses : (F,) FrameAnalysis or None
        :meth:`DentFairer.analyse` of each sample.
    half_width : int >= 0

    Returns
    -------
    (F,) float or None
    """
    from .temporal import fill_reach

    centres = [None if a is None else a.dent_centre for a in analyses]
    return [fill_reach(centres, t, half_width) for t in range(len(centres))]


def remove_dents(
    points: np.ndarray,
    face_vertex_counts: np.ndarray,
    face_vertex_indices: np.ndarray,
    envelope: np.ndarray,
    mode: str = "dent",
    **options: object,
) -> np.ndarray:
    """Remove dents (or wrinkles) from one frame of a mesh.

    Parameters
    ----------
    points : (N, 3) float
        Vertex positions, any float or int dtype.
    face_vertex_counts : (F,) int
    face_vertex_indices : (K,) int
        Topology as in ``UsdGeom.Mesh``.
    envelope : (N,) float in [0, 1]
        Where and how strongly to correct; 0 leaves a vertex bit-for-bit unchanged.
    mode : {"dent", "wrinkle", "both"}
    **options
        Any field of :class:`DentFairOptions` (``method``, ``strength``, ...), and
        ``left_handed`` for meshes with ``orientation = "leftHanded"``. ``temporal_window``
        needs neighbouring frames: one frame is fixed on its own (see
        :meth:`DentFairer.fix_sequence` for a shot).

    Returns
    -------
    (N, 3) float64
        A new array.

    Raises
    ------
    ValueError
        For malformed input, naming what is wrong.
    """
    left_handed = bool(options.pop("left_handed", False))
    opts = DentFairOptions.from_kwargs(mode=mode, **options)
    p = validate_points(points)
    fairer = DentFairer(
        face_vertex_counts, face_vertex_indices, p.shape[0], opts, left_handed=left_handed
    )
    return fairer.fix(p, envelope).points

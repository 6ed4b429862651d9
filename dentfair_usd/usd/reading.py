"""Reading meshes to fix from a composed stage: selection, checks, per-frame points and envelope.

Everything is read through the composed stage, so a shot that references the asset (topology,
envelope, ``DentFairAPI``) and sublayers the cache (points samples) works as it composes. Every
problem with the input raises :class:`DentFairInputError` naming the file, prim and frame.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from pxr import Sdf, Tf, Usd, UsdGeom

from ..core.normals import normals_count
from ..core.options import DentFairOptions
from ..core.temporal import zone_window
from ..frames import format_frames, samples_for_frames
from .errors import DentFairInputError
from .schema import ENVELOPE_PRIMVAR, SCHEMA_NAME, has_api, read_schema_settings

__all__ = [
    "MeshPlan",
    "open_stage",
    "layer_files",
    "select_meshes",
    "plan_mesh",
    "plan_meshes",
    "time_code",
    "read_points",
    "read_envelope",
    "read_topology",
    "read_normals",
    "authored_normals",
    "FrameReader",
]


def time_code(t: float | None) -> Usd.TimeCode:
    """``None`` is the default time (a mesh with no time samples)."""
    return Usd.TimeCode.Default() if t is None else Usd.TimeCode(t)


@dataclass(frozen=True)
class MeshPlan:
    """What to do with one mesh; small and picklable (topology is re-read by each worker).

    Attributes
    ----------
    path : str
        Prim path in the input stage's namespace.
    n_points, n_faces : int
    left_handed : bool
        ``orientation == "leftHanded"``.
    options : DentFairOptions
        Schema settings overridden by the command line.
    times : tuple of (float or None)
        Processed time codes, ascending; ``(None,)`` for a mesh with only a default value.
    envelope_varies : bool
        The envelope primvar (or its indices) is time-sampled.
    settings_source : dict
        Which option came from where (``"schema"`` or ``"cli"``), for the layer's record.
    context : tuple of float
        Authored samples that are not processed but lie in the temporal window of one that is
        (:func:`context_samples`: ``options.temporal_window`` samples on each side, up to
        twice that toward the middle near a shot's end): computed for the window, not written.
    measure : tuple of float
        With the dentfair method and a window, the authored samples past the fixed ones
        (``times`` and ``context``) that their fixes read: the samples whose dent zone they
        average (``zone_window`` on each side) and those whose half-widths the window reads
        for these zones (``temporal_window`` on each side of them). Analysed, neither fixed
        nor written (``runner._fix_tasks``).
    normals : str, optional
        The authored normals the writer turns with the fix (``"normals"`` or
        ``"primvars:normals"``, the one that wins); ``None``: none authored, or kept.
    normals_interpolation : str, optional
    normals_note : str
        What happens to the mesh's authored normals, for the record and the summary.
    coverage_note : str
        For a run of some of the authored samples: how many are left out, and that over the
        input alone USD shows the layer's samples there (a stronger layer's samples win at
        every time: interpolated between them, held past its first and last); empty when
        every sample is processed.
    """

    path: str
    n_points: int
    n_faces: int
    left_handed: bool
    options: DentFairOptions
    times: tuple[float | None, ...]
    envelope_varies: bool
    settings_source: dict[str, str] = field(default_factory=dict)
    context: tuple[float, ...] = ()
    measure: tuple[float, ...] = ()
    normals: str | None = None
    normals_interpolation: str | None = None
    normals_note: str = ""
    coverage_note: str = ""


def layer_files(stage: Usd.Stage) -> list[str]:
    """The files of every layer the stage is composed of (root, sublayers, references,
    payloads, value clips), which no output may overwrite."""
    return sorted({layer.realPath for layer in stage.GetUsedLayers() if layer.realPath})


def open_stage(path: str | os.PathLike) -> Usd.Stage:
    """Open a stage (all payloads loaded); a missing or non-USD file is an input error."""
    path = os.fspath(path)
    if not os.path.exists(path):
        raise DentFairInputError("input file does not exist", file=path)
    if os.path.isdir(path):
        raise DentFairInputError("input is a folder, not a USD file", file=path)
    if Sdf.FileFormat.FindByExtension(os.path.splitext(path)[1].lstrip(".") or "?") is None:
        raise DentFairInputError("not a USD file (unknown extension)", file=path)
    try:
        stage = Usd.Stage.Open(path, Usd.Stage.LoadAll)
    except Tf.ErrorException as exc:
        msg = " ".join(str(exc).split())
        raise DentFairInputError(f"not a readable USD file ({msg[:300]})", file=path) from None
    if stage is None:
        raise DentFairInputError("not a readable USD file", file=path)
    return stage


def _file(stage: Usd.Stage) -> str:
    return stage.GetRootLayer().realPath or stage.GetRootLayer().identifier


def composition_errors(stage: Usd.Stage, prim_path: str | None = None) -> list[str]:
    """Messages of the stage's composition errors (a sublayer or a referenced asset that
    could not be opened, a missing referenced prim, ...) that may change what ``prim_path``
    composes to: those at that prim or an ancestor, the root's (sublayers) included; every
    one when ``prim_path`` is None."""
    out = []
    for err in stage.GetCompositionErrors():
        site = err.rootSite.path
        if prim_path is None or site.IsAbsoluteRootPath() or Sdf.Path(prim_path).HasPrefix(site):
            out.append(" ".join(str(err).split()).rstrip("."))
    return out


def _composition_error(stage: Usd.Stage, prim_path: str | None) -> DentFairInputError | None:
    """An input error for the composition errors that touch ``prim_path``, if any."""
    errs = composition_errors(stage, prim_path)
    if not errs:
        return None
    more = f" (and {len(errs) - 1} more)" if len(errs) > 1 else ""
    return DentFairInputError(
        f"the stage does not compose completely: {errs[0]}{more}; points would be read from "
        "an incomplete stage", file=_file(stage), prim=prim_path)


def select_meshes(stage: Usd.Stage, prim_paths: list[str] | tuple[str, ...] = ()) -> list[Usd.Prim]:
    """The named prims (each must be a ``UsdGeom.Mesh``; one named twice counts once), or
    every mesh with ``DentFairAPI``."""
    file = _file(stage)
    if prim_paths:
        out = []
        for p in dict.fromkeys(prim_paths):  # a farm's list may repeat one: keep the first
            if not Sdf.Path.IsValidPathString(p) or not Sdf.Path(p).IsAbsolutePath():
                raise DentFairInputError("not a valid absolute prim path", file=file, prim=p)
            prim = stage.GetPrimAtPath(p)
            if not prim:
                err = _composition_error(stage, p)
                raise err or DentFairInputError("no such prim on the stage", file=file, prim=p)
            if not prim.IsA(UsdGeom.Mesh):
                kind = prim.GetTypeName() or "typeless prim"
                raise DentFairInputError(f"is a {kind}, not a UsdGeom.Mesh", file=file, prim=p)
            if prim.IsInstanceProxy():
                raise _in_instance(file, p, _instance_of(prim))
            out.append(prim)
        return out
    out = [p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh) and has_api(p)]
    # Stage.Traverse skips instances' contents; a mesh with the API there is reported rather
    # than left out without a word.
    for proto in stage.GetPrototypes():
        for q in Usd.PrimRange(proto):
            if q.IsA(UsdGeom.Mesh) and has_api(q) and proto.GetInstances():
                inst = proto.GetInstances()[0].GetPath()
                where = inst.AppendPath(q.GetPath().MakeRelativePath(proto.GetPath()))
                raise _in_instance(file, str(where), str(inst),
                                   ", or name the meshes to fix with --prim")
    if not out:
        err = _composition_error(stage, None)
        if err is not None:
            raise err
        raise DentFairInputError(
            f"no UsdGeom.Mesh with {SCHEMA_NAME} on the stage "
            "(apply it with 'dentfair setup', or name meshes with --prim)",
            file=file,
        )
    return out


def _instance_of(prim: Usd.Prim) -> str:
    """Path of the instance an instance proxy ``prim`` lies under."""
    while prim and not prim.IsInstance():
        prim = prim.GetParent()
    return str(prim.GetPath())


def _in_instance(file: str, path: str, instance: str, hint: str = "") -> DentFairInputError:
    return DentFairInputError(
        f"lies inside the instance {instance}, whose contents come from a shared prototype: an "
        "override there would have no effect. Make that prim not instanceable "
        f"(instanceable = false) to fix this mesh{hint}", file=file, prim=path)


def read_topology(prim: Usd.Prim, t: float | None) -> tuple[np.ndarray, np.ndarray]:
    """``(faceVertexCounts, faceVertexIndices)`` at time ``t`` as int arrays (views of Vt)."""
    mesh = UsdGeom.Mesh(prim)
    tc = time_code(t)
    counts = mesh.GetFaceVertexCountsAttr().Get(tc)
    indices = mesh.GetFaceVertexIndicesAttr().Get(tc)
    return (np.asarray(counts if counts is not None else [], dtype=np.int32),
            np.asarray(indices if indices is not None else [], dtype=np.int32))


def read_points(prim: Usd.Prim, t: float | None, n_points: int | None = None,
                file: str | None = None) -> np.ndarray:
    """Points at time ``t``: an (N, 3) float32 view of the Vt array (no copy)."""
    value = UsdGeom.Mesh(prim).GetPointsAttr().Get(time_code(t))
    if value is None:
        raise DentFairInputError("mesh has no points value", file=file, prim=str(prim.GetPath()),
                                 frame=_fr(t))
    pts = np.asarray(value)
    if pts.ndim != 2 or pts.shape[1] != 3:
        pts = pts.reshape(-1, 3)
    if n_points is not None and len(pts) != n_points:
        raise DentFairInputError(
            f"points has {len(pts)} entries but the mesh had {n_points} (topology changed?)",
            file=file, prim=str(prim.GetPath()), frame=_fr(t),
        )
    finite = np.isfinite(pts).all(axis=1)
    if not finite.all():
        bad = np.flatnonzero(~finite)
        raise DentFairInputError(
            f"points hold NaN or inf at {bad.size} point(s), the first at point {int(bad[0])}",
            file=file, prim=str(prim.GetPath()), frame=_fr(t),
        )
    return pts


def _fr(t: float | None) -> float:
    return float("nan") if t is None else t  # NaN prints as "default time"


def _envelope_primvar(prim: Usd.Prim, file: str) -> UsdGeom.Primvar:
    pv = UsdGeom.PrimvarsAPI(prim).GetPrimvar(ENVELOPE_PRIMVAR)
    path = str(prim.GetPath())
    if not pv or not pv.HasValue():
        raise DentFairInputError(
            f"mesh has no envelope primvar primvars:{ENVELOPE_PRIMVAR} "
            "(paint one, or author a constant one with 'dentfair setup')",
            file=file, prim=path,
        )
    if pv.GetTypeName().scalarType not in (Sdf.ValueTypeNames.Float, Sdf.ValueTypeNames.Double,
                                           Sdf.ValueTypeNames.Half) or not pv.GetTypeName().isArray:
        raise DentFairInputError(
            f"envelope primvar has type {pv.GetTypeName()}, expected float[]", file=file, prim=path
        )
    interp = pv.GetInterpolation()
    if interp != UsdGeom.Tokens.vertex:
        raise DentFairInputError(
            f"envelope primvar has {interp!r} interpolation, expected 'vertex'",
            file=file, prim=path,
        )
    return pv


def read_envelope(prim: Usd.Prim, t: float | None, n_points: int, file: str) -> np.ndarray:
    """The envelope at time ``t`` as (N,) float32, flattened if indexed, checked in [0, 1]."""
    pv = _envelope_primvar(prim, file)
    value = pv.ComputeFlattened(time_code(t))
    path = str(prim.GetPath())
    if value is None:
        raise DentFairInputError("envelope primvar has no value", file=file, prim=path,
                                 frame=_fr(t))
    env = np.asarray(value, dtype=np.float32)
    if env.shape != (n_points,):
        raise DentFairInputError(
            f"envelope has {env.size} values but the mesh has {n_points} points",
            file=file, prim=path, frame=_fr(t),
        )
    finite = np.isfinite(env)
    if not finite.all():
        bad = np.flatnonzero(~finite)
        raise DentFairInputError(
            f"envelope holds NaN or inf at {bad.size} point(s), the first at point "
            f"{int(bad[0])}; values must lie in [0, 1]",
            file=file, prim=path, frame=_fr(t),
        )
    if env.size and (env.min() < 0 or env.max() > 1):
        raise DentFairInputError(
            f"envelope values must lie in [0, 1], got [{env.min():g}, {env.max():g}]",
            file=file, prim=path, frame=_fr(t),
        )
    return env


def authored_normals(prim: Usd.Prim) -> tuple[Usd.Attribute | None, str, bool]:
    """``(attribute, interpolation, indexed)`` of the normals that shade the mesh:
    ``primvars:normals`` if authored (it wins over ``normals``), else ``normals``; ``None``
    when neither has a value."""
    pv = UsdGeom.PrimvarsAPI(prim).GetPrimvar(UsdGeom.Tokens.normals)
    if pv and pv.HasAuthoredValue():
        return pv.GetAttr(), pv.GetInterpolation(), pv.IsIndexed()
    mesh = UsdGeom.Mesh(prim)
    attr = mesh.GetNormalsAttr()
    if attr and attr.HasAuthoredValue():
        return attr, mesh.GetNormalsInterpolation(), False
    return None, "", False


def plan_normals(prim: Usd.Prim, t: float | None, n_points: int, n_faces: int, n_corners: int,
                 carry: bool = True) -> tuple[str | None, str | None, str]:
    """Decide what becomes of the mesh's authored normals: ``(attribute name to carry or
    None, its interpolation, a note)``. They are carried (turned with the fix) unless
    ``carry`` is off, they are indexed (one value shared by several vertices cannot turn two
    ways), their interpolation is ``constant``, or their count does not fit it."""
    attr, interp, indexed = authored_normals(prim)
    if attr is None:
        return None, None, ""
    name = attr.GetName()
    if not carry:
        return None, interp, f"{name} ({interp}) kept as authored (--normals keep)"
    if indexed:
        return None, interp, (f"{name} ({interp}) is indexed: kept as authored, so its shading "
                              "does not follow the fix")
    want = normals_count(interp, n_points, n_faces, n_corners)
    value = attr.Get(time_code(t))
    if want is None or value is None or len(value) != want:
        why = (f"{interp} interpolation" if want is None else
               "no value" if value is None else f"{len(value)} values for {want}")
        return None, interp, (f"{name} ({why}) kept as authored, so its shading does not "
                              "follow the fix")
    return name, interp, f"{name} ({interp}) turned with the fix"


def read_normals(prim: Usd.Prim, name: str, interpolation: str, t: float | None,
                 n_points: int, n_faces: int, n_corners: int, file: str) -> np.ndarray:
    """The authored normals ``name`` at ``t`` as (M, 3) float32, their count checked against
    ``interpolation``."""
    value = prim.GetAttribute(name).Get(time_code(t))
    want = normals_count(interpolation, n_points, n_faces, n_corners)
    got = 0 if value is None else len(value)
    if got != want:
        raise DentFairInputError(
            f"{name} has {got} values here but {want} for {interpolation} interpolation (run "
            "with --normals keep to leave the normals as authored)",
            file=file, prim=str(prim.GetPath()), frame=_fr(t))
    return np.asarray(value, dtype=np.float32).reshape(-1, 3)


def _topology_varies(mesh: UsdGeom.Mesh) -> bool:
    """Whether the mesh's face counts or indices might change over time."""
    return bool(mesh.GetFaceVertexCountsAttr().ValueMightBeTimeVarying()
                or mesh.GetFaceVertexIndicesAttr().ValueMightBeTimeVarying())


def _same_topology(prim: Usd.Prim, t: float | None, ref: tuple[np.ndarray, np.ndarray]) -> bool:
    """Whether the topology at ``t`` is ``ref`` (counts, indices)."""
    return all(np.array_equal(a, b) for a, b in zip(read_topology(prim, t), ref, strict=True))


def _check_topology(prim: Usd.Prim, times: list[float | None],
                    file: str) -> tuple[int, int, int]:
    """Topology must not vary over ``times``; returns ``(n_points, n_faces, n_corners)``."""
    mesh = UsdGeom.Mesh(prim)
    path = str(prim.GetPath())
    counts, indices = read_topology(prim, times[0])
    if counts.size == 0:
        raise DentFairInputError("mesh has no faceVertexCounts", file=file, prim=path)
    if int(counts.sum()) != indices.size or np.any(counts < 3):
        raise DentFairInputError(
            "faceVertexCounts and faceVertexIndices disagree (or a face has < 3 vertices)",
            file=file, prim=path, frame=_fr(times[0]),
        )
    if _topology_varies(mesh):
        for t in times[1:]:
            if not _same_topology(prim, t, (counts, indices)):
                raise DentFairInputError(
                    "topology (faceVertexCounts/faceVertexIndices) changes between frames "
                    f"{_fmt(times[0])} and {_fmt(t)}; it must stay constant over the processed "
                    "frames", file=file, prim=path, frame=_fr(t),
                )
    n_points = len(read_points(prim, times[0], file=file))
    if indices.size and indices.min() < 0:
        raise DentFairInputError(
            f"faceVertexIndices hold a negative index ({int(indices.min())})",
            file=file, prim=path, frame=_fr(times[0]),
        )
    if indices.size and indices.max() >= n_points:
        raise DentFairInputError(
            f"faceVertexIndices reach point {int(indices.max())} but the mesh has "
            f"{n_points} points",
            file=file, prim=path, frame=_fr(times[0]),
        )
    return n_points, int(counts.size), int(indices.size)


def _fmt(t: float | None) -> str:
    return "default" if t is None else format_frames([t])


def plan_mesh(
    stage: Usd.Stage,
    prim: Usd.Prim,
    frames: list[float] | None = None,
    overrides: dict[str, Any] | None = None,
    *,
    carry_normals: bool = True,
) -> MeshPlan:
    """Check one mesh and decide its frames and settings.

    Parameters
    ----------
    frames : list of float, optional
        Requested time codes; ``None`` means every authored time sample of ``points``.
    overrides : dict, optional
        ``DentFairOptions`` keywords from the command line (``None`` values ignored); they win
        over the prim's ``dentfair:`` attributes.
    carry_normals : bool
        Turn authored normals with the fix (:func:`plan_normals`); off: keep them as authored.
    """
    file = _file(stage)
    path = str(prim.GetPath())
    err = _composition_error(stage, path)
    if err is not None:
        raise err
    samples = UsdGeom.Mesh(prim).GetPointsAttr().GetTimeSamples()
    if frames is None:
        times: list[float | None] = list(samples) if samples else [None]
    else:
        if not samples:
            raise DentFairInputError(
                f"--frames {format_frames(frames)} names no authored frame: points has no time "
                "samples (run without --frames to fix its default value)", file=file, prim=path,
            )
        times = samples_for_frames(samples, frames)
        if not times:
            raise DentFairInputError(
                f"--frames {format_frames(frames)} names no authored frame; points has samples "
                f"at {format_frames(samples)}", file=file, prim=path,
            )
    chosen = set(times)
    left_out = [t for t in samples if t not in chosen]
    coverage = "" if not left_out else (
        f"{len(left_out)} of the {len(samples)} authored samples (from "
        f"{format_frames(left_out[:1])} to {format_frames(left_out[-1:])}) are not in the "
        "layer: over the input alone, USD shows the layer's own samples there (interpolated "
        "between them, held past the first and last); merge it with the layers of the other "
        "frames")
    n_points, n_faces, n_corners = _check_topology(prim, times, file)
    normals, normals_interp, normals_note = plan_normals(prim, times[0], n_points, n_faces,
                                                         n_corners, carry_normals)
    pv = _envelope_primvar(prim, file)
    read_envelope(prim, times[0], n_points, file)
    indices_attr = pv.GetIndicesAttr()
    envelope_varies = bool(pv.ValueMightBeTimeVarying()
                           or (indices_attr and indices_attr.ValueMightBeTimeVarying()))
    schema = read_schema_settings(prim)
    cli = {k: v for k, v in (overrides or {}).items() if v is not None}
    source = {k: "schema" for k in schema} | {k: "cli" for k in cli}
    try:
        options = DentFairOptions.from_kwargs(**(schema | cli))
    except (ValueError, TypeError) as exc:
        raise DentFairInputError(f"bad settings: {exc}", file=file, prim=path) from None
    mesh = UsdGeom.Mesh(prim)
    orientation = mesh.GetOrientationAttr().Get()
    # The window's context samples stop where the topology stops matching the processed
    # frames' (a full run could not cross that change either).
    joins = None
    if _topology_varies(mesh):
        first = read_topology(prim, times[0])

        def joins(t: float) -> bool:
            return _same_topology(prim, t, first)
    context = context_samples(list(samples), times, options.temporal_window, joins)
    measure: tuple[float, ...] = ()
    if options.method == "dentfair" and options.temporal_window > 0:
        # The fixed samples' zones are averaged over zone_window samples, each grown by the
        # half-width read over the temporal window around it.
        fixed = [*times, *context]
        zoned = context_samples(list(samples), fixed, zone_window(options.temporal_window),
                                joins)
        measure = tuple(sorted({*zoned, *context_samples(list(samples), [*fixed, *zoned],
                                                          options.temporal_window, joins)}
                               - set(fixed)))
    return MeshPlan(
        path=path,
        n_points=n_points,
        n_faces=n_faces,
        left_handed=orientation == UsdGeom.Tokens.leftHanded,
        options=options,
        times=tuple(times),
        envelope_varies=envelope_varies,
        settings_source=source,
        context=context,
        measure=measure,
        normals=normals,
        normals_interpolation=normals_interp,
        normals_note=normals_note,
        coverage_note=coverage,
    )


def context_samples(samples: list[float], times: list[float | None], k: int,
                    joins: Callable[[float], bool] | None = None) -> tuple[float, ...]:
    """The authored ``samples`` of the temporal windows of ``times``, not in ``times``.

    Each window spans ``k`` positions on each side. Walking out from a time, a sample for
    which ``joins`` is false ends the window on that side (a change of topology: a shot cut,
    as far as the window is concerned), as does the end of ``samples``; within ``k`` of such
    an end the window reaches ``2 k`` positions from that end on the other side instead
    (:class:`~dentfair_usd.core.temporal.TemporalWindow` shifts it inward there).

    >>> context_samples([1.0, 2.0, 3.0, 4.0, 5.0, 6.0], [3.0, 4.0], 1)
    (2.0, 5.0)
    >>> context_samples([1.0, 2.0, 3.0, 4.0, 5.0, 6.0], [1.0], 2)
    (2.0, 3.0, 4.0, 5.0)
    """
    if k <= 0 or not samples:
        return ()
    chosen = set(times)
    joined: dict[int, bool] = {}

    def inside(j: int) -> bool:
        if not 0 <= j < len(samples):
            return False
        if samples[j] in chosen or joins is None:
            return True
        if j not in joined:
            joined[j] = bool(joins(samples[j]))
        return joined[j]

    def reach(i: int, step: int, most: int) -> int:
        n = 0
        while n < most and inside(i + step * (n + 1)):
            n += 1
        return n

    near: set[int] = set()
    for i in (i for i, s in enumerate(samples) if s in chosen):
        left, right = reach(i, -1, k), reach(i, 1, k)
        if left < k:
            right = reach(i, 1, 2 * k - left)
        if right < k:
            left = reach(i, -1, 2 * k - right)
        near.update(range(i - left, i + right + 1))
    return tuple(samples[j] for j in sorted(near) if samples[j] not in chosen)


def plan_meshes(
    stage: Usd.Stage,
    prim_paths: list[str] | tuple[str, ...] = (),
    frames: list[float] | None = None,
    overrides: dict[str, Any] | None = None,
    *,
    carry_normals: bool = True,
) -> list[MeshPlan]:
    """:func:`select_meshes` then :func:`plan_mesh` for each."""
    return [plan_mesh(stage, p, frames, overrides, carry_normals=carry_normals)
            for p in select_meshes(stage, prim_paths)]


class FrameReader:
    """Per-process reader of one input stage (workers open the stage by path: USD objects do
    not pickle). Caches each mesh's prim and its envelope when that is not time-sampled."""

    def __init__(self, input_path: str) -> None:
        self.input_path = input_path
        self.stage = open_stage(input_path)
        self._static_env: dict[str, np.ndarray] = {}

    def prim(self, path: str) -> Usd.Prim:
        prim = self.stage.GetPrimAtPath(path)
        if not prim:
            raise DentFairInputError("prim disappeared from the stage", file=self.input_path,
                                     prim=path)
        return prim

    def topology(self, plan: MeshPlan) -> tuple[np.ndarray, np.ndarray]:
        return read_topology(self.prim(plan.path), plan.times[0])

    def read(self, plan: MeshPlan, t: float | None) -> tuple[np.ndarray, np.ndarray]:
        """``(points (N, 3) float32, envelope (N,) float32)`` of ``plan``'s mesh at ``t``."""
        pts = read_points(self.prim(plan.path), t, plan.n_points, self.input_path)
        return pts, self.envelope(plan, t)

    def envelope(self, plan: MeshPlan, t: float | None) -> np.ndarray:
        """The envelope (N,) float32 of ``plan``'s mesh at ``t`` (read once if not sampled)."""
        if plan.envelope_varies:
            return read_envelope(self.prim(plan.path), t, plan.n_points, self.input_path)
        env = self._static_env.get(plan.path)
        if env is None:
            env = read_envelope(self.prim(plan.path), t, plan.n_points, self.input_path)
            self._static_env[plan.path] = env
        return env

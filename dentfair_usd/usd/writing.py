"""Writing override layers (streamed to disk) and the composed stage.

The override layer holds only ``over`` specs at each mesh's path in the input stage's namespace
(ancestors too, no ``typeName``) and, on each mesh, a ``points`` attribute spec (``point3f[]``)
with time samples for the processed frames, plus the mesh's authored normals (``normals`` or
``primvars:normals``, ``normal3f[]``) turned with the fix where it has them.

Streaming: samples are authored into a ``.usdc`` layer in the output folder that is saved every
``flush_bytes`` of new samples. A crate ``Save`` of a layer that already lives in that file
appends only the new data, and the saved samples become file-backed values that the layer
no longer holds in memory, so peak memory stays flat however many frames are written (measured:
100k points, 48 and 480 frames, same peak). ``.usda`` output is converted from that file at
the end. The file is renamed into place (``os.replace``) only when complete, so a failure leaves
nothing behind.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterable
from typing import Any

import numpy as np
from pxr import Sdf, Tf, Usd, UsdGeom, Vt

from .errors import DentFairInputError

__all__ = [
    "OverrideWriter",
    "LAYER_TIME_KEYS",
    "check_output_path",
    "atomic_export",
    "write_composed_stage",
    "copy_override_layers",
    "open_layer",
]

# Attributes a chunk may hold, and merge joins.
_MERGED = (UsdGeom.Tokens.points, UsdGeom.Tokens.normals, "primvars:normals")
LAYER_TIME_KEYS = ("startTimeCode", "endTimeCode", "timeCodesPerSecond", "framesPerSecond")
DEFAULT_FLUSH_BYTES = 64 << 20
_EXTENSIONS = (".usd", ".usdc", ".usda")


def _same_file(a: str, b: str) -> bool:
    return os.path.abspath(a) == os.path.abspath(b) or (
        os.path.exists(a) and os.path.exists(b) and os.path.samefile(a, b))


def check_output_path(path: str, *, inputs: Iterable[str] = (), used: Iterable[str] = (),
                      what: str = "output") -> str:
    """Validate an output path before any work: known extension, not one of ``inputs`` nor of
    the layers the input stage ``used`` (its sublayers, references, payloads: writing there
    would overwrite the cache the fix reads), and a parent that is (or can become) a writable
    folder. Returns the absolute path."""
    out = os.path.abspath(path)
    ext = os.path.splitext(out)[1].lower()
    if ext not in _EXTENSIONS:
        raise DentFairInputError(f"{what} must end in .usdc, .usda or .usd, got {ext or 'none'!r}",
                                 file=path)
    for inp in inputs:
        if _same_file(inp, out):
            raise DentFairInputError(f"{what} is the input file; it must be a different file",
                                     file=path)
    for layer in used:
        if _same_file(layer, out):
            raise DentFairInputError(
                f"{what} is {layer}, a layer the input stage is composed of (a sublayer, "
                "reference or payload); it must be a different file", file=path)
    if os.path.isdir(out):
        raise DentFairInputError(f"{what} is a folder", file=path)
    parent = os.path.dirname(out)
    probe = parent
    while not os.path.exists(probe):
        probe = os.path.dirname(probe)
    if not os.path.isdir(probe):
        raise DentFairInputError(f"{what} folder cannot be made: {probe} is a file", file=path)
    if not os.access(probe, os.W_OK):
        raise DentFairInputError(f"{what} folder {probe} is not writable", file=path)
    return out


def _tmp_beside(path: str, ext: str) -> str:
    folder, name = os.path.split(path)
    return os.path.join(folder, f".{name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp{ext}")


def _make_parent(path: str) -> list[str]:
    """Create ``path``'s folder if missing; returns the folders created, deepest first."""
    created = []
    folder = os.path.dirname(path)
    while folder and not os.path.exists(folder):
        created.append(folder)
        folder = os.path.dirname(folder)
    try:
        os.makedirs(os.path.dirname(path), exist_ok=True)
        return created
    except OSError as exc:
        raise DentFairInputError(f"cannot create the output folder ({exc.strerror})",
                                 file=path) from None


def atomic_export(layer: Sdf.Layer, path: str) -> None:
    """Export ``layer`` to ``path`` through a temporary file in the same folder."""
    _make_parent(path)
    tmp = _tmp_beside(path, os.path.splitext(path)[1])
    try:
        if not layer.Export(tmp):
            raise OSError(f"could not write {tmp}")
        os.replace(tmp, path)
    except BaseException:
        _remove(tmp)
        raise


def _remove(path: str) -> None:
    try:
        os.remove(path)
    except FileNotFoundError:
        pass


def copy_layer_time_metadata(src: Sdf.Layer, dst: Sdf.Layer) -> None:
    """Copy the time codes that are authored on ``src``. ``timeCodesPerSecond`` and
    ``framesPerSecond`` are always written: a mismatch between the override and the stage it
    joins would silently rescale its samples."""
    if src.HasStartTimeCode():
        dst.startTimeCode = src.startTimeCode
    if src.HasEndTimeCode():
        dst.endTimeCode = src.endTimeCode
    dst.timeCodesPerSecond = src.timeCodesPerSecond
    dst.framesPerSecond = src.framesPerSecond


def _over_chain(layer: Sdf.Layer, path: Sdf.Path) -> Sdf.PrimSpec:
    """``over`` specs for ``path`` and every ancestor, no ``typeName``."""
    spec = layer.GetPrimAtPath(path)
    if spec:
        return spec
    parent = layer.pseudoRoot if path.GetParentPath() == Sdf.Path.absoluteRootPath else \
        _over_chain(layer, path.GetParentPath())
    return Sdf.PrimSpec(parent, path.name, Sdf.SpecifierOver)


class OverrideWriter:
    """Stream corrected points into an override layer; commit atomically.

    Parameters
    ----------
    path : str
        Final ``.usdc``/``.usda``/``.usd`` path (``.usd`` is written as crate).
    input_root : Sdf.Layer
        The input stage's root layer, whose time metadata is copied.
    mesh_paths : iterable of str
        Meshes that get a ``points`` spec.
    flush_bytes : int
        Save to disk whenever this many bytes of new samples have been authored.

    Use as a context manager: a clean exit commits, an exception removes the temporary file.
    """

    def __init__(self, path: str, input_root: Sdf.Layer, mesh_paths: Iterable[str],
                 flush_bytes: int = DEFAULT_FLUSH_BYTES) -> None:
        self.path = os.path.abspath(path)
        self.flush_bytes = int(flush_bytes)
        self._pending = 0
        self._created = _make_parent(self.path)
        self._tmp = _tmp_beside(self.path, ".usdc")
        self.layer = None
        try:
            self._start(path, input_root, mesh_paths)
        except BaseException:
            # Before __init__ returns no context manager holds the writer: an error here, or
            # a farm's SIGTERM between the layer's creation and the first frame, would leave
            # the temporary file and the folders made for it (seen once in the SIGTERM test).
            self.abort()
            raise

    def _start(self, path: str, input_root: Sdf.Layer, mesh_paths: Iterable[str]) -> None:
        """Create the temporary layer with the input's time metadata and a points spec per
        mesh."""
        try:
            self.layer = Sdf.Layer.CreateNew(self._tmp)
        except Tf.ErrorException as exc:
            raise DentFairInputError(f"cannot write the output folder ({exc})", file=path) from None
        if self.layer is None:
            raise DentFairInputError("cannot write the output folder", file=path)
        self._attr: dict[str, Sdf.Path] = {}
        with Sdf.ChangeBlock():
            copy_layer_time_metadata(input_root, self.layer)
            for mp in mesh_paths:
                prim = _over_chain(self.layer, Sdf.Path(mp))
                attr = Sdf.AttributeSpec(prim, UsdGeom.Tokens.points,
                                         Sdf.ValueTypeNames.Point3fArray)
                self._attr[mp] = attr.path

    def set_points(self, mesh_path: str, t: float | None, points: np.ndarray) -> None:
        """Author ``points`` ((N, 3) float32) at time ``t`` (``None``: the default value)."""
        self._set(self._attr[mesh_path], t, points)

    def set_normals(self, mesh_path: str, name: str, t: float | None,
                    normals: np.ndarray) -> None:
        """Author the normals ``name`` (``normals`` or ``primvars:normals``; (M, 3) float32)
        at time ``t``; the spec is made on first use, without interpolation metadata (the
        input's holds)."""
        apath = Sdf.Path(mesh_path).AppendProperty(name)
        if not self.layer.GetAttributeAtPath(apath):
            Sdf.AttributeSpec(self.layer.GetPrimAtPath(mesh_path), name,
                              Sdf.ValueTypeNames.Normal3fArray)
        self._set(apath, t, normals)

    def _set(self, apath: Sdf.Path, t: float | None, values: np.ndarray) -> None:
        """Author (M, 3) ``values`` on the attribute spec ``apath`` at ``t`` (``None``: its
        default), and flush once ``flush_bytes`` of new samples are pending."""
        arr = np.ascontiguousarray(values, dtype=np.float32)
        value = Vt.Vec3fArray.FromNumpy(arr)
        with Sdf.ChangeBlock():
            if t is None:
                self.layer.GetAttributeAtPath(apath).default = value
            else:
                self.layer.SetTimeSample(apath, float(t), value)
        self._pending += arr.nbytes
        if self._pending >= self.flush_bytes:
            self.flush()

    def flush(self) -> None:
        """Save what is authored so far; the saved samples leave memory (file-backed)."""
        if not self.layer.Save():
            raise OSError(f"could not save {self._tmp}")
        self._pending = 0

    def commit(self, custom_layer_data: dict[str, Any] | None = None) -> str:
        """Record ``customLayerData``, save, and move the file into place. Returns the path."""
        if custom_layer_data:
            self.layer.customLayerData = _vt_dict(custom_layer_data)
        self.flush()
        try:
            if os.path.splitext(self.path)[1].lower() == ".usda":
                atomic_export(self.layer, self.path)
                _remove(self._tmp)
            else:
                os.replace(self._tmp, self.path)
        finally:
            self.layer = None
        return self.path

    def abort(self) -> None:
        """Remove the temporary file, and the folders this writer created if still empty."""
        self.layer = None
        _remove(self._tmp)
        for folder in self._created:
            try:
                os.rmdir(folder)
            except OSError:
                break

    def __enter__(self) -> OverrideWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None and self.layer is not None:
            self.abort()


def _vt_dict(value: Any) -> Any:
    """Python lists inside a dictionary become Vt arrays (crate cannot store lists)."""
    if isinstance(value, dict):
        return {str(k): _vt_dict(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        if all(isinstance(v, (bool, int, np.integer)) for v in value) and value:
            return Vt.IntArray([int(v) for v in value])
        if all(isinstance(v, (int, float, np.number)) for v in value):
            return Vt.DoubleArray([float(v) for v in value])
        return Vt.StringArray([str(v) for v in value])
    return value


def _anchored(path: str, folder: str) -> str:
    """``path`` relative to ``folder`` (``./x`` form) when possible, else absolute."""
    try:
        rel = os.path.relpath(path, folder)
    except ValueError:  # another drive
        return path
    return rel if rel.startswith("..") else "./" + rel


def write_composed_stage(path: str, override_path: str, input_stage: Usd.Stage) -> str:
    """A tiny stage ``subLayers = [OVERRIDE, INPUT]`` carrying the input's stage metadata
    (``defaultPrim``, ``upAxis``, ``metersPerUnit``, time codes). Written atomically."""
    path = os.path.abspath(path)
    folder = os.path.dirname(path)
    root = input_stage.GetRootLayer()
    input_path = root.realPath or root.identifier
    layer = Sdf.Layer.CreateAnonymous(os.path.basename(path))
    with Sdf.ChangeBlock():
        layer.subLayerPaths = [_anchored(os.path.abspath(override_path), folder),
                               _anchored(os.path.abspath(input_path), folder)]
        if root.HasDefaultPrim():
            layer.defaultPrim = root.defaultPrim
        for key in (UsdGeom.Tokens.upAxis, UsdGeom.Tokens.metersPerUnit):
            if root.pseudoRoot.HasInfo(key):
                layer.pseudoRoot.SetInfo(key, root.pseudoRoot.GetInfo(key))
        copy_layer_time_metadata(root, layer)
        layer.comment = "dentfair: the input with its dent-removal override layered on top"
    atomic_export(layer, path)
    return path


def open_layer(path: str) -> Sdf.Layer:
    """Open a layer file; a file USD cannot read is an input error naming it."""
    try:
        lay = Sdf.Layer.FindOrOpen(path)
    except Tf.ErrorException:
        lay = None
    if lay is None:
        raise DentFairInputError("not a readable USD layer", file=path)
    return lay


def copy_override_layers(sources: list[str], path: str, flush_bytes: int = DEFAULT_FLUSH_BYTES,
                         custom_layer_data: dict[str, Any] | None = None) -> str:
    """Join override layers (frame chunks) into one, streaming samples through a flushed
    ``.usdc`` so memory stays flat. Every source must hold only ``over`` specs with ``points``
    (and authored normals') samples; the same attribute's sample time in two sources is an
    error, as is a differing ``timeCodesPerSecond``. Time codes span the union of the
    sources."""
    layers = [open_layer(src) for src in sources]
    first = layers[0]
    for src, lay in zip(sources[1:], layers[1:], strict=True):
        if lay.timeCodesPerSecond != first.timeCodesPerSecond:
            raise DentFairInputError(
                f"timeCodesPerSecond {lay.timeCodesPerSecond:g} differs from "
                f"{first.timeCodesPerSecond:g} in {sources[0]}", file=src)
    attrs: list[tuple[int, Sdf.Path]] = []
    for k, lay in enumerate(layers):
        def visit(p: Sdf.Path, k: int = k, lay: Sdf.Layer = lay) -> None:
            if p.IsPropertyPath():
                attrs.append((k, p))
        lay.Traverse(Sdf.Path.absoluteRootPath, visit)
    writer_paths = sorted({str(p.GetPrimPath()) for _, p in attrs})
    merged_root = Sdf.Layer.CreateAnonymous()
    copy_layer_time_metadata(first, merged_root)
    starts = [lay.startTimeCode for lay in layers if lay.HasStartTimeCode()]
    ends = [lay.endTimeCode for lay in layers if lay.HasEndTimeCode()]
    if starts:
        merged_root.startTimeCode = min(starts)
    if ends:
        merged_root.endTimeCode = max(ends)
    seen: dict[tuple[str, float | None], str] = {}
    with OverrideWriter(path, merged_root, writer_paths, flush_bytes) as w:
        for k, apath in attrs:
            if apath.name not in _MERGED:
                raise DentFairInputError(
                    f"holds {apath.name!r}; only points and normals overrides merge",
                    file=sources[k], prim=str(apath.GetPrimPath()))
            lay = layers[k]
            mp, key = str(apath.GetPrimPath()), str(apath)
            spec = lay.GetAttributeAtPath(apath)

            def put(t: float | None, value: Any, mp: str = mp, name: str = apath.name) -> None:
                if name == UsdGeom.Tokens.points:
                    w.set_points(mp, t, np.asarray(value))
                else:
                    w.set_normals(mp, name, t, np.asarray(value))

            if spec.HasDefaultValue():
                if (key, None) in seen:
                    raise DentFairInputError(f"default {apath.name} also in {seen[(key, None)]}",
                                             file=sources[k], prim=mp)
                seen[(key, None)] = sources[k]
                put(None, spec.default)
            for t in lay.ListTimeSamplesForPath(apath):
                if (key, t) in seen:
                    raise DentFairInputError(
                        f"{apath.name} sample also in {seen[(key, t)]}; chunks overlap",
                        file=sources[k], prim=mp, frame=t)
                seen[(key, t)] = sources[k]
                put(t, lay.QueryTimeSample(apath, t))
        return w.commit(custom_layer_data)

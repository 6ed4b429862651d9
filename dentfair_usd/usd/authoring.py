"""``dentfair setup``: apply ``DentFairAPI`` and author an envelope, in a layer of its own."""

from __future__ import annotations

import os
from typing import Any

import numpy as np
from pxr import Sdf, Usd, UsdGeom, Vt

from .errors import DentFairInputError
from .reading import layer_files, open_stage, read_points, select_meshes
from .schema import ENVELOPE_PRIMVAR, apply_api, author_schema_settings
from .writing import atomic_export, check_output_path

__all__ = ["sphere_falloff", "run_setup"]


def sphere_falloff(points: np.ndarray, centre: np.ndarray, radius: float) -> np.ndarray:
    """Smoothstep falloff (N,) float32: 1 at ``centre``, 0 at distance >= ``radius``."""
    if radius <= 0:
        raise ValueError(f"radius must be > 0, got {radius}")
    x = np.clip(1.0 - np.linalg.norm(np.asarray(points, float) - centre, axis=1) / radius, 0, 1)
    return (x * x * (3.0 - 2.0 * x)).astype(np.float32)


def run_setup(
    input_path: str,
    prim_paths: list[str],
    output: str,
    *,
    value: float = 1.0,
    sphere: tuple[float, float, float, float] | None = None,
    settings: dict[str, Any] | None = None,
) -> str:
    """Write ``output``: ``over`` specs applying ``DentFairAPI`` to each mesh, with the
    envelope primvar (constant ``value``, or a smooth ``sphere`` falloff ``(x, y, z, r)`` on the
    rest pose: the default points, else the first sample) and any schema ``settings``.

    Sublayer the result over the input (or the input under it) to use it.
    """
    if sphere is not None and not float(sphere[3]) > 0:
        raise DentFairInputError(f"--sphere radius must be > 0, got {sphere[3]:g}")
    stage = open_stage(input_path)
    root_path = stage.GetRootLayer().realPath
    out = check_output_path(output, inputs=[root_path], used=layer_files(stage))
    prims = select_meshes(stage, prim_paths)
    setup_layer = Sdf.Layer.CreateAnonymous(".usda")
    root = Sdf.Layer.CreateAnonymous(".usda")
    root.subLayerPaths = [setup_layer.identifier, root_path]
    edit = Usd.Stage.Open(root, Usd.Stage.LoadAll)
    edit.SetEditTarget(Usd.EditTarget(setup_layer))
    for p in prims:
        prim = edit.GetPrimAtPath(p.GetPath())
        mesh = UsdGeom.Mesh(prim)
        samples = mesh.GetPointsAttr().GetTimeSamples()
        rest = None if mesh.GetPointsAttr().HasAuthoredValue() and \
            mesh.GetPointsAttr().Get() is not None else (samples[0] if samples else None)
        pts = read_points(prim, rest, file=root_path)
        if sphere is None:
            env = np.full(len(pts), value, dtype=np.float32)
        else:
            env = sphere_falloff(pts, np.asarray(sphere[:3], float), float(sphere[3]))
            if not env.any():
                lo, hi = np.min(pts, axis=0), np.max(pts, axis=0)
                raise DentFairInputError(
                    f"--sphere {' '.join(f'{v:g}' for v in sphere)} paints no point: the mesh's "
                    f"points (its own coordinates, rest pose) span [{lo[0]:g}, {lo[1]:g}, "
                    f"{lo[2]:g}] to [{hi[0]:g}, {hi[1]:g}, {hi[2]:g}]",
                    file=input_path, prim=str(p.GetPath()), frame=rest)
        apply_api(prim)
        try:
            author_schema_settings(prim, settings or {})
        except (KeyError, ValueError) as exc:
            raise DentFairInputError(f"bad setting: {exc}", file=input_path,
                                     prim=str(p.GetPath())) from None
        pv = UsdGeom.PrimvarsAPI(prim).CreatePrimvar(
            ENVELOPE_PRIMVAR, Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.vertex)
        pv.Set(Vt.FloatArray.FromNumpy(env))
    setup_layer.comment = f"dentfair setup of {os.path.basename(root_path)}"
    atomic_export(setup_layer, out)
    return out

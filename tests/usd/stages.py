"""Tiny stages for the USD and CLI tests, written with the plain Sdf/Usd API."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pxr import Sdf, Usd, UsdGeom, Vt

import dentfair_usd.usd  # noqa: F401  (registers DentFairAPI)
from dentfair_usd.core import synthetic


def dented_sheet(n: int = 17, frames: int = 4) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                        np.ndarray, np.ndarray]:
    """(points (F, N, 3), counts, indices, envelope (N,), truth (F, N, 3)) of a small sheet with
    a Gaussian dent that moves a little each frame."""
    pts, counts, indices = synthetic.sheet(n, n, size=2.0)
    r = np.linalg.norm(pts[:, :2], axis=1)
    env = np.clip(1.5 - 2.0 * r, 0.0, 1.0).astype(np.float32)
    truth = np.repeat(pts[None], frames, axis=0)
    truth[:, :, 2] += np.arange(frames)[:, None] * 0.05
    dented = truth.copy()
    for f in range(frames):
        c = np.array([0.05 * f, 0.0])
        dented[f, :, 2] -= 0.15 * np.exp(-np.sum((pts[:, :2] - c) ** 2, axis=1) / 0.04)
    return dented, counts, indices, env, truth


def write_mesh_stage(
    path: Path,
    *,
    prim: str = "/World/Geo/Body",
    frames: int = 4,
    start: float = 1001.0,
    api: bool = True,
    envelope: str | None = "plain",  # "plain", "indexed", "sampled", "sampled_bad", "short", None
    topology_change: bool = False,
    static: bool = False,
    left_handed: bool = False,
    settings: dict | None = None,
    case=None,  # noqa: ANN001 (a core.cases.DentCase)
    normals: str | None = None,  # "vertex" (the normals attribute), "faceVarying" or "indexed"
) -> Path:
    """Write one dented mesh (time-sampled points) as a stage at ``path``: the small sheet of
    :func:`dented_sheet`, or the first ``frames`` of a ``core.cases`` ``case`` (its mode as
    ``dentfair:mode``). ``normals`` also authors each frame's area-weighted vertex normals:
    as the ``normals`` attribute (``"vertex"``), as a ``faceVarying`` ``primvars:normals``, or
    as that primvar indexed by the face-vertex indices (``"indexed"``)."""
    if case is None:
        dented, counts, indices, env, _ = dented_sheet(frames=frames)
    else:
        dented, counts, indices = case.dented[:frames], case.face_vertex_counts, \
            case.face_vertex_indices
        env = case.envelope.astype(np.float32)
        settings = {"mode": case.mode, **(settings or {})}
    stage = Usd.Stage.CreateNew(str(path))
    stage.SetStartTimeCode(start)
    stage.SetEndTimeCode(start + frames - 1)
    stage.SetTimeCodesPerSecond(24)
    stage.SetFramesPerSecond(24)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(stage.GetPrimAtPath("/World"))
    mesh = UsdGeom.Mesh.Define(stage, prim)
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(counts.astype(np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(indices.astype(np.int32)))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    if left_handed:
        mesh.CreateOrientationAttr(UsdGeom.Tokens.leftHanded)
    pa = mesh.CreatePointsAttr()
    if static:
        pa.Set(Vt.Vec3fArray.FromNumpy(dented[0].astype(np.float32)))
    else:
        for f in range(frames):
            pa.Set(Vt.Vec3fArray.FromNumpy(dented[f].astype(np.float32)), start + f)
    ext = UsdGeom.Boundable.ComputeExtentFromPlugins(mesh, Usd.TimeCode.Default())
    if ext is None:
        ext = Vt.Vec3fArray([tuple(dented.min(axis=(0, 1))), tuple(dented.max(axis=(0, 1)))])
    mesh.CreateExtentAttr(Vt.Vec3fArray([tuple(dented.min(axis=(0, 1))),
                                         tuple(dented.max(axis=(0, 1)))]))
    if topology_change and not static:
        fa = mesh.GetFaceVertexIndicesAttr()
        swapped = indices.copy().reshape(-1, 4)[:, [1, 2, 3, 0]].ravel()
        fa.Set(Vt.IntArray.FromNumpy(indices.astype(np.int32)), start)
        fa.Set(Vt.IntArray.FromNumpy(swapped.astype(np.int32)), start + 2)
    if api:
        mesh.GetPrim().ApplyAPI("DentFairAPI")
        for k, v in (settings or {}).items():
            from dentfair_usd.core.options import usd_attribute_name

            t = Sdf.ValueTypeNames.Token if isinstance(v, str) else (
                Sdf.ValueTypeNames.Int if isinstance(v, int) else Sdf.ValueTypeNames.Double)
            mesh.GetPrim().CreateAttribute(usd_attribute_name(k), t, False,
                                           Sdf.VariabilityUniform).Set(v)
    if envelope is not None:
        pv = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar(
            "dentfair:envelope", Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.vertex)
        if envelope == "plain":
            pv.Set(Vt.FloatArray.FromNumpy(env))
        elif envelope == "short":
            pv.Set(Vt.FloatArray.FromNumpy(env[:-3]))
        elif envelope == "indexed":
            levels, idx = np.unique(env, return_inverse=True)
            pv.Set(Vt.FloatArray.FromNumpy(levels.astype(np.float32)))
            pv.SetIndices(Vt.IntArray.FromNumpy(idx.astype(np.int32)))
        elif envelope in ("sampled", "sampled_bad"):
            for f in range(frames):
                e = (env * (1.0 - 0.1 * f)).astype(np.float32)
                if envelope == "sampled_bad" and f == 2:
                    e = e[:-1]  # one frame with the wrong length: found only by the worker
                pv.Set(Vt.FloatArray.FromNumpy(e), start + f)
    if normals is not None and not static:
        from dentfair_usd.core.normals import vertex_normals
        from dentfair_usd.core.topology import MeshTopology

        topo = MeshTopology(dented.shape[1], counts, indices)
        for f in range(frames):
            n = vertex_normals(dented[f], topo).astype(np.float32)
            if normals == "vertex":
                mesh.GetNormalsAttr().Set(Vt.Vec3fArray.FromNumpy(n), start + f)
                mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
                continue
            pv = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar(
                "normals", Sdf.ValueTypeNames.Normal3fArray, UsdGeom.Tokens.faceVarying)
            if normals == "faceVarying":
                pv.Set(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(n[indices])), start + f)
            else:
                pv.Set(Vt.Vec3fArray.FromNumpy(n), start + f)
                pv.SetIndices(Vt.IntArray.FromNumpy(indices.astype(np.int32)), start + f)
    stage.GetRootLayer().Save()
    return path

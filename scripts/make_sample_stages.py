#!/usr/bin/env python
"""Write the committed sample stages in ``sample_stages/`` (run from anywhere).

Each case is laid out like a production shot::

    sample_stages/NAME.usda            shot: references the asset, sublayers the points cache
    sample_stages/NAME/asset.usda      asset: topology, rest points, envelope, DentFairAPI
    sample_stages/NAME/cache.usdc      animation cache: points time samples (shot paths)
    sample_stages/NAME.truth.usdc      ground truth: the undented points, same prim path

Cases:
- ``neck``: a bending neck (quads, 64 x 96 = 6144 points, 24 frames). The cylinder bends
  over the frames (centreline curvature 0 -> 0.6 per unit); a circumferential dent of Gaussian
  cross-section on its front (the chin-on-neck crease) migrates up by 0.6 units and deepens
  from 0.05 to 0.14 radius. Mode ``dent``.
- ``wrinkle``: a waving sheet (quads, 64 x 64 = 4096 points, 24 frames) with a ridge standing
  out along a line that drifts and turns; ``dentfair:mode = "wrinkle"``.

The envelope is painted with a smoothstep falloff: 1 over the area the defect sweeps, 0 well
away from it. Displacements are along the truth's normals, so truth and input share topology.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from pxr import Sdf, Usd, UsdGeom, Vt  # noqa: E402

import dentfair_usd.usd  # noqa: E402,F401  (registers DentFairAPI)
from dentfair_usd.core import synthetic  # noqa: E402
from dentfair_usd.core.normals import vertex_normals  # noqa: E402
from dentfair_usd.core.topology import MeshTopology  # noqa: E402
from dentfair_usd.usd.schema import author_schema_settings  # noqa: E402

FRAMES = 24
START = 1001.0


def smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def neck() -> dict:
    """Truth and dented frames of the bending neck."""
    n_around, n_along, radius, height = 64, 96, 1.0, 3.0
    _, counts, indices = synthetic.cylinder(n_around, n_along, radius, height)
    th = np.repeat(np.linspace(0.0, 2 * np.pi, n_around, endpoint=False), n_along)
    s = np.tile(np.linspace(0.0, height, n_along), n_around)
    truth, dented = [], []
    for f in range(FRAMES):
        u = f / (FRAMES - 1)
        k = 0.6 * u  # centreline curvature, bending in the xz plane
        if k == 0:
            c = np.stack([np.zeros_like(s), np.zeros_like(s), s], axis=1)
            nrm = np.tile([1.0, 0.0, 0.0], (len(s), 1))
        else:
            c = np.stack([(1 - np.cos(k * s)) / k, np.zeros_like(s), np.sin(k * s) / k], axis=1)
            nrm = np.stack([np.cos(k * s), np.zeros_like(s), -np.sin(k * s)], axis=1)
        radial = np.cos(th)[:, None] * nrm + np.sin(th)[:, None] * np.array([0.0, 1.0, 0.0])
        t = c + radius * radial
        s0, depth, sigma = 1.2 + 0.6 * u, (0.05 + 0.09 * u) * radius, 0.08
        front = np.clip(np.cos(th), 0.0, None) ** 1.5  # the crease fades towards the sides
        d = t - (depth * np.exp(-0.5 * ((s - s0) / sigma) ** 2) * front)[:, None] * radial
        truth.append(t)
        dented.append(d)
    envelope = smoothstep((0.85 - np.abs(s - 1.5)) / 0.25) * smoothstep((np.cos(th) + 0.4) / 0.3)
    return {"counts": counts, "indices": indices, "truth": np.array(truth),
            "dented": np.array(dented), "envelope": envelope, "rest": np.array(truth[0]),
            "settings": {"mode": "dent"}, "asset": "Neck", "mesh": "Body"}


def wrinkle() -> dict:
    """Truth and dented frames of the waving sheet with a drifting ridge."""
    n, size = 64, 2.0
    pts, counts, indices = synthetic.sheet(n, n, size)
    topo = MeshTopology(len(pts), counts, indices)
    x, y = pts[:, 0], pts[:, 1]
    truth, dented = [], []
    for f in range(FRAMES):
        u = f / (FRAMES - 1)
        t = pts.copy()
        t[:, 2] = 0.12 * np.sin(1.6 * x + 2.0 * np.pi * u) * np.cos(0.8 * y)
        nt = vertex_normals(t, topo)
        ang = np.deg2rad(10.0 + 25.0 * u)  # the ridge line turns and drifts
        offset = -0.15 + 0.3 * u
        dist = -np.sin(ang) * x + np.cos(ang) * y - offset
        along = np.cos(ang) * x + np.sin(ang) * y
        height = 0.045 * np.exp(-0.5 * (dist / 0.05) ** 2) * smoothstep((0.6 - np.abs(along)) / 0.2)
        truth.append(t)
        dented.append(t + height[:, None] * nt)
    r = np.maximum(np.abs(x) / 0.85, np.abs(y) / 0.6)
    envelope = smoothstep((1.0 - r) / 0.25)
    return {"counts": counts, "indices": indices, "truth": np.array(truth),
            "dented": np.array(dented), "envelope": envelope, "rest": np.array(truth[0]),
            "settings": {"mode": "wrinkle"}, "asset": "Sheet", "mesh": "Cloth"}


def _vec3(a: np.ndarray) -> Vt.Vec3fArray:
    return Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(a, dtype=np.float32))


def _extent(a: np.ndarray) -> Vt.Vec3fArray:
    return Vt.Vec3fArray([tuple(map(float, a.min(axis=0))), tuple(map(float, a.max(axis=0)))])


def _stage_metadata(stage: Usd.Stage) -> None:
    stage.SetStartTimeCode(START)
    stage.SetEndTimeCode(START + FRAMES - 1)
    stage.SetTimeCodesPerSecond(24)
    stage.SetFramesPerSecond(24)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 0.1)


def write_case(name: str, case: dict, out: Path) -> None:
    folder = out / name
    folder.mkdir(parents=True, exist_ok=True)
    counts = Vt.IntArray.FromNumpy(case["counts"].astype(np.int32))
    indices = Vt.IntArray.FromNumpy(case["indices"].astype(np.int32))
    asset_name, mesh_name = case["asset"], case["mesh"]
    shot_mesh = f"/World/Char/{mesh_name}"

    # Asset: what the modeller and the dent-removal set-up author once.
    asset = Usd.Stage.CreateNew(str(folder / "asset.usda"))
    UsdGeom.SetStageUpAxis(asset, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(asset, 0.1)
    root = UsdGeom.Xform.Define(asset, f"/{asset_name}")
    asset.SetDefaultPrim(root.GetPrim())
    mesh = UsdGeom.Mesh.Define(asset, f"/{asset_name}/{mesh_name}")
    mesh.CreateFaceVertexCountsAttr(counts)
    mesh.CreateFaceVertexIndicesAttr(indices)
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreatePointsAttr(_vec3(case["rest"]))
    mesh.CreateExtentAttr(_extent(case["rest"]))
    mesh.GetPrim().ApplyAPI("DentFairAPI")
    author_schema_settings(mesh.GetPrim(), case["settings"])
    pv = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar(
        "dentfair:envelope", Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.vertex)
    pv.Set(Vt.FloatArray.FromNumpy(case["envelope"].astype(np.float32)))
    asset.GetRootLayer().Save()

    # Cache: points samples only, at the shot's paths (as a simulation or rig bake writes them).
    cache = Sdf.Layer.CreateNew(str(folder / "cache.usdc"))
    with Sdf.ChangeBlock():
        spec = Sdf.CreatePrimInLayer(cache, shot_mesh)
        for p in (spec, spec.nameParent, spec.nameParent.nameParent):
            p.specifier = Sdf.SpecifierOver
        pts_spec = Sdf.AttributeSpec(spec, "points", Sdf.ValueTypeNames.Point3fArray)
        ext_spec = Sdf.AttributeSpec(spec, "extent", Sdf.ValueTypeNames.Float3Array)
        for f, d in enumerate(case["dented"]):
            cache.SetTimeSample(pts_spec.path, START + f, _vec3(d))
            cache.SetTimeSample(ext_spec.path, START + f, _extent(d))
    cache.timeCodesPerSecond = 24
    cache.framesPerSecond = 24
    cache.Save()

    # Shot: references the asset, sublayers the cache.
    shot = Usd.Stage.CreateNew(str(out / f"{name}.usda"))
    _stage_metadata(shot)
    shot.GetRootLayer().subLayerPaths.append(f"./{name}/cache.usdc")
    world = UsdGeom.Xform.Define(shot, "/World")
    shot.SetDefaultPrim(world.GetPrim())
    char = shot.DefinePrim("/World/Char")
    char.GetReferences().AddReference(f"./{name}/asset.usda")
    shot.GetRootLayer().Save()

    # Ground truth: a plain stage with the undented points at the same prim path.
    truth = Usd.Stage.CreateNew(str(out / f"{name}.truth.usdc"))
    _stage_metadata(truth)
    UsdGeom.Xform.Define(truth, "/World")
    truth.SetDefaultPrim(truth.GetPrimAtPath("/World"))
    UsdGeom.Xform.Define(truth, "/World/Char")
    tm = UsdGeom.Mesh.Define(truth, shot_mesh)
    tm.CreateFaceVertexCountsAttr(counts)
    tm.CreateFaceVertexIndicesAttr(indices)
    tm.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    pa = tm.CreatePointsAttr()
    for f, t in enumerate(case["truth"]):
        pa.Set(_vec3(t), START + f)
    truth.GetRootLayer().Save()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=ROOT / "sample_stages")
    args = ap.parse_args()
    for name, make in (("neck", neck), ("wrinkle", wrinkle)):
        write_case(name, make(), args.out)
        print(f"wrote {args.out / name}.usda (+ {name}/asset.usda, {name}/cache.usdc, "
              f"{name}.truth.usdc)")


if __name__ == "__main__":
    main()

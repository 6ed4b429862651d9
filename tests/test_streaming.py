"""Peak memory of a fix does not grow with the number of frames (issue 5).

Each run is a fresh process (``ru_maxrss`` is a high-water mark) on a 30k-point mesh; 10x the
frames must stay within 1.2x the peak. Holding every frame would add ~130 MB (about 1.8x).
"""

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

MAKE_AND_FIX = r"""
import json, resource, sys
import numpy as np
import dentfair_usd.usd
from pxr import Sdf, Usd, UsdGeom, Vt
from dentfair_usd.core import synthetic
from dentfair_usd.runner import FixRequest, run_fix

n_frames, folder, phase = int(sys.argv[1]), sys.argv[2], sys.argv[3]
src = f"{folder}/in{n_frames}.usdc"
if phase == "make":
    pts, counts, idx = synthetic.sheet(174, 174, 2.0)
    layer = Sdf.Layer.CreateNew(src)
    stage = Usd.Stage.Open(layer)
    mesh = UsdGeom.Mesh.Define(stage, "/M")
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(counts.astype(np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(idx.astype(np.int32)))
    mesh.GetPrim().ApplyAPI("DentFairAPI")
    env = np.clip(1.5 - 2 * np.linalg.norm(pts[:, :2], axis=1), 0, 1).astype(np.float32)
    UsdGeom.PrimvarsAPI(mesh).CreatePrimvar(
        "dentfair:envelope", Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.vertex
    ).Set(Vt.FloatArray.FromNumpy(env))
    attr = mesh.CreatePointsAttr()
    for f in range(n_frames):
        p = pts.copy()
        p[:, 2] = 0.001 * f - 0.1 * np.exp(-np.sum(pts[:, :2] ** 2, axis=1) / 0.02)
        attr.Set(Vt.Vec3fArray.FromNumpy(p.astype(np.float32)), f)
        if f % 50 == 49:
            layer.Save()
    layer.Save()
else:
    run_fix(FixRequest(input=src, output=f"{folder}/out{n_frames}.usdc", workers=1,
                       overrides={"method": "laplacian", "baseline_iterations": 1},
                       flush_bytes=8 << 20))
    print(json.dumps(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss))
"""


def _peak(n_frames: int, folder: Path) -> int:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    for phase in ("make", "fix"):
        res = subprocess.run([sys.executable, "-c", MAKE_AND_FIX, str(n_frames), str(folder),
                              phase], capture_output=True, text=True, env=env, timeout=300)
        assert res.returncode == 0, res.stderr
    return json.loads(res.stdout.strip().splitlines()[-1])


def test_peak_memory_flat_in_frame_count(tmp_path):
    small, large = _peak(40, tmp_path), _peak(400, tmp_path)
    assert (tmp_path / "out400.usdc").stat().st_size > 400 * 30276 * 12
    assert large <= 1.2 * small, (small, large)

#!/usr/bin/env python
"""Speed and memory benchmark (issue 5): the product against its I/O floor and the stock peer.

Everything runs in one go on one machine, on stages generated into a temporary folder:

- ``base``: an open cylinder, 400 around x 250 along (100k vertices, quads), radius 1, length 8,
  with a painted band of 25 rings (10k vertices: envelope 1 over the middle 17 rings, a
  smoothstep falloff over 4 rings each side, 0 elsewhere) and a circumferential groove of
  Gaussian cross-section (sigma 2.5 edge lengths along, depth 0.05, 20% deeper on one side) that
  migrates by +-1 ring with a 48-frame period while the cylinder sways a little;
  ``DentFairAPI`` applied (no settings authored: the defaults apply) and
  ``primvars:dentfair:envelope``, every frame a ``points`` time sample, one ``.usdc`` file.
- ``region x2``: the same with a 50-ring band (20k painted).
- ``mesh x2``: 400 x 500, length 16 (200k vertices, same edge lengths), the same 10k band.

Measurements, each in a fresh subprocess (so peak RSS is that run's alone; it is read with
``resource.getrusage(RUSAGE_CHILDREN)`` in a small wrapper process around it):

- ``I/O floor``: read every frame's points and envelope with the product's ``FrameReader`` and
  write them unchanged with its ``OverrideWriter`` (the same Vt/Sdf idiom and streaming flushes).
- ``peer``: trimesh ``filter_laplacian`` (20 iterations, ``lamb=0.5``, no volume constraint --
  the cylinder is open) with the operator prebuilt once by ``laplacian_calculation`` on the
  fan-triangulated mesh, over the whole mesh, then blended by the envelope (so outside vertices
  stay put, like the product); the same reader and writer.
- ``dentfair loop``: the product's per-frame path -- ``FrameReader`` + one ``DentFairer`` built
  once + ``OverrideWriter`` -- with the default options, timed per frame and per phase
  (read / compute / write). This is the per-frame compute time the runner does not report.
- ``paired`` (a ratio row, not a table row): the product and the peer on every frame of one
  loop, in alternating order; the median of the per-frame ratios of ``read + compute +
  write`` is printed beside the loop-median ratio. The loops above run one after the other,
  so the machine's speed drifting between them moves their ratio; the paired one is immune.
- ``paired, fast preset``: the same with ``--fill biharmonic --curvature-guidance 0`` (one
  fill, no judging, no guidance fit), the cheapest converged setting, for comparison only.
- ``paired`` scaling (ratio rows): the product on the base stage and on ``region x2`` (or
  ``mesh x2``) on every frame of one loop, alternating which goes first, each read and written;
  the median of the per-frame ratios, beside the ratio of the two loops' medians.
- ``dentfair CLI``: the real command line, ``python -m dentfair_usd fix ... --workers N``, on
  1 worker and on all cores, in ``--cli-pairs`` (3) pairs in ABBA order; the run time it
  prints (``Processed N frame(s) in X s``: stage open, set-up, frames, commit; not Python
  start-up) and the wall time, both per frame, of each side's median run. The throughput ratio
  is the median of the pairs' ratios: the two runs of a pair saw the same state of the host.
- ``memory``: the CLI with ``--memory-method`` on ``--memory-workers`` (default 1) for
  ``--memory-base-frames`` (48) and for ``--memory-frames`` (480) frames of the same stage; peak
  RSS of each. ``--memory-method auto`` (the default) uses dentfair when the two runs fit
  ``--memory-budget`` seconds at the 1-worker speed just measured, else ``laplacian`` (the
  streaming reader and writer are what the frame count stresses); the table says which ran.
  (Keep the short run at 48 frames or more: the writer flushes every 64 MB, about 56 frames of
  100k points, so a shorter run never reaches the pending-sample peak a long one does.)

Per-frame figures are medians over frames; the cheap ones (I/O floor, peer) are repeated
``--repeats`` times and the median of the medians is shown. Ratios printed, with the targets:
dentfair 1-worker / peer per frame (<= 1.0); all-cores / 1-worker throughput (>= 1.7); region x2
/ base per frame (<= 2.2); mesh x2 / base per frame at most the I/O floor's growth plus 20% of
the base (``t2 <= t1 + (io2 - io1) + 0.2 t1``); peak RSS at ``--memory-frames`` / at
``--frames`` (<= 1.2); and whether the 1-worker and all-core override layers hold bit-identical
point samples.

Usage::

    python scripts/bench_speed.py                    # 48 frames per timing run, 48/480 memory
    python scripts/bench_speed.py --quick --markdown # 8 frames per timing run, 48/480 memory
    python scripts/bench_speed.py --frames 24 --memory-method dentfair --json speed.json
    python scripts/bench_speed.py --tiny             # toy size, seconds (smoke test)

Exit status: 0 when every run succeeded (targets missed are reported, not an error), 1 if a
run failed.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import json
import math
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # run from a checkout without installing
    sys.path.insert(0, str(REPO))

START = 1001.0
PERIOD = 48.0  # frames: the dent's migration and the sway repeat, whatever the shot length
MESH_PATH = "/World/Char/Body"
METHODS = ("dentfair", "laplacian", "taubin")
PEER_ITERATIONS = 20
# The cheapest converged setting: one anisotropic biharmonic fill, no direction guidance.
FAST_PRESET = {"method": "dentfair", "fill": "biharmonic", "curvature_guidance": 0.0}
PEER_LAMBDA = 0.5


# --- the test stages --------------------------------------------------------------------------

@dataclass(frozen=True)
class Size:
    """One generated cylinder: ``n_around x n_along`` vertices, a band of ``painted`` rings."""

    name: str
    n_around: int
    n_along: int
    length: float
    painted: int
    ramp: int = 4
    radius: float = 1.0

    @property
    def n_points(self) -> int:
        return self.n_around * self.n_along

    @property
    def n_painted(self) -> int:
        return self.n_around * self.painted

    @property
    def edge_along(self) -> float:
        return self.length / (self.n_along - 1)

    @property
    def centre_ring(self) -> float:
        """Ring index (fractional for an even band) at the band's middle."""
        return (self.n_along - self.painted) // 2 + (self.painted - 1) / 2


def sizes(tiny: bool) -> dict[str, Size]:
    """``base``, ``region2`` (twice the painted band) and ``mesh2`` (twice the rings)."""
    if tiny:
        base = Size("base", 40, 40, 8 * 39 / 249, 9, ramp=2)
        return {"base": base,
                "region2": Size("region2", 40, 40, base.length, 18, ramp=2),
                "mesh2": Size("mesh2", 40, 80, base.length * 79 / 39, 9, ramp=2)}
    base = Size("base", 400, 250, 8.0, 25)
    return {"base": base,
            "region2": Size("region2", 400, 250, 8.0, 50),
            "mesh2": Size("mesh2", 400, 500, 8.0 * 499 / 249, 25)}


def smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def envelope(size: Size) -> np.ndarray:
    """(N,) float32: 1 over the band's middle, a smoothstep over ``ramp`` rings, 0 outside; exactly
    ``size.n_painted`` vertices are > 0."""
    j = np.tile(np.arange(size.n_along, dtype=np.float64), size.n_around)
    d = np.abs(j - size.centre_ring)
    return smoothstep((size.painted / 2 - d) / (size.ramp + 0.5)).astype(np.float32)


def frame_points(size: Size, frame: int) -> np.ndarray:
    """(N, 3) float64 points of frame index ``frame``: a swaying cylinder with a groove."""
    from dentfair_usd.core import synthetic

    pts, _, _ = synthetic.cylinder(size.n_around, size.n_along, size.radius, size.length)
    th = np.repeat(np.linspace(0.0, 2 * np.pi, size.n_around, endpoint=False), size.n_along)
    phase = 2 * np.pi * frame / PERIOD
    z0 = (size.centre_ring + np.sin(phase)) * size.edge_along  # migrates +-1 ring
    sigma = 2.5 * size.edge_along
    depth = 0.05 * size.radius * (1.0 + 0.2 * np.cos(th))
    groove = depth * np.exp(-0.5 * ((pts[:, 2] - z0) / sigma) ** 2)
    radial = np.stack([np.cos(th), np.sin(th), np.zeros_like(th)], axis=1)
    out = pts - groove[:, None] * radial
    out[:, 0] += 0.03 * np.sin(phase) * (pts[:, 2] / size.length) ** 2
    return out


def write_stage(path: Path, size: Size, n_frames: int) -> None:
    """One ``.usdc`` stage: the mesh with topology, ``DentFairAPI``, envelope, points samples."""
    from pxr import Sdf, Usd, UsdGeom, Vt

    import dentfair_usd.usd  # noqa: F401  (registers DentFairAPI)
    from dentfair_usd.core import synthetic
    from dentfair_usd.usd.schema import ENVELOPE_PRIMVAR, apply_api

    _, counts, indices = synthetic.cylinder(size.n_around, size.n_along, size.radius, size.length)
    stage = Usd.Stage.CreateNew(str(path))
    stage.SetStartTimeCode(START)
    stage.SetEndTimeCode(START + n_frames - 1)
    stage.SetTimeCodesPerSecond(24)
    stage.SetFramesPerSecond(24)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    world = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(world.GetPrim())
    UsdGeom.Xform.Define(stage, "/World/Char")
    mesh = UsdGeom.Mesh.Define(stage, MESH_PATH)
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(counts.astype(np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(indices.astype(np.int32)))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    apply_api(mesh.GetPrim())
    pv = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar(ENVELOPE_PRIMVAR, Sdf.ValueTypeNames.FloatArray,
                                                 UsdGeom.Tokens.vertex)
    pv.Set(Vt.FloatArray.FromNumpy(envelope(size)))
    points_attr = mesh.CreatePointsAttr()
    extent_attr = mesh.CreateExtentAttr()
    layer = stage.GetRootLayer()
    layer.Save()
    for f in range(n_frames):
        p = frame_points(size, f).astype(np.float32)
        points_attr.Set(Vt.Vec3fArray.FromNumpy(p), START + f)
        extent_attr.Set(Vt.Vec3fArray([tuple(map(float, p.min(0))), tuple(map(float, p.max(0)))]),
                        START + f)
        if f % 50 == 49:  # crate saves incrementally: keep the generator's memory bounded
            layer.Save()
    layer.Save()


def frame_range(n: int) -> str:
    return f"{int(START)}-{int(START) + n - 1}"


# --- child: the per-frame loop (I/O floor, peer, product) ------------------------------------

def _compute(kind: str, reader, plan, counts: np.ndarray, indices: np.ndarray):  # noqa: ANN001, ANN202
    """The per-frame ``(points, envelope, time) -> points`` of ``kind``: ``io``, ``peer``,
    ``product``.

    The product's is what ``dentfair fix`` computes for the frame: with a temporal window, the
    first pass on the sample ``K + KZ`` ahead (read from the stage again, as the job's first
    pass does: ``DentFairer.analyse``), the zone of the sample ``KZ`` ahead grown by the
    half-width read over its window (``DentFairer.zone``), then the frame's fix with the
    half-width read over its window, its own analysis (its soft seeds' confidence and its
    denoised fix's tensors read over the window, ``core.temporal.confidence_at``,
    ``tensor_average``) and the average of the zones within ``KZ``
    (``core.temporal.zone_average``); the first call also does the first samples'.
    """
    if kind == "product":
        from dentfair_usd.core import DentFairer
        from dentfair_usd.core.temporal import (
            confidence_at,
            half_widths_at,
            tensor_average,
            zone_average,
            zone_window,
        )

        fairer = DentFairer(counts, indices, plan.n_points, plan.options,
                            left_handed=plan.left_handed)
        k = plan.options.temporal_window
        kz = zone_window(k)
        reads = plan.options.method == "dentfair" and k > 0
        samples = sorted({*plan.times, *plan.context, *plan.measure})
        where = {t: i for i, t in enumerate(samples)}
        measured: list = []  # every analysed sample's half-widths
        confidences: list = []  # and its soft seeds' confidence
        tensors: dict = {}  # and its denoised fix's tensors and region, while a later fix's
        keys: dict = {}  # window holds them
        analyses: dict = {}  # the analyses of samples not fixed yet
        zones: dict = {}  # the zones of samples within kz of the next fixes

        def compute(pts: np.ndarray, env: np.ndarray, t: float) -> np.ndarray:
            if not reads:
                return fairer.fix(pts, env).points
            i = where[t]
            while len(measured) < min(i + kz + k + 1, len(samples)):
                p, e = reader.read(plan, samples[len(measured)])
                a = fairer.analyse(p, e)
                analyses[len(measured)] = a
                measured.append((None, None) if a is None else a.half_widths)
                confidences.append(None if a is None else a.confidence)
                tensors[len(measured) - 1] = None if a is None else a.tensors
                keys[len(measured) - 1] = None if a is None else a.region_key
            lo, hi = max(0, i - kz), min(len(samples), i + kz + 1)
            for j in [j for j in zones if j < lo]:
                del zones[j]
            for j in range(lo, hi):
                if j not in zones:
                    zones[j] = fairer.zone(reader.envelope(plan, samples[j]), analyses[j],
                                           half_widths_at(measured, j, k))
            zone = zone_average([zones[j] for j in range(lo, hi)], i - lo, kz)
            own = analyses.pop(i)
            if own is not None:
                own = own.with_confidence(confidence_at(confidences, i, k))
                if own.tensors is not None:
                    near = [tensors.get(j) for j in range(len(measured))]
                    regions = [keys.get(j) for j in range(len(measured))]
                    own = own.with_tensors(tensor_average(near, i, k, own.noisy.normals,
                                                          regions))
            for j in [j for j in tensors if j < i - k]:
                del tensors[j], keys[j]
            return fairer.fix(pts, env, half_widths_at(measured, i, k), own, zone).points
    elif kind == "peer":
        import trimesh
        from trimesh.smoothing import filter_laplacian, laplacian_calculation

        from dentfair_usd.core import synthetic

        pts0, _ = reader.read(plan, plan.times[0])
        _, _, tris = synthetic.triangulate(pts0, counts, indices)
        tmesh = trimesh.Trimesh(vertices=np.asarray(pts0, dtype=np.float64),
                                faces=tris.reshape(-1, 3), process=False)
        operator = laplacian_calculation(tmesh)

        def compute(pts: np.ndarray, env: np.ndarray, t: float) -> np.ndarray:
            tmesh.vertices = np.asarray(pts, dtype=np.float64)
            filter_laplacian(tmesh, lamb=PEER_LAMBDA, iterations=PEER_ITERATIONS,
                             volume_constraint=False, laplacian_operator=operator)
            smooth = np.asarray(tmesh.vertices)
            return pts + env[:, None] * (smooth - pts)  # the envelope, as the product uses it
    else:
        def compute(pts: np.ndarray, env: np.ndarray, t: float) -> np.ndarray:
            return pts
    return compute


def child_loop(kind: str, input_path: str, output: str, frames: str, method: str,
               other: str | None = None) -> dict:
    """Run one loop over ``frames`` and return its timings (seconds).

    ``kind``: ``io`` (points written back unchanged), ``peer`` (trimesh), ``product``
    (``DentFairer`` with ``method``; ``"fast"`` stands for ``FAST_PRESET``), or ``paired``:
    the peer and the product on every frame of one loop, in alternating order, the product's
    points written (``compute`` is then the product's and ``peer`` the peer's time per frame),
    so that their ratio is taken under the same machine state frame by frame; or ``scale``:
    the product on ``input_path`` and on the stage ``other`` (a larger region or mesh) in the
    same way, each written (to ``output`` and ``output`` with ``.other`` before its suffix),
    the second's times under ``other_read``, ``other_compute`` and ``other_write``.
    """
    if kind == "scale":
        return _scale_loop(input_path, other, output, frames, method)
    t_start = time.perf_counter()
    import dentfair_usd.usd  # noqa: F401  (schema; pread for crate files, as the CLI does)
    from dentfair_usd.frames import parse_frames
    from dentfair_usd.usd.reading import FrameReader, plan_meshes
    from dentfair_usd.usd.writing import OverrideWriter

    t0 = time.perf_counter()
    reader = FrameReader(input_path)
    overrides = {}
    if kind in ("product", "paired"):
        overrides = dict(FAST_PRESET) if method == "fast" else {"method": method}
    (plan,) = plan_meshes(reader.stage, (MESH_PATH,), parse_frames(frames), overrides)
    counts, indices = reader.topology(plan)
    compute = _compute("product" if kind == "paired" else kind, reader, plan, counts, indices)
    peer = _compute("peer", reader, plan, counts, indices) if kind == "paired" else None
    t_setup = time.perf_counter() - t0
    rows, peer_times = [], []
    with OverrideWriter(output, reader.stage.GetRootLayer(), [plan.path]) as writer:
        for i, t in enumerate(plan.times):
            a = time.perf_counter()
            pts, env = reader.read(plan, t)
            b = time.perf_counter()
            if peer is not None and i % 2:  # odd frames: the peer first
                peer(pts, env, t)
                b2 = time.perf_counter()
                peer_times.append(b2 - b)
                b = b2
            fixed = np.asarray(compute(pts, env, t), dtype=np.float32)
            c = time.perf_counter()
            if peer is not None and not i % 2:  # even frames: the peer second
                peer(pts, env, t)
                peer_times.append(time.perf_counter() - c)
            c2 = time.perf_counter()
            writer.set_points(plan.path, t, fixed)
            d = time.perf_counter()
            rows.append((b - a, c - b, d - c2))
        a = time.perf_counter()
        writer.commit()
        t_commit = time.perf_counter() - a
    per = np.array(rows)
    return {"kind": kind, "frames": len(rows), "setup": t_setup, "commit": t_commit,
            "read": per[:, 0].tolist(), "compute": per[:, 1].tolist(),
            "write": per[:, 2].tolist(), "total": per.sum(axis=1).tolist(),
            "peer": peer_times, "run": time.perf_counter() - t0, "imports": t0 - t_start}


def _scale_loop(input_path: str, other: str, output: str, frames: str, method: str) -> dict:
    """``child_loop``'s ``scale`` kind: two stages' product loops interleaved frame by frame."""
    import dentfair_usd.usd  # noqa: F401
    from dentfair_usd.frames import parse_frames
    from dentfair_usd.usd.reading import FrameReader, plan_meshes
    from dentfair_usd.usd.writing import OverrideWriter

    t0 = time.perf_counter()
    sides = []
    for path, out in ((input_path, Path(output)), (other, Path(output).with_suffix(
            ".other" + Path(output).suffix))):
        reader = FrameReader(path)
        (plan,) = plan_meshes(reader.stage, (MESH_PATH,), parse_frames(frames),
                              {"method": method})
        counts, indices = reader.topology(plan)
        sides.append((reader, plan, _compute("product", reader, plan, counts, indices), out))
    n = min(len(side[1].times) for side in sides)
    times = np.zeros((2, n, 3))  # side, frame, (read, compute, write)
    with contextlib.ExitStack() as stack:
        writers = [stack.enter_context(OverrideWriter(str(out), reader.stage.GetRootLayer(),
                                                      [plan.path]))
                   for reader, plan, _, out in sides]
        for i in range(n):
            for side in ((0, 1) if i % 2 == 0 else (1, 0)):  # alternate which runs first
                reader, plan, compute, _ = sides[side]
                t = plan.times[i]
                a = time.perf_counter()
                pts, env = reader.read(plan, t)
                b = time.perf_counter()
                fixed = np.asarray(compute(pts, env, t), dtype=np.float32)
                c = time.perf_counter()
                writers[side].set_points(plan.path, t, fixed)
                times[side, i] = (b - a, c - b, time.perf_counter() - c)
        for w in writers:
            w.commit()
    out = {"kind": "scale", "frames": n, "run": time.perf_counter() - t0}
    for side, prefix in ((0, ""), (1, "other_")):
        for j, key in enumerate(("read", "compute", "write")):
            out[prefix + key] = times[side, :, j].tolist()
    return out


# --- parent: measuring subprocesses -----------------------------------------------------------

MARK = "@@bench_speed@@"
# A fresh wrapper per measurement: RUSAGE_CHILDREN then holds the peak RSS of that run alone
# (its largest process: the CLI, or a worker if larger; Linux ru_maxrss is in KiB).
_WRAPPER = (
    "import json,resource,subprocess,sys,time\n"
    "t=time.perf_counter()\n"
    "p=subprocess.run(sys.argv[1:],capture_output=True,text=True)\n"
    "w=time.perf_counter()-t\n"
    "r=resource.getrusage(resource.RUSAGE_CHILDREN)\n"
    "sys.stdout.write(p.stdout)\n"
    "sys.stderr.write(p.stderr)\n"
    f"print({MARK!r}+json.dumps(dict(rc=p.returncode,wall=w,maxrss_kb=r.ru_maxrss,"
    "cpu=r.ru_utime+r.ru_stime)))\n"
)


class RunFailed(RuntimeError):
    pass


def measure(cmd: list[str], env: dict[str, str]) -> dict[str, Any]:
    """Run ``cmd`` in a fresh wrapper; returns ``wall`` and ``cpu`` (user + system, every
    process of the run) in seconds, ``rss_mb`` and ``stdout``."""
    p = subprocess.run([sys.executable, "-c", _WRAPPER, *cmd], capture_output=True, text=True,
                       env=env)
    lines = p.stdout.splitlines()
    info = next((json.loads(ln[len(MARK):]) for ln in reversed(lines) if ln.startswith(MARK)),
                None)
    if p.returncode != 0 or info is None or info["rc"] != 0:
        raise RunFailed(f"{' '.join(cmd)}\nexit {info and info['rc']}\n{p.stdout[-2000:]}"
                        f"\n{p.stderr[-4000:]}")
    out = "\n".join(ln for ln in lines if not ln.startswith(MARK))
    return {"wall": info["wall"], "cpu": info["cpu"], "rss_mb": info["maxrss_kb"] / 1024.0,
            "stdout": out}


def child_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO)] + [p for p in
                                                       [env.get("PYTHONPATH")] if p])
    env["TF_ENV_SETTING_ALERTS_ENABLED"] = "0"
    return env


def run_loop(kind: str, stage: Path, out: Path, frames: str, method: str,
             env: dict[str, str], other: Path | None = None) -> dict[str, Any]:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", kind, "--child-input",
           str(stage), "--child-output", str(out), "--child-frames", frames,
           "--child-method", method] + (["--child-other", str(other)] if other else [])
    m = measure(cmd, env)
    res = json.loads(m["stdout"].strip().splitlines()[-1])
    res.update(wall=m["wall"], cpu=m["cpu"], rss_mb=m["rss_mb"])
    return res


_SUMMARY = re.compile(r"Processed (\d+) frame\(s\) in ([0-9.]+) s")


def run_cli(stage: Path, out: Path, frames: str, workers: int, method: str | None,
            env: dict[str, str]) -> dict[str, Any]:
    cmd = [sys.executable, "-m", "dentfair_usd", "fix", str(stage), "-o", str(out),
           "--workers", str(workers), "--frames", frames]
    if method:
        cmd += ["--method", method]
    m = measure(cmd, env)
    hit = _SUMMARY.search(m["stdout"])
    if not hit:
        raise RunFailed(f"no summary line in the output of {' '.join(cmd)}:\n{m['stdout']}")
    return {"frames": int(hit.group(1)), "run": float(hit.group(2)), "wall": m["wall"],
            "cpu": m["cpu"], "rss_mb": m["rss_mb"], "workers": workers,
            "method": method or "dentfair"}


def same_samples(a: Path, b: Path) -> bool:
    """Do the two override layers hold the same points samples, bit for bit?"""
    from pxr import Sdf

    la, lb = Sdf.Layer.OpenAsAnonymous(str(a)), Sdf.Layer.OpenAsAnonymous(str(b))
    path = Sdf.Path(MESH_PATH).AppendProperty("points")
    ta, tb = list(la.ListTimeSamplesForPath(path)), list(lb.ListTimeSamplesForPath(path))
    if not ta or ta != tb:
        return False
    return all(np.asarray(la.QueryTimeSample(path, t)).tobytes()
               == np.asarray(lb.QueryTimeSample(path, t)).tobytes() for t in ta)


# --- reporting --------------------------------------------------------------------------------

def median_run(runs: list[dict]) -> dict:
    """The run of median ``run`` time (the lower middle one of an even count)."""
    return sorted(runs, key=lambda r: r["run"])[(len(runs) - 1) // 2]


def median_ms(values: list[float]) -> float:
    return 1e3 * float(np.median(values)) if values else math.nan


def machine() -> dict[str, Any]:
    try:
        nproc = subprocess.run(["nproc"], capture_output=True, text=True).stdout.strip()
    except OSError:
        nproc = "?"
    cpu = platform.processor() or "?"
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next((ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")),
                       cpu)
    except OSError:
        pass
    try:
        affinity = len(os.sched_getaffinity(0))
    except AttributeError:
        affinity = os.cpu_count()
    load = os.getloadavg() if hasattr(os, "getloadavg") else (math.nan,) * 3
    versions = {}
    for mod in ("numpy", "scipy", "trimesh"):
        try:
            versions[mod] = __import__(mod).__version__
        except ImportError:
            versions[mod] = "missing"
    from pxr import Usd

    versions["usd"] = ".".join(map(str, Usd.GetVersion()))
    return {"date": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
            "platform": platform.platform(), "python": platform.python_version(), "cpu": cpu,
            "cpu_count": os.cpu_count(), "affinity": affinity, "nproc": nproc,
            "loadavg": [round(x, 2) for x in load], "versions": versions}


def table(header: list[str], rows: list[list[str]], markdown: bool) -> str:
    if markdown:
        lines = ["| " + " | ".join(header) + " |",
                 "|" + "|".join("---" if i == 0 else "---:" for i in range(len(header))) + "|"]
        lines += ["| " + " | ".join(r) + " |" for r in rows]
        return "\n".join(lines)
    w = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(header)]
    fmt = lambda r: "  ".join(c.ljust(w[i]) if i == 0 else c.rjust(w[i])  # noqa: E731
                              for i, c in enumerate(r))
    return "\n".join([fmt(header), fmt(["-" * x for x in w])] + [fmt(r) for r in rows])


def f1(x: float) -> str:
    return "–" if x is None or not math.isfinite(x) else (f"{x:.1f}" if x < 1000 else f"{x:.0f}")


def count(n: int) -> str:
    return f"{n / 1000:.0f}k" if n >= 10000 else str(n)


def f2(x: float) -> str:
    return "–" if x is None or not math.isfinite(x) else f"{x:.2f}"


# --- main -------------------------------------------------------------------------------------

def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=None,
                    help="frames per timing run (default 48; --quick 8; --tiny 4)")
    ap.add_argument("--memory-base-frames", type=int, default=None,
                    help="frames of the short memory run (default 48; --tiny 4)")
    ap.add_argument("--memory-frames", type=int, default=None,
                    help="frames of the long memory run (default 480; --tiny 20)")
    ap.add_argument("--memory-method", choices=("auto", *METHODS), default="auto",
                    help="--method of the memory runs; auto (default): dentfair if the two runs "
                         "fit --memory-budget at the measured 1-worker speed, else laplacian")
    ap.add_argument("--memory-budget", type=float, default=600.0,
                    help="seconds the memory runs may take under --memory-method auto "
                         "(default 600)")
    ap.add_argument("--memory-workers", type=int, default=1,
                    help="--workers of the memory runs (default 1: in process)")
    ap.add_argument("--workers", type=int, default=None,
                    help="the 'all cores' worker count (default: CPUs available)")
    ap.add_argument("--repeats", type=int, default=None,
                    help="repeats of the cheap loops (I/O floor, peer); default 3, --quick 1")
    ap.add_argument("--cli-pairs", type=int, default=None,
                    help="1-worker / all-core CLI run pairs, alternating (default 3, --tiny 1)")
    ap.add_argument("--dentfair-repeats", type=int, default=1,
                    help="repeats of the dentfair loops (default 1)")
    ap.add_argument("--quick", action="store_true", help="fewer frames and repeats")
    ap.add_argument("--tiny", action="store_true", help="toy mesh sizes (a smoke test)")
    ap.add_argument("--markdown", action="store_true", help="print README-ready tables")
    ap.add_argument("--json", type=Path, help="also write every figure to this file")
    ap.add_argument("--keep", type=Path, help="generate into this folder and keep it")
    for name in ("child", "child-input", "child-output", "child-frames", "child-method",
                 "child-other"):
        ap.add_argument("--" + name, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.frames is None:
        args.frames = 4 if args.tiny else 8 if args.quick else 48
    if args.memory_base_frames is None:
        args.memory_base_frames = 4 if args.tiny else 48
    if args.memory_frames is None:
        args.memory_frames = 20 if args.tiny else 480
    if args.repeats is None:
        args.repeats = 1 if args.tiny else 3
    if args.cli_pairs is None:
        args.cli_pairs = 1 if args.tiny else 3
    counts = (args.frames, args.memory_base_frames, args.memory_frames, args.repeats,
              args.dentfair_repeats, args.memory_workers, args.cli_pairs)
    if min(counts) < 1:
        ap.error("frame counts, repeats and worker counts must be >= 1")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if args.child:
        print(json.dumps(child_loop(args.child, args.child_input, args.child_output,
                                    args.child_frames, args.child_method, args.child_other)))
        return 0
    t_begin = time.perf_counter()
    from dentfair_usd.runner import default_workers

    info = machine()
    workers_all = args.workers or default_workers()
    sz = sizes(args.tiny)
    env = child_env()
    tmp = args.keep or Path(tempfile.mkdtemp(prefix="bench_speed_"))
    tmp.mkdir(parents=True, exist_ok=True)
    log = lambda msg: print(f"[{time.perf_counter() - t_begin:7.1f} s] {msg}",  # noqa: E731
                            file=sys.stderr, flush=True)
    n_base = max(args.frames, args.memory_base_frames, args.memory_frames)
    results: dict[str, Any] = {"machine": info, "args": {k: (str(v) if isinstance(v, Path) else v)
                                                         for k, v in vars(args).items()
                                                         if not k.startswith("child")}}
    try:
        stages = {}
        for key, size in sz.items():
            n = n_base if key == "base" else args.frames
            stages[key] = tmp / f"{key}.usdc"
            log(f"writing {stages[key].name}: {size.n_points} points, {size.n_painted} painted, "
                f"{n} frames")
            write_stage(stages[key], size, n)
        fr = frame_range(args.frames)
        loops: dict[str, list[dict]] = {}

        def loop(label: str, kind: str, key: str, method: str, repeats: int) -> None:
            for r in range(repeats):
                log(f"{label} ({r + 1}/{repeats})")
                res = run_loop(kind, stages[key], tmp / f"out_{kind}_{key}.usdc", fr, method, env)
                loops.setdefault(label, []).append(res | {"size": key, "method": method})

        loop("I/O floor", "io", "base", "dentfair", args.repeats)
        loop("I/O floor, mesh x2", "io", "mesh2", "dentfair", args.repeats)
        loop("peer: trimesh filter_laplacian x20", "peer", "base", "dentfair", args.repeats)
        loop("dentfair loop", "product", "base", "dentfair", args.dentfair_repeats)
        loop("dentfair loop, region x2", "product", "region2", "dentfair", args.dentfair_repeats)
        loop("dentfair loop, mesh x2", "product", "mesh2", "dentfair", args.dentfair_repeats)
        log("paired: dentfair and the peer alternating, frame by frame")
        paired = run_loop("paired", stages["base"], tmp / "out_paired_base.usdc", fr,
                          "dentfair", env)
        log("paired: the fast preset and the peer alternating, frame by frame")
        paired_fast = run_loop("paired", stages["base"], tmp / "out_paired_fast.usdc", fr,
                               "fast", env)
        scale = {}
        for key in ("region2", "mesh2"):
            log(f"paired: dentfair on the base and on {key} alternating, frame by frame")
            scale[key] = run_loop("scale", stages["base"], tmp / f"out_scale_{key}.usdc", fr,
                                  "dentfair", env, other=stages[key])

        # 1 worker and all cores in pairs, in ABBA order: the host's drift over the pairs
        # moves both sides of each pair alike.
        cli_runs: dict[str, list[dict]] = {"1": [], "all": []}
        outputs: list[Path] = []
        for k in range(args.cli_pairs):
            for key in ("1", "all") if k % 2 == 0 else ("all", "1"):
                n = 1 if key == "1" else workers_all
                log(f"dentfair CLI, {n} worker(s) (pair {k + 1}/{args.cli_pairs})")
                outputs.append(tmp / f"cli_{key}_{k}.usdc")
                cli_runs[key].append(run_cli(stages["base"], outputs[-1], fr, n, None, env))
        identical = all(same_samples(outputs[0], o) for o in outputs[1:])
        loop_matches = same_samples(outputs[0], tmp / "out_product_base.usdc")
        clis = {key: median_run(runs) for key, runs in cli_runs.items()}

        mem_method, mem_why = args.memory_method, "chosen with --memory-method"
        reuse = args.memory_base_frames == args.frames and args.memory_workers == 1
        if mem_method == "auto":
            n_mem = args.memory_frames + (0 if reuse else args.memory_base_frames)
            estimate = n_mem * clis["1"]["run"] / clis["1"]["frames"] / args.memory_workers
            mem_method = "dentfair" if estimate <= args.memory_budget else "laplacian"
            mem_why = (f"auto: dentfair would take about {estimate:.0f} s at the measured "
                       f"1-worker speed, budget {args.memory_budget:.0f} s")
        if mem_method == "dentfair" and reuse:
            mem_short = clis["1"]  # the same run: dentfair defaults, 1 worker, same frames
        else:
            log(f"memory: {mem_method}, {args.memory_base_frames} frames")
            mem_short = run_cli(stages["base"], tmp / "mem_short.usdc",
                                frame_range(args.memory_base_frames), args.memory_workers,
                                mem_method, env)
        log(f"memory: {mem_method}, {args.memory_frames} frames")
        mem_long = run_cli(stages["base"], tmp / "mem_long.usdc", frame_range(args.memory_frames),
                           args.memory_workers, mem_method, env)
    except RunFailed as exc:
        print(f"bench_speed: a run failed:\n{exc}", file=sys.stderr)
        return 1
    finally:
        if not args.keep:
            shutil.rmtree(tmp, ignore_errors=True)

    # --- figures ---
    def loop_fig(label: str) -> dict[str, float]:
        runs = loops[label]
        return {k: float(np.median([median_ms(r[k]) for r in runs]))
                for k in ("total", "read", "compute", "write")} | {
            "run": float(np.median([1e3 * r["run"] / r["frames"] for r in runs])),
            "wall": float(np.median([1e3 * r["wall"] / r["frames"] for r in runs])),
            "setup": float(np.median([r["setup"] for r in runs])),
            "cpu": float(np.median([r["cpu"] / r["wall"] for r in runs])),
            "rss": float(max(r["rss_mb"] for r in runs)), "n": len(runs)}

    figs = {label: loop_fig(label) for label in loops}
    results["loops"] = loops
    results["paired"] = paired
    results["paired_fast"] = paired_fast
    results["scale"] = scale
    results["cli"] = clis | {"mem_short": mem_short, "mem_long": mem_long,
                             "pairs": cli_runs}

    rows = []
    for label, fig in figs.items():
        s = sz[loops[label][0]["size"]]
        rows.append([label, count(s.n_points), count(s.n_painted),
                     str(args.frames), "1", f1(fig["total"]), f1(fig["read"]),
                     f1(fig["compute"]), f1(fig["write"]), f"{fig['setup']:.2f}",
                     f1(fig["run"]), f1(fig["wall"]), f2(fig["cpu"]), f"{fig['rss']:.0f}",
                     str(fig["n"])])
    b = sz["base"]
    cli_rows = [("dentfair CLI, 1 worker", clis["1"]),
                (f"dentfair CLI, {workers_all} workers", clis["all"])]
    if mem_short is not clis["1"]:
        cli_rows.append((f"memory: CLI {mem_method}", mem_short))
    cli_rows.append((f"memory: CLI {mem_method}", mem_long))
    for label, c in cli_rows:
        n_runs = args.cli_pairs if label.startswith("dentfair CLI") else 1
        rows.append([label, count(b.n_points), count(b.n_painted), str(c["frames"]),
                     str(c["workers"]), "–", "–", "–", "–", "–",
                     f1(1e3 * c["run"] / c["frames"]), f1(1e3 * c["wall"] / c["frames"]),
                     f2(c["cpu"] / c["wall"]), f"{c['rss_mb']:.0f}", str(n_runs)])
    header = ["measurement", "mesh", "painted", "frames", "workers", "ms/frame", "read",
              "compute", "write", "setup s", "run ms/frame", "wall ms/frame", "CPU/wall",
              "peak RSS MB", "runs"]

    base, peer = figs["dentfair loop"], figs["peer: trimesh filter_laplacian x20"]
    io1, io2 = figs["I/O floor"], figs["I/O floor, mesh x2"]
    reg2, mesh2 = figs["dentfair loop, region x2"], figs["dentfair loop, mesh x2"]
    r_peer = base["total"] / peer["total"]
    r_peer_run = (1e3 * clis["1"]["run"] / clis["1"]["frames"]) / peer["run"]
    # Paired: per frame, (read + dentfair + write) / (read + peer + write) in one process.
    def paired_ratio(run: dict) -> float:
        io_pf = np.asarray(run["read"]) + np.asarray(run["write"])
        return float(np.median((io_pf + np.asarray(run["compute"]))
                               / (io_pf + np.asarray(run["peer"]))))

    r_paired, r_paired_fast = paired_ratio(paired), paired_ratio(paired_fast)

    def scale_ratio(run: dict) -> float:  # per frame, x2 / base, read + compute + write each
        one = sum(np.asarray(run[k]) for k in ("read", "compute", "write"))
        two = sum(np.asarray(run["other_" + k]) for k in ("read", "compute", "write"))
        return float(np.median(two / one))

    r_reg_p, r_mesh_p = scale_ratio(scale["region2"]), scale_ratio(scale["mesh2"])
    # Per pair, then the median: each pair's two runs saw the same state of the host.
    pairs = list(zip(cli_runs["1"], cli_runs["all"], strict=True))
    pair_thr = [one["run"] / (al["run"] or math.nan) for one, al in pairs]
    r_thr = float(np.median(pair_thr))
    r_thr_wall = float(np.median([one["wall"] / al["wall"] for one, al in pairs]))
    r_reg = reg2["total"] / base["total"]
    r_mesh = mesh2["total"] / base["total"]
    r_io = io2["total"] / io1["total"]
    lim_mesh = (base["total"] + (io2["total"] - io1["total"]) + 0.2 * base["total"]) / \
        base["total"]
    r_mem = mem_long["rss_mb"] / mem_short["rss_mb"]
    ok = lambda good: "yes" if good else "NO"  # noqa: E731
    ratios = [
        ["dentfair 1 worker / peer, per frame (loop medians)", f2(r_peer), "<= 1.0",
         ok(r_peer <= 1.0)],
        ["  same, whole runs (CLI run time / peer run time per frame)", f2(r_peer_run), "", ""],
        ["  same, paired: both on every frame of one loop, alternating (median of per-frame "
         "ratios)", f2(r_paired), "", ""],
        ["  fast preset (--fill biharmonic --curvature-guidance 0) / peer, paired",
         f2(r_paired_fast), "", ""],
        [f"{workers_all} workers / 1 worker throughput (CLI run time, median of "
         f"{args.cli_pairs} alternating pairs)", f2(r_thr), ">= 1.7", ok(r_thr >= 1.7)],
        ["  the pairs", ", ".join(f2(r) for r in pair_thr), "", ""],
        ["  same, wall time (Python start-up included)", f2(r_thr_wall), "", ""],
        ["region x2 / base, per frame (loop medians)", f2(r_reg), "<= 2.2", ok(r_reg <= 2.2)],
        ["  same, paired: both on every frame of one loop, alternating", f2(r_reg_p), "<= 2.2",
         ok(r_reg_p <= 2.2)],
        ["mesh x2 / base, per frame (loop medians)", f2(r_mesh), f"<= {lim_mesh:.2f}",
         ok(r_mesh <= lim_mesh)],
        ["  same, paired: both on every frame of one loop, alternating", f2(r_mesh_p),
         f"<= {lim_mesh:.2f}", ok(r_mesh_p <= lim_mesh)],
        ["  I/O floor mesh x2 / base (limit = 1 + I/O growth + 0.2)", f2(r_io), "", ""],
        [f"peak RSS {mem_long['frames']} / {mem_short['frames']} frames "
         f"({mem_method}, {args.memory_workers} worker(s))", f2(r_mem), "<= 1.2",
         ok(r_mem <= 1.2)],
        [f"1 worker and {workers_all} workers bit-identical", ok(identical), "yes",
         ok(identical)],
        ["  dentfair loop output = CLI 1-worker output", ok(loop_matches), "", ""],
    ]
    results["ratios"] = {r[0].strip(): r[1] for r in ratios}
    elapsed = time.perf_counter() - t_begin
    results["seconds"] = elapsed
    results["memory_method"] = {"method": mem_method, "why": mem_why}
    load_end = [round(x, 2) for x in os.getloadavg()] if hasattr(os, "getloadavg") else []

    md = args.markdown
    v = info["versions"]
    print(f"{'**Machine**' if md else 'Machine'}: {info['platform']}, {info['cpu']}, "
          f"os.cpu_count() {info['cpu_count']}, affinity {info['affinity']}, nproc "
          f"{info['nproc']}, load average at start {info['loadavg']}, at end {load_end}; "
          f"Python {info['python']}, numpy {v['numpy']}, scipy {v['scipy']}, "
          f"trimesh {v['trimesh']}, USD {v['usd']}. "
          f"{'**Date**' if md else 'Date'}: {info['date']}.")
    print()
    print(f"Mesh: open cylinder {b.n_around} x {b.n_along} quads ({b.n_points} vertices), "
          f"painted band {b.n_painted} vertices; {args.frames} frames per timing run "
          f"(base stage has {n_base}); memory runs: --method {mem_method} ({mem_why}), "
          f"--workers {args.memory_workers}, {mem_short['frames']} vs {mem_long['frames']} "
          f"frames; repeats: {args.repeats} (I/O floor, peer), {args.dentfair_repeats} "
          f"(dentfair loops). ms/frame, read/compute/write: medians over frames (of the "
          f"per-run medians); run ms/frame: the run's own time (set-up and commit included, "
          f"Python start-up not) / frames; wall: the whole process / frames; CPU/wall: CPU "
          f"seconds of all the run's processes / wall seconds (about 1 per busy core).")
    print()
    print(table(header, rows, md))
    print()
    print(table(["ratio", "value", "target", "met"], ratios, md))
    print()
    print(f"Benchmark took {elapsed:.0f} s. Peer: {PEER_ITERATIONS} iterations, lamb "
          f"{PEER_LAMBDA}, no volume constraint, envelope blend. The machine may be shared: "
          f"compare the load averages with the CPU count.")
    if args.json:
        args.json.write_text(json.dumps(results, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())

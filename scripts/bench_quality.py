#!/usr/bin/env python
"""Quality benchmark: every ground-truth case through every method, metrics side by side.

Methods: the package's ``dentfair``, ``laplacian`` and ``taubin`` (through ``DentFairer``, the
per-mesh object behind ``remove_dents``; the first frame is checked bit for bit against
``remove_dents``), and trimesh's ``filter_laplacian``, ``filter_taubin`` and ``filter_humphrey``
(the ``bench`` extra) on the fan-triangulated faces with their own defaults. trimesh's filters
know no envelope: they run on the whole mesh and the envelope-0 vertices are pinned back to D
afterwards; ``volume_constraint=False`` on open meshes (its constraint rescales about the centre
of mass). Note trimesh builds its umbrella from directed face edges, so a boundary vertex loses
the neighbour whose edge points into it; none of the cases paint their borders, so that bug
does not show here.

Metrics are those of ``DESIGN.md`` pooled over all frames of a case (``core/metrics.py``);
the ``input (D)`` row is the dented input itself (ratios 1 by definition, its angle deviation
is the reference). The ``ideal x envelope`` row is the floor any envelope-respecting method
faces: the truth blended in by the default envelope weight, ``P = D + w (T - D)`` (``w`` from
``envelope_weight``); it is 0 on clean cases (D = T wherever e < 1) and well above 0 on noisy
ones, whose noise also covers the envelope's falloff, where only part of any correction
applies. Two extra columns: ``slide/edge``, the RMS over e>0 of the tangential part of P - T
in mean edge lengths (the normal residual cannot see vertices sliding along the
surface; the jitter can), and ``n-jitter``, the jitter ratio of the normal component
``(P - T) . n_T`` alone, which tells popping of the surface from vertices sliding along it.
``--per-frame`` adds each method's normal residual ratio frame by frame. ``--baked-noise`` adds
every selected noisy case again with frame 0's noise carried by the surface to every frame
(``cases.baked_noise``), as a scan's noise is, instead of drawn anew each frame: the input's
changes over time are then the dent's alone, and the jitter ratio is measured against them.
The ``dentfair`` rows go through its temporal window (``--temporal-window K``, default the
option's) as ``dentfair fix`` writes them: each frame fixed with the dent's half-width read
over the window and its soft seeds' confidence read over it (``DentFairer.analyse``,
``core.pipeline.read_over_window``) and its zone averaged over it (``DentFairer.zone``,
``core.temporal.zone_average``), then
averaged where its region was denoised (over the samples its dent's speed allows,
``core.pipeline.fill_reaches``) or its clean corrections pop
(``core.temporal.filter_results``); where that changed anything a ``dentfair per frame`` row
shows each frame fixed on its own;
``ms/frame`` includes the window.
``ms/frame`` is the wall time of the per-frame call (set-up, done once per mesh, excluded);
``--stages`` rows time the whole CLI run, Python start-up and USD I/O included.

Usage::

    python scripts/bench_quality.py                       # every case, every method
    python scripts/bench_quality.py --cases 'neck*' --methods dentfair laplacian
    python scripts/bench_quality.py --markdown --json bench.json  # + the README's two tables
    python scripts/bench_quality.py --stages              # also sample_stages/NAME.usda
    python scripts/bench_quality.py --cases '*_noisy' --baked-noise  # noise drawn once
    python scripts/bench_quality.py --cases '*_noisy' --baked-noise --temporal-window 0
    python scripts/bench_quality.py --no-cases --stages   # only the stages

Exit status 1 if a package method moves an envelope-0 vertex (outside change != 0) or fails.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # run from a checkout without installing
    sys.path.insert(0, str(REPO))

from dentfair_usd.core import cases as case_lib  # noqa: E402
from dentfair_usd.core import metrics  # noqa: E402
from dentfair_usd.core.fairing import envelope_weight  # noqa: E402
from dentfair_usd.core.normals import vertex_normals  # noqa: E402
from dentfair_usd.core.options import DentFairOptions  # noqa: E402
from dentfair_usd.core.pipeline import (  # noqa: E402
    DentFairer,
    FrameResult,
    fill_reaches,
    read_over_window,
    remove_dents,
)
from dentfair_usd.core.temporal import (  # noqa: E402
    filter_results,
    zone_average,
    zone_window,
)
from dentfair_usd.core.topology import MeshTopology  # noqa: E402

CORE_METHODS = ("dentfair", "laplacian", "taubin")
TRIMESH_METHODS = ("trimesh_laplacian", "trimesh_taubin", "trimesh_humphrey")
ALL_METHODS = CORE_METHODS + TRIMESH_METHODS
IDEAL = "ideal x envelope"  # the truth, applied through the envelope weight
COLUMNS = (
    ("normal_residual_ratio", "normal res.", "{:.3f}"),
    ("max_ratio", "max ratio", "{:.3f}"),
    ("outside_change", "outside", "{:.3g}"),
    ("angle_deviation_deg", "angle dev deg", "{:.3f}"),
    ("tangential_drift_edges", "slide/edge", "{:.3f}"),
    ("temporal_jitter_ratio", "jitter", "{:.3f}"),
    ("normal_jitter_ratio", "n-jitter", "{:.3f}"),
    ("ms_per_frame", "ms/frame", "{:.1f}"),
)

# One frame of D (N, 3) -> P (N, 3), or dentfair's FrameResult (P and its fill part).
Runner = Callable[[np.ndarray], "np.ndarray | FrameResult"]


# ---------------------------------------------------------------------------- methods
def core_runner(case: case_lib.DentCase, method: str) -> Runner:
    """Per-frame call of the package method, built once per mesh (as the CLI does)."""
    opts = DentFairOptions(mode=case.mode, method=method)  # defaults otherwise
    fairer = DentFairer(case.face_vertex_counts, case.face_vertex_indices, case.n_vertices, opts)
    first = remove_dents(
        case.dented[0], case.face_vertex_counts, case.face_vertex_indices, case.envelope,
        mode=case.mode, method=method,
    )
    if not np.array_equal(first, fairer.fix(case.dented[0], case.envelope).points):
        raise RuntimeError("DentFairer.fix and remove_dents disagree on frame 0")

    def run(d: np.ndarray, half_widths: tuple = (None, None), analysis: object = None,
            zone: object = None) -> FrameResult:
        return fairer.fix(d, case.envelope, half_widths, analysis, zone)

    run.analyse = lambda d: fairer.analyse(d, case.envelope)  # type: ignore[attr-defined]
    run.zone = lambda a, w: fairer.zone(case.envelope, a, w)  # type: ignore[attr-defined]
    return run


def trimesh_runner(case: case_lib.DentCase, method: str) -> Runner:
    """trimesh filter on the fan triangulation, defaults, envelope-0 pinned back to D after."""
    import trimesh
    from trimesh import smoothing

    topo = case.topology
    mesh = trimesh.Trimesh(
        vertices=case.dented[0], faces=topo.triangles, process=False, validate=False
    )
    operator = smoothing.laplacian_calculation(mesh)  # prebuilt once, like a tuned peer
    closed = not topo.boundary_vertices.any()
    frozen = case.envelope <= 0

    def run(d: np.ndarray) -> np.ndarray:
        mesh.vertices = d
        if method == "trimesh_laplacian":
            smoothing.filter_laplacian(
                mesh, laplacian_operator=operator, volume_constraint=closed
            )
        elif method == "trimesh_taubin":
            smoothing.filter_taubin(mesh, laplacian_operator=operator)
        else:
            smoothing.filter_humphrey(mesh, laplacian_operator=operator)
        out = np.array(mesh.vertices, dtype=np.float64)
        out[frozen] = d[frozen]
        return out

    return run


def make_runner(case: case_lib.DentCase, method: str) -> Runner:
    if method in CORE_METHODS:
        return core_runner(case, method)
    return trimesh_runner(case, method)


# ---------------------------------------------------------------------------- metrics
def mean_edge_length(points: np.ndarray, topo: MeshTopology) -> float:
    """Mean length of the mesh's unique edges, the unit of ``slide/edge``."""
    e = topo.edges
    return float(np.linalg.norm(points[e[:, 0]] - points[e[:, 1]], axis=1).mean())


def quality(
    P: np.ndarray, T: np.ndarray, D: np.ndarray, envelope: np.ndarray, topo: MeshTopology
) -> dict[str, float | None]:
    """Every DESIGN.md metric, pooled over the frames of (F, N, 3) stacks, and diagnostics."""
    normals = np.stack([vertex_normals(t, topo) for t in T])
    many = len(P) >= 3
    return {
        "normal_residual_ratio": metrics.normal_residual_ratio(P, T, D, envelope, topo),
        "max_ratio": metrics.max_ratio(P, T, D, envelope, topo),
        "outside_change": metrics.outside_change(P, D, envelope),
        "angle_deviation_deg": metrics.angle_deviation(P, T, envelope, topo),
        "tangential_drift_edges": metrics.tangential_drift(P, T, envelope, topo)
        / mean_edge_length(T[0], topo),
        "temporal_jitter_ratio": (
            metrics.temporal_jitter_ratio(P, T, D, envelope) if many else None
        ),
        "normal_jitter_ratio": (
            metrics.temporal_jitter_ratio(P, T, D, envelope, normals=normals) if many else None
        ),
        "per_frame_normal_residual_ratio": [
            metrics.normal_residual_ratio(p, t, d, e, topo)
            for p, t, d, e in zip(P, T, D, np.broadcast_to(envelope, P.shape[:2]), strict=True)
        ],
    }


PER_FRAME = "dentfair per frame"  # dentfair without its temporal window


def bench_case(case: case_lib.DentCase, methods: list[str], window: int | None = None) -> dict:
    """Rows for the dented input and every method on one case.

    ``dentfair`` runs through its temporal window (``window`` samples on each side, default
    the option's), as ``dentfair fix`` writes it; where the window changed anything a
    ``dentfair per frame`` row shows each frame fixed on its own.
    """
    if window is None:
        window = DentFairOptions().temporal_window
    T, D, e, topo = case.truth, case.dented, case.envelope, case.topology
    ref = quality(D, T, D, e, topo)
    ref.update(method="input (D)", ms_per_frame=None)
    weight = envelope_weight(e, DentFairOptions().envelope_sweeps)[None, :, None]
    ideal = quality(D + weight * (T - D), T, D, e, topo)
    ideal.update(method=IDEAL, ms_per_frame=None)
    rows = [ref, ideal]
    for method in methods:
        row: dict = {"method": method}
        try:
            t0 = time.perf_counter()
            run = make_runner(case, method)
            row["setup_ms"] = 1e3 * (time.perf_counter() - t0)
            out, elapsed = [], 0.0
            windowed = method == "dentfair" and window > 0
            widths, analyses = [(None, None)] * len(D), [None] * len(D)
            zones = [None] * len(D)
            if windowed:  # the first pass: the dent's half-width and zone over the window
                t0 = time.perf_counter()
                analyses, widths = read_over_window([run.analyse(d) for d in D], window)
                own = [run.zone(a, w) for a, w in zip(analyses, widths, strict=True)]
                zones = [zone_average(own, t, zone_window(window)) for t in range(len(D))]
                elapsed += time.perf_counter() - t0
            for d, w, a, z in zip(D, widths, analyses, zones, strict=True):
                t0 = time.perf_counter()
                out.append(run(d, w, a, z) if windowed else run(d))
                elapsed += time.perf_counter() - t0
            results = out if out and isinstance(out[0], FrameResult) else None
            if results is not None:
                out = [r.points for r in results]
            P = np.stack(out)
            if windowed:
                if any(r.fill is not None or r.steady is not None for r in results):
                    t0 = time.perf_counter()
                    P = filter_results(results, window, fill_reaches(analyses, window))
                    elapsed += time.perf_counter() - t0
                t0 = time.perf_counter()
                alone = np.stack([run(d).points for d in D])  # each frame on its own
                alone_ms = 1e3 * (time.perf_counter() - t0) / len(D)
                if not np.array_equal(alone, P):
                    rows.append({"method": PER_FRAME, **quality(alone, T, D, e, topo),
                                 "ms_per_frame": alone_ms})
            row.update(quality(P, T, D, e, topo))
            row["ms_per_frame"] = 1e3 * elapsed / len(D)
        except Exception as exc:  # a failing method is a row, not the end of the benchmark
            row["error"] = f"{type(exc).__name__}: {exc}"
        rows.append(row)
    return {
        "case": case.name, "n_vertices": case.n_vertices, "n_faces": case.topology.n_faces,
        "n_frames": case.n_frames, "mode": case.mode, "triangles": case.triangles,
        "irregular": case.irregular, "noisy": case.noisy,
        "painted": float(np.mean(e > 0)), "description": case.description, "rows": rows,
    }


# ---------------------------------------------------------------------------- USD stages
def discover_stages(folder: Path) -> list[tuple[Path, Path]]:
    """``(NAME.usd*, NAME.truth.usda)`` pairs in ``folder``."""
    pairs = []
    for stage in sorted(folder.glob("*.usd*")) if folder.is_dir() else []:
        if ".truth." in stage.name or stage.suffix not in (".usda", ".usdc", ".usd"):
            continue
        stem = stage.name[: -len(stage.suffix)]
        truth = next(
            (t for t in (folder / f"{stem}.truth{ext}" for ext in (".usda", ".usdc", ".usd"))
             if t.exists()), None,
        )
        if truth is not None:
            pairs.append((stage, truth))
    return pairs


def _mesh_frames(stage, path, times) -> np.ndarray:  # noqa: ANN001 (pxr types)
    from pxr import UsdGeom

    attr = UsdGeom.Mesh(stage.GetPrimAtPath(path)).GetPointsAttr()
    return np.stack([np.asarray(attr.Get(t), dtype=np.float64) for t in times])


def bench_stage(stage_path: Path, truth_path: Path, methods: list[str]) -> dict:
    """Run the CLI on one sample stage per method and score every mesh with an envelope."""
    from pxr import Usd, UsdGeom

    inp = Usd.Stage.Open(str(stage_path))
    truth = Usd.Stage.Open(str(truth_path))
    meshes = []
    for prim in truth.Traverse():
        if not prim.IsA(UsdGeom.Mesh):
            continue
        target = inp.GetPrimAtPath(prim.GetPath())
        if not target or not target.IsA(UsdGeom.Mesh):
            continue
        pv = UsdGeom.PrimvarsAPI(target).GetPrimvar("dentfair:envelope")
        if not pv or not pv.HasAuthoredValue():
            continue
        mesh = UsdGeom.Mesh(target)
        samples = mesh.GetPointsAttr().GetTimeSamples()
        times = [Usd.TimeCode(t) for t in samples] or [Usd.TimeCode.Default()]
        env = np.stack([np.asarray(pv.ComputeFlattened(t), dtype=np.float64) for t in times])
        topo = MeshTopology(
            env.shape[1],
            np.asarray(mesh.GetFaceVertexCountsAttr().Get(times[0]), dtype=np.int64),
            np.asarray(mesh.GetFaceVertexIndicesAttr().Get(times[0]), dtype=np.int64),
        )
        meshes.append((prim.GetPath(), times, env, topo))
    result: dict = {"stage": str(stage_path.relative_to(REPO) if stage_path.is_relative_to(REPO)
                                 else stage_path), "meshes": [str(m[0]) for m in meshes],
                    "rows": []}
    if not meshes:
        result["note"] = "no mesh in the truth stage has an envelope in the input"
        return result
    n_frames = sum(len(m[1]) for m in meshes)
    for path, times, envelope, topo in meshes:
        D = _mesh_frames(inp, path, times)
        ref = quality(D, _mesh_frames(truth, path, times), D, envelope, topo)
        result["rows"].append({"method": "input (D)", "mesh": str(path), **ref,
                               "ms_per_frame": None})
    for method in methods:
        with tempfile.TemporaryDirectory(prefix="dentfair-bench-") as tmp:
            override, composed = Path(tmp) / "override.usdc", Path(tmp) / "composed.usda"
            cmd = [sys.executable, "-m", "dentfair_usd", "fix", str(stage_path),
                   "-o", str(override), "--stage", str(composed), "--method", method]
            env = dict(os.environ, PYTHONPATH=os.pathsep.join(
                [str(REPO), *filter(None, [os.environ.get("PYTHONPATH")])]))
            t0 = time.perf_counter()
            proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=REPO)
            wall = time.perf_counter() - t0
            if proc.returncode != 0 or not composed.exists():
                tail = (proc.stderr or proc.stdout).strip().splitlines()[-3:]
                result["rows"].append({"method": method, "error":
                                       f"CLI exit {proc.returncode}: {' | '.join(tail)}"})
                continue
            comp = Usd.Stage.Open(str(composed))
            for path, times, envelope, topo in meshes:
                T = _mesh_frames(truth, path, times)
                D = _mesh_frames(inp, path, times)
                P = _mesh_frames(comp, path, times)
                result["rows"].append({
                    "method": method, "mesh": str(path), **quality(P, T, D, envelope, topo),
                    "ms_per_frame": 1e3 * wall / n_frames,
                })
    return result


def export_case(case: case_lib.DentCase, folder: Path) -> tuple[Path, Path]:
    """Write a case as ``NAME.usda`` (D, envelope, DentFairAPI) and ``NAME.truth.usda`` (T).

    One mesh at ``/Root/<name>``, frames 1..F, z up; the layout ``--stages`` reads.
    """
    from pxr import Sdf, Usd, UsdGeom, Vt

    folder.mkdir(parents=True, exist_ok=True)
    paths = (folder / f"{case.name}.usda", folder / f"{case.name}.truth.usda")
    for path, frames in zip(paths, (case.dented, case.truth), strict=True):
        stage = Usd.Stage.CreateNew(str(path))
        UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
        UsdGeom.SetStageMetersPerUnit(stage, 0.01)
        stage.SetStartTimeCode(1)
        stage.SetEndTimeCode(case.n_frames)
        stage.SetTimeCodesPerSecond(24)
        stage.SetFramesPerSecond(24)
        root = UsdGeom.Xform.Define(stage, "/Root")
        stage.SetDefaultPrim(root.GetPrim())
        mesh = UsdGeom.Mesh.Define(stage, f"/Root/{case.name}")
        mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(case.face_vertex_counts
                                                              .astype(np.int32)))
        mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(case.face_vertex_indices
                                                               .astype(np.int32)))
        points, extent = mesh.CreatePointsAttr(), mesh.CreateExtentAttr()
        for f, pts in enumerate(frames):
            p32 = pts.astype(np.float32)
            points.Set(Vt.Vec3fArray.FromNumpy(p32), f + 1)
            extent.Set(Vt.Vec3fArray.FromNumpy(np.stack([p32.min(0), p32.max(0)])), f + 1)
        if path == paths[0]:
            prim = mesh.GetPrim()
            prim.SetMetadata("apiSchemas", Sdf.TokenListOp.Create(prependedItems=["DentFairAPI"]))
            prim.CreateAttribute("dentfair:mode", Sdf.ValueTypeNames.Token,
                                 variability=Sdf.VariabilityUniform, custom=False).Set(case.mode)
            pv = UsdGeom.PrimvarsAPI(prim).CreatePrimvar(
                "dentfair:envelope", Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.vertex
            )
            pv.Set(Vt.FloatArray.FromNumpy(case.envelope.astype(np.float32)))
        stage.GetRootLayer().Save()
    return paths


# ---------------------------------------------------------------------------- output
def _fmt(value: float | None, spec: str) -> str:
    if value is None:
        return "-"
    if isinstance(value, float) and math.isinf(value):
        return "inf"
    return spec.format(value)


def _cells(row: dict) -> list[str]:
    if "error" in row:
        return [f"ERROR {row['error'][:70]}"] + [""] * (len(COLUMNS) - 1)
    return [_fmt(row.get(key), spec) for key, _, spec in COLUMNS]


def text_table(title: str, rows: list[dict], label: str = "method") -> str:
    head = [label] + [h for _, h, _ in COLUMNS]
    body = [[r.get("mesh_method", r["method"])] + _cells(r) for r in rows]
    widths = [max(len(x[i]) for x in [head, *body]) for i in range(len(head))]

    def line(cells: list[str]) -> str:
        return "  ".join(
            c.ljust(w) if i == 0 else c.rjust(w)
            for i, (c, w) in enumerate(zip(cells, widths, strict=True))
        )

    return "\n".join([title, line(head), line(["-" * w for w in widths]), *map(line, body)])


def per_frame_table(rows: list[dict]) -> str:
    """Normal residual ratio per frame, one line per method."""
    width = max(len(r["method"]) for r in rows)
    out = ["normal residual ratio per frame:"]
    for r in rows:
        vals = r.get("per_frame_normal_residual_ratio")
        if vals is None or r["method"] == "input (D)":
            continue
        out.append(f"  {r['method'].ljust(width)}  " + " ".join(_fmt(v, "{:.2f}") for v in vals))
    return "\n".join(out)


def markdown_table(results: list[dict], stages: list[dict]) -> str:
    head = ["case", "method"] + [h for _, h, _ in COLUMNS]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] * 2 + ["---:"] *
                                                            len(COLUMNS)) + "|"]
    for res in results:
        for row in res["rows"]:
            lines.append("| " + " | ".join([res["case"], row["method"], *_cells(row)]) + " |")
    for st in stages:
        for row in st["rows"]:
            name = f"{Path(st['stage']).name} {row.get('mesh', '')}".strip()
            method = row["method"] if row["method"] == "input (D)" else f"{row['method']} (CLI)"
            lines.append("| " + " | ".join([name, method, *_cells(row)]) + " |")
    return "\n".join(lines)


def summary_table(results: list[dict], stages: list[dict]) -> str:
    """One line per case: dentfair against the floor and the best other method (README table).

    dentfair's normal residual ratio is in bold where it is the lowest of all methods.
    """
    head = ["case", "dentfair normal res.", "ideal x envelope", "best other method (normal res.)",
            "dentfair max ratio", "outside change", "angle dev. input → dentfair (deg)",
            "dentfair jitter", "dentfair ms/frame"]
    lines = ["| " + " | ".join(head) + " |",
             "|---|---:|---:|---|---:|---:|---|---:|---:|"]
    blocks = [(r["case"], r["rows"]) for r in results]
    blocks += [(st["stage"], st["rows"]) for st in stages if st["rows"]]
    for name, rows in blocks:
        by = {r["method"]: r for r in rows}
        ours = by.get("dentfair")
        if ours is None or "error" in ours:
            continue
        others = [r for r in rows if r["method"] not in ("input (D)", IDEAL)
                  and not r["method"].startswith("dentfair") and "error" not in r]
        best = min(others, key=lambda r: r["normal_residual_ratio"], default=None)
        res = _fmt(ours["normal_residual_ratio"], "{:.3f}")
        if best is None or ours["normal_residual_ratio"] < best["normal_residual_ratio"]:
            res = f"**{res}**"
        ideal = by.get(IDEAL)
        cells = [
            name, res,
            _fmt(ideal["normal_residual_ratio"], "{:.3f}") if ideal else "–",
            f"{best['method']} ({best['normal_residual_ratio']:.3f})" if best else "–",
            _fmt(ours["max_ratio"], "{:.3f}"), _fmt(ours["outside_change"], "{:.3g}"),
            f"{by['input (D)']['angle_deviation_deg']:.2f} → {ours['angle_deviation_deg']:.2f}",
            _fmt(ours.get("temporal_jitter_ratio"), "{:.2f}"),
            _fmt(ours.get("ms_per_frame"), "{:.0f}"),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _jsonable(obj):  # noqa: ANN001, ANN202
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return str(obj)
    return obj


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", nargs="*", metavar="PATTERN",
                    help=f"shell patterns over case names ({', '.join(case_lib.CASE_NAMES)})")
    ap.add_argument("--methods", nargs="*", choices=ALL_METHODS, default=list(ALL_METHODS))
    ap.add_argument("--markdown", action="store_true", help="also print one README-ready table")
    ap.add_argument("--json", type=Path, metavar="PATH", help="write every number to PATH")
    ap.add_argument("--stages", action="store_true",
                    help="also run sample_stages/NAME.usda (with NAME.truth.usda) via the CLI")
    ap.add_argument("--stage-dir", type=Path, default=REPO / "sample_stages")
    ap.add_argument("--no-cases", action="store_true", help="skip the in-code cases")
    ap.add_argument("--baked-noise", action="store_true",
                    help="also each selected noisy case with its noise baked into the surface "
                         "(drawn once, carried by the mesh) instead of drawn every frame")
    ap.add_argument("--temporal-window", type=int, default=None, metavar="K",
                    help="dentfair's temporal window, K samples on each side (default: the "
                         "option's; 0: none)")
    ap.add_argument("--per-frame", action="store_true",
                    help="also print every method's normal residual ratio frame by frame")
    ap.add_argument("--export", type=Path, metavar="DIR",
                    help="write the selected cases as DIR/NAME.usda + NAME.truth.usda and stop")
    args = ap.parse_args(argv)

    if args.export:
        for case in case_lib.all_cases(args.cases):
            print("wrote", *export_case(case, args.export))
        return 0

    results: list[dict] = []
    if not args.no_cases:
        selected = case_lib.all_cases(args.cases)
        if not selected:
            ap.error(f"no case matches {args.cases}")
        if args.baked_noise:
            selected += [case_lib.baked_noise(c) for c in selected if c.noisy]
        for case in selected:
            res = bench_case(case, args.methods, args.temporal_window)
            results.append(res)
            title = (f"\n== {res['case']}: {res['n_vertices']} points, {res['n_faces']} faces, "
                     f"{res['n_frames']} frames, mode {res['mode']}, "
                     f"{100 * res['painted']:.0f}% painted -- {res['description']}")
            print(text_table(title, res["rows"]), flush=True)
            if args.per_frame:
                print(per_frame_table(res["rows"]), flush=True)

    stages: list[dict] = []
    if args.stages:
        pairs = discover_stages(args.stage_dir)
        if not pairs:
            print(f"\n(no sample stages: no NAME.usda with NAME.truth.usda in {args.stage_dir};"
                  " stage section skipped)")
        stage_methods = [m for m in args.methods if m in CORE_METHODS]
        for stage_path, truth_path in pairs:
            st = bench_stage(stage_path, truth_path, stage_methods)
            stages.append(st)
            for row in st["rows"]:
                row["mesh_method"] = f"{row['method']} {row.get('mesh', '')}".strip()
            title = f"\n== stage {st['stage']} (CLI, ms/frame includes start-up and I/O)"
            print(text_table(title, st["rows"], label="method mesh")
                  if st["rows"] else f"{title}\n{st.get('note', '')}", flush=True)

    if args.markdown:
        print("\n" + summary_table(results, stages))
        print("\n" + markdown_table(results, stages))
    if args.json:
        payload = {"cases": results, "stages": stages, "numpy": np.__version__,
                   "python": sys.version.split()[0]}
        args.json.write_text(json.dumps(_jsonable(payload), indent=1) + "\n")
        print(f"\nwrote {args.json}")

    bad = [(r.get("case") or r.get("stage"), row["method"])
           for r in results + stages for row in r["rows"]
           if (row["method"] in CORE_METHODS or row["method"].startswith("dentfair"))
           and ("error" in row or (row.get("outside_change") or 0.0) != 0.0)]
    if bad:
        print(f"\nFAILED (error or envelope-0 vertex moved): {bad}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

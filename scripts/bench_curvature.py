#!/usr/bin/env python
"""Accuracy and cost of the principal-curvature estimators on an analytic torus.

Torus R = 1, r = 0.3 with ~12k vertices, in three (optionally four) cases:

* ``grid``: the 150 x 80 quad grid of :func:`dentfair_usd.core.synthetic.torus`;
* ``irregular``: the same number of points at jittered (u, v) parameters, Delaunay-triangulated
  on the periodic parameter domain (valences 4..9, no grid directions);
* ``grid+noise``: the grid with isotropic Gaussian noise of sigma = 0.2 % of the bounding-box
  diagonal added to the points (sigma ~ 0.31 of the shortest edge);
* ``irreg.+noise`` with ``--all``.

Metrics, medians over all vertices, truth from the analytic torus at each vertex's (u, v):

* ``dir``: angle (degrees, sign-invariant) between the estimated direction of the principal
  curvature of larger |k| and the true one (the minor circle's tangent; |k| = 1/r there);
* ``|k|max``, ``|k|min``: relative error of |k| for the larger-|k| and smaller-|k| principal
  values (the small one, along the major circle, passes through 0, hence the median);
* ``ms/10k``: wall time of one full-mesh call per 10,000 vertices (best of 3, normals given);
  ``ms/1k seeds``: one call for 1000 scattered vertices (how the pipeline calls it).

The last row is the curvature dentfair itself works with (its guidance's fit, which also gives
the seeds' directions): on a surface whose noise level (``core.noise.noise_level``)
exceeds the threshold the 2-ring fit on a copy smoothed by the pipeline's Taubin sweeps, on a
clean one the ``CLEAN_GUIDANCE_RINGS`` (1) ring fit; its times are on the clean grid (the
noise check included, no smoothing).

A second table measures the pipeline's real use: the k1 direction at the valley seeds of
elongated dents on quad, triangle and irregular sheets, against the height field's analytic
curvature.

Run: ``PYTHONPATH=. python scripts/bench_curvature.py [--all]``; prints Markdown tables.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import os
import platform
import sys
import time

import numpy as np
from scipy.spatial import Delaunay

from dentfair_usd.core.curvature import principal_curvatures
from dentfair_usd.core.fairing import guidance_rings
from dentfair_usd.core.noise import denoise, is_noisy
from dentfair_usd.core.normals import vertex_normals
from dentfair_usd.core.synthetic import height_field_curvature, torus
from dentfair_usd.core.topology import MeshTopology

R_MAJOR, R_MINOR = 1.0, 0.3
N_MAJOR, N_MINOR = 150, 80


def torus_points(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(N, 3) torus points at parameters (u around the z axis, v around the tube)."""
    r = R_MAJOR + R_MINOR * np.cos(v)
    return np.stack([r * np.cos(u), r * np.sin(u), R_MINOR * np.sin(v)], axis=1)


def torus_truth(u: np.ndarray, v: np.ndarray) -> dict[str, np.ndarray]:
    """Principal curvatures (package sign: convex negative) and the max-|k| direction."""
    k_minor = np.full(u.shape, -1.0 / R_MINOR)  # around the tube, always the larger |k|
    k_major = -np.cos(v) / (R_MAJOR + R_MINOR * np.cos(v))
    t_minor = np.stack([-np.sin(v) * np.cos(u), -np.sin(v) * np.sin(u), np.cos(v)], axis=1)
    return {"kmax": k_minor, "kmin": k_major, "dmax": t_minor}


def grid_case() -> tuple:
    pts, counts, idx = torus(N_MAJOR, N_MINOR, R_MAJOR, R_MINOR)
    u = np.repeat(np.linspace(0, 2 * np.pi, N_MAJOR, endpoint=False), N_MINOR)
    v = np.tile(np.linspace(0, 2 * np.pi, N_MINOR, endpoint=False), N_MAJOR)
    return pts, counts, idx, u, v


def irregular_case(seed: int = 1) -> tuple:
    """Jittered parameters, Delaunay on the periodic (u, v) domain scaled to ~isotropic."""
    rng = np.random.default_rng(seed)
    du, dv = 2 * np.pi / N_MAJOR, 2 * np.pi / N_MINOR
    u = np.repeat(np.arange(N_MAJOR) * du, N_MINOR) + rng.uniform(-0.4, 0.4, N_MAJOR * N_MINOR) * du
    v = np.tile(np.arange(N_MINOR) * dv, N_MAJOR) + rng.uniform(-0.4, 0.4, N_MAJOR * N_MINOR) * dv
    u, v = np.mod(u, 2 * np.pi), np.mod(v, 2 * np.pi)
    n = u.size
    # Metric scaling so Delaunay triangles are roughly well shaped on the surface.
    su, sv = R_MAJOR, R_MINOR
    tiles = [(a, b) for a in (-1, 0, 1) for b in (-1, 0, 1)]
    uv = np.concatenate(
        [np.stack([(u + a * 2 * np.pi) * su, (v + b * 2 * np.pi) * sv], 1) for a, b in tiles]
    )
    tri = Delaunay(uv).simplices
    cen = uv[tri].mean(axis=1)
    inside = (
        (cen[:, 0] >= 0) & (cen[:, 0] < 2 * np.pi * su)
        & (cen[:, 1] >= 0) & (cen[:, 1] < 2 * np.pi * sv)
    )
    tri = tri[inside]
    a, b, c = uv[tri[:, 0]], uv[tri[:, 1]], uv[tri[:, 2]]
    cw = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]) < 0
    tri[cw] = tri[cw][:, [0, 2, 1]]  # counter-clockwise in (u, v): outward normal
    tri = tri % n
    return torus_points(u, v), np.full(len(tri), 3, np.int64), tri.ravel().astype(np.int64), u, v


def add_noise(pts: np.ndarray, rel: float = 0.002, seed: int = 2) -> np.ndarray:
    diag = np.linalg.norm(pts.max(0) - pts.min(0))
    return pts + np.random.default_rng(seed).normal(0.0, rel * diag, pts.shape)




# Dents as the pipeline meets them: an elongated Gaussian trough on a 61 x 61 sheet of
# spacing h, (depth, across-width sigma, along-length sigma) in units of h, rotated off-grid.
DENTS = ((1.0, 2.0, 10.0, 0.3), (2.0, 2.0, 6.0, 0.7), (3.0, 1.5, 10.0, 1.1), (0.5, 3.0, 5.0, 0.2))


def dent_case(mesh: str, depth: float, width: float, length: float, ang: float, n: int = 61):
    """Sheet (``quad``, ``tri`` or Delaunay ``irr``) with a dent; truth from its height field."""
    from dentfair_usd.core.synthetic import irregular_sheet, sheet

    if mesh == "irr":
        p, c, i = irregular_sheet(n * n, 2.0, seed=3)
    else:
        p, c, i = sheet(n, n, 2.0, triangles=mesh == "tri")
    h = 2.0 / (n - 1)
    ca, sa = np.cos(ang), np.sin(ang)
    xr, yr = ca * p[:, 0] + sa * p[:, 1], -sa * p[:, 0] + ca * p[:, 1]
    a, sx, sy = depth * h, width * h, length * h
    g = np.exp(-(xr**2) / (2 * sx**2) - yr**2 / (2 * sy**2))
    zr, zs = a * g * xr / sx**2, a * g * yr / sy**2  # z = -a g, derivatives in the dent frame
    zrr = a * g * (1 / sx**2 - xr**2 / sx**4)
    zss = a * g * (1 / sy**2 - yr**2 / sy**4)
    zrs = -a * g * xr * yr / (sx**2 * sy**2)
    fx, fy = ca * zr - sa * zs, sa * zr + ca * zs
    fxx = ca * ca * zrr - 2 * ca * sa * zrs + sa * sa * zss
    fyy = sa * sa * zrr + 2 * ca * sa * zrs + ca * ca * zss
    fxy = ca * sa * zrr + (ca * ca - sa * sa) * zrs - ca * sa * zss
    p = p.copy()
    p[:, 2] = -a * g
    return p, c, i, height_field_curvature(fx, fy, fxx, fxy, fyy)


def evaluate(k1, k2, d1, d2, truth) -> tuple[float, float, float]:
    """Median max-|k| direction error (deg) and relative |k| errors (larger, smaller |k|)."""
    big1 = np.abs(k1) >= np.abs(k2)
    kmax = np.where(big1, k1, k2)
    kmin = np.where(big1, k2, k1)
    dmax = np.where(big1[:, None], d1, d2)
    cos = np.abs(np.einsum("ij,ij->i", dmax, truth["dmax"]))
    ang = np.degrees(np.arccos(np.clip(cos, 0.0, 1.0)))
    emax = np.abs(np.abs(kmax) - np.abs(truth["kmax"])) / np.abs(truth["kmax"])
    emin = np.abs(np.abs(kmin) - np.abs(truth["kmin"])) / np.maximum(np.abs(truth["kmin"]), 1e-12)
    return float(np.median(ang)), float(np.median(emax)), float(np.median(emin))


METHODS = {
    "taubin": {"method": "taubin"},
    "taubin + smooth 2": {"method": "taubin", "smooth_rings": 2, "smooth_values": True},
    "lsq (face 1-ring)": {"method": "lsq"},
    "rusinkiewicz": {"method": "rusinkiewicz"},
    "rusinkiewicz + smooth 2": {"method": "rusinkiewicz", "smooth_rings": 2,
                                "smooth_values": True},
    "quadric, 1 ring": {"method": "quadric", "rings": 1},
    "**quadric, 2 rings (default)**": {"method": "quadric", "rings": 2},
    "quadric, 3 rings": {"method": "quadric", "rings": 3},
    "quadric, 4 rings": {"method": "quadric", "rings": 4},
    "quadric 2 rings + smooth 2 (dirs)": {"method": "quadric", "rings": 2, "smooth_rings": 2},
    "quadric 2 rings + smooth 1 (values too)": {
        "method": "quadric", "rings": 2, "smooth_rings": 1, "smooth_values": True},
    "**dentfair's curvature: 1 ring clean; denoised first, then 2 rings, when noisy**": {
        "method": "quadric", "pipeline": True},
}


def estimate(
    pts: np.ndarray, topo: MeshTopology, nrm: np.ndarray, vertices: np.ndarray | None = None,
    pipeline: bool = False, **kw,
) -> tuple[np.ndarray, ...]:
    """``principal_curvatures``; with ``pipeline``, the fit ``dentfair_frame`` makes for its
    guidance and seed directions: when the surface :func:`is_noisy`, on its :func:`denoise`
    copy, over the rings :func:`guidance_rings` gives (2 denoised, 1 clean)."""
    if pipeline:
        noisy = is_noisy(pts, topo, nrm, len(pts))
        if noisy:
            pts = denoise(pts, topo, len(pts))
            nrm = vertex_normals(pts, topo)
        kw = {**kw, "rings": guidance_rings(noisy)}
    return principal_curvatures(pts, topo, nrm, vertices=vertices, **kw)


def torus_table(all_cases: bool, repeat: int) -> None:
    grid, irr = grid_case(), irregular_case()
    cases = {"grid": grid, "irregular": irr, "grid+noise": (add_noise(grid[0]),) + grid[1:]}
    if all_cases:
        cases["irreg.+noise"] = (add_noise(irr[0]),) + irr[1:]
    prepared = {}
    for name, (pts, counts, idx, u, v) in cases.items():
        topo = MeshTopology(len(pts), counts, idx)
        prepared[name] = (pts, topo, vertex_normals(pts, topo), torus_truth(u, v))
        print(f"- {name}: {len(pts)} vertices, {topo.n_faces} faces, valence "
              f"{topo.degree.min()}..{topo.degree.max()}")
    print("\nTorus, medians over all vertices: dir = max-|k| direction error (deg), "
          "kmax / kmin = relative |k| error of the larger / smaller |k|; ms per 10k vertices "
          "(one full-mesh call on the grid, normals given, best of "
          f"{repeat}) and ms for 1000 scattered vertices of it (the pipeline's seed call)\n")
    print("| method | " + " | ".join(f"{c} dir | {c} kmax | {c} kmin" for c in cases)
          + " | ms/10k | ms/1k seeds |")
    print("|---|" + "--:|" * (2 + 3 * len(cases)))
    for label, kw in METHODS.items():
        cells = []
        for name, (pts, topo, nrm, truth) in prepared.items():
            k1, k2, d1, d2 = estimate(pts, topo, nrm, **kw)
            if not np.all(np.isfinite(np.concatenate([k1, k2, d1.ravel(), d2.ravel()]))):
                print(f"non-finite output: {label} on {name}", file=sys.stderr)
            a, emax, emin = evaluate(k1, k2, d1, d2, truth)
            cells += [f"{a:.2f}", f"{100 * emax:.1f}%", f"{100 * emin:.1f}%"]
        pts, topo, nrm, _ = prepared["grid"]
        best = np.inf
        for _ in range(repeat):
            t0 = time.perf_counter()
            estimate(pts, topo, nrm, **kw)
            best = min(best, time.perf_counter() - t0)
        cells.append(f"{1e3 * best * 1e4 / len(pts):.0f}")
        seeds = np.random.default_rng(0).choice(len(pts), 1000, replace=False)
        best = np.inf
        for _ in range(repeat):
            t0 = time.perf_counter()
            estimate(pts, topo, nrm, vertices=seeds, **kw)
            best = min(best, time.perf_counter() - t0)
        cells.append(f"{1e3 * best:.1f}")
        print(f"| {label} | " + " | ".join(cells) + " |")


def dent_table(n_seeds: int = 20) -> None:
    from dentfair_usd.core.curvature import fast_curvature

    meshes = ("quad", "tri", "irr")
    data = {}
    for mesh in meshes:
        for dent in DENTS:
            p, c, i, truth = dent_case(mesh, *dent)
            topo = MeshTopology(len(p), c, i)
            nrm = vertex_normals(p, topo)
            seeds = np.argsort(-fast_curvature(p, topo, nrm))[:n_seeds]
            data.setdefault(mesh, []).append((p, topo, nrm, seeds, truth))
    print(f"\nDent valleys ({len(DENTS)} elongated Gaussian dents, depth 0.5..3 h, width "
          f"1.5..3 h, off-grid angles; {n_seeds} top fast-curvature vertices each, the "
          "pipeline's seeds): median k1-direction error (deg) / worst, median relative k1 "
          "error\n")
    print("| method | " + " | ".join(f"{m} dir | {m} worst | {m} k1" for m in meshes) + " |")
    print("|---|" + "--:|" * (3 * len(meshes)))
    for label, kw in METHODS.items():
        cells = []
        for mesh in meshes:
            ang, ek = [], []
            for p, topo, nrm, seeds, (tk1, _, td1) in data[mesh]:
                k1, _, d1, _ = estimate(p, topo, nrm, vertices=seeds, **kw)
                cos = np.abs(np.einsum("ij,ij->i", d1, td1[seeds]))
                ang.append(np.degrees(np.arccos(np.clip(cos, 0.0, 1.0))))
                ek.append(np.abs(k1 - tk1[seeds]) / np.abs(tk1[seeds]))
            ang, ek = np.concatenate(ang), np.concatenate(ek)
            cells += [f"{np.median(ang):.2f}", f"{ang.max():.1f}", f"{100 * np.median(ek):.0f}%"]
        print(f"| {label} | " + " | ".join(cells) + " |")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--all", action="store_true", help="also the noisy irregular torus")
    ap.add_argument("--repeat", type=int, default=3, help="timing repetitions (best kept)")
    args = ap.parse_args(argv)
    cpu = platform.processor() or platform.machine()
    print(f"# Curvature estimators (torus R={R_MAJOR}, r={R_MINOR}; dents on sheets)\n")
    print(f"{_dt.datetime.now():%Y-%m-%d %H:%M}, {platform.node()}, {cpu}, "
          f"{os.cpu_count()} cpus, Python {platform.python_version()}, numpy {np.__version__}\n")
    torus_table(args.all, args.repeat)
    dent_table()
    return 0


if __name__ == "__main__":
    sys.exit(main())

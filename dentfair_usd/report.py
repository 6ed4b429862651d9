"""The report folder of a fix: ``report.json`` (per-frame figures) and ``report.html`` with
SVG charts of the seeds and corrections per frame, for a person to look at."""

from __future__ import annotations

import html
import json
import os
from typing import Any

import numpy as np

from . import __version__
from .frames import format_frame

__all__ = ["write_report", "report_from_result"]


def _svg_chart(xs: list[float], ys: list[float], title: str, unit: str = "") -> str:
    """A small line chart (inline SVG, no plotting dependency)."""
    w, h, m = 560, 180, 40
    if not xs:
        return f"<p>{html.escape(title)}: no frames</p>"
    x0, x1 = min(xs), max(xs)
    y1 = max(max(ys), 1e-30)
    sx = (lambda x: m + (x - x0) / (x1 - x0) * (w - 2 * m)) if x1 > x0 else (lambda x: w / 2)
    sy = lambda y: h - m + 10 - (y / y1) * (h - 2 * m)  # noqa: E731
    pts = " ".join(f"{sx(x):.1f},{sy(y):.1f}" for x, y in zip(xs, ys, strict=True))
    dots = "".join(f'<circle cx="{sx(x):.1f}" cy="{sy(y):.1f}" r="2"/>'
                   for x, y in zip(xs, ys, strict=True))
    return (
        f'<figure><svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" '
        f'style="background:#fafafa;border:1px solid #ddd">'
        f'<polyline fill="none" stroke="#2a6fb0" stroke-width="1.5" points="{pts}"/>'
        f'<g fill="#2a6fb0">{dots}</g>'
        f'<text x="{m}" y="16" font-size="12">{html.escape(title)} (max {y1:.4g}{unit})</text>'
        f'<text x="{m}" y="{h - 6}" font-size="11">frame {format_frame(x0)}</text>'
        f'<text x="{w - m}" y="{h - 6}" font-size="11" text-anchor="end">'
        f"frame {format_frame(x1)}</text></svg></figure>"
    )


def write_report(folder: str, input_path: str, override_path: str,
                 stats: dict[str, list[dict[str, Any]]],
                 settings: dict[str, dict[str, Any]] | None = None) -> str:
    """Write ``report.json`` and ``report.html`` into ``folder``; returns the HTML path.

    ``stats[mesh]`` is a list of per-frame dicts with ``frame`` (None: default time),
    ``n_seeds`` (None if unknown), ``max_correction``, ``rms_correction`` and ``moved``.
    """
    os.makedirs(folder, exist_ok=True)
    data = {"tool": "dentfair-usd", "version": __version__, "input": input_path,
            "override": override_path, "settings": settings or {}, "meshes": stats}
    with open(os.path.join(folder, "report.json"), "w") as f:
        json.dump(data, f, indent=1)
    parts = [
        "<!doctype html><meta charset='utf-8'><title>dentfair report</title>",
        "<style>body{font-family:sans-serif;margin:2em}td,th{padding:2px 8px;text-align:right}"
        "table{border-collapse:collapse}tr:nth-child(even){background:#f3f3f3}</style>",
        f"<h1>dentfair report</h1><p>Input <code>{html.escape(input_path)}</code><br>"
        f"Override <code>{html.escape(override_path)}</code></p>",
    ]
    for mesh, rows in stats.items():
        xs = [r["frame"] if r["frame"] is not None else 0.0 for r in rows]
        parts.append(f"<h2><code>{html.escape(mesh)}</code></h2>")
        if settings and mesh in settings:
            opts = ", ".join(f"{k}={v}" for k, v in settings[mesh].items())
            parts.append(f"<p>Settings: {html.escape(opts)}</p>")
        if any(r.get("n_seeds") is not None for r in rows):
            parts.append(_svg_chart(xs, [r.get("n_seeds") or 0 for r in rows], "seeds per frame"))
        parts.append(_svg_chart(xs, [r["max_correction"] for r in rows], "largest correction"))
        parts.append(_svg_chart(xs, [r["rms_correction"] for r in rows],
                                "RMS correction inside the envelope"))
        parts.append("<table><tr><th>frame</th><th>seeds</th><th>max correction</th>"
                     "<th>RMS correction</th><th>moved vertices</th></tr>")
        for r in rows:
            fr = "default" if r["frame"] is None else format_frame(r["frame"])
            seeds = "&ndash;" if r.get("n_seeds") is None else str(r["n_seeds"])
            parts.append(f"<tr><td>{fr}</td><td>{seeds}</td><td>{r['max_correction']:.5g}</td>"
                         f"<td>{r['rms_correction']:.5g}</td><td>{r['moved']}</td></tr>")
        parts.append("</table>")
    out = os.path.join(folder, "report.html")
    with open(out, "w") as f:
        f.write("\n".join(parts))
    return out


def report_from_result(input_path: str, override_path: str, folder: str) -> str:
    """``dentfair report``: compare an existing override with its input, frame by frame."""
    from pxr import Sdf, Tf, UsdGeom

    from .usd.errors import DentFairInputError
    from .usd.reading import open_stage, read_envelope, read_points

    stage = open_stage(input_path)
    try:
        layer = Sdf.Layer.FindOrOpen(override_path)
    except Tf.ErrorException:
        layer = None
    if layer is None:
        if not os.path.exists(override_path):
            raise DentFairInputError("override layer does not exist", file=override_path)
        raise DentFairInputError("not a readable USD layer", file=override_path)
    record = dict(layer.customLayerData.get("dentfair", {}))
    meshes_rec = dict(record.get("meshes", {}))
    stats: dict[str, list[dict[str, Any]]] = {}
    settings: dict[str, dict[str, Any]] = {}
    attrs: list[Sdf.Path] = []
    layer.Traverse(Sdf.Path.absoluteRootPath,
                   lambda p: attrs.append(p) if p.IsPropertyPath()
                   and p.name == UsdGeom.Tokens.points else None)
    if not attrs:
        raise DentFairInputError("holds no points overrides", file=override_path)
    for apath in sorted(attrs):
        mesh = str(apath.GetPrimPath())
        prim = stage.GetPrimAtPath(mesh)
        if not prim:
            raise DentFairInputError("override names a prim the input lacks", file=override_path,
                                     prim=mesh)
        rec = dict(meshes_rec.get(mesh, {}))
        seeds = dict(zip(rec.get("frames", []), rec.get("nSeeds", []), strict=False))
        settings[mesh] = dict(rec.get("settings", {}))
        spec = layer.GetAttributeAtPath(apath)
        times: list[float | None] = list(layer.ListTimeSamplesForPath(apath))
        if not times and spec.HasDefaultValue():
            times = [None]
        rows = []
        for t in times:
            fixed = np.asarray(layer.QueryTimeSample(apath, t) if t is not None else spec.default)
            orig = read_points(prim, t, len(fixed), input_path)
            env = read_envelope(prim, t, len(fixed), input_path)
            delta = np.linalg.norm(fixed.astype(np.float64) - orig, axis=1)
            inside = env > 0
            rows.append({
                "frame": t,
                "n_seeds": seeds.get(t, rec["nSeeds"][0] if t is None and rec.get("nSeeds")
                                     else None),
                "max_correction": float(delta.max()) if delta.size else 0.0,
                "rms_correction": float(np.sqrt(np.mean(delta[inside] ** 2))) if inside.any()
                else 0.0,
                "moved": int(np.count_nonzero(delta)),
            })
        stats[mesh] = rows
    return write_report(folder, input_path, override_path, stats, settings)

#!/usr/bin/env python
"""Hold-out shots: the quality benchmark's shapes on other meshes and shot lengths.

The named cases of ``bench_quality.py`` were tuned against, on 16 and 20 frames. Issue 4 asks
for its targets on shots not seen, migrating over 10 to 30 frames. Each shot here is one of
the case builders of ``dentfair_usd.core.cases`` with another resolution (the neck 48 x 45
instead of 64 x 61, the sheets 51 instead of 61 on a side, the sphere 40 x 80 instead of
48 x 96, the irregular sheet 2500 points instead of 3600) and ``--frames`` frames (default 10
and 30); the noisy ones draw their noise (0.2 % of the size, every frame) from another seed.
Every method of ``bench_quality.py`` runs on each, with defaults, and each row checks the
issue's targets for dentfair:

- ``res``: normal residual ratio at most 0.10;
- ``lowest``: below every other method's;
- ``outside``: outside change 0;
- ``angle``: angle deviation at most the input's;
- ``jitter``: temporal jitter ratio at most 1.0.

The noisy shots' residual floor (the truth through the envelope, ``ideal``) is above 0.10 by
construction (see the README's quality section), so ``res`` cannot hold there.

Usage::

    python scripts/bench_holdout.py [--frames 10 30] [--families neck sphere] [--clean]
    python scripts/bench_holdout.py --markdown   # the README's table
"""

from __future__ import annotations

import argparse
import sys
import time
import zlib
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
for _p in (HERE.parent, HERE):  # the package from a checkout, and bench_quality beside this
    if str(_p) not in sys.path:
        sys.path.insert(0, str(_p))

import bench_quality as bq  # noqa: E402

from dentfair_usd.core import cases  # noqa: E402

FAMILIES = ("neck", "ridge", "wavy", "sphere", "irregular")
FRAMES = (10, 30)
CHECKS = ("res", "lowest", "outside", "angle", "jitter")


def build(family: str, triangles: bool, noisy: bool, n_frames: int) -> cases.DentCase:
    """One hold-out shot (the irregular sheet is triangles only)."""
    if family == "neck":
        case = cases.bending_neck(triangles, n_frames=n_frames, n_around=48, n_along=45)
    elif family in ("ridge", "wavy"):
        case = cases.ridge_sheet(triangles, n_frames=n_frames, n=51, wavy=family == "wavy")
    elif family == "sphere":
        case = cases.sphere_groove(triangles, n_frames=n_frames, n_lat=40, n_lon=80)
    elif family == "irregular":
        case = cases.irregular_groove(n_frames=n_frames, n_points=2500)
    else:
        raise ValueError(f"unknown family {family!r}")
    name = f"{case.name}_{n_frames}f"
    if not noisy:
        return replace(case, name=name)
    t0 = case.truth[0]
    sigma = cases.NOISE_FRACTION * float(np.linalg.norm(t0.max(axis=0) - t0.min(axis=0)))
    rng = np.random.default_rng(zlib.crc32(f"holdout {name}".encode()))
    noise = rng.normal(0.0, sigma, size=case.dented.shape)
    return replace(case, name=name + "_noisy", dented=case.dented + noise, noisy=True,
                   description=case.description + " (noise 0.2 %)")


def shots(families: tuple[str, ...], frames: tuple[int, ...], clean_only: bool,
          ) -> Iterator[cases.DentCase]:
    for n_frames in frames:
        for family in families:
            for triangles in ((True,) if family == "irregular" else (False, True)):
                for noisy in (False,) if clean_only else (False, True):
                    yield build(family, triangles, noisy, n_frames)


def score(case: cases.DentCase, methods: tuple[str, ...] = bq.ALL_METHODS) -> dict:
    """dentfair's metrics on ``case``, the best other method and which targets hold."""
    rows = {r["method"]: r for r in bq.bench_case(case, list(methods))["rows"]}
    ours, given = rows["dentfair"], rows["input (D)"]
    others = {m: rows[m]["normal_residual_ratio"] for m in methods if m != "dentfair"}
    best = min(others, key=others.get) if others else None
    res = ours["normal_residual_ratio"]
    met = {
        "res": res <= 0.10,
        "lowest": best is None or res < others[best],
        "outside": ours["outside_change"] == 0,
        "angle": ours["angle_deviation_deg"] <= given["angle_deviation_deg"],
        "jitter": ours["temporal_jitter_ratio"] <= 1.0,
    }
    return {
        "case": case.name, "frames": case.n_frames, "res": res,
        "ideal": rows[bq.IDEAL]["normal_residual_ratio"], "best": best,
        "best_res": others.get(best), "outside": ours["outside_change"],
        "angle_in": given["angle_deviation_deg"], "angle": ours["angle_deviation_deg"],
        "jitter": ours["temporal_jitter_ratio"], "met": met,
    }


def render(rows: list[dict], markdown: bool) -> str:
    """The rows as a table (a cell of dentfair's in bold where its target is missed), and a
    count of the targets met."""
    head = ["shot", "frames", "normal res.", "ideal x envelope", "best other method",
            "outside", "angle dev. input -> dentfair", "jitter", "targets missed"]

    def mark(text: str, ok: bool) -> str:
        return text if ok or not markdown else f"**{text}**"

    body = []
    for r in rows:
        m = r["met"]
        best = "-" if r["best"] is None else f"{r['best']} ({r['best_res']:.3f})"
        body.append([
            r["case"], str(r["frames"]), mark(f"{r['res']:.3f}", m["res"] and m["lowest"]),
            f"{r['ideal']:.3f}", best, mark(f"{r['outside']:.3g}", m["outside"]),
            mark(f"{r['angle_in']:.2f} -> {r['angle']:.2f}", m["angle"]),
            mark(f"{r['jitter']:.2f}", m["jitter"]),
            ", ".join(c for c in CHECKS if not m[c]) or "none",
        ])
    if markdown:
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        lines += ["| " + " | ".join(b) + " |" for b in body]
    else:
        widths = [max(len(x) for x in col) for col in zip(head, *body, strict=True)]
        lines = ["  ".join(x.ljust(w) for x, w in zip(row, widths, strict=True))
                 for row in (head, *body)]
    counts = ", ".join(f"{c} {sum(r['met'][c] for r in rows)}" for c in CHECKS)
    lines += ["", f"targets met of {len(rows)} shots: {counts}"]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, nargs="+", default=list(FRAMES),
                    help="shot lengths (default 10 30)")
    ap.add_argument("--families", nargs="+", choices=FAMILIES, default=list(FAMILIES))
    ap.add_argument("--clean", action="store_true", help="only the shots without noise")
    ap.add_argument("--markdown", action="store_true", help="print a Markdown table")
    args = ap.parse_args(argv)
    if any(f < 3 for f in args.frames):
        ap.error("--frames: a shot needs 3 frames or more (the jitter's second difference)")
    t0 = time.perf_counter()
    rows = []
    for case in shots(tuple(args.families), tuple(args.frames), args.clean):
        rows.append(score(case))
        print(f"  {case.name}: done", file=sys.stderr, flush=True)
    print(render(rows, args.markdown))
    print(f"\n{len(rows)} shots in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())

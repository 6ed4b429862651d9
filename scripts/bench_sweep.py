#!/usr/bin/env python
"""Parameter sweep: single-frame dents and wrinkles over a grid of shapes, sizes and meshes.

The named cases of ``bench_quality.py`` are few and were tuned against; this sweep is the
guard against fitting them. Every case is generated here from parameters, one frame each:

- ``neck``: an open cylinder R = 1, 64 around x 61 along (length 2), optionally bent into an
  arc of curvature ``kappa`` (0 or 0.4), with a circumferential Gaussian dent of ``depth``
  (0.04, 0.12) and ``sigma`` (0.06, 0.12, 0.2 = 2, 4, 6 edges) at height 1.0 or 0.85; the
  envelope is 1 for ``|z - 1| < 0.45`` and falls by smoothstep to 0 at 0.75; mode ``dent``;
- ``sheet``: a flat 2 x 2 sheet (61 x 61) with a straight raised wrinkle of ``depth`` (0.03,
  0.08) and ``sigma`` (0.06, 0.12) at angle 0 or 0.5 rad, running through a square envelope
  (1 inside ``max(|x|, |y|) < 0.55``, smoothstep to 0 at 0.85); mode ``wrinkle``. The wrinkle
  crosses the envelope's falloff, where an envelope-scaled fix keeps ``1 - e`` of it;
- ``wave``: the same sheet bent into a wave ``z = A sin(2 pi x / lambda + 0.4)`` of wavelength
  ``lambda`` (1.5, 3) and peak curvature ``A (2 pi / lambda)^2`` (0.5, 1.5), with a raised
  wrinkle of height 0.05 and ``sigma`` (0.06, 0.12) along the wave's normal, at angle 0.3 or
  1.0 rad to the crests, 1.2 long with ends tapered over 0.25; the envelope is 1 within 1.5
  edges of the wrinkle and falls by smoothstep to 0 over 5 edges (as in ``bench_quality.py``),
  so the curvature under the wrinkle varies and changes sign, and the floor is 0; ``wrinkle``;

each as quads and as triangles, and with ``--noisy`` also with isotropic Gaussian noise of
sigma 0.007 (0.2 % of the neck's size) on every painted vertex of D.

Each row gives the normal residual ratio (``DESIGN.md``) of ``dentfair``, ``laplacian`` and
``taubin`` (package defaults), and of ``ideal x envelope`` (the truth blended in by the envelope,
the floor for any envelope-scaled fix). ``lowest`` marks rows where dentfair beats both
baselines; ``<= 0.10`` rows that also meet issue 4's target.

Usage::

    python scripts/bench_sweep.py                 # 96 clean cases, about 1 minute
    python scripts/bench_sweep.py --noisy         # and their 96 noisy twins
    python scripts/bench_sweep.py --only neck --markdown

Exit status 1 if a method moved an envelope-0 vertex.
"""

from __future__ import annotations

import argparse
import itertools
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # run from a checkout without installing
    sys.path.insert(0, str(REPO))

from dentfair_usd.core import synthetic  # noqa: E402
from dentfair_usd.core.cases import (  # noqa: E402
    bump_profile,
    dented_tube,
    envelope_from_support,
    smoothstep,
)
from dentfair_usd.core.metrics import normal_residual_ratio  # noqa: E402
from dentfair_usd.core.pipeline import remove_dents  # noqa: E402
from dentfair_usd.core.topology import MeshTopology  # noqa: E402

METHODS = ("dentfair", "laplacian", "taubin")
NOISE = 0.007


def neck(triangles: bool, kappa: float, depth: float, sigma: float, z0: float) -> dict:
    """Truth, dented input and envelope of one neck case (see the module docstring)."""
    truth, dented, counts, indices, envelope, topo = dented_tube(triangles, kappa, depth, sigma,
                                                                 z0)
    return dict(truth=truth, dented=dented, counts=counts, indices=indices, envelope=envelope,
                topo=topo, mode="dent")


def sheet(triangles: bool, depth: float, sigma: float, angle: float) -> dict:
    """Truth, dented input and envelope of one sheet case (see the module docstring)."""
    p, counts, indices = synthetic.sheet(61, 61, 2.0, triangles=triangles)
    topo = MeshTopology(len(p), counts, indices)
    u = np.cos(angle) * p[:, 0] + np.sin(angle) * p[:, 1]
    envelope = smoothstep((0.85 - np.abs(p[:, :2]).max(axis=1)) / 0.3)
    dented = p.copy()
    dented[:, 2] += depth * np.exp(-0.5 * (u / sigma) ** 2)
    return dict(truth=p, dented=dented, counts=counts, indices=indices, envelope=envelope,
                topo=topo, mode="wrinkle")


def wave(triangles: bool, wavelength: float, curvature: float, sigma: float,
         angle: float) -> dict:
    """Truth, dented input and envelope of one wave case (see the module docstring)."""
    p, counts, indices = synthetic.sheet(61, 61, 2.0, triangles=triangles)
    topo = MeshTopology(len(p), counts, indices)
    k = 2.0 * np.pi / wavelength
    amp = curvature / k**2
    x, y = p[:, 0], p[:, 1]
    truth = p.copy()
    truth[:, 2] = amp * np.sin(k * x + 0.4)
    grad = np.stack([-amp * k * np.cos(k * x + 0.4), np.zeros_like(x), np.ones_like(x)], axis=1)
    normal = grad / np.linalg.norm(grad, axis=1, keepdims=True)
    # The crests run along y: the wrinkle runs at ``angle`` to them.
    along = np.sin(angle) * x + np.cos(angle) * y
    across = np.cos(angle) * x - np.sin(angle) * y
    height = (0.05 * bump_profile(across, sigma)
              * (1.0 - smoothstep((np.abs(along) - 0.35) / 0.25)))
    dented = truth + height[:, None] * normal
    edge = 2.0 / 60.0
    envelope = envelope_from_support(truth, height > 0, 1.5 * edge, 5.0 * edge)
    return dict(truth=truth, dented=dented, counts=counts, indices=indices, envelope=envelope,
                topo=topo, mode="wrinkle")


def sweep(only: str | None = None, noisy: bool = False) -> Iterator[tuple[str, dict]]:
    """Every case of the sweep as ``(name, case)``; ``noisy`` adds each case's noisy twin."""
    cases: list[tuple[str, dict]] = []
    if only in (None, "neck"):
        for kappa, depth, sigma, z0, tri in itertools.product(
            (0.0, 0.4), (0.04, 0.12), (0.06, 0.12, 0.2), (1.0, 0.85), (False, True)
        ):
            mesh = "tri" if tri else "quad"
            name = f"neck k{kappa:.1f} d{depth:.2f} s{sigma:.2f} z{z0:.2f} {mesh}"
            cases.append((name, neck(tri, kappa, depth, sigma, z0)))
    if only in (None, "sheet"):
        for depth, sigma, angle, tri in itertools.product(
            (0.03, 0.08), (0.06, 0.12), (0.0, 0.5), (False, True)
        ):
            name = f"sheet d{depth:.2f} s{sigma:.2f} a{angle:.1f} {'tri' if tri else 'quad'}"
            cases.append((name, sheet(tri, depth, sigma, angle)))
    if only in (None, "wave"):
        for wavelength, curvature, sigma, angle, tri in itertools.product(
            (1.5, 3.0), (0.5, 1.5), (0.06, 0.12), (0.3, 1.0), (False, True)
        ):
            name = (f"wave l{wavelength:.1f} c{curvature:.1f} s{sigma:.2f} a{angle:.1f} "
                    f"{'tri' if tri else 'quad'}")
            cases.append((name, wave(tri, wavelength, curvature, sigma, angle)))
    for name, case in cases:
        yield name, case
        if noisy:
            rng = np.random.default_rng(len(name) * 7919 + sum(map(ord, name)))
            twin = dict(case)
            painted = (case["envelope"] > 0)[:, None]
            twin["dented"] = case["dented"] + rng.normal(0.0, NOISE, case["dented"].shape) * painted
            yield name + " noisy", twin


def score(case: dict) -> dict[str, float]:
    """Normal residual ratio of every method and of the envelope-scaled truth; outside change."""
    t, d, e, topo = case["truth"], case["dented"], case["envelope"], case["topo"]
    out = {}
    moved = 0.0
    for method in METHODS:
        p = remove_dents(d, case["counts"], case["indices"], e, mode=case["mode"], method=method)
        out[method] = normal_residual_ratio(p[None], t[None], d[None], e, topo)
        moved = max(moved, float(np.abs(p - d)[e <= 0].max(initial=0.0)))
    out["ideal"] = normal_residual_ratio((d + e[:, None] * (t - d))[None], t[None], d[None], e,
                                         topo)
    out["outside"] = moved
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", choices=("neck", "sheet", "wave"), help="one family only")
    ap.add_argument("--noisy", action="store_true", help="also every case's noisy twin")
    ap.add_argument("--markdown", action="store_true", help="print a markdown table")
    args = ap.parse_args(argv)

    rows = []
    for name, case in sweep(args.only, args.noisy):
        r = score(case)
        lowest = r["dentfair"] < min(r["laplacian"], r["taubin"])
        rows.append((name, r, lowest, lowest and r["dentfair"] <= 0.10))
        if not args.markdown:
            print(f"{name:38s} dentfair {r['dentfair']:.3f}  laplacian {r['laplacian']:.3f}  "
                  f"taubin {r['taubin']:.3f}  ideal {r['ideal']:.3f}"
                  f"{'' if lowest else '  (not lowest)'}", flush=True)
    if args.markdown:
        print("| case | dentfair | laplacian | taubin | ideal x envelope |")
        print("|---|---:|---:|---:|---:|")
        for name, r, lowest, _ in rows:
            res = f"**{r['dentfair']:.3f}**" if lowest else f"{r['dentfair']:.3f}"
            print(f"| {name} | {res} | {r['laplacian']:.3f} | {r['taubin']:.3f} "
                  f"| {r['ideal']:.3f} |")
    for family in ("neck", "sheet", "wave"):
        for noisy in (False, True):
            sel = [x for x in rows if x[0].startswith(family) and x[0].endswith("noisy") == noisy]
            if sel:
                res = [x[1]["dentfair"] for x in sel]
                print(f"{family}{' noisy' if noisy else ''}: {len(sel)} cases, dentfair "
                      f"{min(res):.3f}-{max(res):.3f}, lowest on {sum(x[2] for x in sel)}, "
                      f"lowest and <= 0.10 on {sum(x[3] for x in sel)}")
    bad = [name for name, r, _, _ in rows if r["outside"] != 0.0]
    if bad:
        print(f"FAILED: an envelope-0 vertex moved in {bad}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

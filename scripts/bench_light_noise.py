#!/usr/bin/env python
"""Light noise: each quality case's frame 5 with Gaussian noise of 0 to 0.2 % of its size.

The quality benchmark's noisy cases carry 0.2 % of the size, well above the noise test's first
threshold; lighter noise (simulation jitter, a fine scan) sits below it. Each row is one case,
each column a noise sigma (as a fraction of the case's bounding size, on the painted vertices
only), and each cell dentfair's normal residual ratio (``DESIGN.md``) with defaults; ``D``
marks a frame worked on a denoised copy, ``~`` one blended from both fixes
(``noise.noise_weight`` between 0 and 1), ``a`` a clean one whose correction a shot's
temporal window would average (light noise below the ramps; a single frame is not
averaged). ``--compare`` adds the same with the light-noise
rule off (``noise.LIGHT_NOISE`` at infinity: only ``noise_level > NOISE_THRESHOLD``
denoises, as before 2026-12-19). The noise is drawn with one seed, so the run is
deterministic.

``--sequence CASE ...`` scores whole shots instead (noise drawn anew on every frame, the
temporal window on): normal residual ratio and temporal jitter ratio, and on how many frames
the region was denoised, at the noise levels where the decision changes.

``--far CASE ...`` scores whole shots moved far from the origin and stored as float32, as a
cache is (no noise added): there float32's steps are a light noise of their own, about 1 %
of the cases' edge at an offset of 1e4 and 8 % at 1e5. The fix is measured in float64 against
the truth at the origin, after float32 rounding of its output too, as a layer stores it;
in brackets, the truth itself stored in float32 there (the floor of any fix).

Usage::

    python scripts/bench_light_noise.py [--compare] [--markdown]
    python scripts/bench_light_noise.py --sequence neck_quad sphere_tri wavy_tri
    python scripts/bench_light_noise.py --far neck_quad wavy_tri
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # run from a checkout without installing
    sys.path.insert(0, str(REPO))

from dentfair_usd.core import cases, fairing, noise  # noqa: E402
from dentfair_usd.core.metrics import normal_residual_ratio, temporal_jitter_ratio  # noqa: E402
from dentfair_usd.core.options import DentFairOptions  # noqa: E402
from dentfair_usd.core.pipeline import DentFairer, remove_dents  # noqa: E402

CASES = ("neck_quad", "neck_tri", "ridge_quad", "ridge_tri", "wavy_quad", "wavy_tri",
         "sphere_quad", "sphere_tri", "irregular")
LEVELS = (0.0, 0.0001, 0.00025, 0.0005, 0.001, 0.002)
FRAME = 5


def score(name: str, level: float) -> tuple[float, float]:
    """dentfair's normal residual ratio on frame ``FRAME`` of case ``name`` with noise of
    ``level`` times its size, and the frame's denoising weight (0 clean, 1 denoised)."""
    case = cases.make_case(name)
    dented, truth = case.dented[FRAME], case.truth[FRAME]
    size = float(np.ptp(truth, axis=0).max())
    painted = (case.envelope > 0)[:, None]
    noisy = dented + np.random.default_rng(3).normal(0.0, level * size, dented.shape) * painted
    with _weights() as seen:
        out = remove_dents(noisy, case.face_vertex_counts, case.face_vertex_indices,
                           case.envelope, mode=case.mode)
    ratio = normal_residual_ratio(out[None], truth[None], noisy[None], case.envelope,
                                  case.topology)
    return ratio, max(seen, default=0.0)  # one frame: its weight


@contextlib.contextmanager
def _weights() -> Iterator[list[float]]:
    """The denoising weight of every frame fixed in the block, in order; a clean frame whose
    fix the temporal window averages (light noise below the ramps) counts as -1."""
    seen: list[float] = []
    real = fairing._noise_state

    def recording(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        w, light = real(*args, **kwargs)
        seen.append(-1.0 if w == 0.0 and light else w)
        return w, light

    fairing._noise_state = recording
    try:
        yield seen
    finally:
        fairing._noise_state = real


SEQUENCE_LEVELS = (0.0001, 0.00015, 0.0002, 0.00025, 0.0005)


def sequence(name: str, level: float) -> tuple[float, float, int, int, int, int]:
    """Case ``name``'s whole shot with noise of ``level`` times its size drawn on every frame:
    (normal residual ratio, temporal jitter ratio, frames denoised, frames blended, clean
    frames averaged by the window, frames)."""
    case = cases.make_case(name)
    size = float(np.ptp(case.truth[0], axis=0).max())
    painted = (case.envelope > 0)[None, :, None]
    noisy = case.dented + np.random.default_rng(7).normal(0.0, level * size,
                                                           case.dented.shape) * painted
    with _weights() as seen:
        fairer = DentFairer(case.face_vertex_counts, case.face_vertex_indices, case.n_vertices,
                            DentFairOptions(mode=case.mode))
        out = np.asarray(fairer.fix_sequence(list(noisy), case.envelope))
    # fix_sequence asks each frame once (the window's own test and the fix agree).
    frames = seen[:case.n_frames]
    return (normal_residual_ratio(out, case.truth, noisy, case.envelope, case.topology),
            temporal_jitter_ratio(out, case.truth, noisy, case.envelope),
            sum(w == 1.0 for w in frames), sum(0.0 < w < 1.0 for w in frames),
            sum(w < 0.0 for w in frames), len(frames))


FAR_OFFSETS = (1e4, 3e4, 1e5)


def far(name: str, offset: float) -> tuple[float, float, float, float]:
    """Case ``name``'s whole shot moved by ``offset`` (along (1, 0.3, -0.2)) and stored as
    float32, fixed with defaults: (normal residual ratio, temporal jitter ratio) against the
    input as stored, and the same for the truth stored in float32 (the floor float32 leaves
    there)."""
    case = cases.make_case(name)
    shift = offset * np.array([1.0, 0.3, -0.2])

    def stored(points: np.ndarray) -> np.ndarray:  # as a float32 layer holds them, moved back
        return np.asarray(points + shift, dtype=np.float32).astype(np.float64) - shift

    dented = stored(case.dented)
    fairer = DentFairer(case.face_vertex_counts, case.face_vertex_indices, case.n_vertices,
                        DentFairOptions(mode=case.mode))
    fixed = stored(np.asarray(fairer.fix_sequence((case.dented + shift).astype(np.float32),
                                                  case.envelope)) - shift)
    return tuple(f(p, case.truth, dented, case.envelope, *extra)
                 for p in (fixed, stored(case.truth))
                 for f, extra in ((normal_residual_ratio, (case.topology,)),
                                  (temporal_jitter_ratio, ())))


def table(rule_on: bool) -> dict[str, list[tuple[float, float]]]:
    saved = noise.LIGHT_NOISE
    noise.LIGHT_NOISE = saved if rule_on else 1e300
    try:
        return {name: [score(name, lv) for lv in LEVELS] for name in CASES}
    finally:
        noise.LIGHT_NOISE = saved


def _mark(weight: float) -> str:
    return " D" if weight == 1.0 else " ~" if weight > 0.0 else " a" if weight < 0.0 else ""


def render(rows: dict[str, list[tuple[float, float]]], title: str, markdown: bool) -> str:
    head = ["case"] + [f"{100 * lv:g} %" for lv in LEVELS]
    lines = [f"{title}"]
    body = [[name] + [f"{r:.3f}{_mark(w)}" for r, w in cells] for name, cells in rows.items()]
    means = [float(np.mean([cells[i][0] for cells in rows.values()])) for i in range(len(LEVELS))]
    worst = [float(np.max([cells[i][0] for cells in rows.values()])) for i in range(len(LEVELS))]
    body += [["mean"] + [f"{m:.3f}" for m in means], ["worst"] + [f"{w:.3f}" for w in worst]]
    if markdown:
        lines += ["| " + " | ".join(head) + " |", "|---" + "|---:" * len(LEVELS) + "|"]
        lines += ["| " + " | ".join(r) + " |" for r in body]
    else:
        lines += ["  ".join(f"{c:>12s}" for c in head)]
        lines += ["  ".join(f"{c:>12s}" for c in r) for r in body]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--compare", action="store_true",
                    help="also run with the light-noise rule off")
    ap.add_argument("--markdown", action="store_true", help="print Markdown tables")
    ap.add_argument("--sequence", nargs="+", metavar="CASE", choices=CASES,
                    help="score these cases' whole shots instead")
    ap.add_argument("--far", nargs="+", metavar="CASE", choices=CASES,
                    help="score these cases' whole shots far from the origin, in float32")
    args = ap.parse_args(argv)
    if args.far:
        print("| case | " + " | ".join(f"offset {o:.0e}" for o in FAR_OFFSETS) + " |")
        print("|---|" + "---:|" * len(FAR_OFFSETS))
        for name in args.far:
            cells = [far(name, o) for o in FAR_OFFSETS]
            print(f"| {name} | " + " | ".join(f"{r:.3f} / {j:.2f} ({ri:.3f} / {ji:.2f})"
                                             for r, j, ri, ji in cells) + " |")
        return 0
    if args.sequence:
        print("| case | noise | normal res. | jitter | frames denoised | blended | averaged |")
        print("|---|---:|---:|---:|---:|---:|---:|")
        for name in args.sequence:
            for lv in SEQUENCE_LEVELS:
                r, j, den, mix, avg, n = sequence(name, lv)
                print(f"| {name} | {100 * lv:g} % | {r:.3f} | {j:.2f} | {den} of {n} | {mix} "
                      f"| {avg} |")
        return 0
    print(render(table(True), "dentfair (defaults), normal residual ratio; D: denoised, "
                 "~: blended, a: averaged in a shot", args.markdown))
    if args.compare:
        print()
        print(render(table(False), "the same with the light-noise rule off", args.markdown))
    return 0


if __name__ == "__main__":
    sys.exit(main())

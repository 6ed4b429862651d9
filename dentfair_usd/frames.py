"""The render farm's frame grammar: ``1001-1100``, ``1001-1100x2``, ``1001,1005,1010-1020``.

A comma-separated list of items; each item is a frame ``F``, a range ``A-B`` (both ends
included) or a stepped range ``A-BxS``. Frames may be negative (``-10--1``) or fractional
(``1001.5``, USD sub-frame time codes). A small parser of our own: the VFX libraries for this
(e.g. ``fileseq``) target integer file-sequence frames and would add a dependency for 30 lines.
"""

from __future__ import annotations

import bisect
import math
import re
from collections.abc import Iterable

__all__ = ["parse_frames", "format_frames", "format_frame", "samples_for_frames"]

_NUM = r"-?\d+(?:\.\d+)?"
_ITEM = re.compile(rf"^(?P<a>{_NUM})(?:-(?P<b>{_NUM})(?:x(?P<s>\d+(?:\.\d+)?))?)?$")
# Guard against "1-1000000000" typos building a huge list.
MAX_FRAMES = 1_000_000


def parse_frames(text: str) -> list[float]:
    """Parse a frame list into sorted, unique time codes.

    Parameters
    ----------
    text : str
        E.g. ``"1001-1100x2"`` or ``"1001,1005,1010-1020"``. Spaces are ignored.

    Returns
    -------
    list of float
        Ascending, without duplicates.

    Raises
    ------
    ValueError
        With the offending item quoted.
    """
    if not text or not text.strip():
        raise ValueError("empty frame list")
    out: set[float] = set()
    for raw in text.replace(" ", "").split(","):
        m = _ITEM.match(raw)
        if not m:
            raise ValueError(
                f"cannot parse frame item {raw!r} in {text!r} "
                "(expected F, A-B or A-BxSTEP, comma-separated)"
            )
        a = float(m["a"])
        if m["b"] is None:
            out.add(a)
            continue
        b = float(m["b"])
        step = float(m["s"]) if m["s"] is not None else 1.0
        if b < a:
            raise ValueError(f"frame range {raw!r} runs backwards")
        if step <= 0:
            raise ValueError(f"frame step in {raw!r} must be > 0")
        n = int((b - a) / step + 1e-9) + 1
        if len(out) + n > MAX_FRAMES:
            raise ValueError(f"frame list {text!r} names more than {MAX_FRAMES} frames")
        out.update(a + i * step for i in range(n))
    return sorted(out)


def samples_for_frames(samples: Iterable[float], frames: Iterable[float]) -> list[float]:
    """The authored time samples that requested frames select, ascending.

    A whole frame ``F`` takes every sample in ``[F - 0.5, F + 0.5)``: its own and the
    sub-frame samples of a motion-blurred cache around it (``1000.75, 1001, 1001.25`` for
    ``1001``), so farm chunks ``1001-1010``, ``1011-1020`` between them take every sample once.
    A fractional time code (``1001.25``) takes only the sample at it.

    Parameters
    ----------
    samples : iterable of float
        The attribute's authored time samples.
    frames : iterable of float
        From :func:`parse_frames`.

    Returns
    -------
    list of float
        The selected samples; empty if none is selected.
    """
    requested = [float(f) for f in frames]
    whole = {f for f in requested if f.is_integer()}
    codes = sorted(f for f in requested if not f.is_integer())

    def near_code(t: float) -> bool:
        # A stepped range's codes carry rounding (1001 + 3 * 0.1): match to 1e-6 of a frame.
        i = bisect.bisect_left(codes, t)
        return any(abs(codes[j] - t) <= 1e-6 for j in (i - 1, i) if 0 <= j < len(codes))

    # The frame a sample belongs to: floor(t + 0.5) puts F + 0.5 in frame F + 1.
    return [t for t in sorted({float(t) for t in samples})
            if math.floor(t + 0.5) in whole or near_code(t)]


def format_frame(t: float) -> str:
    """``1001.0 -> "1001"``, ``1001.125 -> "1001.125"``: to a millionth of a frame, which
    ``samples_for_frames`` matches."""
    return str(int(t)) if float(t).is_integer() else f"{t:.6f}".rstrip("0").rstrip(".")


def format_frames(times: Iterable[float]) -> str:
    """Compress time codes into the grammar: runs of constant step become ``A-BxS``.

    ``parse_frames(format_frames(ts)) == sorted(set(ts))`` for integer frames and for steps
    that are exact in binary (a motion-blurred cache's quarter frames: ``1001-1004.75x0.25``).
    """
    ts = sorted(set(float(t) for t in times))
    items: list[str] = []
    i = 0
    while i < len(ts):
        j = i
        if i + 1 < len(ts) and _exact_step(ts[i + 1] - ts[i]):
            step = ts[i + 1] - ts[i]
            while j + 1 < len(ts) and ts[j + 1] - ts[j] == step:
                j += 1
        if j - i >= 2 or (j - i == 1 and step == 1):
            suffix = "" if step == 1 else f"x{format_frame(step)}"
            items.append(f"{format_frame(ts[i])}-{format_frame(ts[j])}{suffix}")
            i = j + 1
        else:
            items.append(format_frame(ts[i]))
            i += 1
    return ",".join(items)


def _exact_step(step: float) -> bool:
    """A step that ``format_frame`` prints and ``parse_frames`` reads back exactly: whole, or
    a multiple of 1/64 (halves, quarters, eighths of a frame)."""
    return (step * 64).is_integer()

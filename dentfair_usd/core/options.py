"""The algorithm's settings: one dataclass, mirrored by the ``DentFairAPI`` schema attributes.

Every field except ``method`` is an attribute ``dentfair:<camelCaseName>`` of the schema
(``schemas/schema.usda``); a test keeps the two in step. Command-line flags override the
schema's values, which override these defaults.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Any

__all__ = ["MODES", "METHODS", "FILLS", "DENOISE", "DentFairOptions", "usd_attribute_name"]

MODES = ("dent", "wrinkle", "both")
METHODS = ("dentfair", "laplacian", "taubin")
FILLS = ("auto", "biharmonic", "carried", "curvature", "chord")
DENOISE = ("auto", "off")


@dataclass(frozen=True)
class DentFairOptions:
    """Settings for one mesh.

    Attributes
    ----------
    mode : {"dent", "wrinkle", "both"}
        Valleys (concave creases, pressed-in dents), ridges (wrinkles standing out), or both.
    method : {"dentfair", "laplacian", "taubin"}
        The seed's method, or a classic baseline with the same envelope semantics.
    strength : float in [0, 1]
        The fraction of the correction applied (for the baselines, it multiplies the
        envelope, their step size).
    seed_threshold : float > 0
        How far above the region's typical curvature, in robust standard deviations, a vertex
        must be to seed the valley.
    curvature_smoothing : int >= 0
        Rings of averaging of the fast curvature before seeds are picked; guards against noise.
    direction_iterations : int >= 0
        Sweeps of the sign-invariant relaxation of the direction field (seeds locked).
    seed_anchor : float > 0
        How strongly seeds hold their own direction during the relaxation, relative to their
        neighbours (``inf`` locks them, as the paper does; finite values let noisy seeds agree).
    curvature_guidance : float >= 0
        Pull of the surface's own principal frame on the relaxed direction field, where the
        principal curvatures differ (0: the paper's pure propagation and relaxation). On a
        denoised region a quarter of it applies (residual noise makes that frame wander).
    anisotropy : float in (0, 1]
        Coupling along the valley relative to across it (1 is isotropic smoothing).
    zone_width : float >= 0
        Radius of the fairing zone in the dent's half-widths (read from the curvature
        profile): the dent's curvature anomaly grown to this radius; 0 fairs every painted
        vertex the front reaches.
    fill : {"auto", "biharmonic", "carried", "curvature", "chord"}
        How the converged fairing fills the dent. ``"biharmonic"``: eq. 3's anisotropic
        operator applied twice (matches the slope on both sides). ``"carried"``: the same,
        carrying the operator's curvature of the surroundings across the dent (keeps the arc
        of a surface curved across it, where ``"biharmonic"`` sags). ``"curvature"``: carries the
        surrounding curvature across the dent (exact on spheres; isotropic operator
        recommended, it can diverge with a strongly anisotropic one). ``"chord"``: eq. 3 run to
        convergence, a straight chord across the dent (the paper's fixed point). ``"auto"``
        (default): computes the anisotropic biharmonic fill, and unless its mean curvature
        changes across the fill by less than 0.3 % of the surroundings' (nothing could then be
        told to be more even) also the isotropic one, and when that is the smoother of the two
        also two isotropic curvature fills (carrying the operator's own curvature and the
        quadric fit's) and, where the fitted curvature around the dent varies (a wave), the
        isotropic triharmonic fill; it keeps the one whose mean curvature varies least over the
        fill (the triharmonic one only if clearly, by 2 %, or if its curvature turns at most
        half as sharply at the fill's edge as the kept fill's). On a denoised region (see
        ``denoise``) it takes ``"carried"``, since residual noise misleads that judge.
    envelope_sweeps : int >= 1
        In the converged fast path, the envelope acts as eq. 3's step over this many sweeps:
        a vertex gets ``1 - (1 - e)^n`` of the correction (1: exactly ``e``).
    denoise : {"auto", "off"}
        ``"auto"``: when the painted region is rough from vertex to vertex (scanner-like
        noise), work on a Taubin-smoothed copy of it, so noise is neither taken for valleys nor
        left in the filled dent; the region comes back smoothed, scaled by the envelope. Light
        noise near the test's thresholds blends the fixes on the input and on the copy.
    iterations : int >= 0
        0: the converged fill above (the fast path; the envelope scales the correction).
        N > 0: the paper's N explicit sweeps of eq. 3, the envelope as each sweep's step.
    blend_iterations : int >= 0
        Final plain Laplacian sweeps that join the pulled area to the rest (paper step 7).
    baseline_iterations : int >= 1
        Sweeps of the ``laplacian`` and ``taubin`` baselines.
    temporal_window : int >= 0
        Where the painted region is denoised, the dent's fill written at a frame is the
        triangle-weighted average of the fills of this many authored samples on each side
        and its own, or near a shot's end of the samples at that end, half by a linear fit
        (``core.temporal``): the per-frame choices of seeds and zone shift on the residual
        noise, and a fill that follows them shimmers. Where the dent moves more than a
        half-width over the window's half, the average moves toward the samples it takes
        to travel one (``temporal.fill_reach``). A clean region's fix is each frame's
        own, except where its corrections pop between frames (a choice of fill that changes
        hands): then it moves toward their trend in time, or for a sharp pop the same
        average, by how much more sharply they change than that trend
        (``temporal.steady_share``). A farm chunk also computes the samples past its ends.
        0: every frame on its own.
    """

    mode: str = "dent"
    method: str = "dentfair"
    strength: float = 1.0
    seed_threshold: float = 3.0
    curvature_smoothing: int = 3
    direction_iterations: int = 20
    seed_anchor: float = 1.0
    curvature_guidance: float = 4.0
    anisotropy: float = 0.01
    zone_width: float = 3.5
    fill: str = "auto"
    envelope_sweeps: int = 1
    denoise: str = "auto"
    iterations: int = 0
    blend_iterations: int = 0
    baseline_iterations: int = 20
    temporal_window: int = 5

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {self.mode!r}")
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {self.method!r}")
        if not 0.0 <= float(self.strength) <= 1.0:
            raise ValueError(f"strength must be in [0, 1], got {self.strength}")
        if not float(self.seed_threshold) > 0:
            raise ValueError(f"seed_threshold must be > 0, got {self.seed_threshold}")
        if not float(self.seed_anchor) > 0:
            raise ValueError(f"seed_anchor must be > 0, got {self.seed_anchor}")
        if not 0.0 < float(self.anisotropy) <= 1.0:
            raise ValueError(f"anisotropy must be in (0, 1], got {self.anisotropy}")
        if not float(self.curvature_guidance) >= 0:
            raise ValueError(
                f"curvature_guidance must be >= 0, got {self.curvature_guidance}"
            )
        if not float(self.zone_width) >= 0:
            raise ValueError(f"zone_width must be >= 0, got {self.zone_width}")
        for name in ("curvature_smoothing", "direction_iterations", "iterations",
                     "blend_iterations", "temporal_window"):
            if int(getattr(self, name)) != getattr(self, name) or getattr(self, name) < 0:
                raise ValueError(f"{name} must be a whole number >= 0, got {getattr(self, name)}")
        n_sw = self.envelope_sweeps
        if int(n_sw) != n_sw or n_sw < 1:
            raise ValueError(f"envelope_sweeps must be a whole number >= 1, got {n_sw}")
        n_base = self.baseline_iterations
        if int(n_base) != n_base or n_base < 1:
            raise ValueError(f"baseline_iterations must be >= 1, got {self.baseline_iterations}")
        if self.denoise not in DENOISE:
            raise ValueError(f"denoise must be one of {DENOISE}, got {self.denoise!r}")
        if self.fill not in FILLS:
            raise ValueError(f"fill must be one of {FILLS}, got {self.fill!r}")

    @classmethod
    def from_kwargs(cls, **kwargs: Any) -> DentFairOptions:
        """Build from keyword arguments, rejecting unknown names with a clear message."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(kwargs) - known)
        if unknown:
            raise ValueError(f"unknown option(s) {unknown}; known: {sorted(known)}")
        return cls(**kwargs)

    def updated(self, **kwargs: Any) -> DentFairOptions:
        """A copy with some fields replaced (``None`` values are ignored)."""
        return replace(self, **{k: v for k, v in kwargs.items() if v is not None})

    def as_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


def usd_attribute_name(field_name: str) -> str:
    """``seed_threshold`` -> ``dentfair:seedThreshold``."""
    head, *rest = field_name.split("_")
    return "dentfair:" + head + "".join(w.capitalize() for w in rest)

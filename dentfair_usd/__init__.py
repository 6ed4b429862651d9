"""dentfair-usd: remove dents and wrinkles from time-sampled USD mesh caches."""

from .core import DentFairer, DentFairOptions, MeshTopology, remove_dents

__version__ = "0.1.0"

__all__ = ["DentFairOptions", "DentFairer", "MeshTopology", "__version__", "remove_dents"]

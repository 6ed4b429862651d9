"""dentfair-usd: remove dents and wrinkles from time-sampled USD mesh caches.

The geometry names load on first use (see :mod:`dentfair_usd.core`).
"""

from typing import Any

__version__ = "0.1.0"

__all__ = ["DentFairOptions", "DentFairer", "MeshTopology", "__version__", "remove_dents"]


def __getattr__(name: str) -> Any:
    if name not in __all__:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    from . import core

    value = getattr(core, name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))

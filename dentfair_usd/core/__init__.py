"""Geometry core: plain numpy/scipy arrays in and out. Never imports ``pxr``.

The names below load their modules on first use (PEP 562), so a process that needs only
the options (the CLI, before it starts its worker processes) does not pay for scipy.
"""

from importlib import import_module
from typing import Any

__all__ = ["DentFairOptions", "DentFairer", "FrameResult", "MeshTopology", "remove_dents"]

_HOME = {"DentFairOptions": ".options", "DentFairer": ".pipeline", "FrameResult": ".pipeline",
         "MeshTopology": ".topology", "remove_dents": ".pipeline"}


def __getattr__(name: str) -> Any:
    if name not in _HOME:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(_HOME[name], __name__), name)
    globals()[name] = value  # later lookups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))

"""Geometry core: plain numpy/scipy arrays in and out. Never imports ``pxr``."""

from .options import DentFairOptions
from .pipeline import DentFairer, FrameResult, remove_dents
from .topology import MeshTopology

__all__ = ["DentFairOptions", "DentFairer", "FrameResult", "MeshTopology", "remove_dents"]

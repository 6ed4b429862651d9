"""Shared fixtures for the geometry core: a dented cylinder band (the paper's neck case)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from dentfair_usd.core import cases
from dentfair_usd.core.normals import vertex_normals
from dentfair_usd.core.topology import MeshTopology


@dataclass
class DentCase:
    truth: np.ndarray
    dented: np.ndarray
    counts: np.ndarray
    indices: np.ndarray
    envelope: np.ndarray
    topo: MeshTopology


def dented_cylinder(
    triangles: bool = False, depth: float = 0.12, sigma: float = 0.12, z0: float = 1.0,
    ridge: bool = False,
) -> DentCase:
    """Cylinder R=1, z in [0, 2], with a circumferential Gaussian dent (or ridge) at z0.

    The envelope is 1 for |z - 1| < 0.45 and falls smoothly to 0 at 0.75.
    """
    p, d, c, i, env, topo = cases.dented_tube(triangles, 0.0, depth, sigma, z0, ridge)
    return DentCase(p, d, c, i, env, topo)


def normal_residual_ratio(case: DentCase, result: np.ndarray) -> float:
    n = vertex_normals(case.truth, case.topo)
    m = case.envelope > 0
    a = np.einsum("ij,ij->i", result - case.truth, n)[m]
    b = np.einsum("ij,ij->i", case.dented - case.truth, n)[m]
    return float(np.sqrt(np.mean(a**2)) / np.sqrt(np.mean(b**2)))


@pytest.fixture(scope="module")
def neck() -> DentCase:
    return dented_cylinder()

"""Shared fixtures for the geometry core: a dented cylinder band (the paper's neck case) and a
grid strip graph."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from dentfair_usd.core import cases, synthetic
from dentfair_usd.core.normals import vertex_normals
from dentfair_usd.core.topology import MeshTopology


def flat_sheet(triangles: bool = False) -> tuple[np.ndarray, MeshTopology]:
    """A flat 21 x 21 grid 2 units wide (quads, or split into triangles) and its topology."""
    p, c, i = synthetic.sheet(21, 21, 2.0, triangles=triangles)
    return p, MeshTopology(len(p), c, i)


def strip_graph(n: int = 80, width: int = 9) -> tuple:
    """A ``width`` x ``n`` grid's umbrella graph (a strip along x) and its vertices' x in 0..n-1."""
    p, c, i = synthetic.sheet(n, width, 1.0)
    return MeshTopology(len(p), c, i).adjacency, np.round((p[:, 0] + 0.5) * (n - 1)).astype(int)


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

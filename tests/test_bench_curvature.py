"""scripts/bench_curvature.py: the pipeline's curvature (denoised first when noise is seen)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

from dentfair_usd.core.normals import vertex_normals
from dentfair_usd.core.topology import MeshTopology

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "bench_curvature.py"


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("bench_curvature", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    try:
        spec.loader.exec_module(mod)
        yield mod
    finally:
        sys.modules.pop(spec.name, None)


def test_pipeline_estimate_denoises_only_noisy_surfaces(bench):
    pts, counts, idx, u, v = bench.grid_case()
    topo = MeshTopology(len(pts), counts, idx)
    truth = bench.torus_truth(u, v)
    errors = {}
    for name, p in (("clean", pts), ("noisy", bench.add_noise(pts))):
        nrm = vertex_normals(p, topo)
        raw = bench.evaluate(*bench.estimate(p, topo, nrm), truth)[0]
        piped = bench.evaluate(*bench.estimate(p, topo, nrm, pipeline=True), truth)[0]
        errors[name] = raw, piped
    assert errors["clean"][0] == errors["clean"][1]  # no noise seen: the same fit
    assert errors["noisy"][1] < 0.6 * errors["noisy"][0] and errors["noisy"][1] < 15.0

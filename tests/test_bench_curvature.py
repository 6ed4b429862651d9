"""scripts/bench_curvature.py: the pipeline's curvature (denoised first when noise is seen; a
1-ring fit on a clean surface, a 2-ring one on a denoised copy)."""

from __future__ import annotations

import pytest

from dentfair_usd.core.normals import vertex_normals
from dentfair_usd.core.topology import MeshTopology

from ._scripts import load_script


@pytest.fixture(scope="module")
def bench():
    with load_script("bench_curvature") as mod:
        yield mod


def test_pipeline_estimate_denoises_only_noisy_surfaces(bench):
    pts, counts, idx, u, v = bench.grid_case()
    topo = MeshTopology(len(pts), counts, idx)
    truth = bench.torus_truth(u, v)
    errors = {}
    for name, p, rings in (("clean", pts, 1), ("noisy", bench.add_noise(pts), 2)):
        nrm = vertex_normals(p, topo)
        raw = bench.evaluate(*bench.estimate(p, topo, nrm, rings=rings), truth)[0]
        piped = bench.evaluate(*bench.estimate(p, topo, nrm, pipeline=True), truth)[0]
        errors[name] = raw, piped
    assert errors["clean"][0] == errors["clean"][1]  # no noise seen: the same (1-ring) fit
    assert errors["noisy"][1] < 0.6 * errors["noisy"][0] and errors["noisy"][1] < 15.0

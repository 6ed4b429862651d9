"""scripts/bench_speed.py: the generated test mesh, and a toy-size run end to end."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from ._scripts import SCRIPTS, load_script

SCRIPT = SCRIPTS / "bench_speed.py"


@pytest.fixture(scope="module")
def bench():
    with load_script("bench_speed") as mod:
        yield mod


@pytest.mark.parametrize("tiny", [False, True])
def test_sizes_and_painted_band(bench, tiny):
    sz = bench.sizes(tiny)
    base, region2, mesh2 = sz["base"], sz["region2"], sz["mesh2"]
    if not tiny:
        assert (base.n_points, base.n_painted) == (100_000, 10_000)
        assert (region2.n_points, region2.n_painted) == (100_000, 20_000)
        assert (mesh2.n_points, mesh2.n_painted) == (200_000, 10_000)
    assert mesh2.edge_along == pytest.approx(base.edge_along)
    for s in sz.values():
        env = bench.envelope(s)
        assert env.shape == (s.n_points,) and env.dtype == np.float32
        assert np.count_nonzero(env) == s.n_painted
        assert env.min() == 0.0 and env.max() == 1.0
        ring = env.reshape(s.n_around, s.n_along)[0]
        # 1 over the middle, a falloff of `ramp` rings on each side, symmetric about the middle
        assert np.count_nonzero(ring == 1.0) == s.painted - 2 * s.ramp
        band = ring[ring > 0]
        assert band.size == s.painted and np.array_equal(band, band[::-1])
        assert np.flatnonzero(ring).mean() == pytest.approx(s.centre_ring)


def test_frames_dent_and_motion(bench):
    s = bench.sizes(True)["base"]
    p0, p1 = bench.frame_points(s, 0), bench.frame_points(s, 12)
    assert p0.shape == (s.n_points, 3)
    r = np.hypot(p0[:, 0], p0[:, 1])
    # the groove sits in the band's middle, depth 0.05 (x1.2 on one side); far rings untouched
    assert 1.0 - r.max(initial=0) < 1e-12
    assert r.min() == pytest.approx(1.0 - 0.06, abs=2e-3)
    j = np.tile(np.arange(s.n_along), s.n_around)
    assert abs(j[np.argmin(r)] - s.centre_ring) <= 1
    assert not np.array_equal(p0, p1)  # the dent migrates, the cylinder sways


def test_tiny_run_end_to_end(tmp_path):
    out = tmp_path / "speed.json"
    p = subprocess.run([sys.executable, str(SCRIPT), "--tiny", "--cli-pairs", "2", "--markdown",
                        "--json", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr[-3000:]
    assert "| measurement | mesh |" in p.stdout and "| ratio | value |" in p.stdout
    assert "nproc" in p.stdout and "Date" in p.stdout
    data = json.loads(out.read_text())
    n_all = data["cli"]["all"]["workers"]
    assert data["ratios"][f"1 worker and {n_all} workers bit-identical"] == "yes"
    assert data["ratios"]["dentfair loop output = CLI 1-worker output"] == "yes"
    pairs = data["cli"]["pairs"]  # ABBA: each side ran twice, the median run is reported
    assert [r["workers"] for r in pairs["1"]] == [1, 1]
    assert [r["workers"] for r in pairs["all"]] == [n_all, n_all]
    assert data["cli"]["1"]["run"] == min(r["run"] for r in pairs["1"])
    assert len(data["ratios"]["the pairs"].split(", ")) == 2
    assert data["cli"]["mem_long"]["frames"] == 20 and data["cli"]["mem_short"]["frames"] == 4
    paired = data["paired"]
    assert paired["frames"] == 4 and len(paired["peer"]) == 4 and min(paired["peer"]) > 0
    assert float(data["ratios"][next(k for k in data["ratios"] if "paired" in k)]) > 0
    fast = data["paired_fast"]
    assert fast["frames"] == 4 and len(fast["peer"]) == 4
    assert float(data["ratios"][next(k for k in data["ratios"] if "fast preset" in k)]) > 0
    for runs in data["loops"].values():
        for r in runs:
            assert r["frames"] == 4 and len(r["total"]) == 4 and r["rss_mb"] > 0
    for key in ("region2", "mesh2"):  # paired scaling: both stages on every frame of one loop
        run = data["scale"][key]
        assert run["frames"] == 4 and len(run["compute"]) == len(run["other_compute"]) == 4
        assert min(run["compute"]) > 0 and min(run["other_compute"]) > 0

"""scripts/bench_holdout.py: the hold-out shots, the targets each row checks, the table."""

from __future__ import annotations

import numpy as np
import pytest

from ._scripts import load_script


def test_holdout_shots_are_other_meshes_and_lengths_with_their_own_noise():
    from dentfair_usd.core import cases

    with load_script("bench_holdout") as bench:
        shot = bench.build("sphere", False, True, 10)
        assert shot.name == "sphere_quad_10f_noisy" and shot.n_frames == 10 and shot.noisy
        seen = cases.make_case("sphere_quad")
        assert shot.n_vertices != seen.n_vertices
        noise = shot.dented - shot.clean_dented
        assert 0.5 < np.std(noise) / (cases.NOISE_FRACTION * np.sqrt(12.0)) < 1.5
        clean = bench.build("irregular", True, False, 30)
        assert clean.name == "irregular_30f" and not clean.noisy and clean.n_frames == 30
        names = [c.name for c in bench.shots(("irregular", "neck"), (10,), clean_only=True)]
        assert names == ["irregular_10f", "neck_quad_10f", "neck_tri_10f"]


def test_a_shot_is_scored_against_the_issue_targets():
    with load_script("bench_holdout") as bench:
        row = bench.score(bench.build("irregular", True, False, 4), ("dentfair", "laplacian"))
        assert row["best"] == "laplacian" and row["res"] < row["best_res"]
        assert row["met"]["res"] == (row["res"] <= 0.10) and row["met"]["outside"]
        assert row["met"]["jitter"] == (row["jitter"] <= 1.0)
        text = bench.render([row, {**row, "case": "x", "jitter": 3.0,
                                   "met": {**row["met"], "jitter": False}}], markdown=True)
        assert "| irregular_4f | 4 |" in text and "| **3.00** | jitter |" in text
        assert "targets met of 2 shots:" in text and "jitter 1" in text


def test_a_shot_needs_three_frames():
    with load_script("bench_holdout") as bench, pytest.raises(SystemExit) as err:
        bench.main(["--frames", "2"])
    assert err.value.code == 2

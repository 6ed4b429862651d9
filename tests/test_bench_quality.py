"""scripts/bench_quality.py: the ideal-envelope floor and the README summary table."""

from __future__ import annotations

import numpy as np
import pytest

from ._scripts import load_script


@pytest.fixture(scope="module")
def bench():
    with load_script("bench_quality") as mod:
        yield mod


def test_ideal_row_is_zero_on_clean_and_positive_on_noisy_cases(bench):
    from dentfair_usd.core import cases

    for name, clean in (("ridge_quad", True), ("ridge_quad_noisy", False)):
        case = cases.make_case(name)
        res = bench.bench_case(case, [])
        ideal = next(r for r in res["rows"] if r["method"] == bench.IDEAL)
        if clean:
            assert ideal["normal_residual_ratio"] == 0.0
        else:
            # Noise in the envelope's falloff: only part of it can be taken out there.
            assert 0.1 < ideal["normal_residual_ratio"] < 0.5
        assert ideal["outside_change"] == 0.0


def _row(method, res, **extra):
    base = dict(method=method, normal_residual_ratio=res, max_ratio=res, outside_change=0.0,
                angle_deviation_deg=1.0, temporal_jitter_ratio=0.5, ms_per_frame=10.0)
    return {**base, **extra}


def test_summary_table_bolds_dentfair_only_where_it_is_lowest(bench):
    results = [
        {"case": "won", "rows": [_row("input (D)", 1.0), _row(bench.IDEAL, 0.0),
                                 _row("dentfair", 0.05), _row("laplacian", 0.8)]},
        {"case": "lost", "rows": [_row("input (D)", 1.0), _row(bench.IDEAL, 0.2),
                                  _row("dentfair", 0.9), _row("laplacian", 0.7)]},
    ]
    lines = bench.summary_table(results, []).splitlines()
    assert len(lines) == 4
    won, lost = lines[2].split(" | "), lines[3].split(" | ")
    assert won[1] == "**0.050**" and won[2] == "0.000" and won[3] == "laplacian (0.800)"
    assert lost[1] == "0.900" and lost[2] == "0.200" and lost[3] == "laplacian (0.700)"
    assert np.isclose(float(lost[4]), 0.9)


def test_baked_noise_adds_each_noisy_case_with_its_noise_drawn_once(bench, tmp_path):
    import json

    out = tmp_path / "b.json"
    assert bench.main(["--cases", "ridge_quad*", "--methods", "laplacian", "--baked-noise",
                       "--json", str(out)]) == 0
    names = [c["case"] for c in json.loads(out.read_text())["cases"]]
    assert names == ["ridge_quad", "ridge_quad_noisy", "ridge_quad_noisy_baked"]


def test_dentfair_rows_go_through_the_temporal_window_on_denoised_cases(bench, tmp_path):
    import json

    out = tmp_path / "w.json"
    assert bench.main(["--cases", "ridge_quad", "ridge_quad_noisy", "--methods", "dentfair",
                       "laplacian", "--temporal-window", "2", "--json", str(out)]) == 0
    clean, noisy = json.loads(out.read_text())["cases"]
    # Each row is what the library's own windowed path writes (fix_sequence), clean or noisy.
    from dentfair_usd.core import DentFairer
    from dentfair_usd.core import cases as case_lib
    from dentfair_usd.core.options import DentFairOptions

    for got in (clean, noisy):
        case = case_lib.make_case(got["case"])
        fairer = DentFairer(case.face_vertex_counts, case.face_vertex_indices, case.n_vertices,
                            DentFairOptions(mode=case.mode, temporal_window=2))
        P = fairer.fix_sequence(case.dented, case.envelope)
        want = bench.quality(P, case.truth, case.dented, case.envelope, case.topology)
        row = {r["method"]: r for r in got["rows"]}["dentfair"]
        assert row["normal_residual_ratio"] == pytest.approx(want["normal_residual_ratio"],
                                                             rel=1e-12)
    rows = {r["method"]: r for r in noisy["rows"]}
    win, per_frame = rows["dentfair"], rows[bench.PER_FRAME]
    assert win["outside_change"] == 0.0
    assert win["normal_residual_ratio"] != per_frame["normal_residual_ratio"]
    line = bench.summary_table([noisy], []).splitlines()[2].split(" | ")
    assert line[3].startswith("laplacian")  # the per-frame row is not a peer

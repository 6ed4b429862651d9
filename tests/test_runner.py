import multiprocessing as mp
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent / "usd"))
from stages import write_mesh_stage  # noqa: E402

from dentfair_usd.runner import FixRequest, _LocalPool, _windowed, run_fix  # noqa: E402
from dentfair_usd.usd import DentFairInputError  # noqa: E402

PRIM = "/World/Geo/Body"


def _samples(path):
    from pxr import Sdf

    layer = Sdf.Layer.FindOrOpen(str(path))
    ap = Sdf.Path(PRIM + ".points")
    return {t: np.asarray(layer.QueryTimeSample(ap, t)).tobytes()
            for t in layer.ListTimeSamplesForPath(ap)}


@pytest.mark.parametrize("method", ["dentfair", "taubin"])
def test_worker_count_does_not_change_the_output(tmp_path, method):
    src = write_mesh_stage(tmp_path / "shot.usda", frames=5, envelope="sampled")
    outs = {}
    for n in (1, 2):
        req = FixRequest(input=str(src), output=str(tmp_path / f"w{n}.usdc"), workers=n,
                         overrides={"method": method})
        seen: list[tuple[int, int]] = []
        summary = run_fix(req, progress=lambda done, total, seen=seen: seen.append((done, total)))
        assert seen == [(i, 5) for i in range(1, 6)]
        assert [r["frame"] for r in summary.stats[PRIM]] == [1001, 1002, 1003, 1004, 1005]
        outs[n] = _samples(tmp_path / f"w{n}.usdc")
    assert len(outs[1]) == 5
    assert outs[1] == outs[2]  # byte-identical samples


def test_static_mesh_written_as_default(tmp_path):
    from pxr import Sdf

    src = write_mesh_stage(tmp_path / "shot.usda", static=True)
    summary = run_fix(FixRequest(input=str(src), output=str(tmp_path / "o.usda"),
                                 overrides={"method": "laplacian"}))
    assert summary.frames == 1
    layer = Sdf.Layer.FindOrOpen(str(tmp_path / "o.usda"))
    attr = layer.GetAttributeAtPath(PRIM + ".points")
    assert attr.HasDefaultValue() and layer.ListTimeSamplesForPath(attr.path) == []


def test_dask_missing_or_unreachable_is_an_input_error(tmp_path):
    src = write_mesh_stage(tmp_path / "shot.usda")
    req = FixRequest(input=str(src), output=str(tmp_path / "o.usdc"),
                     scheduler="tcp://127.0.0.1:9", overrides={"method": "laplacian"})
    with pytest.raises(DentFairInputError, match="dask|Dask"):
        run_fix(req)
    assert not (tmp_path / "o.usdc").exists()


class _Done:
    def __init__(self, value):
        self.value = value
        self.cancelled = False

    def result(self):
        return self.value

    def cancel(self):
        self.cancelled = True


def test_window_bounds_tasks_in_flight_and_keeps_order():
    in_flight, peak, submitted = [], [0], []

    def submit(task):
        fut = _Done(task)
        submitted.append(fut)
        in_flight.append(fut)
        peak[0] = max(peak[0], len(in_flight))
        return fut

    out = []
    for r in _windowed(list(range(10)), submit, window=3):
        in_flight.pop(0)
        out.append(r)
    assert out == list(range(10)) and peak[0] == 3


def test_worker_side_input_error_crosses_processes(tmp_path):
    """A bad frame found inside a worker process comes back as the same error, no output."""
    src = write_mesh_stage(tmp_path / "shot.usda", frames=4, envelope="sampled_bad")
    req = FixRequest(input=str(src), output=str(tmp_path / "out" / "o.usdc"), workers=2,
                     overrides={"method": "laplacian"})
    with pytest.raises(DentFairInputError) as e:
        run_fix(req)
    assert e.value.frame == 1003.0 and e.value.prim == PRIM and "288 values" in str(e.value)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["shot.usda"]


def test_local_pool_starts_every_worker_at_once():
    """Workers start when the pool is made (before the stage is planned), and exit on close;
    each runs one USD and one BLAS thread, and the parent's environment is left as it was."""
    import os

    before = dict(os.environ)
    pool = _LocalPool(2)
    try:
        assert len(mp.active_children()) == 2
        for name in ("PXR_WORK_THREAD_LIMIT", "OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
            assert pool._pool.submit(os.getenv, name).result() == "1"
    finally:
        pool.close()
    assert mp.active_children() == []
    assert dict(os.environ) == before


def test_bad_input_with_workers_leaves_no_process(tmp_path):
    with pytest.raises(DentFairInputError, match="missing.usda"):
        run_fix(FixRequest(input=str(tmp_path / "missing.usda"),
                           output=str(tmp_path / "o.usdc"), workers=2))
    assert mp.active_children() == [] and list(tmp_path.iterdir()) == []

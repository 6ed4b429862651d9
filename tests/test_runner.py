import multiprocessing as mp
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent / "usd"))
from stages import write_mesh_stage  # noqa: E402

from dentfair_usd.runner import (  # noqa: E402
    FixRequest,
    _LocalPool,
    _shared,
    _windowed,
    local_workers,
    process_frame,
    run_fix,
)
from dentfair_usd.usd import DentFairInputError  # noqa: E402

PRIM = "/World/Geo/Body"


def _samples(path):
    from pxr import Sdf

    layer = Sdf.Layer.FindOrOpen(str(path))
    ap = Sdf.Path(PRIM + ".points")
    return {t: np.asarray(layer.QueryTimeSample(ap, t)).tobytes()
            for t in layer.ListTimeSamplesForPath(ap)}


def _points(path):
    """The written points of ``PRIM``, (F, N, 3) float32 in time order."""
    from pxr import Sdf

    layer = Sdf.Layer.FindOrOpen(str(path))
    ap = Sdf.Path(PRIM + ".points")
    return np.stack([np.asarray(layer.QueryTimeSample(ap, t))
                     for t in layer.ListTimeSamplesForPath(ap)])


def _noise_states_of_run(src, out, overrides):
    """``run_fix`` of ``src`` in this process, and the noise test's ``(weight, light)`` of
    each of its calls."""
    from dentfair_usd.core import fairing

    states = []
    real = fairing._noise_state
    fairing._noise_state = lambda *a: states.append(state := real(*a)) or state
    try:
        run_fix(FixRequest(input=str(src), output=str(out), overrides=overrides))
    finally:
        fairing._noise_state = real
    return states


def _chunked(src, tmp_path, chunks, overrides):
    """The samples of ``--frames`` chunks of ``src``, each ``(frames, workers)``, run one by
    one and taken together; no sample may come from two chunks."""
    got: dict[float, bytes] = {}
    for frames, n in chunks:
        out = tmp_path / f"chunk{frames[0]:g}.usdc"
        run_fix(FixRequest(input=str(src), output=str(out), frames=frames, workers=n,
                           overrides=overrides))
        chunk = _samples(out)
        assert not set(chunk) & set(got)
        got.update(chunk)
    return got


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


def test_static_mesh_with_dentfair_s_window_is_its_own_fix(tmp_path):
    """A mesh with only a default value: the first pass reads the one sample, whose window is
    itself, and the fix is DentFairer.fix of it, bit for bit."""
    from pxr import Sdf

    from dentfair_usd.core import DentFairer, cases
    from dentfair_usd.core.options import DentFairOptions

    case = cases.make_case("neck_tri")
    src = write_mesh_stage(tmp_path / "shot.usda", static=True, case=case, frames=1)
    summary = run_fix(FixRequest(input=str(src), output=str(tmp_path / "o.usdc")))
    assert summary.frames == 1 and summary.stats[PRIM][0]["n_seeds"] > 0
    layer = Sdf.Layer.FindOrOpen(str(tmp_path / "o.usdc"))
    got = np.asarray(layer.GetAttributeAtPath(PRIM + ".points").default, dtype=np.float32)
    fairer = DentFairer(case.face_vertex_counts, case.face_vertex_indices,
                        case.topology.n_vertices, DentFairOptions(mode=case.mode))
    want = fairer.fix(case.dented[0].astype(np.float32), case.envelope.astype(np.float32))
    assert got.tobytes() == want.points.astype(np.float32).tobytes()


def test_dask_missing_or_unreachable_is_an_input_error(tmp_path):
    src = write_mesh_stage(tmp_path / "shot.usda")
    req = FixRequest(input=str(src), output=str(tmp_path / "o.usdc"),
                     scheduler="tcp://127.0.0.1:9", overrides={"method": "laplacian"})
    with pytest.raises(DentFairInputError, match="dask|Dask"):
        run_fix(req)
    assert not (tmp_path / "o.usdc").exists()


def test_a_dask_cluster_writes_the_same_bytes_as_one_process(tmp_path):
    """``--scheduler``: a local Dask cluster of two worker processes (each opens the stage by
    path and registers the schema itself) writes what one process writes, on a noisy mesh
    (temporal window, context samples) with authored normals."""
    from distributed import LocalCluster
    from pxr import Sdf

    from dentfair_usd.core import cases

    src = write_mesh_stage(tmp_path / "shot.usda", case=cases.make_case("neck_tri_noisy"),
                           frames=8, normals="vertex")
    here = run_fix(FixRequest(input=str(src), output=str(tmp_path / "here.usdc"),
                              frames=[1002.0, 1003.0, 1004.0]))
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:
        there = run_fix(FixRequest(input=str(src), output=str(tmp_path / "dask.usdc"),
                                   frames=[1002.0, 1003.0, 1004.0],
                                   scheduler=cluster.scheduler_address))
    assert there.frames == here.frames == 3
    a, b = (Sdf.Layer.FindOrOpen(str(tmp_path / f)) for f in ("here.usdc", "dask.usdc"))
    for name in ("points", "normals"):
        ap = Sdf.Path(PRIM + "." + name)
        assert a.ListTimeSamplesForPath(ap) == b.ListTimeSamplesForPath(ap) == [1002, 1003, 1004]
        for t in a.ListTimeSamplesForPath(ap):
            assert np.asarray(a.QueryTimeSample(ap, t)).tobytes() == \
                np.asarray(b.QueryTimeSample(ap, t)).tobytes()
    assert [r["n_seeds"] for r in there.stats[PRIM]] == [r["n_seeds"] for r in here.stats[PRIM]]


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


def test_local_pool_starts_every_child_at_once():
    """Children start when the pool is made (before the stage is planned), and exit on close;
    each runs one USD and one BLAS thread, and the parent's environment is left as it was."""
    import os

    before = dict(os.environ)
    pool = _LocalPool(3)  # this process and two children
    try:
        assert len(mp.active_children()) == 2
        for name in ("PXR_WORK_THREAD_LIMIT", "OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
            assert pool.executor().submit(os.getenv, name).result() == "1"
    finally:
        pool.close()
    assert mp.active_children() == []
    assert dict(os.environ) == before


def test_a_child_computes_the_same_bytes_as_this_process(tmp_path):
    from dentfair_usd.usd.reading import open_stage, plan_meshes

    src = write_mesh_stage(tmp_path / "shot.usda", frames=5, envelope="sampled")
    plans = tuple(plan_meshes(open_stage(str(src)), [], None, {}))
    tasks = [(str(src), t, plans) for t in plans[0].times]
    pool = _LocalPool(2)
    try:
        pool._groups[0].started[0].result()
        assert pool.ready() == 1
        for t in plans[0].times:
            child = pool.executor().submit(process_frame, str(src), t, plans).result()
            here = process_frame(str(src), t, plans)
            assert child[0].points.tobytes() == here[0].points.tobytes()
            assert child[0].n_seeds == here[0].n_seeds
        # the pool's own run, a started child taking part: the same frames, in order
        shared = list(pool.run(tasks))
        assert pool.sent >= 2
    finally:
        pool.close()
    alone = [process_frame(*task) for task in tasks]
    assert [o[0].time for o in shared] == list(plans[0].times)
    assert [o[0].points.tobytes() for o in shared] == [o[0].points.tobytes() for o in alone]


def test_the_pool_starts_the_rest_of_its_children_once_the_tasks_are_known(tmp_path):
    """Before planning, at most ``prestart`` children; ``fit`` adds what the tasks can use (one
    per task beyond this process's first, up to ``workers - 1``); both groups compute, and the
    output is the same bytes as in this process."""
    from dentfair_usd.usd.reading import open_stage, plan_meshes

    src = write_mesh_stage(tmp_path / "shot.usda", frames=6, envelope="sampled")
    plans = tuple(plan_meshes(open_stage(str(src)), [], None, {"method": "laplacian"}))
    tasks = [(str(src), t, plans) for t in plans[0].times]
    pool = _LocalPool(5, prestart=1)
    try:
        assert pool.children == 1 and len(mp.active_children()) == 1
        pool.fit(2)  # two tasks: this process and the child already started
        assert pool.children == 1
        pool.fit(3)
        assert pool.children == 2 and len(mp.active_children()) == 2
        pool.fit(len(tasks))  # six tasks could use five children; four are wanted
        assert pool.children == 4 and len(mp.active_children()) == 4
        for g in pool._groups:
            for f in g.started:
                f.result()
        shared = list(pool.run(tasks * 3))
        assert all(g.sent > 0 for g in pool._groups), [g.sent for g in pool._groups]
    finally:
        pool.close()
    assert mp.active_children() == []
    alone = [process_frame(*task) for task in tasks]
    assert [o[0].points.tobytes() for o in shared] == [o[0].points.tobytes() for o in alone] * 3


def test_a_short_job_does_not_start_a_child_per_worker(tmp_path, monkeypatch):
    """``--workers 8`` on an all-samples job of 3 frames: the children started before the
    stage is planned, no more (3 tasks would use 2)."""
    import dentfair_usd.runner as runner

    src = write_mesh_stage(tmp_path / "shot.usda", frames=3)
    seen = []
    close = runner._LocalPool.close

    def spy(self):
        seen.append(self.children)
        close(self)

    monkeypatch.setattr(runner._LocalPool, "close", spy)
    run_fix(FixRequest(input=str(src), output=str(tmp_path / "o.usdc"), workers=8,
                       overrides={"method": "laplacian"}))
    assert seen == [runner.PRESTART_CHILDREN]


class _Later:
    """A child's future, done once it has been polled ``polls`` times."""

    def __init__(self, value, polls, fail=False):
        self.value, self.polls, self.fail, self.cancelled = value, polls, fail, False

    def done(self):
        self.polls -= 1
        return self.polls < 0

    def result(self):
        if self.fail:
            raise ValueError(f"child {self.value}")
        return self.value

    def cancel(self):
        self.cancelled = True
        return True


def _run_shared(n, ready, fail_here=(), fail_child=(), limit=4, polls=3):
    who, held, peak = {}, [0], [0]

    def submit(task):
        who[task] = "child"
        held[0] += 1
        peak[0] = max(peak[0], held[0])
        return _Later(task, polls, fail=task in fail_child)

    def compute(task):
        who[task] = "here"
        held[0] += 1
        peak[0] = max(peak[0], held[0])
        if task in fail_here:
            raise ValueError(f"here {task}")
        return task

    out = []
    for r in _shared(list(range(n)), submit, compute, ready, ahead=2, limit=limit):
        held[0] -= 1
        out.append(r)
    return out, who, peak[0]


def test_shared_runs_here_until_a_child_is_ready():
    out, who, _ = _run_shared(6, ready=lambda: 0)
    assert out == list(range(6)) and set(who.values()) == {"here"}


def test_shared_keeps_order_and_bounds_what_it_holds():
    out, who, peak = _run_shared(20, ready=lambda: 1, limit=4)
    assert out == list(range(20))
    assert sorted(who) == list(range(20))  # every task taken once
    assert 0 < list(who.values()).count("child") < 20  # both computed frames
    assert peak <= 4


def test_shared_raises_the_first_bad_task_and_stops_taking_tasks():
    # task 1 goes to the child and fails there; later tasks fail here
    with pytest.raises(ValueError, match="child 1"):
        _run_shared(10, ready=lambda: 1, fail_child={1}, fail_here={2, 3, 4, 5, 6, 7, 8})
    # a task computed here fails: the results before it still come out, in order
    got, taken = [], []

    def compute(t):
        taken.append(t)
        return 1 / (t - 3)

    with pytest.raises(ZeroDivisionError):
        for r in _shared(list(range(10)), None, compute, lambda: 0, ahead=2, limit=4):
            got.append(r)
    assert len(got) == 3 and taken == [0, 1, 2, 3]  # nothing taken after the bad task


def test_bad_input_with_workers_leaves_no_process(tmp_path):
    with pytest.raises(DentFairInputError, match="missing.usda"):
        run_fix(FixRequest(input=str(tmp_path / "missing.usda"),
                           output=str(tmp_path / "o.usdc"), workers=2))
    assert mp.active_children() == [] and list(tmp_path.iterdir()) == []


def _exit_in_a_child(input_path, t, plans):
    """A task that kills the child process it runs in (a worker killed for memory)."""
    import os

    if os.getpid() != int(os.environ["DENTFAIR_TEST_PARENT"]):
        os._exit(9)
    return t


def test_a_child_killed_on_a_task_is_a_run_error_naming_file_and_frame(monkeypatch):
    import os
    from types import SimpleNamespace

    from dentfair_usd.errors import DentFairRunError

    monkeypatch.setenv("DENTFAIR_TEST_PARENT", str(os.getpid()))  # copied by the children
    plans = (SimpleNamespace(path=PRIM),)
    tasks = [("shot.usda", 1001.0 + i, plans) for i in range(6)]
    pool = _LocalPool(2)
    try:
        with pytest.raises(DentFairRunError, match=r"^shot\.usda: prim /World/Geo/Body: "
                           r"frame 100\d: a worker process stopped abruptly"):
            list(pool.run(tasks, _exit_in_a_child, fresh=False))
    finally:
        pool.close()
    assert mp.active_children() == []


def test_a_dask_worker_lost_on_a_task_is_a_run_error_naming_file_and_frame():
    from types import SimpleNamespace

    from distributed import KilledWorker

    from dentfair_usd.errors import DentFairRunError
    from dentfair_usd.runner import _ChildTask

    class Lost:
        def result(self):
            raise KilledWorker("process_frame-1", "tcp://w:1", "died")

    task = ("shot.usda", 1012.0, (SimpleNamespace(path=PRIM),))
    with pytest.raises(DentFairRunError, match="shot.usda: prim /World/Geo/Body: frame 1012"):
        _ChildTask(Lost(), task, KilledWorker).result()


def test_local_workers_never_exceed_the_frames_asked_for():
    def req(**kw):
        return FixRequest(input="a.usda", output="o.usdc", **kw)

    assert local_workers(req(workers=8, frames=[1001.0, 1002.0])) == 2
    assert local_workers(req(workers=8, frames=[1001.0, 1001.0])) == 1  # one time code
    assert local_workers(req(workers=2, frames=[1001.0])) == 1
    assert local_workers(req(workers=3)) == 3  # the frames are not known yet
    assert local_workers(req(workers=4, scheduler="tcp://h:8786")) == 1


@pytest.fixture(scope="module")
def noisy_stage(tmp_path_factory):
    """A noisy neck (noise baked into the surface, 9 frames): every frame is denoised."""
    from dentfair_usd.core import cases

    case = cases.baked_noise(cases.make_case("neck_tri_noisy"))
    return write_mesh_stage(tmp_path_factory.mktemp("noisy") / "neck.usdc", case=case, frames=9)


def test_temporal_window_chunks_write_what_one_run_writes(noisy_stage, tmp_path):
    """A chunk computes the window's samples past its ends and writes only its own frames,
    the same bytes as one run over the shot, on 1 worker and on 2."""
    window = {"temporal_window": 2}
    whole = run_fix(FixRequest(input=str(noisy_stage), output=str(tmp_path / "all.usdc"),
                               overrides=window))
    assert whole.frames == 9 and [r["frame"] for r in whole.stats[PRIM]] == list(range(1001, 1010))
    full = _samples(tmp_path / "all.usdc")
    chunk_frames = [1004.0, 1005.0]
    for n in (1, 2):
        out = tmp_path / f"chunk{n}.usdc"
        seen: list[tuple[int, int]] = []
        summary = run_fix(FixRequest(input=str(noisy_stage), output=str(out), frames=chunk_frames,
                                     workers=n, overrides=window),
                          progress=lambda done, total, seen=seen: seen.append((done, total)))
        assert summary.frames == 2
        assert seen[-1] == (6, 6)  # 1002-1007 computed: two samples on each side
        assert [r["frame"] for r in summary.stats[PRIM]] == chunk_frames
        chunk = _samples(out)
        assert sorted(chunk) == chunk_frames
        assert all(chunk[t] == full[t] for t in chunk_frames)
    # At the shot's end the window is its last 2 K + 1 samples: the chunk reads 1005-1007 too.
    end_frames = [1008.0, 1009.0]
    seen = []
    run_fix(FixRequest(input=str(noisy_stage), output=str(tmp_path / "end.usdc"),
                       frames=end_frames, overrides=window),
            progress=lambda done, total: seen.append((done, total)))
    assert seen[-1] == (5, 5)
    end = _samples(tmp_path / "end.usdc")
    assert sorted(end) == end_frames and all(end[t] == full[t] for t in end_frames)


def test_soft_seed_confidences_are_read_over_the_window_as_fix_sequence_reads_them(
        tmp_path, monkeypatch):
    """The irregular saddle with baked noise finds its faint groove by a soft seed group on
    its first frames (confidences below 1): a run writes what ``DentFairer.fix_sequence``
    computes, each frame's fill scaled by the confidence read over its window, and a chunk
    writes the same bytes on 1 worker and on 2."""

    from dentfair_usd.core import DentFairer, cases, temporal
    from dentfair_usd.core.options import DentFairOptions

    case = cases.baked_noise(cases.make_case("irregular_noisy"))
    src = write_mesh_stage(tmp_path / "saddle.usdc", case=case, frames=7)
    window = {"temporal_window": 2}
    run_fix(FixRequest(input=str(src), output=str(tmp_path / "all.usdc"), overrides=window))
    full = _samples(tmp_path / "all.usdc")
    got = _points(tmp_path / "all.usdc")
    fairer = DentFairer(case.face_vertex_counts, case.face_vertex_indices,
                        case.topology.n_vertices, DentFairOptions(mode=case.mode, **window))
    frames = case.dented[:7].astype(np.float32)
    env = case.envelope.astype(np.float32)
    own = [fairer.analyse(p, env).confidence for p in frames]
    assert min(own) < 1.0 and own != [temporal.confidence_at(own, t, 2) for t in range(7)]
    want = fairer.fix_sequence(frames, env)
    # The same but for the rounding of the window's parts, which a run carries in float32.
    assert np.abs(got - want).max() < 1e-6
    monkeypatch.setattr(temporal, "confidence_at", lambda measured, t, k: measured[t])
    assert np.abs(fairer.fix_sequence(frames, env) - want).max() > 1e-3  # each frame's own
    monkeypatch.undo()
    for n in (1, 2):
        out = tmp_path / f"chunk{n}.usdc"
        run_fix(FixRequest(input=str(src), output=str(out), frames=[1003.0], workers=n,
                           overrides=window))
        assert _samples(out) == {1003.0: full[1003.0]}


def test_a_fast_dent_s_fill_reach_is_read_as_fix_sequence_reads_it(tmp_path, monkeypatch):
    """A noisy neck whose groove migrates over 8 frames moves more than a half-width a sample:
    its fills are averaged over the reach its speed allows (temporal.fill_reach), as
    ``DentFairer.fix_sequence`` averages them, and a chunk writes the bytes of one run on 1
    worker and on 2."""

    from dentfair_usd.core import DentFairer, cases, pipeline, temporal
    from dentfair_usd.core.options import DentFairOptions

    case = cases.bending_neck(noisy=True, n_frames=8)
    src = write_mesh_stage(tmp_path / "neck.usdc", case=case, frames=8)
    window = {"temporal_window": 2}
    run_fix(FixRequest(input=str(src), output=str(tmp_path / "all.usdc"), overrides=window))
    full = _samples(tmp_path / "all.usdc")
    got = _points(tmp_path / "all.usdc")
    fairer = DentFairer(case.face_vertex_counts, case.face_vertex_indices,
                        case.topology.n_vertices, DentFairOptions(mode=case.mode, **window))
    frames = case.dented.astype(np.float32)
    env = case.envelope.astype(np.float32)
    reaches = pipeline.fill_reaches([fairer.analyse(p, env) for p in frames], 2)
    assert sum(r is not None for r in reaches) >= 4
    want = fairer.fix_sequence(frames, env)
    assert np.abs(got - want).max() < 1e-6  # the window's parts are carried in float32
    monkeypatch.setattr(temporal, "fill_reach", lambda centres, t, k: None)
    assert np.abs(fairer.fix_sequence(frames, env) - want).max() > 1e-4  # the whole window
    monkeypatch.undo()
    for n in (1, 2):
        out = tmp_path / f"chunk{n}.usdc"
        run_fix(FixRequest(input=str(src), output=str(out), frames=[1004.0], workers=n,
                           overrides=window))
        assert _samples(out) == {1004.0: full[1004.0]}


def test_sub_frame_chunks_write_what_one_run_writes(noisy_stage, tmp_path):
    """The noisy neck's 9 samples as quarter frames 1001-1003 (a sublayer offset and scale):
    whole-frame chunks take every sample once, their window's context included, and write
    the bytes of one run."""
    from pxr import Sdf

    shot = Sdf.Layer.CreateNew(str(tmp_path / "shot.usda"))
    shot.subLayerPaths.append(str(noisy_stage))
    shot.subLayerOffsets[0] = Sdf.LayerOffset(1001 - 0.25 * 1001, 0.25)
    shot.Save()
    window = {"temporal_window": 2}
    run_fix(FixRequest(input=shot.identifier, output=str(tmp_path / "all.usdc"),
                       overrides=window))
    full = _samples(tmp_path / "all.usdc")
    assert sorted(full) == [1001 + 0.25 * k for k in range(9)]
    got = _chunked(shot.identifier, tmp_path, (([1001.0, 1002.0], 2), ([1003.0], 1)), window)
    assert got == full


def test_blended_frames_chunk_to_the_bytes_of_one_run(tmp_path):
    """Light noise (0.01 % of the neck's size) puts every frame in the blend band
    (0 < noise.noise_weight < 1): chunks, with their window's context, on 2 and 1 workers,
    still write one run's bytes."""
    from dataclasses import replace

    from dentfair_usd.core import cases

    case = cases.make_case("neck_quad")
    size = float(np.ptp(case.truth[0], axis=0).max())
    painted = (case.envelope > 0)[None, :, None]
    noisy = case.dented + np.random.default_rng(7).normal(0.0, 1e-4 * size,
                                                           case.dented.shape) * painted
    src = write_mesh_stage(tmp_path / "neck.usdc", case=replace(case, dented=noisy), frames=8)
    window = {"temporal_window": 2}
    weights = _noise_states_of_run(src, tmp_path / "all.usdc", window)
    assert len(weights) >= 8 and all(0.0 < w < 1.0 for w, _ in weights)
    full = _samples(tmp_path / "all.usdc")
    chunks = (([1001.0, 1002.0, 1003.0], 2), ([1004.0, 1005.0, 1006.0, 1007.0, 1008.0], 1))
    assert _chunked(src, tmp_path, chunks, window) == full


def test_a_shot_whose_noise_test_changes_its_mind_chunks_to_one_run(tmp_path):
    """The quad neck 3e4 from the origin, in float32: float32's steps read as light noise on
    its first 14 frames and not on the rest, so windows around frame 1015 mix averaged and
    plain clean frames. Chunks across that change, on 2 and 1 workers, write one run's bytes,
    and the written correction is no longer halved next to the change (residual 0.124 before,
    with this window of 2 samples on each side)."""
    from dataclasses import replace

    from dentfair_usd.core import cases, metrics

    case = cases.make_case("neck_quad")
    shift = 3e4 * np.array([1.0, 0.3, -0.2])
    stored = (case.dented + shift).astype(np.float32).astype(np.float64)
    src = write_mesh_stage(tmp_path / "far.usdc", case=replace(case, dented=stored), frames=20)
    window = {"temporal_window": 2}
    lights = [light for _, light in _noise_states_of_run(src, tmp_path / "all.usdc", window)]
    assert any(lights) and not all(lights)
    full = _samples(tmp_path / "all.usdc")
    chunks = (([1013.0, 1014.0, 1015.0], 2), ([1016.0, 1017.0], 1))
    assert _chunked(src, tmp_path, chunks, window) == {t: full[t] for t in
                                                       (1013.0, 1014.0, 1015.0, 1016.0, 1017.0)}
    fixed = np.stack([np.frombuffer(full[1001.0 + t], dtype=np.float32).reshape(-1, 3)
                      for t in range(20)]).astype(np.float64) - shift
    assert metrics.normal_residual_ratio(fixed, case.truth, stored - shift, case.envelope,
                                         case.topology) < 0.1


@pytest.mark.parametrize("name, n_frames, k, chunks", [
    # A full window of 5 samples; chunks on 2 and 1 workers.
    ("neck_quad", 9, 2, (([1001.0, 1002.0, 1003.0, 1004.0], 2), ([1005.0, 1006.0], 1),
                         ([1007.0, 1008.0, 1009.0], 2))),
    # A shot of 7 samples under K = 5: the pop test spans all 7 (K = 3).
    ("neck_tri", 7, 5, (([1001.0, 1002.0], 1), ([1003.0, 1004.0, 1005.0], 1),
                        ([1006.0, 1007.0], 1))),
])
def test_averaged_clean_corrections_chunk_to_the_bytes_of_one_run(tmp_path, monkeypatch, name,
                                                                  n_frames, k, chunks):
    """A clean shot whose corrections the window averages (the pop test forced on): chunks,
    with their context, write one run's bytes, which differ from the frames fixed alone."""
    from dentfair_usd.core import cases, temporal

    src = write_mesh_stage(tmp_path / "neck.usdc", case=cases.make_case(name), frames=n_frames)
    monkeypatch.setattr(temporal, "POP_RAMP", (-1.0, 0.0))  # any pop averages fully
    window = {"temporal_window": k}
    run_fix(FixRequest(input=str(src), output=str(tmp_path / "all.usdc"), overrides=window))
    run_fix(FixRequest(input=str(src), output=str(tmp_path / "alone.usdc"),
                       overrides={"temporal_window": 0}))
    full, alone = _samples(tmp_path / "all.usdc"), _samples(tmp_path / "alone.usdc")
    assert full.keys() == alone.keys() and any(full[t] != alone[t] for t in full)
    assert _chunked(src, tmp_path, chunks, window) == full


def test_a_chunk_averages_the_zones_one_run_averages(tmp_path, monkeypatch):
    """A clean shot's zones are averaged over the window (each grown by the half-width read
    around it): a chunk in the middle of a longer shot, which reads the samples past its
    context's own context for it, writes one run's bytes (with the pop test forced on, so
    that the context's fixes count); without the average they differ."""
    from dentfair_usd.core import cases, temporal

    src = write_mesh_stage(tmp_path / "neck.usdc", case=cases.make_case("neck_quad"),
                           frames=16)
    monkeypatch.setattr(temporal, "POP_RAMP", (-1.0, 0.0))  # any pop averages fully
    window = {"temporal_window": 2}
    run_fix(FixRequest(input=str(src), output=str(tmp_path / "all.usdc"), overrides=window))
    full = _samples(tmp_path / "all.usdc")
    got = _chunked(src, tmp_path, (([1008.0, 1009.0], 1),), window)
    assert got == {t: full[t] for t in (1008.0, 1009.0)}
    monkeypatch.setattr(temporal, "ZONE_WINDOW", 0)  # each frame's own zone
    run_fix(FixRequest(input=str(src), output=str(tmp_path / "own.usdc"), overrides=window))
    own = _samples(tmp_path / "own.usdc")
    assert any(own[t] != full[t] for t in (1008.0, 1009.0))


def test_each_samples_half_width_trend_is_read_once(tmp_path, monkeypatch):
    """The fix tasks read a sample's half-width trend once, for its zone and its own fix
    alike: one reading per analysed sample of a 12-frame shot."""
    from dentfair_usd.core import cases, temporal

    src = write_mesh_stage(tmp_path / "neck.usdc", case=cases.make_case("neck_quad"),
                           frames=12)
    calls = []
    original = temporal.half_widths_at
    monkeypatch.setattr(temporal, "half_widths_at",
                        lambda *a: calls.append(a[1]) or original(*a))
    run_fix(FixRequest(input=str(src), output=str(tmp_path / "out.usdc"),
                       overrides={"temporal_window": 2}))
    assert len(calls) == 12


def test_temporal_window_averages_the_noisy_fill_and_reports_the_written_correction(
        noisy_stage, tmp_path):
    from pxr import Sdf

    plain = run_fix(FixRequest(input=str(noisy_stage), output=str(tmp_path / "plain.usdc"),
                               overrides={"temporal_window": 0}))
    windowed = run_fix(FixRequest(input=str(noisy_stage), output=str(tmp_path / "win.usdc"),
                                  overrides={"temporal_window": 3}))
    a, b = _samples(tmp_path / "plain.usdc"), _samples(tmp_path / "win.usdc")
    assert a.keys() == b.keys() and all(a[t] != b[t] for t in a)
    assert [r["n_seeds"] for r in windowed.stats[PRIM]] == [r["n_seeds"] for r in plain.stats[PRIM]]
    layer = Sdf.Layer.FindOrOpen(str(tmp_path / "win.usdc"))
    source = Sdf.Layer.FindOrOpen(str(noisy_stage))
    ap = Sdf.Path(PRIM + ".points")
    for row in windowed.stats[PRIM]:
        t = row["frame"]
        got = np.asarray(layer.QueryTimeSample(ap, t), dtype=np.float64)
        inp = np.asarray(source.QueryTimeSample(ap, t), dtype=np.float64)
        assert row["max_correction"] == pytest.approx(np.linalg.norm(got - inp, axis=1).max())


def test_temporal_window_leaves_a_clean_mesh_as_each_frame_fixes_it(tmp_path):
    """Nothing is averaged where nothing is denoised and a clean shot's corrections do not
    pop: a chunk's frame is the core's fix of it with the dent's half-width read over the
    window (the trend of the half-widths of its window and of its context's) and its zone
    averaged over the window (each sample's grown by its own trend), bit for bit."""
    from dentfair_usd.core import DentFairer, cases
    from dentfair_usd.core.options import DentFairOptions
    from dentfair_usd.core.temporal import half_width_trends, zone_average

    case = cases.make_case("neck_tri")
    src = write_mesh_stage(tmp_path / "neck.usdc", case=case, frames=7)
    plain = run_fix(FixRequest(input=str(src), output=str(tmp_path / "a.usdc"),
                               overrides={"temporal_window": 0}))
    win = run_fix(FixRequest(input=str(src), output=str(tmp_path / "b.usdc"),
                             frames=[1003.0], overrides={"temporal_window": 2}))
    assert plain.stats[PRIM][2]["n_seeds"] > 0 and plain.stats[PRIM][2]["max_correction"] > 0
    fairer = DentFairer(case.face_vertex_counts, case.face_vertex_indices,
                        case.topology.n_vertices,
                        DentFairOptions(mode=case.mode, temporal_window=2))
    frames = case.dented[:7].astype(np.float32)
    env = case.envelope.astype(np.float32)
    # 1003's window is 1001-1005, their windows reach 1001-1007 (a shot's end: 2 K inward).
    analyses = [fairer.analyse(p, env) for p in frames]
    widths = half_width_trends([a.half_widths for a in analyses], 2)
    assert widths[2][0] is not None and widths[2][0] != fairer.half_widths(frames[2], env)[0]
    zones = [fairer.zone(env, a, w) for a, w in zip(analyses[:5], widths, strict=False)]
    zone = zone_average(zones, 2, 2)
    assert not np.array_equal(zone.membership, zones[2].membership)
    own = fairer.fix(frames[2], env, widths[2], zone=zone).points.astype(np.float32)
    assert _samples(tmp_path / "b.usdc")[1003.0] == own.tobytes()
    assert win.stats[PRIM][0]["n_seeds"] == plain.stats[PRIM][2]["n_seeds"]


def test_context_frames_carry_the_window_parts(noisy_stage, tmp_path):
    """A context sample gives the window its parts on the painted rows: a clean frame its whole
    correction, a denoised one its fill; where the fix gives none (the explicit sweeps) it is
    not computed."""
    from dentfair_usd.core import cases
    from dentfair_usd.usd.reading import open_stage, plan_meshes

    src = write_mesh_stage(tmp_path / "shot.usda", case=cases.make_case("neck_tri"), frames=3)

    (clean,) = plan_meshes(open_stage(src), overrides={"temporal_window": 1})
    (out,) = process_frame(str(src), 1002.0, (clean,), (clean.path,))
    assert out.points is None and out.fill is None
    assert out.steady.shape == out.normals.shape == (out.rows.size, 3)
    assert np.abs(out.steady).max() > 0
    (explicit,) = plan_meshes(open_stage(src), overrides={"temporal_window": 1,
                                                          "iterations": 5})
    (out,) = process_frame(str(src), 1002.0, (explicit,), (explicit.path,))
    assert out.points is None and out.fill is None and out.steady is None and out.normals is None
    (noisy,) = plan_meshes(open_stage(noisy_stage), overrides={"temporal_window": 1})
    (out,) = process_frame(str(noisy_stage), 1002.0, (noisy,), (noisy.path,))
    rows = out.rows
    assert 0 < rows.size < noisy.n_points  # the painted rows only
    assert out.points is None and out.fill.shape == out.normals.shape == (rows.size, 3)
    assert np.abs(out.fill).max() > 0 and out.steady is None


def test_shared_queues_one_task_for_a_starting_child():
    # A child still starting gets one task queued (none more until it is ready), and the
    # results still come out in order.
    state = {"ready": 0}
    who = {}

    class Queued(_Later):  # a starting child cannot finish a task before it is ready
        def done(self):
            return bool(state["ready"]) and super().done()

    def submit(task):
        who[task] = "child"
        return Queued(task, 3)

    def compute(task):
        who[task] = "here"
        if task == 4:
            state["ready"] = 1  # the child has started by the time this frame is done
        return task

    out = list(_shared(list(range(12)), submit, compute, lambda: state["ready"], ahead=2,
                       limit=8, children=1))
    assert out == list(range(12))
    assert who[0] == "child"  # queued while the child starts
    assert [who[t] for t in (1, 2, 3, 4)] == ["here"] * 4  # one task only until it is ready
    assert list(who.values()).count("child") > 1  # then it is topped up


def test_shared_gives_the_children_a_task_made_while_they_ran_dry():
    # Making a task can take long (a fix task pulls the first pass, whose tasks may run in
    # this process): if the children finished what they held meanwhile, that task is theirs.
    futures, who = [], {}

    class Held(_Later):  # done only once the task after it has been made
        def done(self):
            return self.polls < 0

    def submit(task):
        who[task] = "child"
        futures.append(Held(task, 0))
        return futures[-1]

    def compute(task):
        who[task] = "here"
        return task

    def tasks():
        for t in range(8):
            if t == 5:  # a slow one: the children's tasks finish while it is made
                for f in futures:
                    f.polls = -1
            yield t

    out = list(_shared(tasks(), submit, compute, lambda: 1, ahead=2, limit=8, children=1))
    assert out == list(range(8))
    assert [who[t] for t in range(5)] == ["child", "child", "here", "here", "here"]
    assert who[5] == "child"  # the old rule computed it here, the children idle

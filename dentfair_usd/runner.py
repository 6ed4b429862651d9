"""Orchestration: the fix job, its executors (in-process, local processes, Dask) and progress.

Frames go to workers (this process and spawned children) that each open the stage by path
(USD objects do not pickle), build one :class:`~dentfair_usd.core.DentFairer` per mesh and
reuse it for every frame they get. Results come back as float32 arrays and are written by one
writer in frame order, so the output does not depend on the number of workers. With dentfair's
temporal window a first pass (:func:`measure_frame`) runs ``K + KZ`` samples ahead of the
fixes on the same workers: each fix takes the dent's half-width read over its window, its own
frame's analysis and, on a clean region, its zone averaged over ``KZ`` samples on each side,
read here from the analyses (:func:`zone_of`, :func:`_fix_tasks`). This module
imports no ``pxr`` at import time: a spawned worker must set ``PXR_WORK_THREAD_LIMIT`` before
``pxr`` loads.
"""

from __future__ import annotations

import os
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from . import __version__
from .frames import format_frames

if TYPE_CHECKING:  # the core is imported where it is used, not at import time
    from .core.pipeline import FrameResult

__all__ = [
    "FixRequest",
    "FrameOutput",
    "FixSummary",
    "run_fix",
    "run_merge",
    "process_frame",
    "measure_frame",
    "default_workers",
]

ProgressFn = Callable[[int, int], None]


@dataclass(frozen=True)
class FixRequest:
    """One ``dentfair fix`` run.

    Attributes
    ----------
    input, output : str
        Input stage; override layer to write (``.usdc``/``.usda``/``.usd``).
    prims : tuple of str
        Meshes to fix; empty: every mesh with ``DentFairAPI``.
    frames : list of float, optional
        Time codes; ``None``: every authored sample.
    overrides : dict
        ``DentFairOptions`` keywords from the command line (``None`` = not given).
    workers : int
        Processes computing frames: this one and ``workers - 1`` children; 1 runs in this
        process only.
    scheduler : str, optional
        Dask distributed scheduler address (needs the ``dask`` extra).
    composed : str, optional
        Also write a stage ``subLayers = [OVERRIDE, INPUT]`` here.
    report_dir : str, optional
        Also write ``report.json`` and ``report.html`` here.
    normals : str
        ``"carry"``: turn each mesh's authored normals with the fix (written beside the
        points); ``"keep"``: write only points, the normals stay as authored.
    """

    input: str
    output: str
    prims: tuple[str, ...] = ()
    frames: list[float] | None = None
    overrides: dict[str, Any] = field(default_factory=dict)
    workers: int = 1
    scheduler: str | None = None
    composed: str | None = None
    report_dir: str | None = None
    flush_bytes: int = 64 << 20
    normals: str = "carry"


@dataclass(frozen=True)
class FrameOutput:
    """One mesh at one frame, as sent back by a worker.

    Attributes
    ----------
    path : str
    time : float or None
        ``None``: the default value.
    points : (N, 3) float32
    n_seeds : int
    max_correction : float
        Largest displacement, in stage units.
    rms_correction : float
        RMS displacement over vertices with envelope > 0.
    moved : int
        Vertices that moved.
    rows : (R,) int, optional
        For a mesh with a temporal window: the painted rows (envelope > 0), which the next
        three give.
    fill, normals, source : (R, 3) float32, optional
        The fix's fill part and the input's normals (``None`` without a fill: nothing
        denoised), and the input; the writer averages the fills. A context sample of the
        window has no ``points`` and no ``source``.
    steady : (R, 3) float32, optional
        A clean frame's whole correction, which the writer's window averages where it pops
        (:func:`~dentfair_usd.core.temporal.steady_share`).
    """

    path: str
    time: float | None
    points: np.ndarray | None
    n_seeds: int
    max_correction: float
    rms_correction: float
    moved: int
    rows: np.ndarray | None = None
    fill: np.ndarray | None = None
    normals: np.ndarray | None = None
    source: np.ndarray | None = None
    steady: np.ndarray | None = None


@dataclass
class FixSummary:
    """What a fix run did; ``stats[mesh]`` lists per-frame figures in frame order."""

    input: str
    output: str
    composed: str | None
    report_dir: str | None
    frames: int
    stats: dict[str, list[dict[str, Any]]]
    settings: dict[str, dict[str, Any]]
    seconds: float
    normals: dict[str, str] = field(default_factory=dict)  # mesh -> what became of its normals
    coverage: dict[str, str] = field(default_factory=dict)  # mesh -> samples left out, if any

    @property
    def max_correction(self) -> float:
        return max((s["max_correction"] for v in self.stats.values() for s in v), default=0.0)


def default_workers() -> int:
    """One worker per CPU available to this process."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


# --- worker side ------------------------------------------------------------------------------

_STATE: dict[str, Any] = {"reader": None, "fairers": {}}
# One USD work thread and one BLAS thread per worker process (the processes are the
# parallelism), without the banner Tf prints when an env setting differs from its default.
# Two workers on two cores, 48 benchmark frames, three interleaved runs each: 9.1-9.3 s with
# the BLAS cap against 9.2-9.6 s without (an earlier set gave 7.3-8.2 against 8.7-9.1 s;
# the host drifts), so it guards against oversubscription more than it speeds up.
_WORKER_ENV = {"PXR_WORK_THREAD_LIMIT": "1", "TF_ENV_SETTING_ALERTS_ENABLED": "0",
               "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def _init_worker() -> None:
    """Process-pool initialiser: one USD work thread per process, schema registered, and the
    frame path's modules imported (about 0.6 s, paid while the parent plans the job)."""
    os.environ.update(_WORKER_ENV)
    import dentfair_usd.core.pipeline  # noqa: F401  (the package's names load lazily)
    import dentfair_usd.usd  # noqa: F401  (registers DentFairAPI before any stage opens)
    import dentfair_usd.usd.reading  # noqa: F401


def _ready() -> None:
    """No-op task: submitting one per worker makes the pool start every process at once."""


def _reader(input_path: str):
    from .usd.reading import FrameReader

    r = _STATE["reader"]
    if r is None or r.input_path != input_path:
        r = FrameReader(input_path)
        _STATE["reader"] = r
        _STATE["fairers"] = {}
    return r


def _fairer(reader: Any, plan: Any) -> Any:
    """This process's ``DentFairer`` of ``plan``'s mesh, built on first use."""
    from .core import DentFairer

    key = (plan.path, plan.options, plan.left_handed)
    fairer = _STATE["fairers"].get(key)
    if fairer is None:
        counts, indices = reader.topology(plan)
        fairer = DentFairer(counts, indices, plan.n_points, plan.options,
                            left_handed=plan.left_handed)
        _STATE["fairers"][key] = fairer
    return fairer


HalfWidths = tuple[float | None, float | None]


def measure_frame(input_path: str, t: float | None, plans: Sequence[Any]
                  ) -> list[tuple[str, Any]]:
    """The first pass of a job with a temporal window: every mesh of ``plans`` at time ``t``
    up to its fill (``DentFairer.analyse``: the noise test, steps 1-2 and the dent's
    half-widths, or None); runs in a worker (or in process)."""
    reader = _reader(input_path)
    out = []
    for plan in plans:
        pts, env = reader.read(plan, t)
        out.append((plan.path, _fairer(reader, plan).analyse(pts, env)))
    return out


def zone_of(input_path: str, plan: Any, t: float | None, analysis: Any,
            half_widths: HalfWidths) -> Any:
    """The dent's zone of ``plan``'s mesh at ``t`` grown by ``half_widths``, from the first
    pass's ``analysis`` and the envelope (``DentFairer.zone``); computed where the fix tasks
    are made, in this process."""
    if analysis is None:
        return None
    reader = _reader(input_path)
    return _fairer(reader, plan).zone(reader.envelope(plan, t), analysis, half_widths)


def process_frame(input_path: str, t: float | None, plans: Sequence[Any],
                  context: Sequence[str] = (),
                  first_pass: dict[str, tuple[HalfWidths, Any, Any]] | None = None
                  ) -> list[FrameOutput]:
    """Fix every mesh of ``plans`` at time ``t``; runs in a worker (or in process).

    For the meshes named in ``context``, ``t`` is only a sample of their temporal window:
    their output carries the window's parts and normals, no points, and where the fix would
    give none (``DentFairer.windowed``) it is not computed at all. ``first_pass`` holds, for
    the meshes it names, the dent's half-widths read over the window
    (:func:`~dentfair_usd.core.temporal.half_width_trend`) that their zone grows by, this
    frame's analysis from the first pass (:func:`measure_frame`), which the fix does not
    repeat, and the zone averaged over the window
    (:func:`~dentfair_usd.core.temporal.zone_average`, or None).

    The stage and each mesh's ``DentFairer`` are cached per process and reused across frames.
    """
    reader = _reader(input_path)
    out = []
    for plan in plans:
        fairer = _fairer(reader, plan)
        widths, analysis, zone = (first_pass or {}).get(plan.path, ((None, None), None, None))
        pts, env = reader.read(plan, t)
        rows = np.flatnonzero(env > 0)
        if plan.path in context:
            res = (fairer.fix(pts, env, widths, analysis, zone) if fairer.windowed(env)
                   else None)
            out.append(FrameOutput(plan.path, t, None, 0, 0.0, 0.0, 0, rows=rows,
                                   **({} if res is None else _window_parts(res, rows))))
            continue
        res = fairer.fix(pts, env, widths, analysis, zone)
        fixed = res.points.astype(np.float32)
        painted = pts[rows]
        window = {}
        if plan.options.temporal_window > 0:
            window = dict(_window_parts(res, rows), source=painted.astype(np.float32),
                          rows=rows)
        _, rms, moved = _movement(fixed[rows], painted)
        out.append(FrameOutput(plan.path, t, fixed, int(res.n_seeds), float(res.max_correction),
                               rms, moved, **window))
    return out


def _window_parts(res: FrameResult, rows: np.ndarray) -> dict[str, np.ndarray | None]:
    """A ``FrameResult``'s parts for the temporal window, on the painted ``rows``."""
    return dict(fill=_rows_f32(res.fill, rows), normals=_rows_f32(res.fill_normals, rows),
                steady=_rows_f32(res.steady, rows))


def _rows_f32(a: np.ndarray | None, rows: np.ndarray) -> np.ndarray | None:
    return None if a is None else a[rows].astype(np.float32)


def _movement(fixed: np.ndarray, source: np.ndarray) -> tuple[float, float, int]:
    """Largest and RMS displacement of the painted rows ``fixed`` from ``source`` (the others
    do not move), and how many of them moved."""
    delta = np.linalg.norm(fixed.astype(np.float64) - source, axis=1)
    rms = float(np.sqrt(np.mean(delta**2))) if delta.size else 0.0
    return float(delta.max(initial=0.0)), rms, int(np.count_nonzero(delta))


# --- executors --------------------------------------------------------------------------------

Task = tuple  # the arguments of one process_frame or measure_frame call


@contextmanager
def _fresh_state() -> Iterator[None]:
    """This process's stage and fairer cache, empty for one run and emptied after it: a stage
    kept from an earlier run in this process could be stale."""
    _STATE.update(reader=None, fairers={})
    try:
        yield
    finally:
        _STATE.update(reader=None, fairers={})


def _in_process(tasks: Iterable[Task], fn: Callable[..., Any], fresh: bool = True
                ) -> Iterator[Any]:
    with _fresh_state() if fresh else nullcontext():
        for task in tasks:
            yield fn(*task)


# Children started before the stage is planned, when the number of frames is not known yet;
# the rest start once it is (``_LocalPool.fit``). Up to 4 cores everything overlaps the
# parent's set-up as before; on a many-core node a short all-samples job no longer spawns a
# child per core (measured: an idle child holds about 140 MB once imported).
PRESTART_CHILDREN = 3


class _Children:
    """One ``ProcessPoolExecutor`` of spawned children and the ``_ready`` probe of each."""

    def __init__(self, n: int) -> None:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        self.size = n
        # Spawned children copy os.environ at start: set the limits before they import numpy
        # and pxr (the initialiser sets them too, for start methods that fork).
        old = {k: os.environ.get(k) for k in _WORKER_ENV}
        os.environ.update(_WORKER_ENV)
        try:
            self.executor = ProcessPoolExecutor(max_workers=n, mp_context=mp.get_context("spawn"),
                                                initializer=_init_worker)
            # The pool spawns a process per submission while none is idle; a child that has
            # run its no-op is ready for frames.
            self.started = [self.executor.submit(_ready) for _ in range(n)]
        finally:
            for k, v in old.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        self.queued: list[Any] = []  # futures of tasks handed to this group, not yet done
        self.sent = 0  # tasks handed to this group

    def ready(self) -> int:
        return sum(f.done() for f in self.started)

    def spare(self, ahead: int) -> float:
        """Room left before each ready child holds ``ahead`` tasks and each starting one 1."""
        self.queued = [f for f in self.queued if not f.done()]
        up = self.ready()
        return (ahead * up + (self.size - up) - len(self.queued)) / self.size


class _LocalPool:
    """``workers - 1`` child processes, started as soon as the job knows it needs them; this
    process computes frames too (see :func:`_shared`), so ``workers`` processes compute.

    ``run_fix`` creates it before it opens and plans the stage, with up to
    ``PRESTART_CHILDREN`` children, so their start-up (interpreter and imports) overlaps the
    parent's own set-up instead of following it, and the parent's first frames overlap what is
    left of it. Once the job's tasks are known, :meth:`fit` starts the rest, but no more than
    the tasks can use.
    """

    AHEAD = 2  # tasks kept queued on each ready child

    def __init__(self, workers: int, prestart: int = PRESTART_CHILDREN) -> None:
        self.wanted = workers - 1
        self._groups: list[_Children] = []
        self._grow(min(self.wanted, prestart))

    @property
    def children(self) -> int:
        """Children started so far."""
        return sum(g.size for g in self._groups)

    @property
    def sent(self) -> int:
        """Tasks handed to the children."""
        return sum(g.sent for g in self._groups)

    def _grow(self, n: int) -> None:
        if n > 0:
            self._groups.append(_Children(n))

    def fit(self, n_tasks: int) -> None:
        """Start the children still wanted that ``n_tasks`` tasks can use: one for each task
        beyond the one this process starts on."""
        self._grow(min(self.wanted, n_tasks - 1) - self.children)

    def executor(self, group: int = 0) -> Any:
        """The ``ProcessPoolExecutor`` of one group of children (for tests and probes)."""
        return self._groups[group].executor

    def ready(self) -> int:
        """How many children have started (imports done)."""
        return sum(g.ready() for g in self._groups)

    def submit(self, fn: Callable[..., Any], *args: Any) -> _ChildTask:
        """``fn(*args)`` (a :func:`process_frame` or :func:`measure_frame` task) on the group
        of children with the most room."""
        from concurrent.futures.process import BrokenProcessPool

        group = max(self._groups, key=lambda g: g.spare(self.AHEAD))
        try:
            fut = group.executor.submit(fn, *args)
        except BrokenProcessPool:  # a child of the group died on an earlier task
            raise _ChildTask.died(args) from None
        group.queued.append(fut)
        group.sent += 1
        return _ChildTask(fut, args)

    def run(self, tasks: Iterable[Task], fn: Callable[..., Any] = process_frame,
            fresh: bool = True) -> Iterator[Any]:
        """Results of ``fn(*task)`` for ``tasks`` in order, computed by the children and by
        this process (with this process's stage and fairers emptied first where ``fresh``)."""
        with _fresh_state() if fresh else nullcontext():
            yield from _shared(tasks, lambda task: self.submit(fn, *task),
                               lambda task: fn(*task), self.ready,
                               ahead=self.AHEAD, limit=4 * (self.children + 1),
                               children=self.children)

    def close(self) -> None:
        """Cancel what is queued and wait for the processes to exit."""
        for g in self._groups:
            g.executor.shutdown(wait=True, cancel_futures=True)


class _ChildTask:
    """A task handed to another process: its future, whose ``result`` tells the task's file
    and frame if that process died on it (killed by a signal or for memory) instead of
    raising the executor's bare exception for it (``lost``: the local pool's
    ``BrokenProcessPool``, Dask's ``KilledWorker``)."""

    def __init__(self, future: Any, task: Task, lost: type[BaseException] | None = None
                 ) -> None:
        if lost is None:
            from concurrent.futures.process import BrokenProcessPool as lost
        self.future, self.task, self.lost = future, task, lost

    @staticmethod
    def died(task: Task) -> Exception:
        from .errors import DentFairRunError

        input_path, t, plans = task[:3]
        return DentFairRunError(
            "a worker process stopped abruptly (killed by a signal, or by the system for "
            "memory); nothing was written. Run again, with fewer --workers if memory is short",
            file=input_path, prim=plans[0].path if len(plans) == 1 else None,
            frame=float("nan") if t is None else t)

    def done(self) -> bool:
        return self.future.done()

    def cancel(self) -> bool:
        return self.future.cancel()

    def result(self) -> Any:
        try:
            return self.future.result()
        except self.lost:
            raise self.died(self.task) from None


class _Computed:
    """A task this process ran: its result, or the error it raised (re-raised in order)."""

    def __init__(self, compute: Callable[[Task], Any], task: Task) -> None:
        self.error: BaseException | None = None
        try:
            self.value = compute(task)
        except Exception as exc:  # re-raised by result(), in frame order
            self.error = exc

    def done(self) -> bool:
        return True

    def result(self) -> Any:
        if self.error is not None:
            raise self.error
        return self.value

    def cancel(self) -> bool:
        return False


def _shared(tasks: Iterable[Task], submit: Callable[[Task], Any], compute: Callable[[Task], Any],
            ready: Callable[[], int], ahead: int, limit: int, children: int = 0,
            ) -> Iterator[Any]:
    """Run ``tasks`` on child processes and in this process; yield results in task order.

    Each ready child (``ready()`` of the ``children``) is kept ``ahead`` tasks deep through
    ``submit`` (which returns a future); between top-ups this process takes the next task
    itself with ``compute``, unless the children have room again once it is made (making a
    fix task can run first-pass tasks here: on the speed benchmark's 2 workers the child
    then sat idle 0.32-0.74 s of a run, 0.19-0.30 s since). A child still starting is given
    one task, queued, so it starts on it as soon as its imports are done rather than when
    this process next looks up from a frame (the first frame, with the mesh's set-up, takes
    about 0.6 s on the speed benchmark: the child had sat idle that long). At most ``limit``
    results are held, whatever the length of the shot. An error is raised when its task's
    turn comes, so the first bad frame is the one reported.
    """
    pending: deque = deque()
    it = iter(tasks)
    left = True

    def room() -> bool:
        """Whether the children hold fewer tasks than they should."""
        busy = sum(not p.done() for p in pending)  # a _Computed is always done
        up = ready()
        return busy < ahead * up + max(children - up, 0)

    try:
        while True:
            while pending and pending[0].done():
                yield pending.popleft().result()
            if left:
                while room() and len(pending) < limit:
                    task = next(it, None)
                    if task is None:
                        left = False
                        break
                    pending.append(submit(task))
            if left and len(pending) < limit:
                task = next(it, None)
                if task is None:
                    left = False
                elif room():
                    # Making the task took a while (it pulled another stream whose tasks ran
                    # here) and the children ran dry meanwhile: theirs, not this process's.
                    pending.append(submit(task))
                    continue
                else:
                    pending.append(_Computed(compute, task))
                    left = pending[-1].error is None  # after an error, only drain
                    continue
            if not pending:
                return
            yield pending.popleft().result()  # nothing to take: wait for the oldest
    finally:
        for fut in pending:
            fut.cancel()


def _dask(tasks: Iterable[Task], address: str, fn: Callable[..., Any], fresh: bool = True
          ) -> Iterator[Any]:
    """Results of ``fn(*task)`` computed on a Dask cluster, in order (this process's stage and
    fairers, which the fix tasks' zones are computed with, emptied first where ``fresh``)."""
    from .usd.errors import DentFairInputError

    try:
        from distributed import Client, KilledWorker
    except ImportError:
        raise DentFairInputError(
            "--scheduler needs Dask distributed: pip install 'dentfair-usd[dask]'"
        ) from None
    try:
        client = Client(address, timeout="20s")
    except (OSError, TimeoutError) as exc:
        raise DentFairInputError(f"cannot reach the Dask scheduler {address!r}: {exc}") from None
    try:
        n = max(1, len(client.scheduler_info().get("workers", {})))
        with _fresh_state() if fresh else nullcontext():
            yield from _windowed(
                tasks, lambda task: _ChildTask(client.submit(fn, *task, pure=False), task,
                                               KilledWorker), 2 * n)
    finally:
        client.close()


def _windowed(tasks: Iterable[Task], submit: Callable[[Task], Any],
              window: int) -> Iterator[list[FrameOutput]]:
    """Keep at most ``window`` tasks in flight; yield results in submission (frame) order, so
    memory holds a bounded number of frames whatever the length of the shot."""
    pending: deque = deque()
    it = iter(tasks)
    try:
        for task in it:
            pending.append(submit(task))
            if len(pending) >= window:
                yield pending.popleft().result()
        while pending:
            yield pending.popleft().result()
    finally:
        for fut in pending:
            fut.cancel()


def _executor(tasks: Iterable[Task], pool: _LocalPool | None, scheduler: str | None,
              fn: Callable[..., Any], fresh: bool = True) -> Iterator[Any]:
    """Results of ``fn(*task)`` for ``tasks``, in order; ``fresh`` is false for a stream run
    inside another's (the first pass inside the fixes')."""
    if scheduler:
        return _dask(tasks, scheduler, fn, fresh)
    if pool is None:
        return _in_process(tasks, fn, fresh)
    return pool.run(tasks, fn, fresh)


def _time_order(t: float | None) -> tuple[bool, float]:
    """Sort key of time codes: the default time (None) first."""
    return t is not None, t or 0.0


def _fix_tasks(input_path: str, plans: Sequence[Any], by_time: dict[float | None, list],
               times: list[float | None], pool: _LocalPool | None, scheduler: str | None,
               reaches: dict[str, dict[float | None, float]] | None = None,
               ) -> Iterator[Task]:
    """The fix tasks in time order, the first pass streamed ahead of them.

    With the dentfair method and a temporal window of ``K`` samples a mesh's zone grows by
    the dent's half-width read over the window, and is averaged over the ``KZ`` samples on
    each side (:func:`~dentfair_usd.core.temporal.zone_window`). The first pass analyses every
    sample these windows reach (:func:`measure_frame` on the fixed samples and
    ``MeshPlan.measure``); as soon as a sample's window is analysed, this process reads its
    zone (:func:`zone_of`) grown by the Theil-Sen line of the window's half-widths at it
    (:func:`~dentfair_usd.core.temporal.half_widths_at`), and a fix task is made once the
    zones within ``KZ`` of its sample are read, with its half-widths, its own analysis (which
    it does not repeat, its seed confidence and its denoised fix's diffusion tensors read
    over its window: :func:`~dentfair_usd.core.temporal.confidence_at`, ``tensor_average``)
    and the average of those zones
    (:func:`~dentfair_usd.core.temporal.zone_average`). A kept frame's fill reach, read from
    the dent's speed over its window (:func:`~dentfair_usd.core.temporal.fill_reach`), goes
    to ``reaches[mesh][time]`` for the writer's window where it has one. A chunk analyses the
    same windows as one run over the shot, so it fixes its frames with the same half-widths,
    confidences, zones and reaches. About ``K + KZ`` samples' analyses (and the first pass's
    queue) and ``2 KZ + 1`` zones are held at once, and the tensors and dent centres of about
    ``2 K + KZ + 1`` denoised samples (72 bytes a region vertex each, and four floats); the
    half-widths and confidences, three floats a sample, of the whole run.
    """
    from .core.temporal import (
        confidence_at,
        fill_reach,
        half_widths_at,
        tensor_average,
        zone_average,
        zone_window,
    )

    def task(t: float | None, first: dict) -> Task:
        return (input_path, t, tuple(by_time[t]),
                tuple(p.path for p in by_time[t] if t in p.context), first)

    reading = [p for p in plans if p.options.method == "dentfair"
               and p.options.temporal_window > 0]
    if not reading:
        yield from (task(t, {}) for t in times)
        return
    on: dict[float | None, list] = {}
    for plan in reading:
        for t in (*plan.times, *plan.context, *plan.measure):
            on.setdefault(t, []).append(plan)
    first_times = sorted(on, key=_time_order)
    samples = {p.path: sorted({*p.times, *p.context, *p.measure}, key=_time_order)
               for p in reading}
    where = {path: {t: i for i, t in enumerate(ts)} for path, ts in samples.items()}
    index = {t: i for i, t in enumerate(first_times)}
    stream = zip(first_times, _executor([(input_path, t, tuple(on[t])) for t in first_times],
                                        pool, scheduler, measure_frame, fresh=False),
                 strict=True)
    measured = -1  # the index in first_times analysed up to
    widths: dict[str, dict[float | None, HalfWidths]] = {p.path: {} for p in reading}
    confidences: dict[str, dict[float | None, float | None]] = {p.path: {} for p in reading}
    # A denoised fix's diffusion tensors, per sample not yet behind every later fix's window.
    tensors: dict[str, dict[float | None, np.ndarray | None]] = {p.path: {} for p in reading}
    keys: dict[str, dict[float | None, int | None]] = {p.path: {} for p in reading}  # regions
    centres: dict[str, dict[float | None, Any]] = {p.path: {} for p in reading}  # dent_centre
    fixed = {(p.path, t) for p in reading for t in (*p.times, *p.context)}
    zoned = set()  # the samples whose zone a fix averages: the fixed ones and their neighbours
    for plan in reading:
        ts, kz = samples[plan.path], zone_window(plan.options.temporal_window)
        for t in (*plan.times, *plan.context):
            i = where[plan.path][t]
            zoned.update((plan.path, ts[j])
                         for j in range(max(0, i - kz), min(len(ts), i + kz + 1)))
    kept: dict[tuple[str, float | None], Any] = {}  # analyses not yet used up
    # Per mesh and sample: the half-widths' trend there and the zone grown by it.
    zones: dict[str, dict[float | None, tuple[HalfWidths, Any]]] = {p.path: {} for p in reading}

    def around(plan: Any, j: int, readings: dict) -> tuple[list, int, int]:
        """The window's readings around sample ``j``, ``j``'s place in them, and ``K``."""
        ts, k = samples[plan.path], plan.options.temporal_window
        lo, hi = max(0, j - k), min(len(ts), j + k + 1)
        return [readings[plan.path][ts[x]] for x in range(lo, hi)], j - lo, k

    def trend(plan: Any, j: int) -> HalfWidths:
        return half_widths_at(*around(plan, j, widths))

    def confidence(plan: Any, j: int) -> float | None:
        return confidence_at(*around(plan, j, confidences))

    for t in times:
        mine = [p for p in by_time[t] if p.path in widths]
        need = index.get(t, -1)
        for plan in mine:
            ts, i, k = samples[plan.path], where[plan.path][t], plan.options.temporal_window
            need = max(need, index[ts[min(i + zone_window(k) + k, len(ts) - 1)]])
        while measured < need:
            at, outputs = next(stream)
            measured = index[at]
            for path, analysis in outputs:
                widths[path][at] = (None, None) if analysis is None else analysis.half_widths
                confidences[path][at] = None if analysis is None else analysis.confidence
                tensors[path][at] = None if analysis is None else analysis.tensors
                keys[path][at] = None if analysis is None else analysis.region_key
                centres[path][at] = None if analysis is None else analysis.dent_centre
                if (path, at) in zoned:  # every fixed sample is in its own window
                    kept[path, at] = analysis
        first = {}
        for plan in mine:
            ts, i = samples[plan.path], where[plan.path][t]
            kz = zone_window(plan.options.temporal_window)
            lo, hi = max(0, i - kz), min(len(ts), i + kz + 1)
            read = zones[plan.path]
            for s in [s for s in read if where[plan.path][s] < lo]:  # behind every later fix
                del read[s]
            for j in range(lo, hi):
                s = ts[j]
                if s not in read:  # its half-widths' trend, and the zone grown by it
                    a = (kept.get((plan.path, s)) if (plan.path, s) in fixed
                         else kept.pop((plan.path, s), None))
                    at = trend(plan, j)
                    read[s] = at, zone_of(input_path, plan, s, a, at)
            zone = zone_average([read[ts[j]][1] for j in range(lo, hi)], i - lo, kz)
            own = kept.pop((plan.path, t), None)
            if own is not None:  # its seed confidence and its tensors read over the window
                own = own.with_confidence(confidence(plan, i))
                if own.tensors is not None:
                    near, at_i, k = around(plan, i, tensors)
                    own = own.with_tensors(tensor_average(near, at_i, k, own.noisy.normals,
                                                          around(plan, i, keys)[0]))
            k = plan.options.temporal_window
            if reaches is not None and t in plan.times:
                reach = fill_reach(*around(plan, i, centres))
                if reach is not None:
                    reaches.setdefault(plan.path, {})[t] = reach
            for held in (tensors[plan.path], keys[plan.path], centres[plan.path]):
                for s in [s for s in held if where[plan.path][s] < i - k]:  # behind every later fix
                    del held[s]
            first[plan.path] = (read[t][0], own, zone)
        yield task(t, first)


# --- jobs -------------------------------------------------------------------------------------

def _settings_record(plans) -> dict[str, dict[str, Any]]:
    return {p.path: p.options.as_dict() for p in plans}


def local_workers(req: FixRequest) -> int:
    """Processes a local run uses: ``req.workers``, but no more than the frames asked for
    (one task per time code; ``None`` frames are known only once the stage is planned), and
    1 when a Dask scheduler computes."""
    if req.scheduler:
        return 1
    if req.frames is not None:
        return max(1, min(req.workers, len(set(req.frames))))
    return req.workers


def run_fix(req: FixRequest, progress: ProgressFn | None = None) -> FixSummary:
    """Run a fix job end to end; raises ``DentFairInputError`` for bad input (no output left).

    Returns
    -------
    FixSummary
    """
    from .errors import DentFairInputError  # not .usd: pxr loads after the workers start

    t0 = time.perf_counter()
    if req.workers < 1:
        raise DentFairInputError(f"--workers must be >= 1, got {req.workers}")
    if req.normals not in ("carry", "keep"):
        raise DentFairInputError(f"--normals must be carry or keep, got {req.normals!r}")
    # Local workers start first: their start-up overlaps opening and planning the stage.
    n = local_workers(req)
    pool = _LocalPool(n) if n > 1 else None
    try:
        return _fix(req, pool, progress, t0)
    finally:
        if pool is not None:
            pool.close()


def _fix(req: FixRequest, pool: _LocalPool | None, progress: ProgressFn | None,
         t0: float) -> FixSummary:
    from .usd.errors import DentFairInputError
    from .usd.reading import layer_files, open_stage, plan_meshes
    from .usd.writing import OverrideWriter, check_output_path, write_composed_stage

    stage = open_stage(req.input)
    input_path = stage.GetRootLayer().realPath or os.path.abspath(req.input)
    used = layer_files(stage)
    output = check_output_path(req.output, inputs=[input_path], used=used)
    composed = None
    if req.composed:
        composed = check_output_path(req.composed, inputs=[input_path], used=used,
                                     what="--stage")
        if composed == output:
            raise DentFairInputError("--stage must differ from the override layer (-o)",
                                     file=req.composed)
    plans = plan_meshes(stage, req.prims, req.frames, req.overrides,
                        carry_normals=req.normals == "carry")
    # One task per time code, holding every mesh sampled there (with the samples a temporal
    # window needs around them, computed but not written); the default time goes first.
    by_time: dict[float | None, list] = {}
    for plan in plans:
        for t in (*plan.times, *plan.context):
            by_time.setdefault(t, []).append(plan)
    times = sorted(by_time, key=_time_order)
    if pool is not None:
        pool.fit(len(times))
    reaches: dict[str, dict[float | None, float]] = {p.path: {} for p in plans}
    tasks = _fix_tasks(input_path, plans, by_time, times, pool, req.scheduler, reaches)
    stats: dict[str, list[dict[str, Any]]] = {p.path: [] for p in plans}
    settings = _settings_record(plans)
    written = [t for t in times if any(t in p.times for p in by_time[t])]  # in that order
    all_times = [t for t in written if t is not None]
    windows = {p.path: _MeshWindow(p, reaches[p.path]) for p in plans
               if p.options.temporal_window > 0}
    carriers = {p.path: _NormalsCarrier(stage, p, input_path) for p in plans if p.normals}
    with OverrideWriter(output, stage.GetRootLayer(), [p.path for p in plans],
                        req.flush_bytes) as writer:
        for done, outputs in enumerate(_executor(tasks, pool, req.scheduler, process_frame),
                                       1):
            for o in outputs:
                for w in (windows[o.path].outputs(o) if o.path in windows else [o]):
                    writer.set_points(w.path, w.time, w.points)
                    if w.path in carriers:
                        c = carriers[w.path]
                        writer.set_normals(w.path, c.name, w.time, c.carry(w.time, w.points))
                    stats[w.path].append({
                        "frame": w.time, "n_seeds": w.n_seeds,
                        "max_correction": w.max_correction,
                        "rms_correction": w.rms_correction, "moved": w.moved,
                    })
            if progress:
                progress(done, len(times))
        normals = {p.path: p.normals_note for p in plans if p.normals_note}
        writer.commit(_layer_record(input_path, all_times, settings, stats, normals))
    if composed:
        write_composed_stage(composed, output, stage)
    if req.report_dir:
        from .report import write_report

        write_report(req.report_dir, input_path, output, stats, settings)
    return FixSummary(req.input, output, composed, req.report_dir, len(written), stats,
                      settings, time.perf_counter() - t0, normals,
                      {p.path: p.coverage_note for p in plans if p.coverage_note})


class _NormalsCarrier:
    """Turns one mesh's authored normals with the fix, in the writing process (after the
    temporal window, on the points that are written): the input's points and normals at the
    frame are read from this process's stage, and only the moved region is recomputed."""

    def __init__(self, stage: Any, plan: Any, file: str) -> None:
        from .core.topology import MeshTopology
        from .usd.reading import read_topology

        self.prim = stage.GetPrimAtPath(plan.path)
        self.plan, self.file, self.name = plan, file, plan.normals
        counts, indices = read_topology(self.prim, plan.times[0])
        self.topo = MeshTopology(plan.n_points, counts, indices)

    def carry(self, t: float | None, points: np.ndarray) -> np.ndarray:
        """The normals to write at ``t`` for the written ``points`` ((N, 3) float32)."""
        from .core.normals import carry_normals
        from .usd.reading import read_normals, read_points

        p = self.plan
        before = read_points(self.prim, t, p.n_points, self.file)
        normals = read_normals(self.prim, self.name, p.normals_interpolation, t, p.n_points,
                               p.n_faces, self.topo.face_vertex_indices.size, self.file)
        return carry_normals(normals, p.normals_interpolation, before, points, self.topo)


class _MeshWindow:
    """A mesh's streaming temporal window (:class:`~dentfair_usd.core.temporal.TemporalWindow`)
    and what the writer needs of its kept frames until they come out of it."""

    def __init__(self, plan, reaches: dict[float | None, float] | None = None,  # noqa: ANN001
                 ) -> None:  # (plan: a MeshPlan)
        from .core.temporal import TemporalWindow

        self.window = TemporalWindow(sorted((*plan.times, *plan.context)), plan.times,
                                     plan.options.temporal_window)
        self.pending: dict[float | None, FrameOutput] = {}  # kept, not yet written
        # Kept frames' fill reaches (_fix_tasks), each set before its task is made.
        self.reaches = {} if reaches is None else reaches

    def outputs(self, o: FrameOutput) -> Iterator[FrameOutput]:
        """Push one frame; yield the kept frames it completes, filtered, in time order."""
        if o.points is not None:
            self.pending[o.time] = o
        for t, pts, changed in self.window.push(o.time, o.points, o.fill, o.normals, o.rows,
                                                o.steady, self.reaches.pop(o.time, None)):
            done = self.pending.pop(t)
            if not changed:  # nothing averaged: the frame as the worker fixed it
                yield done
                continue
            fixed = pts.astype(np.float32)
            top, rms, moved = _movement(fixed[done.rows], done.source)
            yield FrameOutput(o.path, t, fixed, done.n_seeds, top, rms, moved)


def _layer_record(input_path: str, times: list[float], settings: dict,
                  stats: dict[str, list[dict[str, Any]]],
                  normals: dict[str, str] | None = None) -> dict[str, Any]:
    """``customLayerData`` of an override: tool, version, input, frames, settings, the
    per-frame seed counts and corrections (for ``dentfair report``), and what became of each
    mesh's authored normals."""
    per_mesh = {}
    for path, rows in stats.items():
        per_mesh[path] = {
            "settings": settings[path],
            # A mesh without samples has one default-time row and no frames.
            "frames": [r["frame"] for r in rows if r["frame"] is not None],
            "nSeeds": [r["n_seeds"] for r in rows],
            "maxCorrection": [r["max_correction"] for r in rows],
        }
        if normals and path in normals:
            per_mesh[path]["normals"] = normals[path]
    return {"dentfair": {
        "tool": "dentfair-usd",
        "version": __version__,
        "input": input_path,
        "frames": format_frames(times) if times else "default",
        "meshes": per_mesh,
    }}


def _stage_name(record: dict[str, Any]) -> str:
    return os.path.basename(str(record.get("input", "")))


def run_merge(chunks: Sequence[str], output: str) -> str:
    """``dentfair merge``: join chunk override layers; their per-mesh records are combined.

    Every chunk must be a ``dentfair fix`` layer (it carries the ``dentfair`` record) of an
    input stage of the same file name, with the same settings for each mesh it shares with
    the others: a chunk left over from a run with other settings is refused rather than mixed
    in under the first chunk's record.
    """
    from .usd.errors import DentFairInputError
    from .usd.writing import check_output_path, copy_override_layers, open_layer

    if not chunks:
        raise DentFairInputError("merge needs at least one override layer")
    for c in chunks:
        if not os.path.isfile(c):
            raise DentFairInputError("override layer does not exist", file=c)
    out = check_output_path(output, inputs=list(chunks))
    meshes: dict[str, dict[str, Any]] = {}
    owner: dict[str, str] = {}  # mesh path -> the chunk its settings came from
    record: dict[str, Any] = {}
    first = ""
    for c in chunks:
        data = dict(open_layer(c).customLayerData.get("dentfair", {}))
        if not data:
            raise DentFairInputError(
                "not a dentfair override layer (no customLayerData dentfair record); merge "
                "joins the layers 'dentfair fix' wrote for frame chunks", file=c)
        if not record:
            record, first = {k: v for k, v in data.items() if k != "meshes"}, c
        elif _stage_name(data) != _stage_name(record):
            # By file name: farm nodes may each read a localised copy of the same stage.
            raise DentFairInputError(
                f"was fixed from {data.get('input')!r}, {first} from {record.get('input')!r}; "
                "chunks must come from the same input stage", file=c)
        for path, m in dict(data.get("meshes", {})).items():
            settings = dict(m.get("settings", {}))
            acc = meshes.setdefault(path, {"settings": settings,
                                           "frames": [], "nSeeds": [], "maxCorrection": []})
            if "normals" in m:
                acc.setdefault("normals", str(m["normals"]))
            owner.setdefault(path, c)
            if settings != acc["settings"]:
                diff = sorted(k for k in settings.keys() | acc["settings"].keys()
                              if settings.get(k) != acc["settings"].get(k))
                k = diff[0]
                raise DentFairInputError(
                    f"settings differ from {owner[path]}'s ({k} = {settings.get(k)!r} here, "
                    f"{acc['settings'].get(k)!r} there); chunks of one shot must be fixed with "
                    "the same settings", file=c, prim=path)
            for key in ("frames", "nSeeds", "maxCorrection"):
                acc[key] = list(acc[key]) + list(m.get(key, []))
    for m in meshes.values():  # frame order across chunks
        if len(m["frames"]) == len(m["nSeeds"]):
            order = np.argsort(np.asarray(m["frames"], dtype=float), kind="stable")
            for key in ("frames", "nSeeds", "maxCorrection"):
                m[key] = [m[key][i] for i in order]
    all_frames = sorted({f for m in meshes.values() for f in m["frames"]})
    if record or meshes:
        record = record | {"meshes": meshes, "frames": format_frames(all_frames) or "default"}
    return copy_override_layers(list(chunks), out,
                                custom_layer_data={"dentfair": record} if record else None)

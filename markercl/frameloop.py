"""The one frame loop: every job that walks a dataset frame pair by frame pair runs here.

``markercl solve`` and ``markercl detect`` are two :class:`FrameJob` objects; :func:`run_frames`
takes the frames of a source (:class:`markercl.frames.FrameSource`, or any iterator of items
with a ``frame`` name), cuts them into chunks of consecutive frames, processes the chunks in
worker processes (or in this one), and hands every outcome, in frame order, to ``emit`` (which
streams it to the output). What a frame needs of its predecessors is the prior:

**The prior rule.** A frame's prior is the LED selection of the most recent earlier frame whose
selection was ``ok``, if that frame is at most :data:`PRIOR_MAX_AGE` (3) frames back; frames
without an ``ok`` selection in between (a failed read, hidden LEDs, an ambiguous choice) do not
break it, three of them in a row do. The prior feeds the detector's ``temporal`` L/R rule and its
region of interest (``--roi``); a chunk of frames is processed in order, so the rule holds within
a chunk, and across the whole run when one process sees every frame (``workers == 1``, always so
for a job that asks for it: :attr:`FrameJob.sequential`, the ``temporal`` rule).

Videos (and any source that must decode in order) are decoded in this process as the chunks are
handed out; the pool's pipe holds them back while the workers are busy, so memory stays flat.
A worker ignores Ctrl-C: the main process stops the pool and keeps what was written.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import sys
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import Any, Protocol

from markercl.errors import MarkerclError

__all__ = ["PRIOR_MAX_AGE", "PriorTracker", "FrameJob", "run_frames", "n_workers"]

PRIOR_MAX_AGE = 3  # frames: how far back the last ok selection still serves as the prior


@dataclass
class PriorTracker:
    """The prior rule (module docstring): feed every frame's selection in order with :meth:`push`;
    :attr:`prior` is the next frame's prior."""

    max_age: int = PRIOR_MAX_AGE
    prior: Any = None  # markercl.detect.LedSelection
    _age: int = 0

    def push(self, selection: Any) -> None:
        """Record a processed frame's selection (``None`` for a frame that got none)."""
        if selection is not None and getattr(selection, "status", "") == "ok":
            self.prior, self._age = selection, 0
        self._age += 1
        if self._age > self.max_age:
            self.prior = None


class FrameJob(Protocol):
    """What is done to one frame, in a worker (picklable: it travels to the workers once).

    ``process`` gets the source's item and the prior (:class:`PriorTracker`) and returns the
    frame's outcome, which must have ``frame`` (its name) and ``selection`` (the detector's
    :class:`~markercl.detect.LedSelection`, or ``None``) and is sent back to the main process.
    """

    @property
    def sequential(self) -> bool:
        """The job needs every frame in order in one process (its prior must never restart)."""
        ...

    def process(self, item: Any, prior: Any) -> Any:
        """Process one item given the prior from the previous frame (``None`` at the start or after a failure)."""
        ...


_JOB: FrameJob | None = None


def _one_cv2_thread() -> None:
    """One OpenCV thread: parallelism is across frames. Called in the main process too before the
    pool forks: a process whose OpenCV thread pool is running forks children whose first OpenCV
    call waits for threads they do not have (a deadlock, seen when a program used OpenCV before)."""
    try:
        import cv2

        cv2.setNumThreads(1)
    except Exception:  # pragma: no cover - cv2 always present in practice
        pass


def load_kernels() -> bool:
    """Load markercl's compiled kernels now (:mod:`markercl._compiled`: compiled at the first call after
    installing the ``fast`` extra, about a minute once, then read from numba's cache in about a second),
    instead of at the first frame that needs them: a live loop calls this before its first
    :func:`markercl.pipeline.process_pair`; a batch run before forking its workers, which inherit them.

    Returns:
        True if every kernel is available (numba installed, ``MARKERCL_NUMBA`` not ``0``, each one
        compiled); False otherwise (the Python code then runs where a kernel is missing).
    """
    from markercl.camera import _load_rays_kernel
    from markercl.detect import _kernels
    from markercl.solver import _scalar

    got = (_scalar._load_compiled(), _scalar._load_refine(), _load_rays_kernel(), _kernels.load())
    return all(k is not None for k in got)


def _init_worker(job: FrameJob, compiled: bool | None = None) -> None:
    global _JOB
    _JOB = job
    _one_cv2_thread()
    from markercl import _compiled

    _compiled.set_compiled(compiled)


def _init_pool_worker(job: FrameJob, compiled: bool | None = None) -> None:
    """A pool worker: Ctrl-C is the main process's to handle (it stops the pool, keeping the rows
    written so far), so the workers ignore it instead of each printing a traceback."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _init_worker(job, compiled)


def _process_chunk(items: list, tracker: PriorTracker | None = None) -> list:
    """A chunk of consecutive frames, in order; ``tracker`` carries the prior from the frame before
    the chunk (a pool worker starts every chunk afresh)."""
    tracker = PriorTracker() if tracker is None else tracker
    out = []
    for item in items:
        res = _JOB.process(item, tracker.prior)
        tracker.push(getattr(res, "selection", None))
        out.append(res)
    return out


def n_workers(requested: int | None, n_tasks: int) -> int:
    """Worker processes for ``n_tasks`` frames: ``requested`` (``None``: all cores), at most one per frame.

    Raises:
        MarkerclError: ``requested`` below 1.
    """
    n = (os.cpu_count() or 1) if requested is None else requested
    if n < 1:
        raise MarkerclError(f"--workers must be at least 1, got {n}")
    return max(1, min(n, n_tasks))


def _chunks(items: Iterable, n: int) -> Iterator[list]:
    chunk: list = []
    for it in items:
        chunk.append(it)
        if len(chunk) == n:
            yield chunk
            chunk = []
    if chunk:
        yield chunk


def run_frames(
    items: Iterable,
    n_items: int,
    job: FrameJob,
    emit: Callable[[Any], None],
    *,
    workers: int | None = None,
    chunk: int = 8,
) -> int:
    """Process ``items`` (``n_items`` of them) with ``job`` and ``emit`` every outcome in order.

    Args:
        items: the frames to do, in order (a source's :meth:`~markercl.frames.FrameSource.frames`).
        n_items: how many there are (to size the chunks and the pool).
        job: see :class:`FrameJob`.
        emit: called in this process with each outcome, in frame order.
        workers: worker processes (``None``: all cores); 1 (or a sequential job) processes
            every frame here, with the prior carried across the whole run.
        chunk: frames per task at most; at least about four tasks per worker are made so that
            short runs use every worker.

    Returns:
        The number of worker processes used.
    """
    nw = 1 if job.sequential else n_workers(workers, n_items)
    size = max(1, min(chunk, -(-n_items // (4 * nw))))
    from markercl import _compiled

    # the compiled kernels only where they pay for numba's import (a long run; MARKERCL_NUMBA decides)
    compiled = _compiled.batch_choice(n_items / nw)
    before = _compiled.set_compiled(compiled)
    try:
        if nw <= 1:
            _init_worker(job, compiled)
            tracker = PriorTracker()  # one process sees every frame in order: the prior is never restarted
            for ch in _chunks(items, size):
                for res in _process_chunk(ch, tracker):
                    emit(res)
            return 1
        _one_cv2_thread()
        if compiled is not False:  # loaded once here: forked workers inherit them
            load_kernels()
        ctx = mp.get_context("fork" if sys.platform.startswith("linux") else "spawn")
        with ctx.Pool(nw, initializer=_init_pool_worker, initargs=(job, compiled)) as pool:
            for batch in pool.imap(_process_chunk, _chunks(items, size)):
                for res in batch:
                    emit(res)
        return nw
    finally:
        _compiled.set_compiled(before)

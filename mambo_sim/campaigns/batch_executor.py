"""The Batch in worker processes: the sweep's ``BatchExecutor`` and its plumbing.

``campaigns.batch`` flies many variants in one ``mujoco.batch.Batch`` (``summarize_batch``);
this module runs that loop for a campaign: ``run_batch_jobs`` parses and flies a chunk of
sweep jobs, ``split_jobs`` cuts a campaign into chunks, ``BatchExecutor`` spawns the workers
(each with ``exact_numpy_env``: numpy's SIMD transcendental functions off, so that results
equal the process pool's) and hands a chunk whose worker died to the ordinary executors.
"""

from __future__ import annotations

import contextlib
import math
import multiprocessing
import os
import time
import traceback
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any

from mambo_sim.campaigns import batch
from mambo_sim.campaigns.batch import DEFAULT_BATCH_SIZE, RowBuffers, summarize_batch
from mambo_sim.campaigns.executors import (
    ProcessExecutor,
    SerialExecutor,
    VariantRunner,
    drain,
    stop_pool,
    worker_init,
)
from mambo_sim.errors import SweepError
from mambo_sim.run.metrics import Summary

# --- exact numpy in worker processes -----------------------------------------------------------


def exact_numpy_env() -> dict[str, str]:
    """Environment for a child whose numpy computes tanh, exp, atan2, ... as ``math`` does.

    numpy's SIMD versions of these differ from the C library's by an ulp or so; with its
    runtime-dispatched CPU features off (``NPY_DISABLE_CPU_FEATURES``, read once at import)
    numpy calls the C library, and the vectorised state conversion equals the scalar one bit for
    bit.  Costs ~10 ns per element of each transcendental call, under 2 % of a batch step.
    """
    try:
        from numpy._core._multiarray_umath import __cpu_dispatch__ as dispatch
    except ImportError:  # numpy < 2
        from numpy.core._multiarray_umath import __cpu_dispatch__ as dispatch  # type: ignore
    env = dict(os.environ)
    old = env.get("NPY_DISABLE_CPU_FEATURES", "")
    env["NPY_DISABLE_CPU_FEATURES"] = " ".join([*old.split(), *dispatch]).strip()
    return env


@contextlib.contextmanager
def _environment(env: dict[str, str] | None):
    """os.environ = env while child processes start (spawned children copy it)."""
    if env is None:
        yield
        return
    saved = dict(os.environ)
    os.environ.update(env)
    try:
        yield
    finally:
        for k in set(os.environ) - set(saved):
            del os.environ[k]
        os.environ.update(saved)


# --- the sweep's executor --------------------------------------------------------------------


def _outcome_error(run: int, exc: BaseException, wall: float, cpu: float) -> dict[str, Any]:
    return {
        "run": run,
        "summary": None,
        "error": f"{type(exc).__name__}: {exc}",
        "traceback": "".join(traceback.format_exception(exc)),
        "wall_s": wall,
        "cpu_s": cpu,
    }


def run_batch_jobs(
    text: str,
    source: str,
    controller: str | None,
    jobs: Sequence,
    nthread: int = 1,
    batch_size: int = DEFAULT_BATCH_SIZE,
    pool: RowBuffers | None = None,
) -> list[dict]:
    """Parse and fly sweep jobs (``executors.Job``) as batches; one outcome per job, in order,
    in ``executors.VariantRunner``'s format.  Never raises for a job: its failure is its outcome.

    wall_s and cpu_s of each outcome are the call's totals shared equally by its jobs.
    """
    from mambo_sim.scenario.spec import parse_scenario

    start, cpu = time.perf_counter(), time.process_time()
    outcomes: dict[int, Summary | BaseException] = {}
    parsed: list[tuple[Any, Any]] = []
    for job in jobs:
        try:
            parsed.append((job, parse_scenario(text, source=source, overrides=job.overrides)))
        except Exception as exc:
            outcomes[job.run] = exc
    for idx, res in summarize_batch(
        [sc for _, sc in parsed],
        controller=controller,
        batch_size=batch_size,
        nthread=nthread,
        pool=pool,
    ):
        outcomes[parsed[idx][0].run] = res
    wall = (time.perf_counter() - start) / max(len(jobs), 1)
    cpu_each = (time.process_time() - cpu) / max(len(jobs), 1)
    out = []
    for job in jobs:
        got = outcomes.get(job.run)
        if got is None:
            got = KeyboardInterrupt("not run: the campaign was interrupted")
        if isinstance(got, BaseException):
            out.append(_outcome_error(job.run, got, wall, cpu_each))
        else:
            out.append(
                {
                    "run": job.run,
                    "summary": got.to_json(),
                    "error": None,
                    "wall_s": wall,
                    "cpu_s": cpu_each,
                }
            )
    return out


_WORKER_ROWS = RowBuffers()  # a worker process's rows, reused from chunk to chunk
_WORKER_PROGRESS = None  # a worker's queue to the parent: (chunk token, runs' worth flown)


def _batch_worker_init(preload, progress_queue, main_pid=None) -> None:
    global _WORKER_PROGRESS
    worker_init(preload, main_pid)
    _WORKER_PROGRESS = progress_queue


def _batch_worker(text, source, controller, jobs, nthread, batch_size, token) -> list[dict]:
    queue = _WORKER_PROGRESS
    # the loop's step reports (batch._run_group reads its module's _STEP_REPORT)
    batch._STEP_REPORT = None if queue is None else (lambda runs: queue.put((token, runs)))
    try:
        return run_batch_jobs(text, source, controller, jobs, nthread, batch_size, _WORKER_ROWS)
    finally:
        batch._STEP_REPORT = None


def split_jobs(items: Sequence, workers: int, batch_size: int) -> list[list]:
    """Chunks of at most ``batch_size``, a multiple of ``workers`` of them, of equal size."""
    if not items:
        return []
    nchunk = math.ceil(len(items) / batch_size)
    nchunk = min(len(items), math.ceil(nchunk / workers) * workers)
    size = math.ceil(len(items) / nchunk)
    return [list(items[i : i + size]) for i in range(0, len(items), size)]


class BatchExecutor:
    """The sweep's ``Executor`` with ``mujoco.batch.Batch``: ``workers`` processes, each
    flying chunks of up to ``batch_size`` variants as one Batch of ``threads`` threads.

    Only ``executors.VariantRunner`` jobs batch; jobs that record (``Job.record``), and any
    other ``fn``, go to the ordinary executors.  Workers are spawned with
    ``exact_numpy_env()`` (``exact=True``) so that results equal the process pool's.  A
    variant that raises is its own error outcome; a chunk whose worker dies is re-run
    variant by variant in the process pool, so one bad variant loses no others.
    """

    def __init__(
        self,
        workers: int,
        *,
        threads: int = 1,
        batch_size: int = DEFAULT_BATCH_SIZE,
        exact: bool = True,
    ) -> None:
        if workers < 1:
            raise SweepError(f"--workers: expected at least 1, got {workers}")
        if threads < 1:
            raise SweepError(f"batch threads: expected at least 1, got {threads}")
        if batch_size < 1:
            raise SweepError(f"--batch-size: expected at least 1, got {batch_size}")
        self.workers = workers
        self.threads = threads
        self.batch_size = batch_size
        self.exact = exact

    #: Called during ``map`` with the runs' worth flown in chunks not yet finished (a float):
    #: the sweep's progress between finished chunks (``sweep.run_sweep`` sets it).
    partial: Callable[[float], None] | None = None

    def _pool(self, workers: int, queue) -> ProcessPoolExecutor:
        ctx = multiprocessing.get_context("spawn")  # a fresh numpy import, with exact_env
        return ProcessPoolExecutor(
            max_workers=workers,
            mp_context=ctx,
            initializer=_batch_worker_init,
            initargs=(
                ("mambo_sim.campaigns.batch_executor", "mambo_sim.campaigns.warm"),
                queue,
                os.getpid(),
            ),
        )

    def _fallback(self, workers: int):
        return SerialExecutor() if workers == 1 else ProcessExecutor(workers)

    def map(self, fn: Callable, items: Iterable) -> Iterator[tuple[Any, Any]]:
        items = list(items)
        if not items:
            return
        if not isinstance(fn, VariantRunner):
            yield from self._fallback(min(self.workers, len(items))).map(fn, items)
            return
        record = [j for j in items if j.record is not None]
        plain = [j for j in items if j.record is None]
        if record:
            yield from self._fallback(min(self.workers, len(record))).map(fn, record)
        chunks = split_jobs(plain, self.workers, self.batch_size)
        if not chunks:
            return
        lost: list = []
        queue = multiprocessing.get_context("spawn").Queue()
        pool = self._pool(min(self.workers, len(chunks)), queue)
        flown = [0.0] * len(chunks)  # runs' worth flown per chunk, until its results are out
        chunk_of = {id(j): k for k, c in enumerate(chunks) for j in c}
        futures: list = []

        def poll() -> None:
            """The workers' step reports -> ``partial``."""
            while True:
                try:
                    token, runs = queue.get_nowait()
                except Exception:  # queue.Empty
                    break
                if flown[token] >= 0.0:
                    flown[token] += runs
            if self.partial is not None:
                self.partial(
                    sum(min(f, len(c)) for f, c in zip(flown, chunks, strict=True) if f > 0.0)
                )

        try:
            with _environment(exact_numpy_env() if self.exact else None):
                # spawn starts every worker at the first submit, with this environment
                for k, c in enumerate(chunks):
                    futures.append(
                        pool.submit(
                            _batch_worker,
                            fn.text,
                            fn.source,
                            fn.controller,
                            c,
                            self.threads,
                            self.batch_size,
                            k,
                        )
                    )
                pending = dict(zip(futures, chunks, strict=True))
            # a chunk that failed as a whole: each of its jobs raised that error
            for item, res in drain(
                pending,
                lost,
                on_error=lambda chunk, exc: [
                    _outcome_error(j.run, exc, math.nan, 0.0) for j in chunk
                ],
                poll=poll,
            ):
                flown[chunk_of[id(item)]] = -1.0  # its results are out: counted as runs
                yield item, res
        finally:
            stop_pool(pool)
            queue.close()
        if lost:  # one by one, so that one bad variant cannot take others with it
            yield from self._fallback(min(self.workers, len(lost))).map(fn, lost)

"""How a campaign's runs execute: the ``Executor`` interface, the serial and process pools,
and the one job a worker runs (``Job``, ``VariantRunner``).

``campaigns.sweep`` plans a campaign and ``campaigns.batch`` adds the Batch executor; both
use what is here, and neither imports the other's private names.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import sys
import threading
import time
import traceback
import warnings
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, TypeVar

from mambo_sim.errors import ExpectationWarning, MamboSimWarning, SweepError, Terminated

T = TypeVar("T")
R = TypeVar("R")


# --- executors -----------------------------------------------------------------------------


class WorkerDied(RuntimeError):  # noqa: N818 - it is what happened
    """The process running an item died (e.g. killed, or a crash inside a C library)."""


class Executor(Protocol):
    """Runs ``fn`` on every item; yields ``(item, fn(item))`` in completion order.

    ``fn`` and the items must be picklable.  If ``fn`` raises, or its process dies, the
    exception takes the place of the result; an executor never stops on one item.
    """

    workers: int

    def map(self, fn: Callable[[T], R], items: Sequence[T]) -> Iterator[tuple[T, Any]]: ...


class SerialExecutor:
    """Everything in this process, in order (``--workers 1``; tests; debugging)."""

    workers = 1

    def map(self, fn: Callable[[T], R], items: Sequence[T]) -> Iterator[tuple[T, Any]]:
        for item in items:
            try:
                yield item, fn(item)
            except Exception as exc:
                yield item, exc


WATCH_S = 0.5  # how often a worker looks whether the main process is still there


def _die_with_main(main_pid: int | None) -> None:
    """A worker ends when the sweep's main process does, even by SIGKILL (which no handler
    sees).  Linux: PR_SET_PDEATHSIG has the kernel kill it when its parent goes; the parent
    of a forkserver worker is the fork server, which outlives a SIGKILLed main process (seen
    with CPython 3.11), so a watch thread also polls ``main_pid`` and, once it is gone, kills
    the fork server (its other workers then get their PDEATHSIG) and exits."""
    parent = os.getppid()
    if sys.platform.startswith("linux"):
        import ctypes

        with contextlib.suppress(OSError, AttributeError):  # PR_SET_PDEATHSIG = 1
            ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL), 0, 0, 0)
        if os.getppid() != parent:  # the parent went before the prctl took effect
            os._exit(1)
    if main_pid is None:
        return

    def watch() -> None:
        from mambo_sim.files import pid_alive

        while True:
            time.sleep(WATCH_S)
            if not pid_alive(main_pid) or os.getppid() not in (parent, main_pid):
                if parent != main_pid:
                    with contextlib.suppress(OSError):
                        os.kill(parent, signal.SIGKILL)
                os._exit(1)

    threading.Thread(target=watch, name="mambo-sim-main-watch", daemon=True).start()


def worker_init(preload: Sequence[str], main_pid: int | None = None) -> None:
    # Ctrl-C is the parent's business: a worker would otherwise turn it into an
    # "interrupted" run.  The parent terminates the workers.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _die_with_main(main_pid)
    # A campaign over yaw would print a warning per variant; runs.csv has the outcome.
    warnings.simplefilter("ignore", MamboSimWarning)
    for name in preload:
        __import__(name)


def _run_chunk(fn: Callable[[T], R], chunk: Sequence[T]) -> list[Any]:
    out: list[Any] = []
    for item in chunk:
        try:
            out.append(fn(item))
        except Exception as exc:
            out.append(exc)
    return out


class ProcessExecutor:
    """A pool of worker processes, each importing the simulator once and taking chunks.

    ``context`` is ``forkserver`` (default on Linux: the server imports ``preload`` once, every
    worker forks from it) or ``spawn``.  Workers live for the whole ``map``: the import and
    model compilation are paid once per worker, not per item.  An item whose worker died is
    retried alone in a fresh process; if that dies too, its result is ``WorkerDied``.
    """

    def __init__(
        self,
        workers: int,
        *,
        context: str | None = None,
        chunksize: int | None = None,
        preload: Sequence[str] = ("mambo_sim.run.simulate", "mambo_sim.campaigns.warm"),
    ) -> None:
        if workers < 1:
            raise SweepError(f"--workers: expected at least 1, got {workers}")
        methods = multiprocessing.get_all_start_methods()
        self.context = context or ("forkserver" if "forkserver" in methods else "spawn")
        self.workers = workers
        self.chunksize = chunksize
        self.preload = tuple(preload)

    def _pool(self, workers: int) -> ProcessPoolExecutor:
        ctx = multiprocessing.get_context(self.context)
        if self.context == "forkserver":
            ctx.set_forkserver_preload(list(self.preload))
        return ProcessPoolExecutor(
            max_workers=workers,
            mp_context=ctx,
            initializer=worker_init,
            initargs=(self.preload, os.getpid()),
        )

    def map(self, fn: Callable[[T], R], items: Sequence[T]) -> Iterator[tuple[T, Any]]:
        items = list(items)
        if not items:
            return
        # Small chunks: results (and the progress bar) arrive steadily and the last chunks
        # balance the load; each costs one round trip, far less than a run.
        cs = self.chunksize or max(1, min(4, len(items) // (4 * self.workers)))
        chunks = [items[i : i + cs] for i in range(0, len(items), cs)]
        lost: list[T] = []
        pool = self._pool(min(self.workers, len(chunks)))
        try:
            pending = {pool.submit(_run_chunk, fn, c): c for c in chunks}
            yield from drain(pending, lost)
        finally:
            stop_pool(pool)
        for item in lost:  # alone, so that one bad item cannot take others with it
            pool = self._pool(1)
            try:
                yield item, pool.submit(fn, item).result()
            except BrokenProcessPool:
                yield item, WorkerDied("the worker process died while running this item")
            except Exception as exc:
                yield item, exc
            finally:
                stop_pool(pool)


#: Seconds between two ``poll`` calls of ``drain`` (batched campaigns' progress).
POLL_S = 0.25


def drain(
    pending: dict,
    lost: list,
    on_error: Callable[[Any, Exception], list] | None = None,
    poll: Callable[[], None] | None = None,
) -> Iterator[tuple[Any, Any]]:
    """Yield ``(item, result)`` of each chunk's future as it finishes, removing it from ``pending``.

    The items of a chunk whose worker process died go to ``lost`` (for a re-run alone); a
    chunk whose future raised gets ``on_error(chunk, exc)`` as its results (or the error
    propagates when there is no ``on_error``).  ``poll`` is called at least every
    ``POLL_S`` while chunks run (a side channel's progress).
    """
    while pending:
        done, _ = wait(pending, timeout=POLL_S if poll else None, return_when=FIRST_COMPLETED)
        if poll is not None:
            poll()
        for fut in done:
            chunk = pending.pop(fut)
            try:
                results = fut.result()
            except BrokenProcessPool:
                lost.extend(chunk)
                continue
            except Exception as exc:
                if on_error is None:
                    raise
                results = on_error(chunk, exc)
            yield from zip(chunk, results, strict=True)


def stop_pool(pool: ProcessPoolExecutor) -> None:
    """Shut a pool down now: cancel what has not started, terminate what is still running."""
    procs = dict(getattr(pool, "_processes", None) or {})
    # shutdown(wait=False) forgets the pool's manager thread, so the second shutdown cannot
    # join it: keep it here.  A manager thread still running at interpreter exit races
    # CPython 3.11's atexit wake-up ("Exception ignored ... Bad file descriptor" on stderr).
    manager = getattr(pool, "_executor_manager_thread", None)
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs.values():
        if p.is_alive():
            p.terminate()
    if manager is not None:
        manager.join(timeout=30.0)
    pool.shutdown(wait=True)


# --- running one variant -------------------------------------------------------------------


@dataclass(frozen=True)
class Job:
    """One run for a worker: which variant, the full override list, where to record."""

    run: int
    overrides: tuple[str, ...]
    record: str | None = None


@dataclass(frozen=True)
class VariantRunner:
    """Parse and fly one variant in a worker; never raises (a failure becomes the outcome)."""

    text: str
    source: str
    controller: str | None

    def __call__(self, job: Job) -> dict[str, Any]:
        start, cpu = time.perf_counter(), time.process_time()
        try:
            from mambo_sim.run.simulate import simulate
            from mambo_sim.scenario.spec import parse_scenario

            scenario = parse_scenario(self.text, source=self.source, overrides=job.overrides)
            with warnings.catch_warnings():  # plan_sweep said it once for the campaign
                warnings.simplefilter("ignore", ExpectationWarning)
                result = simulate(scenario, controller=self.controller)
            if job.record is not None:
                from mambo_sim import recording

                recording.write_recording(Path(job.record), [result], overwrite=False)
            return {
                "run": job.run,
                "summary": result.summary.to_json(),
                "error": None,
                "wall_s": time.perf_counter() - start,
                "cpu_s": time.process_time() - cpu,
            }
        except (KeyboardInterrupt, Terminated):
            raise
        except BaseException as exc:  # SystemExit too: one failed row, as on Ray
            return {
                "run": job.run,
                "summary": None,
                "error": f"{type(exc).__name__}: {exc}",
                "traceback": traceback.format_exc(),
                "wall_s": time.perf_counter() - start,
                "cpu_s": time.process_time() - cpu,
            }

"""Campaigns beyond one machine: the sweep's ``Executor`` on a Ray cluster.

``RayExecutor(address)`` connects to a running Ray cluster (``ray start --head`` on one
machine, ``ray start --address HEAD:PORT`` on the others; docs/performance.md) or, with no
address, starts a Ray instance on this machine for the campaign.  Each variant is one Ray
task of one CPU, so the campaign's progress moves with every finished variant and the
cluster balances the load.  What a variant computes does not depend on where it runs, so
``runs.csv`` is byte for byte the process pool's for the same seed.

* A task whose worker process (or node) dies is retried by Ray, up to ``max_retries``
  times; after that its outcome is ``executors.WorkerDied``, as with the process pool.
* Jobs that write a recording (the worst runs, re-run at the end) run on this machine, so
  the ``.rrd`` files land in the campaign's folder, not on a worker node.
* Every node needs the same mambo-sim (and Python, numba, MuJoCo) installed: the tasks
  carry the scenario text and the variant's overrides, not the code.

Ray is an optional extra (``pip install -e ".[ray]"``), imported only here, when used.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from mambo_sim.errors import SweepError

#: Retries of a task whose worker died (Ray's own retry of system failures).
DEFAULT_MAX_RETRIES = 3


def _import_ray():
    try:
        import ray
    except ImportError:
        raise SweepError('--executor ray needs Ray: pip install -e ".[ray]"') from None
    return ray


def _call(fn: Callable, item: Any) -> Any:
    """What a Ray task runs: ``fn(item)`` (a VariantRunner never raises)."""
    return fn(item)


class RayExecutor:
    """The sweep's ``Executor`` on Ray: one task per item, results as they finish.

    ``address``: ``HOST:PORT`` of a running cluster's head (``ray start --head`` prints it),
    ``"auto"`` for the cluster this machine belongs to, or None for a Ray instance of
    ``workers`` CPUs started here for the campaign (stopped after it).  ``workers`` is the
    number of CPUs the campaign may use (None: the whole cluster).
    """

    def __init__(
        self,
        address: str | None = None,
        *,
        workers: int | None = None,
        max_retries: int = DEFAULT_MAX_RETRIES,
    ) -> None:
        if workers is not None and workers < 1:
            raise SweepError(f"--workers: expected at least 1, got {workers}")
        if max_retries < 0:
            raise SweepError(f"max_retries: expected at least 0, got {max_retries}")
        if address is not None and address != "auto" and ":" not in address:
            raise SweepError(f"--address: expected HOST:PORT (or auto), got {address!r}")
        self.address = address
        self.max_retries = max_retries
        self._requested = workers
        self.workers = workers or 0  # the cluster's CPUs once connected
        self.nodes = 0

    def _connect(self, ray) -> bool:
        """Connect (or start Ray here); True when this call started it."""
        if ray.is_initialized():
            return False
        kw: dict[str, Any] = {
            "include_dashboard": False,
            "log_to_driver": False,
            "configure_logging": False,
        }
        if self.address is None:
            kw["num_cpus"] = self._requested or os.cpu_count() or 1
        else:
            kw["address"] = self.address
        try:
            ray.init(**kw)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            where = self.address or "this machine"
            raise SweepError(f"--executor ray: cannot connect to Ray at {where}: {exc}") from None
        return True

    def map(self, fn: Callable, items: Iterable) -> Iterator[tuple[Any, Any]]:
        from mambo_sim.campaigns.executors import ProcessExecutor, SerialExecutor, WorkerDied

        items = list(items)
        if not items:
            return
        local = [j for j in items if getattr(j, "record", None) is not None]
        remote = [j for j in items if getattr(j, "record", None) is None]
        if local:  # recordings are written here, into the campaign's folder
            n = min(len(local), os.cpu_count() or 1)
            yield from (SerialExecutor() if n == 1 else ProcessExecutor(n)).map(fn, local)
        if not remote:
            return
        ray = _import_ray()
        started = self._connect(ray)
        pending: dict = {}
        try:
            cpus = int(ray.cluster_resources().get("CPU", 1))
            self.workers = min(self._requested or cpus, cpus)
            self.nodes = sum(1 for node in ray.nodes() if node.get("Alive"))
            task = ray.remote(num_cpus=1, max_retries=self.max_retries)(_call)
            fn_ref = ray.put(fn)
            queue = list(remote)
            limit = self.workers * 2  # in flight: keeps every CPU busy, the queue here
            while queue or pending:
                while queue and len(pending) < limit:
                    item = queue.pop(0)
                    pending[task.remote(fn_ref, item)] = item
                done, _ = ray.wait(list(pending), num_returns=1)
                for ref in done:
                    item = pending.pop(ref)
                    try:
                        yield item, ray.get(ref)
                    except ray.exceptions.WorkerCrashedError:
                        yield (
                            item,
                            WorkerDied(
                                f"the Ray worker died {self.max_retries + 1} "
                                "times while running this item"
                            ),
                        )
                    except ray.exceptions.RayTaskError as exc:
                        yield item, exc.as_instanceof_cause()
                    except ray.exceptions.RayError as exc:  # node lost, object lost, ...
                        yield item, WorkerDied(f"Ray lost this item: {exc}")
        finally:
            for ref in pending:  # Ctrl-C, or the caller stopped early
                ray.cancel(ref, force=True)
            if started:
                ray.shutdown()

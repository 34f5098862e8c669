"""The Ray executor: the process pool's runs.csv byte for byte, a worker that dies is retried,
progress per finished variant, recordings written here.  Needs the ``ray`` extra."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

pytestmark = [pytest.mark.slow, pytest.mark.subprocess]

ray = pytest.importorskip("ray")

from mambo_sim.campaigns.distributed import RayExecutor  # noqa: E402
from mambo_sim.campaigns.sweep import (  # noqa: E402
    ProcessExecutor,
    SweepSpec,
    WorkerDied,
    make_executor,
    plan_sweep,
    prepare_output,
    run_sweep,
)
from mambo_sim.errors import SweepError  # noqa: E402
from tests.helpers import small_scenario_text  # noqa: E402

SCENARIO = small_scenario_text("""\
    expect:
      bounded_ude: {crashed: {equals: false}}
    """)


@pytest.fixture(scope="module")
def local_ray():
    """One Ray instance of two CPUs for the module (started by the executor otherwise)."""
    # the workers cannot import this test module: send its helpers by value
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


class _DiesOnce:
    """Kills its worker process the first time it sees item 1 (a marker file says so)."""

    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __call__(self, item: int) -> int:
        if item == 1 and not os.path.exists(self.marker):
            Path(self.marker).touch()
            os._exit(1)  # the worker process dies mid-task
        return item * 10


class _AlwaysDies:
    def __call__(self, item: int) -> int:
        os._exit(1)


def test_runs_csv_equals_the_process_pools(tmp_path, local_ray):
    path = tmp_path / "short.yaml"
    path.write_text(SCENARIO)
    spec = SweepSpec.parse(
        grid=["plant.gravity_mps2=9.81,100"],
        random=["plant.payload_kg=uniform(0,0.01)"],
        n=2,
        seed=5,
    )
    plan = plan_sweep(path, spec)
    outs = {}
    for name, executor in (("process", ProcessExecutor(2)), ("ray", RayExecutor())):
        out = tmp_path / name
        prepare_output(out, overwrite=False)
        calls = []
        res = run_sweep(
            plan, out, executor=executor, progress=lambda d, t, calls=calls: calls.append(d)
        )
        outs[name] = (out / "runs.csv").read_bytes()
        assert calls == list(range(len(plan.variants) + 1))  # one step per finished variant
        assert res.summary["executor"] == type(executor).__name__
        # the worst run of the failing expectation is recorded here, in the campaign's folder
        assert sorted(p.name for p in out.glob("run-*.rrd")) == ["run-0002.rrd"]
    assert outs["ray"] == outs["process"]


def test_a_worker_that_dies_is_retried(tmp_path, local_ray):
    got = dict(RayExecutor(max_retries=2).map(_DiesOnce(tmp_path / "died"), [0, 1, 2]))
    assert got == {0: 0, 1: 10, 2: 20}
    assert (tmp_path / "died").exists()  # it did die once
    [(item, res)] = list(RayExecutor(max_retries=1).map(_AlwaysDies(), [7]))
    assert item == 7 and isinstance(res, WorkerDied)


def test_address_is_checked():
    with pytest.raises(SweepError, match="HOST:PORT"):
        RayExecutor("localhost")
    with pytest.raises(SweepError, match="--address is for --executor ray"):
        make_executor(2, "process", address="127.0.0.1:6379")
    assert isinstance(make_executor(None, "ray", address="127.0.0.1:6379"), RayExecutor)

"""CI: a small campaign across a local two-node Ray cluster, checked against the process pool.

Starts a Ray cluster of two nodes on this machine (Ray's own test utility,
``ray.cluster_utils.Cluster``: a head and a second node, one CPU each), runs
``mambo-sim sweep --executor ray --address HEAD`` on it, runs the same campaign with
``--executor process``, requires both runs.csv to be byte for byte equal, and stops the
cluster.  ``--scaling`` (with ``--variants N``) makes it a scaling measurement
(docs/performance.md): it then also times the campaign on the head node alone.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ray.cluster_utils import Cluster

ROOT = Path(__file__).resolve().parents[1]


def sweep(out: Path, n: int, *extra: str) -> float:
    cmd = [
        "mambo-sim",
        "sweep",
        str(ROOT / "scenarios" / "three_waypoint.yaml"),
        "--random",
        "plant.payload_kg=uniform(0,0.01)",
        "--n",
        str(n),
        "--seed",
        "3",
        "-o",
        str(out),
        *extra,
    ]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if p.returncode not in (0, 1):  # 1: an expectation failed, still a finished campaign
        sys.exit(f"{' '.join(cmd)} failed ({p.returncode}):\n{p.stderr}")
    return wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--variants", type=int, default=6, help="of the 25 s flight")
    ap.add_argument("--scaling", action="store_true", help="also time one node alone")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="mambo-ray-"))
    times = {}
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    try:
        if args.scaling:
            times["ray, 1 node"] = sweep(
                tmp / "one", args.variants, "--executor", "ray", "--address", cluster.address
            )
        cluster.add_node(num_cpus=1)
        cluster.wait_for_nodes()
        times["ray, 2 nodes"] = sweep(
            tmp / "ray", args.variants, "--executor", "ray", "--address", cluster.address
        )
    finally:
        cluster.shutdown()
    times["process, 2 workers"] = sweep(
        tmp / "process", args.variants, "--executor", "process", "--workers", "2"
    )
    a, b = (tmp / "ray" / "runs.csv").read_bytes(), (tmp / "process" / "runs.csv").read_bytes()
    if a != b:
        sys.exit("runs.csv of the Ray cluster differs from the process pool's")
    for k, v in times.items():
        print(f"{k}: {args.variants} variants of the 25 s flight in {v:.1f} s")
    print("runs.csv: Ray cluster == process pool, byte for byte")


if __name__ == "__main__":
    main()

"""Why the per-step code uses plain floats (docs/performance.md): one small controller, a
PD position loop with a tilt limit, an attitude PD and a cross product of the kind an
attitude law needs, written twice, on Python floats and on numpy 3-vectors, timed per
call; beside them ``np.cross`` alone, ``MjData.qpos.tolist()`` on the Mambo's model, and
the paper's ``cascade_step`` as the Python loop calls it (plain CPython; the compiled loop
compiles the same source with numba, mambo_sim/fast/jit.py).

    python benchmarks/floats.py            # best of 5 rounds of 20,000 calls each

The two controllers compute the same numbers (checked before timing).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import timeit
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

KP, KD, KATT, KATT_D, TILT = 4.0, 2.5, 60.0, 8.0, math.radians(12.0)
M, G = 0.073, 9.81


def ctrl_floats(x, y, z, vx, vy, vz, phi, theta, p, q, r, xr, yr, zr):
    ax = KP * (xr - x) - KD * vx
    ay = KP * (yr - y) - KD * vy
    az = KP * (zr - z) - KD * vz
    phi_r = max(-TILT, min(TILT, -ay / G))
    theta_r = max(-TILT, min(TILT, ax / G))
    F = M * (G - az) / (math.cos(phi) * math.cos(theta))
    wx, wy, wz = p, q, r
    jx, jy, jz = 1.0e-5 * p, 1.1e-5 * q, 1.9e-5 * r
    gx, gy, gz = wy * jz - wz * jy, wz * jx - wx * jz, wx * jy - wy * jx  # omega x J omega
    tx = KATT * (phi_r - phi) - KATT_D * p + gx
    ty = KATT * (theta_r - theta) - KATT_D * q + gy
    tz = -KATT_D * r + gz
    return F, tx, ty, tz


J = np.array([1.0e-5, 1.1e-5, 1.9e-5])


def ctrl_numpy(pos, vel, att, rate, ref):
    acc = KP * (ref - pos) - KD * vel
    ang_r = np.clip(np.array([-acc[1] / G, acc[0] / G]), -TILT, TILT)
    F = M * (G - acc[2]) / (np.cos(att[0]) * np.cos(att[1]))
    gyro = np.cross(rate, J * rate)
    tau = np.empty(3)
    tau[:2] = KATT * (ang_r - att) - KATT_D * rate[:2]
    tau[2] = -KATT_D * rate[2]
    return F, tau + gyro


def _us(fn, number: int, repeat: int) -> float:
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--number", type=int, default=20_000, help="calls a round")
    ap.add_argument("--repeat", type=int, default=5, help="rounds (the best is kept)")
    args = ap.parse_args(argv)
    import mujoco

    from controllers.cascade import cascade_step
    from mambo_sim.plant.model import load_model

    s = (0.1, -0.2, -0.8, 0.3, 0.1, 0.0, 0.05, -0.04, 0.2, -0.1, 0.05)
    ref = (-0.1, 0.9, -0.8)
    f = ctrl_floats(*s, *ref)
    pos, vel = np.array(s[:3]), np.array(s[3:6])
    att, rate = np.array(s[6:8]), np.array(s[8:11])
    F, tau = ctrl_numpy(pos, vel, att, rate, np.array(ref))
    if not np.allclose((F, *tau), f, rtol=1e-12, atol=0.0):
        raise SystemExit("floats and numpy controllers disagree")

    model = load_model()
    data = mujoco.MjData(model)
    a, b = np.array([0.1, 0.2, 0.3]), np.array([0.3, 0.2, 0.1])
    n, k = args.number, args.repeat
    rows = [
        ("controller on Python floats", _us(lambda: ctrl_floats(*s, *ref), n, k)),
        (
            "the same on numpy 3-vectors",
            _us(lambda: ctrl_numpy(pos, vel, att, rate, np.array(ref)), n, k),
        ),
        ("`np.cross` of two 3-vectors alone", _us(lambda: np.cross(a, b), n, k)),
        ("`MjData.qpos.tolist()` (the Mambo: 7 numbers)", _us(data.qpos.tolist, n, k)),
    ]
    args_cascade = _cascade_args()
    rows.append(("`cascade_step` in CPython", _us(lambda: cascade_step(*args_cascade), n, k)))
    print(f"Best of {k} rounds of {n} calls; load average {os.getloadavg()[0]:.1f} at the end.\n")
    print("| call | us |\n|---|---|")
    for name, us in rows:
        print(f"| {name} | {us:.2f} |")
    return 0


def _cascade_args() -> tuple:
    """The arguments of one ``cascade_step`` call of the paper's bounded design, hovering
    at its start (the parameters and state the built-in controller holds)."""
    from controllers.base import Reference, State
    from mambo_sim.run.controllers import build_controller, controller_context
    from mambo_sim.scenario.spec import load_scenario

    scenario = load_scenario(ROOT / "scenarios" / "three_waypoint.yaml")
    ctrl = build_controller("bounded_ude", controller_context(scenario))
    state = State(*((0.0,) * 2), -0.8, *((0.0,) * 12))
    ref = Reference(-0.1, -0.1, -0.8, *((0.0,) * 9))
    ctrl.reset(0.0, state, ref)
    return ctrl.params, ctrl.controller_state, state, ref


if __name__ == "__main__":
    raise SystemExit(main())

"""The libmujoco that the ``mujoco`` module loaded, for what its Python bindings do not expose.

``libmujoco()`` is that shared library through ctypes (the same file, so the same globals and
functions the bindings call).  ``timers_off()`` switches MuJoCo's profiling timers off for a
block of code.

Why: since mujoco 3.3 the Python bindings install a C clock as ``mjcb_time`` when they are
imported, so that ``MjData.timer`` is filled (google-deepmind/mujoco#2354).  MuJoCo reads that
clock at the start and end of every stage of every forward pass, four passes a step with RK4.
On this project's model that is a large part of ``mj_step`` (docs/performance.md, "MuJoCo's
profiling clock": A and Aclk of benchmarks/run.py).  ``MjData.timer`` is profiling
output that nothing in MuJoCo's physics reads, so every state is the same bit for bit
(tests/test_mjlib.py).  ``mujoco.set_mjcb_time(None)`` does not remove the bindings' clock
(it only drops a Python callable), hence the ctypes write.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import glob
import threading
from collections.abc import Iterator
from pathlib import Path

_lock = threading.Lock()
_depth = 0  # timers_off blocks open in this process (threads may nest them)
_saved: int | None = None  # the clock they took away, put back by the last one to close


@functools.cache
def libmujoco() -> ctypes.CDLL:
    """The libmujoco shipped next to the ``mujoco`` module (RuntimeError when absent)."""
    import mujoco

    here = Path(mujoco.__file__).parent
    libs = [
        *sorted(glob.glob(str(here / "libmujoco*"))),
        *sorted(glob.glob(str(here / "mujoco*.dll"))),
    ]
    if not libs:
        raise RuntimeError(f"no libmujoco next to {mujoco.__file__}")
    return ctypes.CDLL(libs[0])  # already loaded by mujoco: the same library, the same symbols


@functools.cache
def _mjcb_time() -> ctypes.c_void_p | None:
    """MuJoCo's ``mjcb_time`` global (None where the library or the symbol is not found)."""
    try:
        return ctypes.c_void_p.in_dll(libmujoco(), "mjcb_time")
    except (RuntimeError, OSError, ValueError):
        return None


def timer_installed() -> bool:
    """Whether MuJoCo's timer callback is set now (its profiling timers run)."""
    cb = _mjcb_time()
    return cb is not None and cb.value is not None


@contextlib.contextmanager
def timers_off() -> Iterator[None]:
    """MuJoCo's profiling timers off inside the block (``MjData.timer`` stays as it was), for
    the whole process: put back when the last block open in any thread closes.

    A timer the user set from Python (``mujoco.set_mjcb_time(f)``) is theirs and stays on; one
    set while a block is open is not replaced when it closes.
    """
    global _depth, _saved
    import mujoco

    cb = _mjcb_time()
    if cb is None or mujoco.get_mjcb_time() is not None:
        yield
        return
    with _lock:
        if _depth == 0:
            _saved = cb.value
            cb.value = None
        _depth += 1
    try:
        yield
    finally:
        with _lock:
            _depth -= 1
            if _depth == 0:
                if cb.value is None:
                    cb.value = _saved
                _saved = None

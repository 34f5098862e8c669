"""numba, where it is installed: the pure functions compiled once, cached per source.

``kernels()`` compiles (lazily, on first call) every function of ``KERNEL_SOURCES`` with
``numba.njit(cache=True, nogil=True)`` from a copy of its module's globals in which each of
those functions is replaced by its compiled version, so that compiled code only calls
compiled code.  Nothing is compiled twice: the source of each function is the one in its
module.  ``nogil``: a chunk of steps releases the GIL, so that another thread (the live
viewer's sender, recording/live.py) runs beside the physics instead of between its chunks.

The cache is keyed on every source file the kernels are compiled from.  numba's own cache
checks only the file of the function it loads, so a cached loop would keep calling the old
machine code of a function from another file after an edit; here every kernel's cache lives
in a directory named by a hash of all those files (and of the numba, llvmlite, mujoco and
Python versions), so any edit of any of them starts a fresh directory: a cold compile
(seconds; announced once on stderr), never stale code.  numba itself also keeps one index
per source folder in that directory
(a fresh install of the same files in another folder has none yet): ``is_cached`` asks
numba's own index reader for the kernel about to run, so the notice comes whenever numba
is about to compile, not only when the directory is empty.

``mj_step`` is called through its C address in ``libmujoco`` (shipped in the mujoco wheel)
with a small numba intrinsic that casts an integer argument to the function pointer: the
address is an argument, not a global, so the machine code can be cached (numba refuses to
cache a ctypes function global).  ``MjModel._address`` / ``MjData._address`` are the struct
pointers.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import importlib
import os
import sys
import threading
import types
from pathlib import Path
from typing import Any

from mambo_sim.plant.mjlib import libmujoco

#: The functions compiled, by module: the controllers' pure functions, the frame boundary's
#: state conversion, the plant effects' wrench, the sensors' reading and the loops themselves.
KERNEL_SOURCES = {
    "controllers.ude": ("ude_term", "ude_start", "attitude_axis", "position_axis"),
    "controllers.bounded": (
        "bounded_floor_limit",
        "bounded_reset",
        "bounded_input",
        "bounded_rate",
        "bounded_rate_limit",
        "midpoint_sigma",
        "bounded_advance",
    ),
    "controllers.stages": (
        "remainder_2pi",
        "body_from_world",
        "k_b_world",
        "bounded_x_params",
        "bounded_y_params",
        "altitude_start",
        "altitude_loop",
        "position_start",
        "position_loop",
        "attitude_start",
        "attitude_loop",
    ),
    "controllers.cascade": ("cascade_reset", "cascade_step"),
    "mambo_sim.plant.frames": (
        "state_tuple_from_mujoco",
        "body_rates_from_euler_rates",
        "euler_rates_from_body_rates",
    ),
    "mambo_sim.plant.aero": ("rotor_speed", "ground_extra", "effects_wrench"),
    "controllers.mixer": ("mix_thrusts", "matrix_rows", "limits4"),
    "mambo_sim.plant.sensors": ("pose_sample", "sensor_reading"),
    "mambo_sim.pipeline.stages": ("crash_screen", "disturbance_wrench"),
    "mambo_sim.fast.kernels": (
        "step_chunk",
        "cascade_variants",
        "sense_variants",
        "control_variants",
    ),
    "mambo_sim.fast.envkernel": ("env_step", "_axis", "env_outcome"),
}

COMPILE_NOTICE = (
    "mambo-sim: compiling the fast loop (nothing in numba's cache for this "
    "install yet: the first run after an install or an edit; 5-30 s, once)"
)

_lock = threading.Lock()
_announced = False


def jit_unavailable() -> str | None:
    """Why the compiled kernels cannot be used here (None: they can)."""
    try:
        import numba
    except ImportError:
        return "numba is not installed"
    config: Any = numba.config  # its settings are module attributes set at import (no stubs)
    if config.DISABLE_JIT:
        return "NUMBA_DISABLE_JIT is set"
    return None


def source_files(sources: dict[str, tuple[str, ...]] | None = None) -> list[Path]:
    """The files the kernels are compiled from (and this one, which builds them)."""
    files = [Path(__file__)]
    for name in sources or KERNEL_SOURCES:
        files.append(Path(str(importlib.import_module(name).__file__)))
    return files


def cache_dir(sources: dict[str, tuple[str, ...]] | None = None, root: Path | None = None) -> Path:
    """The cache directory of these sources: ``root`` (default ``$MAMBO_SIM_CACHE_DIR`` or
    ``~/.cache/mambo-sim``) / ``numba-<hash of every source file and the versions>``."""
    import llvmlite
    import mujoco
    import numba

    h = hashlib.sha256()
    for part in (numba.__version__, llvmlite.__version__, mujoco.__version__, sys.version):
        h.update(part.encode())
    for path in source_files(sources):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    if root is None:
        env = os.environ.get("MAMBO_SIM_CACHE_DIR")
        root = Path(env) if env else Path.home() / ".cache" / "mambo-sim"
    return root / f"numba-{h.hexdigest()[:20]}"


def compile_sources(
    sources: dict[str, tuple[str, ...]],
    cache: Path,
    extra: dict[str, object] | None = None,
    overrides: dict[str, dict[str, object]] | None = None,
) -> types.SimpleNamespace:
    """numba dispatchers (``cache=True`` into ``cache``) of ``sources``' functions, each
    seeing the others compiled (under any name a module binds them to: an alias such as
    ``kernels.control_step`` or a re-export); ``extra`` binds further global names
    (intrinsics) in every module, ``overrides`` names of one module (module -> name -> value,
    bound last: a plug-in's control stage and command length)."""
    import numba

    funcs = {}
    spaces = {}
    for modname, names in sources.items():
        mod = importlib.import_module(modname)
        spaces[modname] = dict(vars(mod))
        for name in names:
            funcs[name] = (modname, getattr(mod, name))
    compiled: dict[str, object] = {}
    config: Any = numba.config  # its settings are module attributes set at import (no stubs)
    saved = config.CACHE_DIR
    config.CACHE_DIR = str(cache)  # read when each dispatcher picks its cache locator
    try:
        for name, (modname, fn) in funcs.items():
            copy = types.FunctionType(
                fn.__code__, spaces[modname], fn.__name__, fn.__defaults__, fn.__closure__
            )
            copy.__qualname__ = fn.__qualname__
            copy.__module__ = fn.__module__
            compiled[name] = numba.njit(cache=True, nogil=True)(copy)
    finally:
        config.CACHE_DIR = saved
    by_id = {id(fn): compiled[name] for name, (_, fn) in funcs.items()}
    for modname, space in spaces.items():
        space.update(compiled)
        for key, value in list(space.items()):
            if id(value) in by_id:
                space[key] = by_id[id(value)]
        space.update(extra or {})
        space.update((overrides or {}).get(modname, {}))
    return types.SimpleNamespace(**compiled)


def is_cached(dispatcher) -> bool:
    """numba will load ``dispatcher``'s machine code from its cache, not compile it: the
    cache index numba reads for this function holds an entry for this CPU (numba's codegen
    "magic tuple") and the function's current bytecode, and numba accepts the index (its
    version and source stamp).  numba keeps one index per source folder inside
    ``cache_dir``: a fresh install of the same files shares the directory (it is named by
    the contents) but has no index of its own yet, so "any index in the directory" is no
    answer.

    It asks numba's own index reader (``numba.core.caching``, numba 0.68); any error there
    counts as not cached (a notice too many, never one too few)."""
    try:
        from numba.core.registry import cpu_target

        index = dispatcher._cache._cache_file._load_index()
        magic = cpu_target.target_context.codegen().magic_tuple()
        code = hashlib.sha256(dispatcher.py_func.__code__.co_code).hexdigest()
        return any(key[1] == magic and key[2][0] == code for key in index)
    except Exception:
        return False


def announce_cold_compile(dispatchers) -> None:
    """Say once a process, on stderr, that the kernels are being compiled: whenever one of
    ``dispatchers`` (the top-level kernels about to run) is not in numba's cache."""
    global _announced
    if _announced:
        return
    if not all(is_cached(d) for d in dispatchers):
        print(COMPILE_NOTICE, file=sys.stderr, flush=True)
    _announced = True


@functools.cache
def kernels() -> types.SimpleNamespace:
    """The compiled kernels of ``KERNEL_SOURCES`` (RuntimeError when ``jit_unavailable()``)."""
    reason = jit_unavailable()
    if reason is not None:
        raise RuntimeError(f"compiled kernels unavailable: {reason}")
    cache = cache_dir()
    with _lock:
        ns = compile_sources(KERNEL_SOURCES, cache, extra=_intrinsics())
    ns.cache_dir = cache
    return ns


def _intrinsics() -> dict[str, object]:
    import numba
    from numba.np.unsafe.ndarray import to_fixed_tuple

    return {
        "mj_step_raw": _mj_step_intrinsic(),
        "to_fixed_tuple": to_fixed_tuple,
        "f64_at": _pointer_intrinsic("float64"),
        "i32_at": _pointer_intrinsic("int32"),
        "carray": numba.carray,
    }


@functools.cache
def plugin_kernels(step, n_cmd: int, n_cstate: int) -> types.SimpleNamespace:
    """The compiled loop with a plug-in's control stage (``controllers.compiled``):
    ``step_chunk`` compiled afresh with ``control_step`` = ``step`` (compiled by numba unless
    it is a numba dispatcher already) and the plug-in's command and state lengths.

    Its cache is a directory of its own inside the kernels' (``cache_dir()``), named by the
    file that defines ``step``, its name and the lengths: numba's index is keyed on a
    function's file and name only, so the plug-in's ``step_chunk`` must never share the
    built-in one's.  An edit of that file compiles afresh; a function it calls from another
    file is not part of the key (numba's own limit)."""
    import inspect

    import numba
    from numba.core.registry import CPUDispatcher

    reason = jit_unavailable()
    if reason is not None:
        raise RuntimeError(f"compiled kernels unavailable: {reason}")
    fn = step.py_func if isinstance(step, CPUDispatcher) else step
    h = hashlib.sha256()
    source = inspect.getsourcefile(fn)
    h.update(Path(source).read_bytes() if source else fn.__code__.co_code)
    h.update(f"{fn.__module__}:{fn.__qualname__}:{n_cmd}:{n_cstate}".encode())
    cache = cache_dir() / f"plugin-{h.hexdigest()[:20]}"
    sources = {k: v for k, v in KERNEL_SOURCES.items() if k != "mambo_sim.fast.envkernel"}
    with _lock:
        control: Any
        if isinstance(step, CPUDispatcher):
            control = step
        else:
            config: Any = numba.config  # module attributes set at import (no stubs)
            saved = config.CACHE_DIR
            config.CACHE_DIR = str(cache)
            try:
                control = numba.njit(cache=True, nogil=True)(step)
            finally:
                config.CACHE_DIR = saved
        ns = compile_sources(
            sources,
            cache,
            extra=_intrinsics(),
            overrides={
                "mambo_sim.fast.kernels": {
                    "control_step": control,
                    "N_CMD": int(n_cmd),
                    "N_CSTATE": int(n_cstate),
                }
            },
        )
    ns.control_step = control
    ns.cache_dir = cache
    return ns


def _mj_step_intrinsic():
    """``mj_step_raw(fn, m, d)``: call the C function at address ``fn`` with two pointers."""
    from llvmlite import ir
    from numba import types as nt
    from numba.extending import intrinsic

    @intrinsic
    def mj_step_raw(typingctx, fn, m, d):
        sig = nt.void(nt.intp, nt.intp, nt.intp)

        def codegen(context, builder, signature, args):
            vp = ir.IntType(8).as_pointer()
            fnty = ir.FunctionType(ir.VoidType(), [vp, vp])
            f = builder.inttoptr(args[0], fnty.as_pointer())
            builder.call(f, [builder.inttoptr(args[1], vp), builder.inttoptr(args[2], vp)])
            return context.get_dummy_value()

        return sig, codegen

    return mj_step_raw


def _pointer_intrinsic(dtype: str):
    """``f64_at(addr)`` / ``i32_at(addr)``: an integer address as a pointer to ``dtype``, for
    ``numba.carray`` (the vector env reads each copy's MjData fields through their
    addresses: a typed List of arrays costs tens of us to pass, an address array nothing)."""
    from numba import types as nt
    from numba.extending import intrinsic

    item = getattr(nt, dtype)

    @intrinsic
    def pointer_at(typingctx, addr):
        sig = nt.CPointer(item)(nt.intp)

        def codegen(context, builder, signature, args):
            return builder.inttoptr(args[0], context.get_value_type(signature.return_type))

        return sig, codegen

    return pointer_at


@functools.cache
def mj_step_address() -> int:
    """The C address of ``mj_step`` in the libmujoco that the mujoco module loaded."""
    return int(ctypes.cast(libmujoco().mj_step, ctypes.c_void_p).value or 0)  # never NULL

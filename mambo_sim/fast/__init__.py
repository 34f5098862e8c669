"""The compiled core: the pure per-step functions and the step loop compiled with numba.

``jit`` compiles and caches; ``kernels`` is the loops' source; ``loop`` is what
``mambo_sim.run.simulate`` needs to drive the compiled loop.  Without numba (or with
``NUMBA_DISABLE_JIT=1``) every run takes the Python loop and the batch path calls the same
pure functions in plain Python.
"""

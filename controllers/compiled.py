"""The protocol by which a controller flies on the compiled loop (docs/api.md, "A
controller on the compiled loop").

A controller that has a ``compiled_control()`` method returning a ``CompiledControl`` flies
on the compiled loop (``mambo_sim.fast``) like the built-in cascades, with any
disturbances, plant effects and sensors: the loop calls ``step`` in place of
``update``, every control step, inside the compiled code.  ``step`` must be something numba
compiles in nopython mode: a ``numba.njit`` function, or a plain Python function that numba
can compile (floats, tuples, ``math``; anything it calls must be njit functions itself)::

    step(params, cstate, state, reference) -> (cstate, command)

* ``params``: the constants, a tuple of floats (``CompiledControl.params``);
* ``cstate``: the controller's state, a tuple of floats of fixed length (the value after
  ``reset``, ``CompiledControl.state``, on the first call; what the last call returned after);
* ``state``: the 15 floats of ``State`` (paper frame, measured when there are sensors),
  ``reference``: the 12 floats of ``Reference``, both as plain tuples (by index, in field
  order: ``State._fields``, ``Reference._fields``);
* ``command``: ``(F, tau_phi, tau_theta, tau_psi, phi_r, theta_r, psi_r, *signals)``, all
  floats, the references NaN when not given, the signals in the order of the controller's
  declared ``signals``.

``compiled_control()`` is called after ``reset``.  The same ``step`` should also be what
``update`` does (the Python loop flies the controller when the compiled loop cannot, with
vision, without numba or with ``compiled=False``); ``update`` returns None for a reference
that is NaN in ``step``'s command.  The compiled loop refuses a non-finite wrench (a
ControllerError, as the Python loop's check); it does not check the references.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

__all__ = ["CompiledControl"]


class CompiledControl(NamedTuple):
    """What a plug-in hands the compiled loop: its step function and its data."""

    step: Callable  # step(params, cstate, state, reference) -> (cstate, command), numba-compilable
    params: tuple[float, ...]  # constants, in the step's own order and units
    state: tuple[float, ...]  # the controller state after reset (fixed length)

"""The mixer stage: eqs (1)-(4) inverted, (F, tau_phi, tau_theta, tau_psi) -> rotor thrusts.

The paper's eqs (1)-(4) map the four rotor thrusts f_k (N) to the thrust F (N, along -z_B)
and the FRD body torques (N m); the mixer inverts that map and clips each thrust to its
rotor's range.  ``mix_thrusts`` is the one mixer every loop runs (the Python loops through
``mambo_sim.plant.mixer.Mixer.mix``, the compiled loop, the batch's loop over variants and
the vector env's kernel through ``mambo_sim.fast``): a pure function on floats and tuples,
so numba compiles the same source.  The inverse matrix itself comes from the model
(``mambo_sim.plant.mixer.allocation_matrix``: sites and gears); here it is data.

``inv`` is the inverse allocation matrix as four rows of four floats (``matrix_rows``),
``lo``/``hi`` the rotors' thrust limits (N) as four floats each.
"""

from __future__ import annotations

__all__ = ["limits4", "matrix_rows", "mix_thrusts"]


def mix_thrusts(
    inv, lo, hi, F: float, tau_phi: float, tau_theta: float, tau_psi: float
) -> tuple[float, float, float, float, int]:
    """Rotor thrusts (N) of the wrench by eqs (1)-(4) inverted, each clipped to ``lo..hi``.

    Returns ``(f0, f1, f2, f3, mask)``: bit k-1 of ``mask`` is set when rotor k was clipped.
    A non-finite wrench gives NaN thrusts (NaN passes both comparisons): the caller refuses
    them (``Mixer.mix`` raises, the compiled loops stop with their NaN status)."""
    (a0, a1, a2, a3), (b0, b1, b2, b3), (c0, c1, c2, c3), (d0, d1, d2, d3) = inv
    f0 = a0 * F + a1 * tau_phi + a2 * tau_theta + a3 * tau_psi
    f1 = b0 * F + b1 * tau_phi + b2 * tau_theta + b3 * tau_psi
    f2 = c0 * F + c1 * tau_phi + c2 * tau_theta + c3 * tau_psi
    f3 = d0 * F + d1 * tau_phi + d2 * tau_theta + d3 * tau_psi
    l0, l1, l2, l3 = lo
    h0, h1, h2, h3 = hi
    mask = 0
    # Unrolled: a loop over the four rotors cost as much as the whole allocation (CPython).
    if f0 < l0:
        f0, mask = l0, mask | 1
    elif f0 > h0:
        f0, mask = h0, mask | 1
    if f1 < l1:
        f1, mask = l1, mask | 2
    elif f1 > h1:
        f1, mask = h1, mask | 2
    if f2 < l2:
        f2, mask = l2, mask | 4
    elif f2 > h2:
        f2, mask = h2, mask | 4
    if f3 < l3:
        f3, mask = l3, mask | 8
    elif f3 > h3:
        f3, mask = h3, mask | 8
    return f0, f1, f2, f3, mask


def matrix_rows(a) -> tuple:
    """A 4x4 matrix (nested sequences, or a 2-D array also inside numba) as four 4-tuples of
    floats: ``mix_thrusts``'s ``inv``."""
    return (
        (float(a[0][0]), float(a[0][1]), float(a[0][2]), float(a[0][3])),
        (float(a[1][0]), float(a[1][1]), float(a[1][2]), float(a[1][3])),
        (float(a[2][0]), float(a[2][1]), float(a[2][2]), float(a[2][3])),
        (float(a[3][0]), float(a[3][1]), float(a[3][2]), float(a[3][3])),
    )


def limits4(a) -> tuple[float, float, float, float]:
    """Four thrust limits (a sequence or a 1-D array) as a 4-tuple of floats."""
    return float(a[0]), float(a[1]), float(a[2]), float(a[3])

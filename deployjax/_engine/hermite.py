"""The cubic Hermite interpolant of a solver step: the one cubic with values ``y0``,
``y1`` and scaled slopes ``d0 = h dy/dt(t0)``, ``d1 = h dy/dt(t1)`` at ``s = 0`` and
``s = 1``, where ``s = (t - t0) / h`` and ``h = t1 - t0``::

    p(s) = h00(s) y0 + h10(s) d0 + h01(s) y1 + h11(s) d1
         = a s^3 + b s^2 + c s + y0,
    a = 2 (y0 - y1) + d0 + d1,   b = 3 (y1 - y0) - 2 d0 - d1,   c = d0.

Fourth-order accurate in ``h`` for a smooth ``y``. It fills the plotted series
between steps, gives the states at requested sample times, and locates the minimum
of T_V inside a step (`deployjax._engine.tracking`). Plain arithmetic: the functions work
on NumPy and JAX arrays alike, elementwise.
"""


def hermite(s, y0, d0, y1, d1):
    """p(s) in the basis form (the interpolated value at ``s`` in [0, 1])."""
    h00 = 2 * s**3 - 3 * s**2 + 1
    h10 = s**3 - 2 * s**2 + s
    h01 = -2 * s**3 + 3 * s**2
    h11 = s**3 - s**2
    return h00 * y0 + h10 * d0 + h01 * y1 + h11 * d1


def hermite_coefficients(y0, d0, y1, d1):
    """``(a, b, c)`` of the power form ``p(s) = a s^3 + b s^2 + c s + y0``."""
    a = 2.0 * (y0 - y1) + d0 + d1
    b = 3.0 * (y1 - y0) - 2.0 * d0 - d1
    return a, b, d0

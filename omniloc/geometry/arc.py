"""The compiled SE(2) primitives: the exponential (a pose moved along the arc of a constant
twist) and the angle wrap.

:func:`arc_step` is the one implementation of the step, used by
:func:`omniloc.geometry.integrate_twist` (from Python), the wheel odometry and the 1 kHz motor
loop (inside their kernels). :func:`wrap_angle_kernel` is
:func:`omniloc.geometry.se2.wrap_angle` for compiled code: the same formula, the same results.
"""

from __future__ import annotations

import math

from .._jit import njit

__all__ = ["arc_step", "wrap_angle_kernel"]


@njit
def arc_step(x, y, th, dx, dy, dth):
    """Pose (x, y, th) [m, m, rad] moved by the body-frame displacement (dx, dy, dth) along the exact arc.

    (dx, dy, dth) is a constant twist times its duration, in the robot frame at the start
    [m, m, rad]. The result's heading is wrapped to (-pi, pi] when |dth| < 2 pi and the
    start heading is in range (one add or subtract, no division).
    """
    if abs(dth) < 1e-6:  # series expansion of sin(d)/d and (1 - cos d)/d, exact to ~1e-18 relative
        a = 1.0 - dth * dth / 6.0
        b = dth / 2.0 - dth * dth * dth / 24.0
    else:
        a = math.sin(dth) / dth
        b = (1.0 - math.cos(dth)) / dth
    mx = a * dx - b * dy
    my = b * dx + a * dy
    c, s = math.cos(th), math.sin(th)
    th = th + dth
    if th > math.pi:
        th -= 2.0 * math.pi
    elif th <= -math.pi:
        th += 2.0 * math.pi
    return x + c * mx - s * my, y + s * mx + c * my, th


@njit
def wrap_angle_kernel(a):
    """Angle ``a`` [rad] wrapped to (-pi, pi], in compiled code.

    The formula of :func:`omniloc.geometry.se2.wrap_angle` (bit for bit the same
    result): ``pi - (pi - a) mod 2 pi``, and ``+ 2 pi`` when the modulo rounds up
    to 2 pi. NaN and infinities give NaN.
    """
    w = math.pi - (math.pi - a) % (2.0 * math.pi)
    if w <= -math.pi:
        w += 2.0 * math.pi
    return w

r"""Desired joint trajectories x_d(t) with analytic first and second derivatives.

===========  ===========================  ======  ===========
symbol       meaning                      shape   unit
===========  ===========================  ======  ===========
x_d          desired joint positions      (3,)    rad
xd_d         :math:`\dot x_d`             (3,)    rad/s
xdd_d        :math:`\ddot x_d`            (3,)    rad/s^2
w            angular frequency            scalar  rad/s
===========  ===========================  ======  ===========

Both are the paper's, as printed (Section 4 and the Appendix):

.. math:: x_d(t) = [\cos wt - 1,\; \cos wt - 1,\; \sin(wt + \pi/2) - 1]^T

with w = 1/(5 pi) ("slow", Section 4, where "t/5pi" is read as t/(5 pi)) and w = 1 ("fast",
Appendix). Note: as printed, sin(wt + pi/2) = cos(wt), so x_d,3 is identical to x_d,1; this is
implemented as printed. x_d(0) = 0, so Set1 = [0, 0, 0] starts on the trajectory.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from graph_common.compiling import jit

__all__ = ["Trajectory", "SLOW", "FAST", "by_name", "trajectory_at"]

Vec3 = tuple[float, float, float]


@jit
def trajectory_at(w: float, t_s: float) -> tuple[Vec3, Vec3, Vec3]:
    """(x_d, xd_d, xdd_d) of the family at angular frequency w [rad/s], time t_s [s]."""
    c, s = math.cos(w * t_s), math.sin(w * t_s)
    c3, s3 = math.cos(w * t_s + 0.5 * math.pi), math.sin(w * t_s + 0.5 * math.pi)
    return ((c - 1.0, c - 1.0, s3 - 1.0),
            (-w * s, -w * s, w * c3),
            (-w * w * c, -w * w * c, -w * w * s3))


@dataclass(frozen=True)
class Trajectory:
    """The paper's trajectory family at angular frequency ``w`` [rad/s]."""

    name: str
    w: float

    def __call__(self, t_s: float) -> tuple[Vec3, Vec3, Vec3]:
        """(x_d, xd_d, xdd_d) at time t_s [s]; units rad, rad/s, rad/s^2."""
        return trajectory_at(float(self.w), float(t_s))


SLOW = Trajectory("slow", 1.0 / (5.0 * math.pi))
FAST = Trajectory("fast", 1.0)


def by_name(name: str) -> Trajectory:
    """The trajectory of that name: ``slow`` (Section 4) or ``fast`` (Appendix)."""
    table = {"slow": SLOW, "fast": FAST}
    if name not in table:
        raise ValueError(f"trajectory must be one of {sorted(table)}, got {name!r}")
    return table[name]

r"""Joint-space PID with integral action (benchmark "PID" of the paper, its ref. [46]).

.. math:: u = K_P e + K_I \int_0^t e\,d\tau + K_D \dot e, \qquad e = x_d - q

=======  ===============================  ======  =============
symbol   meaning                          shape   unit
=======  ===============================  ======  =============
e        position error x_d - q           (3,)    rad
K_P      proportional gains (diagonal)    (3,)    N m/rad
K_I      integral gains                   (3,)    N m/(rad s)
K_D      derivative gains                 (3,)    N m s/rad
=======  ===============================  ======  =============

The textbook independent-joint PID (e.g. Spong, Hutchinson & Vidyasagar, *Robot Modeling and
Control*, Sec. 8.3), without model or gravity feed-forward: gravity is taken up by the integral
term. The integral is advanced between samples with the previous error held.

Gains (documented choice): K_P = (800, 1500, 500), K_I = (400, 800, 250), K_D = (80, 150, 40).
With lambda(M) in [1.08, 7.75] kg m^2 these give closed-loop joint bandwidths of roughly
10-30 rad/s, well below the Nyquist limit of any rate used here, and keep |u| within the
PUMA 560 torque limits in scenario 1.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from ppc_controller_node.base import (NO_INTEGRAL, IntegralMemory, KernelLaw, Vec3,
                                      diag_tuple, dot, held_rate_integral, limits_or_inf,
                                      require_positive, saturate, sub)
from ppc_controller_node.trajectory import SLOW, Trajectory
from graph_common.compiling import jit


@dataclass(frozen=True)
class PidGains:
    """Diagonal PID gains, joint order."""

    kp: Vec3 = (800.0, 1500.0, 500.0)
    ki: Vec3 = (400.0, 800.0, 250.0)
    kd: Vec3 = (80.0, 150.0, 40.0)
    torque_limits: Vec3 | None = None

    def __post_init__(self) -> None:
        require_positive(self, "kp", "ki", "kd", "torque_limits")


class PidConstants(NamedTuple):
    """Kernel constants: the gains and torque limits (inf = off)."""

    kp: Vec3
    ki: Vec3
    kd: Vec3
    limits: Vec3


@jit
def pid_kernel(k: PidConstants, mem: IntegralMemory, t_s: float, dt_s: float, q: Vec3,
               qd: Vec3, ref):
    """u = K_P e + K_I int e + K_D e_dot with constants k at time t_s [s], dt_s [s] after the
    previous sample, for the state (q, qd) and the reference ``ref`` = (x_d, xd_d, xdd_d);
    mem = (int e (3), e of the previous sample (3))."""
    x_d, xd_d, _ = ref
    e = sub(x_d, q)
    ed = sub(xd_d, qd)
    ie = held_rate_integral(mem.integral, dt_s, mem.e_prev)
    u = (k.kp[0] * e[0] + k.ki[0] * ie[0] + k.kd[0] * ed[0],
         k.kp[1] * e[1] + k.ki[1] * ie[1] + k.kd[1] * ed[1],
         k.kp[2] * e[2] + k.ki[2] * ie[2] + k.kd[2] * ed[2])
    u, sat = saturate(u, k.limits)
    mem = IntegralMemory(ie, e)
    d = diag_tuple((-e[0], -e[1], -e[2]), norm_e1=math.sqrt(dot(e, e)), saturated=sat)
    return u, mem, d


class Pid(KernelLaw):
    """Independent-joint PID; ``update`` returns u [N m] (3,)."""

    kernel = staticmethod(pid_kernel)

    def __init__(self, gains: PidGains = PidGains(), trajectory: Trajectory = SLOW) -> None:
        super().__init__(gains, trajectory)

    def kernel_constants(self) -> PidConstants:
        g = self.gains
        return PidConstants(g.kp, g.ki, g.kd, limits_or_inf(g.torque_limits))

    def initial_memory(self) -> IntegralMemory:
        return NO_INTEGRAL

r"""Sliding-mode control on a PID sliding surface, with boundary layer (benchmark "SMPID", ref. [47]).

.. math::
    s = \dot e + \lambda_1 e + \lambda_2 \int_0^t e\,d\tau, \quad e = q - x_d \\
    u = M_0(q)(\ddot x_d - \lambda_1 \dot e - \lambda_2 e) + C_0(q,\dot q)\dot q + G_0(q)
        - K_D s - K\,\mathrm{sat}(s/\phi_b)

========  =========================================  ======  ==========
symbol    meaning                                    shape   unit
========  =========================================  ======  ==========
s         PID sliding variable                       (3,)    rad/s
lambda1   surface slope                              (3,)    1/s
lambda2   surface integral weight                    (3,)    1/s^2
K_D       linear reaching gain                       (3,)    N m s/rad
K         switching gain                             (3,)    N m
phi_b     boundary-layer width (sat instead of sign) scalar  rad/s
M0,C0,G0  nominal model (published constants)        -       -
========  =========================================  ======  ==========

The PID-sliding-surface SMC with equivalent control on the nominal model and a saturation
boundary layer (Slotine & Li, *Applied Nonlinear Control*, Sec. 7.2-7.3, with the integral
surface as in the SMPID literature). The nominal model never sees the plant's perturbed constants
or its friction. Gains (documented choice): lambda1 = 20, lambda2 = 100, K_D = 50, K = 20,
phi_b = 0.05 rad/s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from ppc_controller_node.base import (NO_INTEGRAL, IntegralMemory, KernelLaw, Vec3,
                                      diag_tuple, dot, held_rate_integral, limits_or_inf,
                                      nominal_inverse_dynamics, require_positive, saturate, sub)
from ppc_controller_node.trajectory import SLOW, Trajectory
from graph_common.compiling import jit


@dataclass(frozen=True)
class SmpidGains:
    """SMPID gains, joint order."""

    lambda1: Vec3 = (20.0, 20.0, 20.0)
    lambda2: Vec3 = (100.0, 100.0, 100.0)
    kd: Vec3 = (50.0, 50.0, 50.0)
    k_switch: Vec3 = (20.0, 20.0, 20.0)
    boundary_layer: float = 0.05
    torque_limits: Vec3 | None = None

    def __post_init__(self) -> None:
        require_positive(self, "lambda1", "lambda2", "kd", "k_switch", "boundary_layer",
                         "torque_limits")


class SmpidExtra(NamedTuple):
    """The law's own diagnostics: ‖s‖ of the sliding variable."""

    norm_s: float


class SmpidConstants(NamedTuple):
    """Kernel constants: the gains and torque limits (inf = off)."""

    lambda1: Vec3
    lambda2: Vec3
    kd: Vec3
    k_switch: Vec3
    boundary_layer: float
    limits: Vec3


@jit
def _sat(x: float) -> float:
    return max(-1.0, min(1.0, x))


@jit
def smpid_kernel(k: SmpidConstants, mem: IntegralMemory, t_s: float, dt_s: float, q: Vec3,
                 qd: Vec3, ref):
    """The SMPID law with constants k at time t_s [s], dt_s [s] after the previous sample, for
    the state (q, qd) and the reference ``ref`` = (x_d, xd_d, xdd_d); mem = (int e (3),
    previous e (3))."""
    x_d, xd_d, xdd_d = ref
    e = sub(q, x_d)
    ed = sub(qd, xd_d)
    ie = held_rate_integral(mem.integral, dt_s, mem.e_prev)
    l1, l2 = k.lambda1, k.lambda2
    s = (ed[0] + l1[0] * e[0] + l2[0] * ie[0], ed[1] + l1[1] * e[1] + l2[1] * ie[1],
         ed[2] + l1[2] * e[2] + l2[2] * ie[2])
    a = (xdd_d[0] - l1[0] * ed[0] - l2[0] * e[0], xdd_d[1] - l1[1] * ed[1] - l2[1] * e[1],
         xdd_d[2] - l1[2] * ed[2] - l2[2] * e[2])
    tau0 = nominal_inverse_dynamics(q, qd, a)
    b = k.boundary_layer
    u = (tau0[0] - k.kd[0] * s[0] - k.k_switch[0] * _sat(s[0] / b),
         tau0[1] - k.kd[1] * s[1] - k.k_switch[1] * _sat(s[1] / b),
         tau0[2] - k.kd[2] * s[2] - k.k_switch[2] * _sat(s[2] / b))
    u, sat = saturate(u, k.limits)
    mem = IntegralMemory(ie, e)
    d = diag_tuple(e, norm_e1=math.sqrt(dot(e, e)), saturated=sat,
                   extra=SmpidExtra(norm_s=math.sqrt(dot(s, s))))
    return u, mem, d


class Smpid(KernelLaw):
    """SMPID on the nominal model; ``update`` returns u [N m] (3,)."""

    kernel = staticmethod(smpid_kernel)
    EXTRA = SmpidExtra._fields

    def __init__(self, gains: SmpidGains = SmpidGains(), trajectory: Trajectory = SLOW) -> None:
        super().__init__(gains, trajectory)

    def kernel_constants(self) -> SmpidConstants:
        g = self.gains
        return SmpidConstants(g.lambda1, g.lambda2, g.kd, g.k_switch, float(g.boundary_layer),
                              limits_or_inf(g.torque_limits))

    def initial_memory(self) -> IntegralMemory:
        return NO_INTEGRAL

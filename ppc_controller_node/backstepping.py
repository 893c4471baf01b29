r"""Model-based barrier backstepping shared by the LogBLF and TanBLF benchmarks.

.. math::
    \alpha_1 = \dot x_d - k_1 e_1, \quad e_2 = \dot q - \alpha_1, \quad
    \dot\alpha_1 = \ddot x_d - k_1 \dot e_1 \\
    u = M_0(q)\,(\dot\alpha_1 - k_2 e_2 - \beta(e_1)\,e_1) + C_0(q,\dot q)\dot q + G_0(q)

with the barrier's coupling gain beta = dV1/d(|e1|^2) x 2: 1/(kb^2 - |e1|^2) for the log BLF,
sec^2(pi |e1|^2 / (2 kb^2)) for the tan BLF. With the exact model, V = V1 + |e2|^2/2 gives
Vdot = -k1 beta |e1|^2 - k2 |e2|^2. The benchmarks use the nominal model (published constants,
no friction), never the plant's perturbed one.

Barrier guard: both barriers are undefined once |e1| >= kb. rho = |e1|^2/kb^2 is saturated at
``barrier_rho_max`` for beta (finite, large), the sample is flagged and counted; no NaN.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from ppc_controller_node.base import (KernelLaw, Vec3, diag_tuple, dot, limits_or_inf,
                                      nominal_inverse_dynamics, require_positive, saturate, sub)
from ppc_controller_node.trajectory import SLOW, Trajectory
from graph_common.compiling import jit

LOG, TAN = 0, 1     # BlfConstants.barrier


@dataclass(frozen=True)
class BlfGains:
    """Gains of the barrier backstepping benchmarks (documented choice: k1 = 20, k2 = 50)."""

    k1: float = 20.0             # [1/s]
    k2: float = 50.0             # [1/s]
    kb: float = 0.1              # barrier on |e1| [rad], the paper's gamma1
    barrier_rho_max: float = 0.99
    torque_limits: Vec3 | None = None

    def __post_init__(self) -> None:
        require_positive(self, "k1", "k2", "kb", "torque_limits")
        if not 0.0 < self.barrier_rho_max < 1.0:
            raise ValueError(f"BlfGains.barrier_rho_max must be in (0, 1), got "
                             f"{self.barrier_rho_max!r}")


class BlfConstants(NamedTuple):
    """Kernel constants: gains, torque limits (inf = off), barrier kind."""

    k1: float
    k2: float
    kb: float
    barrier_rho_max: float
    limits: Vec3
    barrier: int


class BlfExtra(NamedTuple):
    """The law's own diagnostics: ‖e2‖ [rad/s]."""

    norm_e2: float


class BlfMemory(NamedTuple):
    """What the barrier laws keep from one sample to the next (the kernel's ``mem``)."""

    violations: float         # barrier violations so far


@jit
def coupling(barrier: int, kb: float, rho: float) -> float:
    """beta of rho = |e1|^2 / kb^2 in [0, 1) for the barrier kind barrier:
    1 / (kb^2 (1 - rho)) [1/rad^2] for LOG,
    sec^2(pi rho / 2) [-] for TAN."""
    if barrier == LOG:
        return 1.0 / (kb * kb * (1.0 - rho))
    c = math.cos(0.5 * math.pi * rho)
    return 1.0 / (c * c)


@jit
def blf_kernel(k: BlfConstants, mem: BlfMemory, t_s: float, dt_s: float, q: Vec3, qd: Vec3,
               ref):
    """The barrier backstepping law with constants k at time t_s [s] (dt_s [s] after the
    previous sample; the law keeps no integral) for the state (q, qd) and the reference
    ``ref`` = (x_d, xd_d, xdd_d); mem: :class:`BlfMemory`."""
    x_d, xd_d, xdd_d = ref
    e1 = sub(q, x_d)
    e1d = sub(qd, xd_d)
    rho = dot(e1, e1) / (k.kb * k.kb)
    violation = rho >= k.barrier_rho_max
    violations = mem.violations + (1.0 if violation else 0.0)
    beta = coupling(k.barrier, k.kb, min(rho, k.barrier_rho_max))
    alpha1 = (xd_d[0] - k.k1 * e1[0], xd_d[1] - k.k1 * e1[1], xd_d[2] - k.k1 * e1[2])
    e2 = sub(qd, alpha1)
    a = (xdd_d[0] - k.k1 * e1d[0] - k.k2 * e2[0] - beta * e1[0],
         xdd_d[1] - k.k1 * e1d[1] - k.k2 * e2[1] - beta * e1[1],
         xdd_d[2] - k.k1 * e1d[2] - k.k2 * e2[2] - beta * e1[2])
    u, sat = saturate(nominal_inverse_dynamics(q, qd, a), k.limits)
    n1 = math.sqrt(dot(e1, e1))
    d = diag_tuple(e1, norm_e1=n1, saturated=sat, norm_z1=n1, gamma1=k.kb, violation=violation,
                   violations=violations, extra=BlfExtra(norm_e2=math.sqrt(dot(e2, e2))))
    return u, BlfMemory(violations), d


class BarrierBackstepping(KernelLaw):
    """Base of LogBlf / TanBlf; subclasses set ``BARRIER`` (LOG or TAN)."""

    kernel = staticmethod(blf_kernel)
    EXTRA = BlfExtra._fields
    BARRIER = LOG

    def __init__(self, gains: BlfGains = BlfGains(), trajectory: Trajectory = SLOW) -> None:
        super().__init__(gains, trajectory)

    def kernel_constants(self) -> BlfConstants:
        g = self.gains
        return BlfConstants(float(g.k1), float(g.k2), float(g.kb), float(g.barrier_rho_max),
                            limits_or_inf(g.torque_limits), self.BARRIER)

    def initial_memory(self) -> BlfMemory:
        return BlfMemory(0.0)

    def coupling(self, rho: float) -> float:
        """beta as a function of rho = |e1|^2 / kb^2 in [0, 1)."""
        return coupling(self.BARRIER, float(self.gains.kb), float(rho))

r"""Computed-torque control on the nominal model (benchmark "CTC"; not in the paper): the
textbook baseline, written as a plug-in law (:mod:`ppc_controller_node.plugin`) the way a user
would write one.

.. math:: u = \hat M(q)\,(\ddot x_d + K_d \dot e + K_p e) + \hat C(q, \dot q)\,\dot q
          + \hat G(q), \qquad e = x_d - q

with the *nominal* published constants (M̂, Ĉ, Ĝ: ``base.nominal_inverse_dynamics``), so it
cancels the rigid-body dynamics it knows and leaves friction, faults and the inertia
uncertainty to the PD terms. Defaults: K_p = ω² and K_d = 2ζω per joint with ω = 20 rad/s,
ζ = 1 (a critically damped 20 rad/s error loop on the nominal model).

Two classes, one law. :class:`ComputedTorque` is the worked example of a plug-in in plain
Python (``ppc_controller_node.ctc:ComputedTorque``); :class:`ComputedTorqueKernel` is the same
law with its own compiled kernel, the second step of the walk-through (``base.KernelLaw``), and
is what the short name ``ctc`` runs: its closed loop is compiled (and cached) like the built-in
laws'. The two give
bit-identical samples (tested): the kernel does the same float operations in the same order.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from typing import NamedTuple

from ppc_controller_node.base import (KernelLaw, Vec3, diag_tuple, nominal_inverse_dynamics,
                                      require_positive)
from ppc_controller_node.plugin import PluginLaw
from ppc_controller_node.trajectory import SLOW, Trajectory, trajectory_at
from puma_sim_node.compiling import jit


@dataclass(frozen=True)
class CtcGains:
    """Computed-torque gains, joint order."""

    kp: Vec3 = (400.0, 400.0, 400.0)     # K_p [1/s^2]
    kd: Vec3 = (40.0, 40.0, 40.0)        # K_d [1/s]

    def __post_init__(self) -> None:
        require_positive(self, "kp", "kd")


class ComputedTorque(PluginLaw):
    """u = M̂(q)(ẍ_d + K_d ė + K_p e) + Ĉ q̇ + Ĝ (see the module docstring)."""

    label = "CTC"
    Gains = CtcGains
    EXTRA = ("norm_e_dot",)

    def update(self, t_s: float, q: Vec3, qd: Vec3) -> tuple[Vec3, dict[str, float]]:
        """The torque u [N m] for ``q`` [rad], ``qd`` [rad/s] at ``t_s`` [s], and ‖ė‖."""
        x, xd, xdd = self.trajectory(t_s)
        g = self.gains
        e = [x[i] - q[i] for i in range(3)]
        ed = [xd[i] - qd[i] for i in range(3)]
        a = tuple(xdd[i] + g.kd[i] * ed[i] + g.kp[i] * e[i] for i in range(3))
        u = nominal_inverse_dynamics(tuple(q), tuple(qd), a)
        return u, {"norm_e_dot": math.sqrt(sum(v * v for v in ed))}


class CtcConstants(NamedTuple):
    """Kernel constants: the gains and the trajectory's w [rad/s]."""

    kp: Vec3
    kd: Vec3
    w: float


@jit
def ctc_kernel(k: CtcConstants, mem: tuple, t_s: float, q: Vec3, qd: Vec3):
    """:meth:`ComputedTorque.update` compiled: u with constants k at time t_s [s] for the
    state (q, qd); mem is empty (the law keeps nothing between samples)."""
    x, xd, xdd = trajectory_at(k.w, t_s)
    e = (x[0] - q[0], x[1] - q[1], x[2] - q[2])
    ed = (xd[0] - qd[0], xd[1] - qd[1], xd[2] - qd[2])
    a = (xdd[0] + k.kd[0] * ed[0] + k.kp[0] * e[0], xdd[1] + k.kd[1] * ed[1] + k.kp[1] * e[1],
         xdd[2] + k.kd[2] * ed[2] + k.kp[2] * e[2])
    u = nominal_inverse_dynamics(q, qd, a)
    e1 = (q[0] - x[0], q[1] - x[1], q[2] - x[2])
    d = diag_tuple(e1, norm_e1=math.sqrt(e1[0] * e1[0] + e1[1] * e1[1] + e1[2] * e1[2]),
                   saturated=False,
                   x1=math.sqrt(0.0 + ed[0] * ed[0] + ed[1] * ed[1] + ed[2] * ed[2]))
    return u, mem, d


class ComputedTorqueKernel(KernelLaw):
    """:class:`ComputedTorque` with its own kernel (``ctc``; see the module docstring)."""

    label = "CTC"
    Gains = CtcGains
    EXTRA = ("norm_e_dot",)
    kernel = staticmethod(ctc_kernel)

    def __init__(self, gains: CtcGains = CtcGains(), trajectory: Trajectory = SLOW) -> None:
        super().__init__(gains, trajectory)

    def kernel_constants(self) -> CtcConstants:
        return CtcConstants(self.gains.kp, self.gains.kd, self.trajectory.w)

    def initial_memory(self) -> tuple:
        return ()

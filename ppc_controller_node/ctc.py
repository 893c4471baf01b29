r"""Computed-torque control on the nominal model (benchmark "CTC"; not in the paper): the
textbook baseline, written as a plug-in law (:mod:`ppc_controller_node.plugin`) the way a user
would write one.

.. math:: u = \hat M(q)\,(\ddot x_d + K_d \dot e + K_p e) + \hat C(q, \dot q)\,\dot q
          + \hat G(q), \qquad e = x_d - q

with the *nominal* published constants (M̂, Ĉ, Ĝ: ``base.nominal_inverse_dynamics``), so it
cancels the rigid-body dynamics it knows and leaves friction, faults and the inertia
uncertainty to the PD terms. Defaults: K_p = ω² and K_d = 2ζω per joint with ω = 20 rad/s,
ζ = 1 (a critically damped 20 rad/s error loop on the nominal model).

The law is written once, :func:`computed_torque`. :class:`ComputedTorqueKernel` runs it as a
compiled kernel (``base.KernelLaw``), and is what the short name ``ctc`` runs: its closed loop
is compiled (and cached) like the built-in laws'. :class:`ComputedTorque` runs the same
function's source as plain Python through the plug-in contract
(``ppc_controller_node.ctc:ComputedTorque``), which the tests use to check that a plug-in and a
kernel law give the same samples.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from typing import NamedTuple

from ppc_controller_node.base import (KernelLaw, Vec3, diag_tuple, nominal_inverse_dynamics,
                                      require_positive)
from ppc_controller_node.plugin import PluginLaw
from ppc_controller_node.trajectory import SLOW, Trajectory
from graph_common.compiling import jit


@dataclass(frozen=True)
class CtcGains:
    """Computed-torque gains, joint order."""

    kp: Vec3 = (400.0, 400.0, 400.0)     # K_p [1/s^2]
    kd: Vec3 = (40.0, 40.0, 40.0)        # K_d [1/s]

    def __post_init__(self) -> None:
        require_positive(self, "kp", "kd")


@jit
def computed_torque(kp: Vec3, kd: Vec3, q: Vec3, qd: Vec3, ref) -> tuple[Vec3, Vec3, float]:
    """The law: u [N m] (3,) for gains kp [1/s^2], kd [1/s] (3,), the state q [rad],
    qd [rad/s] (3,) and the reference ``ref`` = (x_d, xd_d, xdd_d); also e1 = q - x_d [rad]
    and ‖ė‖ [rad/s]."""
    x, xd, xdd = ref
    e = (x[0] - q[0], x[1] - q[1], x[2] - q[2])
    ed = (xd[0] - qd[0], xd[1] - qd[1], xd[2] - qd[2])
    a = (xdd[0] + kd[0] * ed[0] + kp[0] * e[0], xdd[1] + kd[1] * ed[1] + kp[1] * e[1],
         xdd[2] + kd[2] * ed[2] + kp[2] * e[2])
    u = nominal_inverse_dynamics(q, qd, a)
    e1 = (q[0] - x[0], q[1] - x[1], q[2] - x[2])
    return u, e1, math.sqrt(ed[0] * ed[0] + ed[1] * ed[1] + ed[2] * ed[2])


#: :func:`computed_torque`'s source run as plain Python (not compiled)
_computed_torque_py = getattr(computed_torque, "py_func", computed_torque)


class CtcExtra(NamedTuple):
    """The law's own diagnostics: ‖ė‖ [rad/s]."""

    norm_e_dot: float


class ComputedTorque(PluginLaw):
    """:func:`computed_torque` as a plain-Python plug-in law."""

    label = "CTC"
    Gains = CtcGains
    EXTRA = CtcExtra._fields

    def update(self, t_s: float, dt_s: float, q: Vec3, qd: Vec3,
               ref) -> tuple[Vec3, dict[str, float]]:
        """The torque u [N m] for ``q`` [rad], ``qd`` [rad/s] and the reference ``ref`` at
        ``t_s`` [s], and ‖ė‖."""
        u, _, norm_ed = _computed_torque_py(self.gains.kp, self.gains.kd, tuple(q), tuple(qd),
                                            ref)
        return u, {"norm_e_dot": norm_ed}


class CtcConstants(NamedTuple):
    """Kernel constants: the gains."""

    kp: Vec3
    kd: Vec3


@jit
def ctc_kernel(k: CtcConstants, mem: tuple, t_s: float, dt_s: float, q: Vec3, qd: Vec3, ref):
    """:func:`computed_torque` as a law kernel (constants k, time t_s [s], dt_s [s], state
    (q, qd), reference ``ref``); mem is empty (the law keeps nothing between samples)."""
    u, e1, norm_ed = computed_torque(k.kp, k.kd, q, qd, ref)
    d = diag_tuple(e1, norm_e1=math.sqrt(e1[0] * e1[0] + e1[1] * e1[1] + e1[2] * e1[2]),
                   saturated=False, extra=CtcExtra(norm_e_dot=norm_ed))
    return u, mem, d


class ComputedTorqueKernel(KernelLaw):
    """:class:`ComputedTorque` with its own kernel (``ctc``; see the module docstring)."""

    label = "CTC"
    Gains = CtcGains
    EXTRA = CtcExtra._fields
    kernel = staticmethod(ctc_kernel)

    def __init__(self, gains: CtcGains = CtcGains(), trajectory: Trajectory = SLOW) -> None:
        super().__init__(gains, trajectory)

    def kernel_constants(self) -> CtcConstants:
        return CtcConstants(self.gains.kp, self.gains.kd)

    def initial_memory(self) -> tuple:
        return ()

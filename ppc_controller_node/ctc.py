r"""Computed-torque control on the nominal model (benchmark "CTC"; not in the paper): the
textbook baseline, written as a plug-in law (:mod:`ppc_controller_node.plugin`) the way a user
would write one.

.. math:: u = \hat M(q)\,(\ddot x_d + K_d \dot e + K_p e) + \hat C(q, \dot q)\,\dot q
          + \hat G(q), \qquad e = x_d - q

with the *nominal* published constants (M̂, Ĉ, Ĝ: ``base.nominal_inverse_dynamics``), so it
cancels the rigid-body dynamics it knows and leaves friction, faults and the inertia
uncertainty to the PD terms. Defaults: K_p = ω² and K_d = 2ζω per joint with ω = 20 rad/s,
ζ = 1 (a critically damped 20 rad/s error loop on the nominal model).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from ppc_controller_node.base import Vec3, nominal_inverse_dynamics, require_positive
from ppc_controller_node.plugin import PluginLaw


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

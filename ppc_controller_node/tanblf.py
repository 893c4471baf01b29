r"""Tan-barrier backstepping on the nominal model, no scaling function (benchmark "TanBLF", ref. [34]).

.. math:: V_1 = \frac{k_b^2}{\pi}\tan\frac{\pi\|e_1\|^2}{2k_b^2}, \qquad
          \beta = \sec^2\frac{\pi\|e_1\|^2}{2k_b^2}

The tangent-type BLF backstepping (as in the paper's ref. [34]; the barrier of the proposed law,
eq. (21), on e1 itself instead of the scaled z1) with a model-based second step using the
nominal inertia matrix. Without the scaling function it is only defined for |e1(0)| < kb.
Equations, symbols and the barrier guard: :mod:`ppc_controller_node.backstepping`.
"""
from __future__ import annotations

from ppc_controller_node.backstepping import TAN, BarrierBackstepping, BlfGains

__all__ = ["TanBlf", "BlfGains"]


class TanBlf(BarrierBackstepping):
    """TanBLF benchmark: beta = sec^2(pi rho / 2) [-]
    (:func:`~ppc_controller_node.backstepping.coupling`)."""

    BARRIER = TAN

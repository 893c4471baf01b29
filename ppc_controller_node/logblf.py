r"""Log-barrier backstepping on the nominal model (benchmark "LogBLF", the paper's ref. [48]).

.. math:: V_1 = \tfrac12 \log\frac{k_b^2}{k_b^2 - \|e_1\|^2}, \qquad
          \beta = \frac{1}{k_b^2 - \|e_1\|^2}

The log-type BLF backstepping of K. P. Tee, S. S. Ge, E. H. Tay, "Barrier Lyapunov functions
for the control of output-constrained nonlinear systems", Automatica 45(4), 2009, applied to the
error norm (one barrier |e1| < kb, as the paper's PPB) with a model-based second step. Equations,
symbols and the barrier guard: :mod:`ppc_controller_node.backstepping`.
"""
from __future__ import annotations

from ppc_controller_node.backstepping import LOG, BarrierBackstepping, BlfGains

__all__ = ["LogBlf", "BlfGains"]


class LogBlf(BarrierBackstepping):
    """LogBLF benchmark: beta = 1 / (kb^2 (1 - rho)) [1/rad^2]
    (:func:`~ppc_controller_node.backstepping.coupling`)."""

    BARRIER = LOG

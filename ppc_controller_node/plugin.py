"""Bring your own control law: the plug-in interface.

A plug-in law is a class derived from :class:`PluginLaw`::

    from dataclasses import dataclass
    from ppc_controller_node.plugin import PluginLaw

    @dataclass(frozen=True)
    class PdGains:                      # optional: the law's gains, set from the scenario file
        kp: tuple[float, float, float] = (900.0, 1600.0, 600.0)
        kd: tuple[float, float, float] = (90.0, 160.0, 50.0)

    class Pd(PluginLaw):
        label = "PD"                    # its name in the score tables (default: the class name)
        Gains = PdGains
        EXTRA = ("norm_u",)             # up to four named diagnostics of its own

        def update(self, t_s, dt_s, q, qd, ref):
            x, xd, _ = ref
            g = self.gains
            u = tuple(g.kp[i] * (x[i] - q[i]) + g.kd[i] * (xd[i] - qd[i]) for i in range(3))
            return u, {"norm_u": sum(v * v for v in u) ** 0.5}

A law can also bring its own compiled kernel: a subclass of ``base.KernelLaw`` (a numba
``kernel(k, mem, t_s, dt_s, q, qd, ref) -> (u, mem, base.diag_tuple(...))`` with ``kernel_constants()``
and ``initial_memory()``, as the built-in laws are written, plus the ``Gains`` and ``label``
attributes above). The in-process backend then compiles the closed loop around it (once per
process, a few seconds, not cached on disk); the samples are the same as stepping it sample by
sample, as the node does (tested).

It is named ``module:Class`` wherever a controller is named (``run.py --controllers
mymod:Pd``, ``controllers:`` and ``gains:`` of a scenario file, the controller node's
``controller`` parameter), or by a short name registered in the entry-point group
``puma_ppc.laws`` of the package that ships it (``pyproject.toml``: ``[project.entry-points.
"puma_ppc.laws"] pd = "mymod:Pd"``); the module must be importable (``PYTHONPATH``).

Contract: ``update(t_s, dt_s, q, qd, ref)`` gets each sample in time order: t_s [s]
(increasing from 0), dt_s [s] since the previous sample (0 at the first), the measured state q
[rad] and qd [rad/s] as 3-tuples and the reference sample ``ref`` = (x_d [rad], xd_d [rad/s],
xdd_d [rad/s^2]); it returns the torque u [N m] (3 floats) and a dict of its ``EXTRA``
diagnostics (missing ones are NaN); ``reset()`` returns to t = 0. The law reads
``self.gains`` (its ``Gains`` dataclass, or None); the caller (the controller node, the
in-process loop) evaluates the reference, the law never does. It runs unchanged in the
controller node, and stepped as plain Python in the in-process backend, with the same samples
(tested). In the in-process backend a plain-Python law costs its ``update`` plus the loop's
calls into the compiled sensor path, faults, trajectory and plant (figures:
``docs/benchmarks.md``). Tracking error, ‖e1‖ and the scores are computed for it as for the
built-in laws.
"""
from __future__ import annotations

import math
from typing import Any

from ppc_controller_node.base import (Ref, SampledLaw, Vec3, check_inputs, diag_tuple,
                                      sample_inputs)

__all__ = ["PluginLaw", "PluginShell"]

#: diag_tuple as plain Python: a compiled function called with keywords from Python takes
#: numba's slow dispatch path; the values are the same
_diag_tuple = getattr(diag_tuple, "py_func", diag_tuple)


class PluginLaw:
    """Base class of a plug-in control law (see the module docstring)."""

    #: the law's name in the score tables and figures (default: the class name)
    label: str = ""
    #: a frozen dataclass of the law's gains, or None for a law without gains
    Gains: type | None = None
    #: names of up to four diagnostics of the law's own, returned by :meth:`update`
    EXTRA: tuple[str, ...] = ()

    def __init__(self, gains: Any, trajectory) -> None:
        self.gains = gains
        self.trajectory = trajectory

    def reset(self) -> None:
        """Back to t = 0 (a law with memory clears it here)."""

    def update(self, t_s: float, dt_s: float, q: Vec3, qd: Vec3,
               ref: Ref) -> tuple[Vec3, dict[str, float]]:
        """The torque u [N m] for the state ``q`` [rad], ``qd`` [rad/s] at ``t_s`` [s],
        ``dt_s`` [s] after the previous sample, tracking ``ref`` = (x_d, xd_d, xdd_d); and the
        values of :attr:`EXTRA`."""
        raise NotImplementedError


class PluginShell(SampledLaw):
    """A :class:`PluginLaw` seen as the built-in laws are (``update``, ``update_raw`` with the
    kernels' diagnostics layout, ``gains``, ``warm_up``): the controller node, the in-process
    loop and the tests call it as any law. Checks the inputs, the time order and the output."""

    def __init__(self, law: PluginLaw, name: str) -> None:
        if len(law.EXTRA) > 4:
            raise ValueError(f"{name}: at most 4 EXTRA diagnostics, got {len(law.EXTRA)}")
        self.law = law
        self.name = name
        self.EXTRA = tuple(law.EXTRA)
        self.trajectory = law.trajectory

    @property
    def gains(self) -> Any:
        return self.law.gains

    @gains.setter
    def gains(self, value: Any) -> None:
        self.law.gains = value

    def reset(self) -> None:
        """Back to t = 0."""
        self.law.reset()
        self._restart()

    def warm_up(self) -> None:
        """Nothing to compile; the kernel of the sample inputs is loaded."""
        sample_inputs(self.trajectory.w, 0, -1)

    def update_raw(self, t_s: float, dt_s: float, q: Vec3, qd: Vec3,
                   ref: Ref) -> tuple[Vec3, tuple]:
        """u and the diagnostics tuple (e1 = q - x_d, ‖e1‖, the values of the law's EXTRA, NaN
        where its dict has none)."""
        check_inputs(t_s, dt_s, q, qd)
        u, extra = self.law.update(float(t_s), float(dt_s), tuple(q), tuple(qd), ref)
        try:
            if len(u) != 3:
                raise ValueError
            u = (float(u[0]), float(u[1]), float(u[2]))
            if not all(math.isfinite(x) for x in u):
                raise ValueError
        except (TypeError, ValueError, IndexError):
            raise ValueError(f"{self.name}.update returned {u!r}, not 3 finite torques") from None
        x_d = ref[0]
        e1 = (q[0] - x_d[0], q[1] - x_d[1], q[2] - x_d[2])
        x = tuple(float((extra or {}).get(n, math.nan)) for n in self.EXTRA)
        d = _diag_tuple(e1, norm_e1=math.sqrt(e1[0] * e1[0] + e1[1] * e1[1] + e1[2] * e1[2]),
                       saturated=False, extra=x)
        return u, d

"""The one interface of every control law, and small float helpers shared by the laws.

Every law is pure (no rclpy, no clock, no I/O) and is given, for each sample, its time, the
time since the previous sample and the reference sample, as control_toolbox's
``compute_command(error, dt)`` is: it never evaluates the trajectory or keeps the time itself.

Each law's arithmetic is one compiled kernel (:mod:`graph_common.compiling`)

    kernel(k, mem, t_s, dt_s, q, qd, ref) -> (u, mem', diag)

with ``k`` the law's constants as a NamedTuple (``KernelLaw.constants``), ``mem`` its whole
memory as a NamedTuple (``PpcMemory``, :class:`IntegralMemory`, ``BlfMemory``), ``dt_s`` the
time since the previous sample (0 at the first), ``ref`` = (x_d, xd_d, xdd_d) and ``diag`` a
tuple laid out as :data:`DIAG_FIELDS` (named as :class:`Diagnostics`). What a sample gives the
law is computed in one place, :func:`sample_inputs`, for the controller node and the compiled
closed loop alike. The class (:class:`KernelLaw`) checks the inputs, keeps ``mem`` and builds
:class:`Diagnostics`; the in-process closed loop calls the same kernel directly, so both give
the same bits.
"""
from __future__ import annotations

import math
import operator
from dataclasses import dataclass, field
from typing import NamedTuple, Protocol

from numba.extending import overload

from ppc_controller_node.trajectory import trajectory_at
from graph_common.compiling import Direct, floats3, jit, jit_shared
from puma_sim_node.model import (NOMINAL, PUMA560_TORQUE_LIMITS_NM, coriolis_kernel,  # noqa: F401
                                 gravity_kernel, mass_kernel, sym_mul)
from graph_common import schema

Vec3 = tuple[float, float, float]
INF3: Vec3 = (math.inf, math.inf, math.inf)
NAN = math.nan

class KernelDiag(NamedTuple):
    """A kernel's diagnostics of one sample, all floats (flags 0.0 / 1.0): the
    :class:`Diagnostics` fields, then up to four law-specific values (named by the law's
    ``EXTRA``; NaN where unused). The in-process loop stores them as a row in this order."""

    e1_1: float
    e1_2: float
    e1_3: float
    norm_e1: float
    norm_z1: float
    Phi: float
    kappa_hat: float
    xi: float
    N_xi: float
    gamma1: float
    barrier_violation: float
    barrier_violations: float
    nussbaum_sign_changes: float
    saturated: float
    extra_1: float
    extra_2: float
    extra_3: float
    extra_4: float


#: Layout of a kernel's diagnostics (the fields of :class:`KernelDiag`).
DIAG_FIELDS = KernelDiag._fields



@dataclass
class Diagnostics:
    """What a law reports each sample (NaN where a quantity does not apply to the law).

    Fields: e1 [rad] (3,), norm_e1 [rad], norm_z1 [rad], Phi [-], kappa_hat [-], xi [-],
    N_xi [-], gamma1 [rad], barrier_violation (this sample), barrier_violations (count),
    nussbaum_sign_changes (count since reset), saturated (any |u_i| clipped this sample).
    """

    e1: Vec3 = (math.nan, math.nan, math.nan)
    norm_e1: float = math.nan
    norm_z1: float = math.nan
    Phi: float = math.nan
    kappa_hat: float = math.nan
    xi: float = math.nan
    N_xi: float = math.nan
    gamma1: float = math.nan
    barrier_violation: bool = False
    barrier_violations: int = 0
    nussbaum_sign_changes: int = 0
    saturated: bool = False
    extra: dict[str, float] = field(default_factory=dict)

    SCALARS = ("kappa_hat", "xi", "N_xi", "Phi", "norm_z1", "norm_e1", "gamma1",
               "barrier_violation", "barrier_violations", "nussbaum_sign_changes", "saturated")

    def scalars(self) -> list[float]:
        """The values of :attr:`SCALARS` as floats, in that order."""
        return [float(getattr(self, n)) for n in self.SCALARS]

    @classmethod
    def from_kernel(cls, d: KernelDiag, extra_names: tuple[str, ...] = ()) -> "Diagnostics":
        """From a kernel's diagnostics (a :class:`KernelDiag`, or a row in its layout)."""
        d = KernelDiag(*d)
        extras = (d.extra_1, d.extra_2, d.extra_3, d.extra_4)
        return cls(e1=(d.e1_1, d.e1_2, d.e1_3), norm_e1=d.norm_e1, norm_z1=d.norm_z1, Phi=d.Phi,
                   kappa_hat=d.kappa_hat, xi=d.xi, N_xi=d.N_xi, gamma1=d.gamma1,
                   barrier_violation=d.barrier_violation != 0.0,
                   barrier_violations=int(d.barrier_violations),
                   nussbaum_sign_changes=int(d.nussbaum_sign_changes),
                   saturated=d.saturated != 0.0,
                   extra=dict(zip(extra_names, extras)))


#: Channel names of /ppc_controller/diagnostics (:attr:`Diagnostics.SCALARS`).
DIAGNOSTIC_NAMES = tuple(Diagnostics.SCALARS)
#: Positions in a kernel's diagnostics tuple of :attr:`Diagnostics.SCALARS`, in that order.
SCALAR_COLUMNS = tuple(DIAG_FIELDS.index(n) for n in Diagnostics.SCALARS)

#: :meth:`Diagnostics.scalars` straight from a kernel's diagnostics tuple (same order).
diag_scalars = operator.itemgetter(*SCALAR_COLUMNS)
#: The four extra slots of a kernel's diagnostics tuple (the law's ``EXTRA``, its last fields).
EXTRA_COLUMNS = slice(DIAG_FIELDS.index("extra_1"), DIAG_FIELDS.index("extra_4") + 1)


Ref = tuple[Vec3, Vec3, Vec3]


class ControlLaw(Protocol):
    """What the node and the in-process runner call."""

    def reset(self) -> None: ...

    def step(self, t_ns: int, q: Vec3, qd: Vec3) -> tuple[Vec3, tuple, Ref]: ...


@jit
def sample_inputs(w: float, t_ns: int, prev_ns: int) -> tuple[float, float, Ref]:
    """What the law gets of the sample stamped ``t_ns`` [ns] after the one stamped
    ``prev_ns`` (< 0: none, the first sample): (t [s], dt [s], ref) with t = t_ns 1e-9,
    dt = t - prev_ns 1e-9 (0.0 for the first) and ref = (x_d, xd_d, xdd_d) of the reference
    trajectory of angular frequency ``w`` [rad/s] at t. The one place where this is computed:
    the controller node (:meth:`SampledLaw.step`) and the compiled closed loop call it."""
    t = t_ns * 1e-9
    dt = 0.0 if prev_ns < 0 else t - prev_ns * 1e-9
    return t, dt, trajectory_at(w, t)


@jit
def sub(a: Vec3, b: Vec3) -> Vec3:
    """a - b of two 3-vectors."""
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@jit
def dot(a: Vec3, b: Vec3) -> float:
    """a^T b of two 3-vectors."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@jit
def scale(k: float, a: Vec3) -> Vec3:
    """k a: the 3-vector a times the scalar k."""
    return (k * a[0], k * a[1], k * a[2])


@jit
def saturate(u: Vec3, limits: Vec3) -> tuple[Vec3, bool]:
    """Clip |u_i| <= limits_i (infinite limits: saturation off, u returned as it is); also say
    whether anything was clipped."""
    v = (max(-limits[0], min(limits[0], u[0])), max(-limits[1], min(limits[1], u[1])),
         max(-limits[2], min(limits[2], u[2])))
    return v, (v[0] != u[0]) or (v[1] != u[1]) or (v[2] != u[2])


def limits_or_inf(limits: Vec3 | None) -> Vec3:
    """Kernel form of optional torque limits: None (off) becomes +inf."""
    return INF3 if limits is None else floats3(limits)


def pad_extra(extra: tuple) -> tuple[float, float, float, float]:
    """A law's own diagnostics ``extra`` (a NamedTuple of at most four floats, named by the
    law's ``EXTRA``) as the four extra slots of :class:`KernelDiag`, NaN after its values."""
    if len(extra) > 4:
        raise ValueError(f"at most 4 extra diagnostics, got {len(extra)}")
    return tuple(extra) + (NAN,) * (4 - len(extra))


@overload(pad_extra)
def _pad_extra_compiled(extra):
    """:func:`pad_extra` in compiled code (one implementation per length of ``extra``)."""
    return {0: lambda extra: (NAN, NAN, NAN, NAN),
            1: lambda extra: (extra[0], NAN, NAN, NAN),
            2: lambda extra: (extra[0], extra[1], NAN, NAN),
            3: lambda extra: (extra[0], extra[1], extra[2], NAN),
            4: lambda extra: (extra[0], extra[1], extra[2], extra[3])}.get(len(extra))


@jit_shared
def diag_tuple(e1: Vec3, norm_e1: float, saturated: bool, norm_z1: float = NAN,
               Phi: float = NAN, kappa_hat: float = NAN, xi: float = NAN, N_xi: float = NAN,
               gamma1: float = NAN, violation: bool = False, violations: float = 0.0,
               sign_changes: float = 0.0, extra: tuple = ()) -> KernelDiag:
    """A kernel's :class:`KernelDiag` from the values of its fields, given by name: e1 (3),
    norm_e1 and saturated always; norm_z1, Phi, kappa_hat, xi, N_xi, gamma1, violation,
    violations, sign_changes where the law has them (NaN, false or 0 otherwise), and the law's
    own values as ``extra``, a NamedTuple whose fields are the law's ``EXTRA``
    (:func:`pad_extra`)."""
    x = pad_extra(extra)
    return KernelDiag(e1[0], e1[1], e1[2], norm_e1, norm_z1, Phi, kappa_hat, xi, N_xi, gamma1,
                      1.0 if violation else 0.0, violations, sign_changes,
                      1.0 if saturated else 0.0, x[0], x[1], x[2], x[3])


def check_inputs(t_s: float, dt_s: float, q: Vec3, qd: Vec3) -> None:
    """ValueError on a non-finite time t_s, a time step dt_s that is not finite and >= 0, or a
    non-finite state (q, qd) (checked at the edge of every law)."""
    # x - x is 0.0 for a finite x and NaN for an infinite or NaN one
    if not ((t_s - t_s) + (dt_s - dt_s) + (q[0] - q[0]) + (q[1] - q[1]) + (q[2] - q[2])
            + (qd[0] - qd[0]) + (qd[1] - qd[1]) + (qd[2] - qd[2]) == 0.0) or dt_s < 0.0:
        raise ValueError(f"non-finite input or negative dt: t={t_s}, dt={dt_s}, q={q}, qd={qd}")


def require_positive(obj: object, *names: str) -> None:
    """ValueError naming the first field of ``obj`` in ``names`` that is not finite and > 0.

    ``torque_limits`` may also be None (saturation off).
    """
    for n in names:
        v = getattr(obj, n)
        if v is None and n == "torque_limits":
            continue
        vals = v if isinstance(v, tuple) else (v,)
        if not all(isinstance(x, (int, float)) and math.isfinite(x) and x > 0 for x in vals):
            raise ValueError(f"{type(obj).__name__}.{n} must be finite and > 0, got {v!r}")


def gains_from_dict(cls: type, values: dict[str, object], path: str = "") -> object:
    """Build the gain dataclass ``cls`` from a dict, typed by its fields
    (:func:`graph_common.schema.from_dict`): unknown keys, wrong types or lengths and values
    out of range are a SchemaError (a ValueError) naming the key path."""
    return schema.from_dict(cls, values, path)


@jit
def nominal_inverse_dynamics(q: Vec3, qd: Vec3, qdd: Vec3) -> Vec3:
    """M0(q) qdd + C0(q, qd) qd + G0(q) [N m] with the *nominal* published constants, no friction.

    The model-based benchmarks use this; they never see the plant's perturbed constants.
    """
    m = mass_kernel(NOMINAL, q[1], q[2])
    a = sym_mul(m, qdd[0], qdd[1], qdd[2])
    c = coriolis_kernel(NOMINAL, q[1], q[2], qd[0], qd[1], qd[2])
    g = gravity_kernel(NOMINAL, q[1], q[2])
    return (a[0] + c[0] + g[0], a[1] + c[1] + g[1], a[2] + c[2] + g[2])


#: :func:`sample_inputs` per sample from Python, without numba's dispatch
_SAMPLE_INPUTS = Direct(sample_inputs)


class SampledLaw:
    """What every law's shell does at its edge, built-in or plug-in: the samples in time order
    and what each gives the law (:func:`sample_inputs`), the inputs checked, the diagnostics
    named (subclasses implement :meth:`update_raw`; ``trajectory`` is the reference the
    caller gives the law)."""

    EXTRA: tuple[str, ...] = ()
    _prev_ns: int = -1

    def step(self, t_ns: int, q: Vec3, qd: Vec3) -> tuple[Vec3, tuple, Ref]:
        """One sample, stamped t_ns [ns] (>= 0 for the first, then increasing), of the state
        q [rad] (3,), qd [rad/s] (3,): (u [N m] (3,), the diagnostics tuple, the reference
        sample given to the law). What the controller node calls."""
        if t_ns < 0 or t_ns <= self._prev_ns:
            raise ValueError(f"time must increase from 0: {t_ns} ns after {self._prev_ns} ns")
        t, dt, ref = _SAMPLE_INPUTS(float(self.trajectory.w), int(t_ns), self._prev_ns)
        u, d = self.update_raw(t, dt, q, qd, ref)
        self._prev_ns = t_ns
        return u, d, ref

    def update(self, t_s: float, q: Vec3, qd: Vec3) -> tuple[Vec3, Diagnostics]:
        """u [N m] (3,) and the named diagnostics of the sample at t_s [s] (rounded to whole
        nanoseconds): :meth:`step` for scripts and tests."""
        u, d, _ = self.step(round(t_s * 1e9), q, qd)
        return u, Diagnostics.from_kernel(d, self.EXTRA)

    def update_raw(self, t_s: float, dt_s: float, q: Vec3, qd: Vec3,
                   ref: Ref) -> tuple[Vec3, tuple]:
        """The law on one sample: u [N m] (3,) and its diagnostics tuple
        (:data:`DIAG_FIELDS`) at t_s [s], dt_s [s] after the previous sample (0 at the first),
        for the state q [rad] (3,), qd [rad/s] (3,) and the reference ``ref`` = (x_d [rad],
        xd_d [rad/s], xdd_d [rad/s^2])."""
        raise NotImplementedError

    def continue_after(self, t_ns: int) -> None:
        """The next sample follows the one stamped ``t_ns`` [ns] (which a caller such as the
        compiled closed loop stepped without :meth:`step`)."""
        self._prev_ns = int(t_ns)

    def _restart(self) -> None:
        self._prev_ns = -1


class KernelLaw(SampledLaw):
    """Shell of every law around its compiled kernel (see the module docstring).

    Subclasses set ``kernel``, ``EXTRA`` (the fields of the NamedTuple the kernel passes to
    :func:`diag_tuple` as ``extra``) and implement :meth:`kernel_constants` and
    :meth:`initial_memory`.
    """

    kernel = None

    def __init__(self, gains: object, trajectory) -> None:
        self._gains = gains
        self.trajectory = trajectory
        self.constants = self.kernel_constants()
        self._kernel = Direct(type(self).kernel)      # per sample: no dispatch
        self.reset()

    @property
    def gains(self) -> object:
        """The gains dataclass; setting it (a run-time gain change) takes effect at the next
        sample, the memory is kept."""
        return self._gains

    @gains.setter
    def gains(self, value: object) -> None:
        self._gains = value
        self.constants = self.kernel_constants()

    def kernel_constants(self) -> tuple:
        """The kernel's constant argument ``k`` (the gains as a NamedTuple)."""
        raise NotImplementedError

    def initial_memory(self) -> tuple:
        """The kernel's memory at t = 0 (before the first sample)."""
        raise NotImplementedError

    def reset(self) -> None:
        """Back to t = 0: memory re-initialised, time origin forgotten."""
        self.memory = self.initial_memory()
        self._restart()

    def warm_up(self) -> None:
        """Load (or compile) the kernel and the trajectory for this law's argument types, so
        that no sample ever waits for the compiler; the memory is left as it is."""
        zero = (0.0, 0.0, 0.0)
        self.kernel(self.constants, self.memory, 0.0, 0.0, zero, zero, (zero, zero, zero))
        sample_inputs(self.trajectory.w, 0, -1)

    def update_raw(self, t_s: float, dt_s: float, q: Vec3, qd: Vec3,
                   ref: Ref) -> tuple[Vec3, tuple]:
        check_inputs(t_s, dt_s, q, qd)
        u, self.memory, d = self._kernel(self.constants, self.memory, float(t_s), float(dt_s),
                                        floats3(q), floats3(qd), ref)
        return u, d


class IntegralMemory(NamedTuple):
    """What PID and SMPID keep from one sample to the next (the kernel's ``mem``)."""

    integral: Vec3            # int e dt up to the previous sample [rad s]
    e_prev: Vec3              # e of the previous sample [rad], held until this one


NO_INTEGRAL = IntegralMemory((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


@jit
def held_rate_integral(value: Vec3, dt_s: float, rate: Vec3) -> Vec3:
    """Integral of a signal sampled at t_k, advanced by dt_s [s] with the previous sample's
    value ``rate`` held (dt_s = 0 at the first sample: the integral stays as it is)."""
    if dt_s == 0.0:
        return value
    return (value[0] + dt_s * rate[0], value[1] + dt_s * rate[1], value[2] + dt_s * rate[2])

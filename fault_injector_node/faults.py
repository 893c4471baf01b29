r"""Actuator faults between controller and plant: effectiveness loss, additive bias, backlash,
and (beyond the paper) a reversed actuator polarity and the actuator's torque saturation.

.. math:: u_a = \Gamma_1(t)\,P(t)\,B(\mathrm{sat}(u)) + \Gamma_2(t, q, \dot q, u)    \qquad (2)

==========  ===================================================  ======  ======
symbol      meaning                                              shape   unit
==========  ===================================================  ======  ======
u           commanded torque (controller output)                 (3,)    N m
sat(u)      u clipped to +-limit_Nm per joint, or u if off       (3,)    N m
B(u)        Duhem backlash-hysteresis output (44), or u if off   (3,)    N m
Gamma1      effectiveness diag gamma_i1(t - t_f), eq. (3)        (3,)    -
Gamma2      additive bias gamma_i2(t, ...), 0 before its start   (3,)    N m
P           polarity diag p_i(t): 1, or -1 from a reversal on    (3,)    -
u_a         torque applied to the plant                          (3,)    N m
==========  ===================================================  ======  ======

Order (documented contract): the saturation (``Saturation``: the most torque the actuator
can give, not in the paper) clips the commanded signal first, as a real arm's amplifier does;
the backlash acts on what it passes (it is the actuator's input characteristic), the
effectiveness loss scales what the actuator delivers, and the bias adds last. A reversal (``Reversal``: a wiring fault, not in the paper) flips the sign of
what the actuator delivers from its start time on; eq. (3) cannot express it, since gamma_i1 is
in (0, 1]. It is reported in Gamma1 (/fault_injector/state), which is then negative. Reversing
every joint at once flips the sign of the control gain g(q) = M(q)^-1, the case the PC's
Nussbaum gain is for; reversing only some joints makes g indefinite, outside the paper's
assumptions. Each stage that is not configured for a joint is skipped, so with nothing
configured ``apply`` returns its input unchanged, bit for bit (not even ``x * 1.0 + 0.0``,
which would turn -0.0 into 0.0).

Effectiveness (3): gamma(t) = 1 for t < t_f, else 1 - b (1 - exp(a (t_f - t))), 0 <= b < 1,
a > 0 (large a: abrupt loss). Bias: a parsed expression (:mod:`.expressions`) of t, q1..q3,
qd1..qd3, u1..u3 (the commanded u), zero before its start time.

Duhem backlash-hysteresis (44): du_a/dt = gamma_h |du/dt| (delta_h u - u_a) + beta_h du/dt,
delta_h > beta_h > 0, gamma_h > 0. The model is rate independent: along a monotone input
segment from u0 to u1 with direction s = sign(u1 - u0), du_a/du = s gamma_h (delta_h u - u_a)
+ beta_h, a linear ODE in u with the exact solution

.. math:: u_a(u_1) = \delta_h u_1 + \frac{\beta_h - \delta_h}{c}
          + \Big(u_a(u_0) - \delta_h u_0 - \frac{\beta_h - \delta_h}{c}\Big) e^{-c (u_1 - u_0)},
          \quad c = s\gamma_h

which is applied between consecutive samples (the input is taken monotone between samples).
No derivative of u is ever formed. u_a starts at 0 with u = 0 before the first sample.

The arithmetic is one compiled kernel, :func:`fault_kernel` (constants from
:func:`kernel_constants`, memory (u_prev, u_a_prev)); :class:`FaultInjector` keeps the memory and
turns a failed bias expression into a ValueError naming it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import NamedTuple

import numpy as np

from fault_injector_node.expressions import VARIABLES, Expression, evaluate
from graph_common.compiling import Direct, floats3, jit_numpy_errors

__all__ = ["EffectivenessLoss", "Bias", "Backlash", "Reversal", "Saturation", "JointFaults",
           "FaultConfig", "FaultInjector",
           "FAULT_STATE_NAMES", "parameter_spec", "fault_parameters", "config_from_parameters",
           "effectiveness", "duhem_step", "FaultConstants", "kernel_constants", "fault_kernel"]

Vec3 = tuple[float, float, float]

#: Channel names of /fault_injector/state: Gamma1's diagonal, then Gamma2.
FAULT_STATE_NAMES = ("gamma1_1", "gamma1_2", "gamma1_3", "gamma2_1", "gamma2_2", "gamma2_3")


def _finite(owner: str, **values: float) -> None:
    for k, v in values.items():
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
            raise ValueError(f"{owner}.{k} must be a finite number, got {v!r}")


@dataclass(frozen=True)
class EffectivenessLoss:
    """gamma_i1 of eq. (3): start time t_f [s], lost fraction b in [0, 1), rate a > 0 [1/s]."""

    start_s: float = field(metadata={"doc": "t_f [s]", "idle": 0.0})
    b: float = field(metadata={"doc": "lost fraction, 0 <= b < 1", "idle": 0.0})
    a: float = field(metadata={"doc": "evolution rate a > 0 [1/s]", "idle": 1.0})
    joint: int = 0          # 1-based, for error messages only

    def __post_init__(self) -> None:
        who = f"joint_{self.joint}.effectiveness"
        _finite(who, start_s=self.start_s, b=self.b, a=self.a)
        if not 0.0 <= self.b < 1.0:
            raise ValueError(f"{who}.b must satisfy 0 <= b < 1, got {self.b!r}")
        if not self.a > 0.0:
            raise ValueError(f"{who}.a must be > 0, got {self.a!r}")


@dataclass(frozen=True)
class Bias:
    """gamma_i2: an expression, zero before start_s [s]."""

    start_s: float = field(metadata={"doc": "start of the bias [s]", "idle": 0.0})
    expression: str = field(metadata={
        "doc": "expression of t, q1..q3, qd1..qd3, u1..u3 [N m]", "idle": "0"})
    joint: int = 0

    def __post_init__(self) -> None:
        _finite(f"joint_{self.joint}.bias", start_s=self.start_s)
        try:
            Expression(self.expression)
        except ValueError as err:
            raise ValueError(f"joint_{self.joint}.bias.expression: {err}") from None


@dataclass(frozen=True)
class Backlash:
    """Duhem backlash-hysteresis (44): gamma_h > 0, delta_h > beta_h > 0."""

    gamma_h: float = field(metadata={"doc": "gamma_h > 0", "idle": 1.0})
    delta_h: float = field(metadata={"doc": "slope delta_h > beta_h", "idle": 1.16})
    beta_h: float = field(metadata={"doc": "beta_h > 0", "idle": 0.35})
    joint: int = 0

    def __post_init__(self) -> None:
        who = f"joint_{self.joint}.backlash"
        _finite(who, gamma_h=self.gamma_h, delta_h=self.delta_h, beta_h=self.beta_h)
        if not self.gamma_h > 0.0:
            raise ValueError(f"{who}.gamma_h must be > 0, got {self.gamma_h!r}")
        if not self.delta_h > self.beta_h > 0.0:
            raise ValueError(f"{who}: need delta_h > beta_h > 0, got delta_h={self.delta_h!r}, "
                             f"beta_h={self.beta_h!r}")


@dataclass(frozen=True)
class Saturation:
    """The actuator's torque limit: |sat(u)| <= limit_Nm [N m] (the arm's, not a fault of the
    paper's; the PUMA 560's are ``ppc_controller_node.base.PUMA560_TORQUE_LIMITS_NM``)."""

    limit_Nm: float = field(metadata={"doc": "largest |torque| the actuator gives [N m], > 0",
                                      "idle": 1.0})
    joint: int = 0

    def __post_init__(self) -> None:
        who = f"joint_{self.joint}.saturation"
        _finite(who, limit_Nm=self.limit_Nm)
        if not self.limit_Nm > 0.0:
            raise ValueError(f"{who}.limit_Nm must be > 0, got {self.limit_Nm!r}")


@dataclass(frozen=True)
class JointFaults:
    """The faults of one joint; None = that stage is off."""

    effectiveness: EffectivenessLoss | None = None
    bias: Bias | None = None
    backlash: Backlash | None = None
    reversal: Reversal | None = None
    saturation: Saturation | None = None


@dataclass(frozen=True)
class Reversal:
    """The actuator's polarity reversed from start_s [s] on (a wiring fault; not in the paper)."""

    start_s: float = field(metadata={"doc": "time of the reversal [s]", "idle": 0.0})
    joint: int = 0

    def __post_init__(self) -> None:
        _finite(f"joint_{self.joint}.reversal", start_s=self.start_s)


#: stage name -> its dataclass, in the order of :class:`JointFaults` (and of application: see
#: the module docstring). Each field's metadata holds its description (``doc``) and the value
#: a disabled stage's ROS parameter takes (``idle``); the injector's parameters derive from it.
STAGES: dict[str, type] = {"effectiveness": EffectivenessLoss, "bias": Bias, "backlash": Backlash,
                           "reversal": Reversal, "saturation": Saturation}
STAGE_TITLES = {"effectiveness": "effectiveness loss, eq. (3)", "bias": "additive bias gamma_i2",
                "backlash": "Duhem backlash-hysteresis, eq. (44)",
                "reversal": "reversed actuator polarity (not in the paper)",
                "saturation": "actuator torque saturation (not in the paper)"}


def stage_fields(stage: str) -> list:
    """The dataclass fields of ``stage`` that are parameters (all but ``joint``)."""
    return _parameter_fields(STAGES[stage])


@dataclass(frozen=True)
class FaultConfig:
    """Faults of joints 1..3 (index 0..2)."""

    joints: tuple[JointFaults, JointFaults, JointFaults] = (JointFaults(),) * 3

    def is_pass_through(self) -> bool:
        return all(j == JointFaults() for j in self.joints)


def stage_spec(stages: dict[str, type], titles: dict[str, str],
               prefix: str = "") -> dict[str, tuple[object, str]]:
    """ROS parameters (name -> (default, description)) of ``stages`` (stage name -> its
    dataclass), each per joint: ``<prefix>joint_<i>.<stage>.enabled`` (described by ``titles``
    [stage]) and one parameter per field of each stage's dataclass, with the description and
    idle value its field declares (the idle value's type is the parameter's ROS type)."""
    spec: dict[str, tuple[object, str]] = {}
    for j in (1, 2, 3):
        for stage, cls in stages.items():
            spec[f"{prefix}joint_{j}.{stage}.enabled"] = (False, titles[stage])
            for f in _parameter_fields(cls):
                spec[f"{prefix}joint_{j}.{stage}.{f.name}"] = (f.metadata["idle"], f.metadata["doc"])
    return spec


def stage_parameters(joints, stages: dict[str, type], prefix: str = "") -> dict[str, object]:
    """The ROS parameters (names as :func:`stage_spec` of ``stages`` and ``prefix``) of
    per-joint stage configs ``joints`` (three objects with one attribute per stage, None = off):
    the inverse of :func:`stages_from_parameters`; a disabled stage gives only its ``enabled``
    switch."""
    out: dict[str, object] = {}
    for j, joint in enumerate(joints, start=1):
        for stage, cls in stages.items():
            sec = getattr(joint, stage)
            out[f"{prefix}joint_{j}.{stage}.enabled"] = sec is not None
            for f in _parameter_fields(cls) if sec is not None else ():
                out[f"{prefix}joint_{j}.{stage}.{f.name}"] = type(f.metadata["idle"])(
                    getattr(sec, f.name))
    return out


def stages_from_parameters(values: dict[str, object], stages: dict[str, type],
                           prefix: str = "") -> list[list]:
    """Per joint, the stage objects (None = off) of the flat parameter dict ``values``, named as
    :func:`stage_spec` of ``stages`` and ``prefix`` names them (the dataclasses check them)."""
    joints = []
    for j in (1, 2, 3):
        row = []
        for stage, cls in stages.items():
            p = f"{prefix}joint_{j}.{stage}."
            row.append(cls(**{f.name: values[p + f.name] for f in _parameter_fields(cls)},
                           joint=j) if values[p + "enabled"] else None)
        joints.append(row)
    return joints


def _parameter_fields(cls: type) -> list:
    return [f for f in fields(cls) if f.name != "joint"]


def parameter_spec() -> dict[str, tuple[object, str]]:
    """The injector's actuator-fault parameters (:func:`stage_spec` of :data:`STAGES`); the
    node adds its sensor path's (:func:`fault_injector_node.sensors.parameter_spec`)."""
    return stage_spec(STAGES, STAGE_TITLES)


def fault_parameters(config: FaultConfig) -> dict[str, object]:
    """The ROS parameters that give ``config`` (the inverse of :func:`config_from_parameters`)."""
    return stage_parameters(config.joints, STAGES)


def config_from_parameters(values: dict[str, object]) -> FaultConfig:
    """The FaultConfig of the flat parameter dict ``values`` (the dataclasses check them)."""
    return FaultConfig(tuple(JointFaults(*row) for row in
                             stages_from_parameters(values, STAGES)))  # type: ignore[arg-type]


@jit_numpy_errors
def _effectiveness(start_s: float, b: float, a: float, t_s: float) -> float:
    return 1.0 - b * (1.0 - math.exp(a * (start_s - t_s)))


@jit_numpy_errors
def _duhem(gamma_h: float, delta_h: float, beta_h: float, u0: float, ua0: float,
           u1: float) -> float:
    du = u1 - u0
    if du == 0.0:
        return ua0
    c = gamma_h if du > 0.0 else -gamma_h
    k = (beta_h - delta_h) / c
    return delta_h * u1 + k + (ua0 - delta_h * u0 - k) * math.exp(-c * du)


def effectiveness(f: EffectivenessLoss | None, t_s: float) -> float:
    """gamma_i1(t_s - t_f) of eq. (3) at time t_s [s], in (0, 1]; 1 when f is None."""
    if f is None or t_s < f.start_s:
        return 1.0
    return _effectiveness(float(f.start_s), float(f.b), float(f.a), float(t_s))


def duhem_step(p: Backlash, u0: float, ua0: float, u1: float) -> float:
    """Exact Duhem output at u1 after a monotone input segment u0 -> u1 from output ua0 [N m],
    for the backlash constants p."""
    return _duhem(float(p.gamma_h), float(p.delta_h), float(p.beta_h), float(u0), float(ua0),
                  float(u1))


class BacklashStage(NamedTuple):
    """One joint's backlash in kernel form (``on`` False: the stage is off)."""

    on: bool
    gamma_h: float
    delta_h: float
    beta_h: float


class EffectivenessStage(NamedTuple):
    """One joint's effectiveness loss in kernel form."""

    on: bool
    start_s: float
    b: float
    a: float


class TimedStage(NamedTuple):
    """A stage that only starts: the bias (its program apart) or the reversal."""

    on: bool
    start_s: float


class SaturationStage(NamedTuple):
    """One joint's torque saturation in kernel form."""

    on: bool
    limit: float


_NO_BACKLASH = BacklashStage(False, 0.0, 0.0, 0.0)
_NO_SATURATION = SaturationStage(False, math.inf)
_NO_LOSS = EffectivenessStage(False, 0.0, 0.0, 1.0)
_NOT_TIMED = TimedStage(False, 0.0)


class FaultConstants(NamedTuple):
    """Kernel form of a :class:`FaultConfig`: per joint (index 0..2) each stage, and the bias
    programs (padded to one length; ``bias_length`` rows are used)."""

    pass_through: bool
    backlash: tuple             # 3 x BacklashStage
    effectiveness: tuple        # 3 x EffectivenessStage
    bias: tuple                 # 3 x TimedStage
    reversal: tuple             # 3 x TimedStage
    saturation: tuple           # 3 x SaturationStage
    bias_program: np.ndarray    # (3, L, 2) int64
    bias_length: np.ndarray     # (3,) int64
    bias_constants: np.ndarray  # (3, C)


def kernel_constants(config: FaultConfig) -> FaultConstants:
    """The compiled kernel's constants for ``config``."""
    backlash, eff = [_NO_BACKLASH] * 3, [_NO_LOSS] * 3
    bias, reversal = [_NOT_TIMED] * 3, [_NOT_TIMED] * 3
    saturation = [_NO_SATURATION] * 3
    exprs = [Expression(j.bias.expression) if j.bias else None for j in config.joints]
    length = max([1] + [len(e.program) for e in exprs if e])
    width = max([1] + [len(e.constants) for e in exprs if e])
    program = np.zeros((3, length, 2), dtype=np.int64)
    lengths = np.zeros(3, dtype=np.int64)
    consts = np.zeros((3, width))
    for i, j in enumerate(config.joints):
        if j.backlash:
            backlash[i] = BacklashStage(True, float(j.backlash.gamma_h),
                                        float(j.backlash.delta_h), float(j.backlash.beta_h))
        if j.effectiveness:
            eff[i] = EffectivenessStage(True, float(j.effectiveness.start_s),
                                        float(j.effectiveness.b), float(j.effectiveness.a))
        if j.reversal:
            reversal[i] = TimedStage(True, float(j.reversal.start_s))
        if j.saturation:
            saturation[i] = SaturationStage(True, float(j.saturation.limit_Nm))
        if j.bias:
            e = exprs[i]
            bias[i] = TimedStage(True, float(j.bias.start_s))
            program[i, :len(e.program)] = e.program
            lengths[i] = len(e.program)
            consts[i, :len(e.constants)] = e.constants
    return FaultConstants(config.is_pass_through(), tuple(backlash), tuple(eff), tuple(bias),
                          tuple(reversal), tuple(saturation), program, lengths, consts)


@jit_numpy_errors
def _joint(k: FaultConstants, i: int, t_s: float, x: tuple, u_i: float, up: float, uap: float):
    """(u_a, gamma_1, gamma_2, u_prev, u_a_prev) of joint i; see the module docstring."""
    out, g1, g2 = u_i, 1.0, 0.0
    sat = k.saturation[i]
    if sat.on:
        out = min(max(out, -sat.limit), sat.limit)
    b = k.backlash[i]
    if b.on:
        u_in = out
        out = _duhem(b.gamma_h, b.delta_h, b.beta_h, up, uap, u_in)
        up, uap = u_in, out
    e = k.effectiveness[i]
    if e.on and t_s >= e.start_s:
        g1 = _effectiveness(e.start_s, e.b, e.a, t_s)
        out = g1 * out
    r = k.reversal[i]
    if r.on and t_s >= r.start_s:
        g1 = -g1
        out = -out
    if k.bias[i].on and t_s >= k.bias[i].start_s:
        g2 = evaluate(k.bias_program[i, :k.bias_length[i]], k.bias_constants[i], x)
        out = out + g2
    return out, g1, g2, up, uap


class BacklashMemory(NamedTuple):
    """What the backlash keeps from one sample to the next (the fault kernel's ``mem``)."""

    u_prev: tuple[float, float, float]      # the backlash input of the previous sample [N m]
    u_a_prev: tuple[float, float, float]    # the backlash output of the previous sample [N m]


@jit_numpy_errors
def fault_kernel(k: FaultConstants, mem: tuple, t_s: float, q: tuple, qd: tuple, u: tuple):
    """Eq. (2) for one sample.

    Parameters
    ----------
    k : the faults, :func:`kernel_constants`.
    mem : the backlash memory, :class:`BacklashMemory` [N m].
    t_s : time [s].
    q : (3,) measured positions [rad] (bias variables).
    qd : (3,) measured velocities [rad/s] (bias variables).
    u : (3,) commanded torque [N m].

    Returns
    -------
    (u_a (3,), Gamma1 (3,), Gamma2 (3,), mem', failed): failed is the joint (1..3) whose bias
    was not finite, else 0.
    """
    if k.pass_through:
        return u, (1.0, 1.0, 1.0), (0.0, 0.0, 0.0), mem, 0
    x = (t_s, q[0], q[1], q[2], qd[0], qd[1], qd[2], u[0], u[1], u[2])
    up, uap = mem.u_prev, mem.u_a_prev
    out = np.empty((5, 3))                 # one call site of _joint: compiled once, not 3 times
    for i in range(3):
        out[0, i], out[1, i], out[2, i], out[3, i], out[4, i] = _joint(k, i, t_s, x, u[i],
                                                                       up[i], uap[i])
    failed = 0
    for j in range(3):
        if failed == 0 and not math.isfinite(out[2, j]):
            failed = j + 1
    return ((out[0, 0], out[0, 1], out[0, 2]), (out[1, 0], out[1, 1], out[1, 2]),
            (out[2, 0], out[2, 1], out[2, 2]),
            BacklashMemory((out[3, 0], out[3, 1], out[3, 2]), (out[4, 0], out[4, 1], out[4, 2])),
            failed)


class FaultInjector:
    """Applies :class:`FaultConfig` sample by sample; holds the backlash memory."""

    def __init__(self, config: FaultConfig = FaultConfig()) -> None:
        self.config = config
        self.constants = kernel_constants(config)
        self._kernel = Direct(fault_kernel)           # per sample: no dispatch
        self.reset()

    def reset(self) -> None:
        """Backlash memory back to u = 0, u_a = 0."""
        self.memory = BacklashMemory((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))

    def warm_up(self) -> None:
        """Load (or compile) the fault kernel for these constants' types; the memory is left
        as it is. Nothing without a fault (:meth:`apply` then calls no kernel)."""
        if self.constants.pass_through:
            return
        zero = (0.0, 0.0, 0.0)
        fault_kernel(self.constants, self.memory, 0.0, zero, zero, zero)

    def apply(self, t_s: float, q: Vec3, qd: Vec3, u: Vec3) -> tuple[Vec3, Vec3, Vec3]:
        """(u_a [N m], Gamma1 diagonal [-], Gamma2 [N m]) for command u [N m] at t_s [s]."""
        if self.constants.pass_through:
            return u, (1.0, 1.0, 1.0), (0.0, 0.0, 0.0)
        f3 = floats3
        u_a, g1, g2, memory, failed = self._kernel(self.constants, self.memory, float(t_s),
                                                   f3(q), f3(qd), f3(u))
        if failed:
            raise ValueError(bias_failure(self.config, failed, t_s, q, qd, u))
        self.memory = memory
        return u_a, g1, g2


def bias_failure(config: FaultConfig, joint: int, t_s: float, q, qd, u) -> str:
    """The message for a non-finite bias of ``joint`` (1..3) of ``config``, naming the
    expression and the values t_s, q, qd, u it was evaluated at."""
    x = dict(zip(VARIABLES, (t_s, *q, *qd, *u)))
    return (f"joint_{joint}.bias.expression {config.joints[joint - 1].bias.expression!r} "
            f"failed: not finite at {x}")

r"""Sensor-side faults (beyond the paper): the measurement path from the plant to the controller.

The paper feeds its laws the exact state. A real arm's controller reads encoders through a bus:
the reading is quantized, noisy, late, sometimes lost, and a sensor can die. The fault injector
node turns each /joint_states sample (q, q̇) into the measured sample (q_m, q̇_m) that the
controller gets (on /measured_joint_states), joint by joint, through these stages, in this
order (each one optional and off when it is not configured):

==============  =========================================================================
stage           what it does to joint i at sample k (time t_k, stamp t_k in ns)
==============  =========================================================================
noise           q_s = q + σ_q n_q,  q̇_s = q̇ + σ_q̇ n_q̇ with n ~ N(0, 1), seeded (below)
quantization    q_s = Δ floor(q_s / Δ), Δ = 2π / counts_per_rev (an incremental encoder's
                count of the edges passed); with ``velocity: difference`` the velocity is
                the backward difference q̇_s = (q_s,k − q_s,k−1) / (t_k − t_k−1) of the
                quantized position (a PUMA 560 has no tachometers), the sensor's own q̇ at k = 0
stuck           from ``start_s`` on, the sensor repeats its last reading before it (q̇ = 0
                when the velocity is differenced)
delay           the controller gets the reading of sample k − d (d = ``samples``); before
                sample d it gets the reading of sample 0
dropout         with ``probability`` p, sample k's reading is lost and the controller gets
                the last one it got (never at k = 0)
==============  =========================================================================

==========  ==================================================  ======  ======
symbol      meaning                                             shape   unit
==========  ==================================================  ======  ======
q, q̇        true state (the plant's /joint_states)              (3,)    rad, rad/s
q_m, q̇_m    measured state (what the law gets)                  (3,)    rad, rad/s
σ_q, σ_q̇    noise standard deviations                           (3,)    rad, rad/s
Δ           encoder quantum 2π / counts_per_rev                 (3,)    rad
d           transport delay                                     (3,)    samples
p           dropout probability                                 (3,)    -
==========  ==================================================  ======  ======

The plant, the scores and the fault model's bias expressions see the true state; only the law
sees the measured one. The lock-step protocol stays exact: every sample is still answered
with the stamp it was asked with (a delayed reading is old content under the current stamp).

Seeded and deterministic on every backend. Each random number is a pure function of (seed,
stamp t_k in ns, joint, channel), a counter-based hash (:func:`uniform`, 32-bit integer
arithmetic exact in numba and in Python), not a stream: so a run's noise does not depend on
the order or the process in which samples are measured, and reruns and backends agree bit for
bit. Gaussians by Box-Muller from two such uniforms.

The arithmetic is one compiled kernel, :func:`sensor_kernel` (constants from
:func:`kernel_constants`, memory :class:`SensorMemory` changed in place); :class:`SensorPath`
holds the memory for the node.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from fault_injector_node import faults
from fault_injector_node.faults import _finite, stage_parameters, stage_spec, stages_from_parameters
from graph_common.compiling import Direct, floats3, jit_numpy_errors

__all__ = ["Noise", "Quantization", "Stuck", "Delay", "Dropout", "JointSensor", "SensorConfig",
           "SENSOR_STAGES", "SensorPath", "parameter_spec", "node_parameter_spec", "sensor_parameters",
           "config_from_parameters", "kernel_constants", "sensor_kernel", "SensorMemory",
           "uniform", "normal", "MAX_DELAY_SAMPLES"]

#: The longest transport delay [samples] (1 s at 1 kHz): the delay line is that long.
MAX_DELAY_SAMPLES = 1000
VELOCITY_SOURCES = ("sensor", "difference")


@dataclass(frozen=True)
class Noise:
    """Seeded white Gaussian noise on the reading: standard deviations of q and q̇."""

    q_std: float = field(metadata={"doc": "standard deviation on q [rad]", "idle": 0.0})
    qd_std: float = field(metadata={"doc": "standard deviation on qd [rad/s]", "idle": 0.0})
    joint: int = 0

    def __post_init__(self) -> None:
        who = f"joint_{self.joint}.noise"
        _finite(who, q_std=self.q_std, qd_std=self.qd_std)
        for k in ("q_std", "qd_std"):
            if getattr(self, k) < 0.0:
                raise ValueError(f"{who}.{k} must be >= 0, got {getattr(self, k)!r}")


@dataclass(frozen=True)
class Quantization:
    """An incremental encoder of ``counts_per_rev`` counts per joint revolution; ``velocity``:
    ``sensor`` (q̇ as measured, unquantized) or ``difference`` (from the quantized q)."""

    counts_per_rev: float = field(metadata={"doc": "encoder counts per joint revolution",
                                            "idle": 1.0})
    velocity: str = field(default="sensor", metadata={
        "doc": "sensor (qd as measured) or difference (backward difference of q)",
        "idle": "sensor"})
    joint: int = 0

    def __post_init__(self) -> None:
        who = f"joint_{self.joint}.quantization"
        _finite(who, counts_per_rev=self.counts_per_rev)
        if not self.counts_per_rev >= 1.0:
            raise ValueError(f"{who}.counts_per_rev must be >= 1, got {self.counts_per_rev!r}")
        if self.velocity not in VELOCITY_SOURCES:
            raise ValueError(f"{who}.velocity must be one of {list(VELOCITY_SOURCES)}, got "
                             f"{self.velocity!r}")


@dataclass(frozen=True)
class Stuck:
    """The sensor repeats its last reading from ``start_s`` [s] on."""

    start_s: float = field(metadata={"doc": "time the sensor sticks [s]", "idle": 0.0})
    joint: int = 0

    def __post_init__(self) -> None:
        _finite(f"joint_{self.joint}.stuck", start_s=self.start_s)


@dataclass(frozen=True)
class Delay:
    """A transport delay of ``samples`` sample periods."""

    samples: int = field(metadata={"doc": "delay [samples]", "idle": 0})
    joint: int = 0

    def __post_init__(self) -> None:
        who = f"joint_{self.joint}.delay.samples"
        if not isinstance(self.samples, int) or isinstance(self.samples, bool):
            raise ValueError(f"{who} must be an integer, got {self.samples!r}")
        if not 0 <= self.samples <= MAX_DELAY_SAMPLES:
            raise ValueError(f"{who} must be in [0, {MAX_DELAY_SAMPLES}], got {self.samples!r}")


@dataclass(frozen=True)
class Dropout:
    """Each sample's reading is lost with ``probability`` (seeded) and the last one held."""

    probability: float = field(metadata={"doc": "chance a sample is lost, 0 <= p < 1",
                                         "idle": 0.0})
    joint: int = 0

    def __post_init__(self) -> None:
        who = f"joint_{self.joint}.dropout"
        _finite(who, probability=self.probability)
        if not 0.0 <= self.probability < 1.0:
            raise ValueError(f"{who}.probability must satisfy 0 <= p < 1, got "
                             f"{self.probability!r}")


#: stage name -> its dataclass, in the order of application (the module docstring).
SENSOR_STAGES: dict[str, type] = {"noise": Noise, "quantization": Quantization, "stuck": Stuck,
                                  "delay": Delay, "dropout": Dropout}
SENSOR_TITLES = {"noise": "sensor noise (seeded Gaussian)",
                 "quantization": "encoder quantization", "stuck": "stuck sensor",
                 "delay": "transport delay", "dropout": "dropped samples, last value held"}
#: the injector node's parameters of the sensor path start with this
PREFIX = "sensor."


@dataclass(frozen=True)
class JointSensor:
    """The sensor faults of one joint; None = that stage is off."""

    noise: Noise | None = None
    quantization: Quantization | None = None
    stuck: Stuck | None = None
    delay: Delay | None = None
    dropout: Dropout | None = None


@dataclass(frozen=True)
class SensorConfig:
    """Sensor faults of joints 1..3 (index 0..2) and the seed of their random numbers."""

    joints: tuple[JointSensor, JointSensor, JointSensor] = (JointSensor(),) * 3
    seed: int = 0

    def __post_init__(self) -> None:
        if not 0 <= self.seed < 1 << 63:
            raise ValueError(f"sensor_faults.seed must be in [0, 2**63), got {self.seed!r}")

    def is_pass_through(self) -> bool:
        """No stage on any joint: the controller reads /joint_states itself."""
        return all(j == JointSensor() for j in self.joints)


def parameter_spec() -> dict[str, tuple[object, str]]:
    """The injector node's sensor-path parameters: ``sensor.seed`` and
    ``sensor.joint_<i>.<stage>.{enabled, <field>}`` for every stage of :data:`SENSOR_STAGES`."""
    return {f"{PREFIX}seed": (0, "seed of the sensor noise and dropouts"),
            **stage_spec(SENSOR_STAGES, SENSOR_TITLES, PREFIX)}


def node_parameter_spec() -> dict[str, tuple[object, str]]:
    """Every parameter of the fault injector node: its actuator faults
    (:func:`fault_injector_node.faults.parameter_spec`) and its sensor path."""
    return {**faults.parameter_spec(), **parameter_spec()}


def sensor_parameters(config: SensorConfig) -> dict[str, object]:
    """The ROS parameters that give ``config`` (the inverse of :func:`config_from_parameters`)."""
    return {f"{PREFIX}seed": int(config.seed),
            **stage_parameters(config.joints, SENSOR_STAGES, PREFIX)}


def config_from_parameters(values: dict[str, object]) -> SensorConfig:
    """The SensorConfig of the flat parameter dict ``values`` (the dataclasses check them)."""
    rows = stages_from_parameters(values, SENSOR_STAGES, PREFIX)
    return SensorConfig(tuple(JointSensor(*row) for row in rows),  # type: ignore[arg-type]
                        int(values[f"{PREFIX}seed"]))  # type: ignore[arg-type]


# ----------------------------------------------------------------------------- random numbers
_M32 = 0xFFFFFFFF


@jit_numpy_errors
def _h32(x: int) -> int:
    """A 32-bit integer hash (xorshift-multiply); only the low 32 bits of each product are
    kept, which are the same whether the product wrapped (numba int64) or not (Python int)."""
    x = x & _M32
    x ^= x >> 16
    x = (x * 0x7FEB352D) & _M32
    x ^= x >> 15
    x = (x * 0x846CA68B) & _M32
    x ^= x >> 16
    return x


@jit_numpy_errors
def uniform(seed: int, t_ns: int, joint: int, channel: int) -> float:
    """A uniform number in (0, 1) that depends only on its four keys, all >= 0: ``seed``,
    the stamp ``t_ns`` [ns], ``joint`` (0..2) and ``channel`` (which number of that sample)."""
    h = _h32(seed ^ 0x9E3779B9)
    h = _h32(h ^ (seed >> 32))
    h = _h32(h ^ (t_ns & _M32))
    h = _h32(h ^ (t_ns >> 32))
    h = _h32(h ^ (joint * 16 + channel))
    return (h + 0.5) * 2.3283064365386963e-10          # 2**-32


@jit_numpy_errors
def normal(seed: int, t_ns: int, joint: int, channel: int) -> float:
    """A standard normal number for the keys ``seed``, ``t_ns``, ``joint`` and ``channel``
    (Box-Muller of the uniforms of channels 2 channel and 2 channel + 1)."""
    u1 = uniform(seed, t_ns, joint, 2 * channel)
    u2 = uniform(seed, t_ns, joint, 2 * channel + 1)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


_CH_Q, _CH_QD, _CH_DROP = 0, 1, 4       # normal channels 0, 1 use uniform channels 0..3


# ----------------------------------------------------------------------------- the kernel
class NoiseStage(NamedTuple):
    """One joint's noise in kernel form (``on`` False: the stage is off)."""

    on: bool
    q_std: float               # [rad]
    qd_std: float              # [rad/s]


class QuantizationStage(NamedTuple):
    """One joint's encoder in kernel form."""

    on: bool
    quantum: float             # 2 pi / counts per revolution [rad]
    differenced: bool          # the velocity is the backward difference of the position


class StuckStage(NamedTuple):
    """One joint's stuck sensor in kernel form."""

    on: bool
    start_s: float


class DropoutStage(NamedTuple):
    """One joint's dropouts in kernel form."""

    on: bool
    probability: float


class SensorConstants(NamedTuple):
    """Kernel form of a :class:`SensorConfig`, per joint (index 0..2)."""

    pass_through: bool
    seed: int
    noise: tuple               # 3 x NoiseStage
    quantization: tuple        # 3 x QuantizationStage
    stuck: tuple               # 3 x StuckStage
    delay: tuple               # 3 x int: samples
    dropout: tuple             # 3 x DropoutStage
    depth: int                 # the delay line's length, max delay + 1


class SensorMemory(NamedTuple):
    """What the path keeps between samples (arrays, changed in place by the kernel)."""

    line: np.ndarray           # (depth, 6): the readings q | qd of the last depth samples
    last_reading: np.ndarray   # (6,): the sensor's reading of the previous sample
    last_output: np.ndarray    # (6,): what the controller got at the previous sample
    count: np.ndarray          # (2,) int64: samples measured, stamp of the previous one [ns]


def kernel_constants(config: SensorConfig) -> SensorConstants:
    """The compiled kernel's constants for ``config``."""
    noise, quant = [NoiseStage(False, 0.0, 0.0)] * 3, [QuantizationStage(False, 1.0, False)] * 3
    stuck, drop = [StuckStage(False, 0.0)] * 3, [DropoutStage(False, 0.0)] * 3
    delay = [0, 0, 0]
    for i, j in enumerate(config.joints):
        if j.noise:
            noise[i] = NoiseStage(True, float(j.noise.q_std), float(j.noise.qd_std))
        if j.quantization:
            quant[i] = QuantizationStage(True, 2.0 * math.pi / j.quantization.counts_per_rev,
                                         j.quantization.velocity == "difference")
        if j.stuck:
            stuck[i] = StuckStage(True, float(j.stuck.start_s))
        if j.delay:
            delay[i] = int(j.delay.samples)
        if j.dropout:
            drop[i] = DropoutStage(True, float(j.dropout.probability))
    return SensorConstants(config.is_pass_through(), int(config.seed), tuple(noise),
                           tuple(quant), tuple(stuck), tuple(delay), tuple(drop),
                           max(delay) + 1)


def new_memory(k: SensorConstants) -> SensorMemory:
    """The memory before the first sample, for the constants ``k``."""
    return SensorMemory(np.zeros((k.depth, 6)), np.zeros(6), np.zeros(6),
                        np.zeros(2, dtype=np.int64))


@jit_numpy_errors
def sensor_kernel(k: SensorConstants, mem: SensorMemory, t_ns: int, q: tuple, qd: tuple):
    """The measured (q_m, q̇_m) of the true state at stamp ``t_ns`` [ns].

    Parameters
    ----------
    k : the sensor faults, :func:`kernel_constants`.
    mem : the memory, :class:`SensorMemory` (advanced in place).
    t_ns : the sample's stamp [ns]; samples come in time order, each once.
    q : (3,) true positions [rad].
    qd : (3,) true velocities [rad/s].

    Returns
    -------
    (q_m (3,), q̇_m (3,)) after the stages of the module docstring, in order.
    """
    if k.pass_through:
        return q, qd
    n = mem.count[0]
    t_s = t_ns * 1e-9
    dt = (t_ns - mem.count[1]) * 1e-9
    slot = n % k.depth
    out = np.empty(6)
    for j in range(3):
        stuck, noise, quant, drop = k.stuck[j], k.noise[j], k.quantization[j], k.dropout[j]
        if stuck.on and t_s >= stuck.start_s and n > 0:
            qs, qds = mem.last_reading[j], mem.last_reading[3 + j]
        else:
            qs, qds = q[j], qd[j]
            if noise.on:
                qs = qs + noise.q_std * normal(k.seed, t_ns, j, _CH_Q)
                qds = qds + noise.qd_std * normal(k.seed, t_ns, j, _CH_QD)
            if quant.on:
                qs = quant.quantum * math.floor(qs / quant.quantum)
        if quant.on and quant.differenced and n > 0:
            qds = (qs - mem.last_reading[j]) / dt
        mem.last_reading[j], mem.last_reading[3 + j] = qs, qds
        if n == 0:                        # the delay line starts full of the first reading
            for r in range(k.depth):
                mem.line[r, j], mem.line[r, 3 + j] = qs, qds
        mem.line[slot, j], mem.line[slot, 3 + j] = qs, qds
        src = (n - k.delay[j]) % k.depth
        qo, qdo = mem.line[src, j], mem.line[src, 3 + j]
        if drop.on and n > 0 and uniform(k.seed, t_ns, j, _CH_DROP) < drop.probability:
            qo, qdo = mem.last_output[j], mem.last_output[3 + j]
        mem.last_output[j], mem.last_output[3 + j] = qo, qdo
        out[j], out[3 + j] = qo, qdo
    mem.count[0] = n + 1
    mem.count[1] = t_ns
    return (out[0], out[1], out[2]), (out[3], out[4], out[5])


class SensorPath:
    """Applies a :class:`SensorConfig` sample by sample; holds the memory."""

    def __init__(self, config: SensorConfig = SensorConfig()) -> None:
        self.config = config
        self.constants = kernel_constants(config)
        self._kernel = Direct(sensor_kernel)          # per sample: no dispatch
        self.reset()

    def reset(self) -> None:
        """Back to before the first sample."""
        self.memory = new_memory(self.constants)

    def warm_up(self) -> None:
        """Load (or compile) the kernel for these constants' types; the memory is untouched.
        Nothing for a path without a sensor fault (the injector then measures nothing)."""
        if self.constants.pass_through:
            return
        zero = (0.0, 0.0, 0.0)
        sensor_kernel(self.constants, new_memory(self.constants), 0, zero, zero)

    def measure(self, t_ns: int, q, qd) -> tuple[tuple, tuple]:
        """(q_m [rad], q̇_m [rad/s]) of the true state (q, q̇) at stamp ``t_ns`` [ns]."""
        return self._kernel(self.constants, self.memory, int(t_ns), floats3(q), floats3(qd))

"""The closed loop: one sample defined once (:func:`closed_loop_sample`), compiled whole or
stepped in Python, sample after sample.

A sample is the sensor path (``sensor_kernel``, the injector's measurement), the law on what
it measured with what the sample gives it (``base.sample_inputs``: t, dt and the reference;
the law's kernel), the faults on its command (``fault_kernel``), then the RK4 plant holding
the applied effort over the period (``plant.advance``, its clock accumulated t += h). The
nodes call exactly these stages one at a time, each in its own callback (the injector's
``SensorPath.measure`` and ``FaultInjector.apply``, the controller's ``SampledLaw.step``, the
plant's ``plant.step``), so the backends agree by construction (and bit for bit, tested). A
new stage or law is added here and in its node's callback, nowhere else. One compiled loop per law (``LOOPS``), each a
module-level function that names its law kernel as a global, so that numba can cache it on disk
like the kernels (a closure over the kernel, or the kernel passed as an argument, cannot be
cached: numba keys those on the function object of one process).
"""
from __future__ import annotations

import math
import types
from dataclasses import dataclass
from typing import Callable, NamedTuple

import numpy as np
from numba import njit

from fault_injector_node.faults import FAULT_STATE_NAMES, fault_kernel
from fault_injector_node.sensors import SensorPath, sensor_kernel
from ppc_controller_node.backstepping import blf_kernel
from ppc_controller_node.ctc import ctc_kernel
from ppc_controller_node.pid import pid_kernel
from ppc_controller_node.ppc import ppc_kernel
from ppc_controller_node.smpid import smpid_kernel
from ppc_controller_node.base import DIAG_FIELDS, sample_inputs
from ppc_controller_node.plugin import LawError, PluginShell
from graph_common.compiling import floats3, jit_nogil
from puma_sim_node.plant import advance, healthy, params_in_force

COMPLETED, DIVERGED, FAULT_FAILED, LAW_FAILED = 0, 1, 2, 3


class LoopArgs(NamedTuple):
    """Everything one block of the compiled loop reads and writes (see :func:`run_loop`)."""

    k: tuple                  # the law's kernel constants
    mem: tuple                # the law's memory at the first sample
    fk: tuple                 # the fault kernel's constants
    fmem: tuple               # and its memory
    sk: tuple                 # the sensor kernel's constants
    smem: tuple               # and its memory (arrays, advanced in place)
    p_nom: object             # PumaParams before the uncertainty time
    p_unc: object             # and from it on (p_nom again without uncertainty)
    t_unc: float              # the uncertainty time [s] (inf: none)
    friction: bool
    substeps: int             # RK4 substeps per sample
    q: tuple                  # plant state at the first sample [rad, rad/s]
    qd: tuple
    t_plant: float            # the plant's clock at the first sample [s]
    i0: int                   # index of the first sample
    h_ns: int                 # sample period [ns]
    n: int                    # samples in this block
    w: float                  # the trajectory's angular frequency [rad/s]
    max_speed: float          # divergence bound [rad/s]
    out_q: np.ndarray         # outputs, (n, 3) each
    out_qd: np.ndarray
    out_u: np.ndarray
    out_ua: np.ndarray
    out_g: np.ndarray         # the columns of BLOCK_COLUMNS["g"]: Gamma1 | Gamma2
    out_ref: np.ndarray       # BLOCK_COLUMNS["ref"]: x_d | xd_d | xdd_d
    out_diag: np.ndarray      # BLOCK_COLUMNS["diag"]: the DIAG_FIELDS layout
    out_m: np.ndarray         # BLOCK_COLUMNS["measured"]: the measured q | qd the law got


@njit(inline="always")
def closed_loop_sample(law, k, mem, fk, fmem, sk, smem, w: float, t_ns: int, prev_ns: int,
                       q, qd):
    """One sample of the closed loop at stamp ``t_ns`` [ns] (``prev_ns``: the previous one's,
    -1 for the first), from the true state (q, qd): the sensor path (constants ``sk``, memory
    ``smem``, advanced in place), the law ``law`` (a kernel, or a callable of the kernel's
    signature; constants ``k``, memory ``mem``) on the measured state with the sample's inputs
    (trajectory of angular frequency ``w``), the faults (``fk``, ``fmem``) on its command.

    Returns (t [s], ref, qm, qdm, u, mem', d, u_a, Gamma1, Gamma2, fmem', failed joint or 0);
    the plant then holds u_a over the period. Inlined into the compiled loops (numba IR), and
    its source (``.py_func``) is the Python loop's, so there is one definition of a sample."""
    qm, qdm = sensor_kernel(sk, smem, t_ns, q, qd)
    t, dt, ref = sample_inputs(w, t_ns, prev_ns)
    u, mem, d = law(k, mem, t, dt, qm, qdm, ref)
    ua, g1, g2, fmem, failed = fault_kernel(fk, fmem, t, q, qd, u)
    return t, ref, qm, qdm, u, mem, d, ua, g1, g2, fmem, failed


@njit(inline="always")
def _store(a: LoopArgs, i: int, q, qd, u, ua, g1, g2, ref, qm, qdm, d) -> None:
    """Row ``i`` of the loop's outputs."""
    for j in range(3):
        a.out_q[i, j] = q[j]
        a.out_qd[i, j] = qd[j]
        a.out_u[i, j] = u[j]
        a.out_ua[i, j] = ua[j]
        a.out_g[i, j] = g1[j]
        a.out_g[i, 3 + j] = g2[j]
        a.out_ref[i, j] = ref[0][j]
        a.out_ref[i, 3 + j] = ref[1][j]
        a.out_ref[i, 6 + j] = ref[2][j]
        a.out_m[i, j] = qm[j]
        a.out_m[i, 3 + j] = qdm[j]
    for j in range(len(d)):
        a.out_diag[i, j] = d[j]


@njit(inline="always")
def _closed_loop(law, a: LoopArgs):
    """Run ``law`` in the loop described by ``a`` (see :func:`run_loop`).

    Inlined into each law's loop (numba IR), so the kernel stays a compile-time global there: a
    dispatcher passed as a run-time value is a process address, which numba refuses to cache
    ("dynamic globals")."""
    mem, fmem, q, qd, t_plant = a.mem, a.fmem, a.q, a.qd, a.t_plant
    h = a.h_ns * 1e-9
    u = (0.0, 0.0, 0.0)
    done, status, failed = a.n, COMPLETED, 0
    for i in range(a.n):
        t_ns = (a.i0 + i) * a.h_ns
        prev_ns = t_ns - a.h_ns if a.i0 + i > 0 else -1
        t, ref, qm, qdm, u, mem, d, ua, g1, g2, fmem, failed = closed_loop_sample(
            law, a.k, mem, a.fk, fmem, a.sk, a.smem, a.w, t_ns, prev_ns, q, qd)
        if failed != 0:
            done, status = i, FAULT_FAILED
            break
        _store(a, i, q, qd, u, ua, g1, g2, ref, qm, qdm, d)
        p = params_in_force(a.p_nom, a.p_unc, a.t_unc, t_plant)
        q, qd = advance(p, a.friction, a.substeps, q, qd, ua, h)
        t_plant += h
        if not healthy(q, qd, a.max_speed):
            done, status = i + 1, DIVERGED
            break
    return done, status, failed, q, qd, t_plant, u, mem, fmem


def _as_python(loop, store=getattr(_store, "py_func", _store)):
    """``loop`` (an inlined loop of this module) as plain Python: its own code, with the
    per-sample stages it inlines (:func:`closed_loop_sample`, ``_store``: ``store``, called as
    it is), the plant's uncertainty switch and divergence test (``params_in_force``,
    ``healthy``) run from their Python sources; the plant's ``advance`` stays the compiled
    function, called."""
    py = getattr(loop, "py_func", loop)
    stages = {f.__name__: getattr(f, "py_func", f)
              for f in (closed_loop_sample, params_in_force, healthy)}
    return types.FunctionType(py.__code__, {**py.__globals__, **stages, "_store": store},
                              py.__name__, py.__defaults__, py.__closure__)


_closed_loop_in_python = _as_python(_closed_loop)

#: What :func:`_python_loop` calls after each sample's row is stored:
#: ``hook(k, q, qd, u, u_a, Gamma1, Gamma2, d)``, k the sample's index, (q, qd) the plant state
#: the sample read (before the period), d the law's diagnostics tuple (``DIAG_FIELDS``).
LoopHook = Callable[[int, tuple, tuple, tuple, tuple, tuple, tuple, tuple], None]


def _python_loop(law, a: LoopArgs, hook: LoopHook | None = None):
    """:func:`_closed_loop` in Python, the same code with the law's ``update_raw`` (any
    ``SampledLaw``: a plug-in law's shell, or a kernel law's, which keeps its memory in
    place) as the controller node calls it, so the samples are those of the node graph
    (``a.k`` and ``a.mem`` are unused), and ``hook`` (None: none) after every stored sample.
    Returns the loop's outcome and the law's LawError, or None: after a LawError the outcome
    is LAW_FAILED with the samples before the failed one done (their rows are stored), the
    plant state that of the block's start."""
    calls = [0]

    def step(k, mem, t, dt, qm, qdm, ref):
        calls[0] += 1
        u, d = law.update_raw(t, dt, qm, qdm, ref)
        return u, mem, d
    loop = _closed_loop_in_python
    if hook is not None:
        store = getattr(_store, "py_func", _store)

        def stored(a, i, q, qd, u, ua, g1, g2, ref, qm, qdm, d):
            store(a, i, q, qd, u, ua, g1, g2, ref, qm, qdm, d)
            hook(a.i0 + i, q, qd, u, ua, g1, g2, d)
        loop = _as_python(_closed_loop, stored)
    try:
        return (*loop(step, a), None)
    except LawError as err:
        return calls[0] - 1, LAW_FAILED, 0, a.q, a.qd, a.t_plant, (0.0, 0.0, 0.0), None, \
            a.fmem, err


def _loop_of(kernel):
    """The compiled closed loop of a law kernel: a built-in's cached one (:data:`LOOPS`), or,
    for a user's kernel (a plug-in ``KernelLaw``), one compiled in this process (the kernel is
    a compile-time constant of the closure; such a loop cannot be cached on disk)."""
    if kernel not in LOOPS:
        @njit(nogil=True)
        def _user_loop(a):
            return _closed_loop(kernel, a)
        LOOPS[kernel] = _user_loop
    return LOOPS[kernel]


# One cached loop per law (see the module docstring); _closed_loop itself is not cached.
@jit_nogil
def _pid_loop(a):
    return _closed_loop(pid_kernel, a)


@jit_nogil
def _smpid_loop(a):
    return _closed_loop(smpid_kernel, a)


@jit_nogil
def _blf_loop(a):
    return _closed_loop(blf_kernel, a)


@jit_nogil
def _ppc_loop(a):
    return _closed_loop(ppc_kernel, a)


@jit_nogil
def _ctc_loop(a):
    return _closed_loop(ctc_kernel, a)


#: law kernel -> its compiled closed loop
LOOPS = {pid_kernel: _pid_loop, smpid_kernel: _smpid_loop, blf_kernel: _blf_loop,
         ppc_kernel: _ppc_loop, ctc_kernel: _ctc_loop}


@dataclass
class Block:
    """The outcome of :func:`run_loop`: samples done, status, the failed joint (FAULT_FAILED),
    the plant state after the block, the last command, and per-sample arrays (trimmed to the
    samples done): q, qd, u, u_a (n, 3), g = Gamma1 | Gamma2 (n, 6), ref = x_d | xd_d | xdd_d
    (n, 9), diag (n, 18) in the DIAG_FIELDS layout, measured = q_m | qd_m the law got (n, 6)."""

    done: int
    status: int
    failed_joint: int
    q: tuple
    qd: tuple
    t_plant: float
    u_last: tuple
    arrays: dict[str, np.ndarray]
    law_error: Exception | None = None     # status LAW_FAILED: the plug-in law's LawError


def _joint(*signals: str) -> tuple[str, ...]:
    return tuple(f"{sig}_{j}" for sig in signals for j in (1, 2, 3))


#: The columns of each per-sample array of a block, by name (python-control's habit of named
#: signals): array ``name`` of :func:`block_arrays` holds these, in this order, and
#: :func:`block_signal` reads one signal of it by name. Gamma1 and Gamma2 are the fault state's
#: (``FAULT_STATE_NAMES``), the diagnostics the kernels' (``DIAG_FIELDS``).
BLOCK_COLUMNS: dict[str, tuple[str, ...]] = {
    "q": _joint("q"), "qd": _joint("qd"), "u": _joint("u"), "u_a": _joint("u_a"),
    "g": FAULT_STATE_NAMES, "ref": _joint("x_d", "xd_d", "xdd_d"), "diag": DIAG_FIELDS,
    "measured": _joint("q", "qd"),
}


def block_signal(arrays: dict[str, np.ndarray], name: str, sig: str) -> np.ndarray:
    """The columns of ``arrays[name]`` (:data:`BLOCK_COLUMNS`) of the signal ``sig``: its
    joints ``sig_1`` .. ``sig_3`` (``signal(a, "ref", "xd_d")``), or the one column ``sig``
    (``block_signal(a, "diag", "xi")``, (n, 1)); a view. ValueError naming what there is."""
    cols = BLOCK_COLUMNS[name]
    at = [i for i, c in enumerate(cols) if c == sig or c.rsplit("_", 1)[0] == sig]
    if not at or at != list(range(at[0], at[-1] + 1)):
        raise ValueError(f"block array {name!r} has no signal {sig!r}: its columns are {cols}")
    return arrays[name][:, at[0]:at[-1] + 1]


def block_arrays(n: int) -> dict[str, np.ndarray]:
    """The per-sample arrays :func:`run_loop` fills for ``n`` samples (:class:`Block`'s, whole):
    one for each name of :data:`BLOCK_COLUMNS`, (n, its columns)."""
    return {name: np.empty((n, len(cols))) for name, cols in BLOCK_COLUMNS.items()}


def run_loop(law, faults, plant_config, q, qd, t_plant: float, first: int, n: int, h_ns: int,
             max_speed: float, sensors=None, arrays=None, hook: LoopHook | None = None) -> Block:
    """Run samples first .. first + n - 1 of ``law`` (a KernelLaw) through ``faults`` (a
    FaultInjector) into the plant of ``plant_config`` from state (q, qd) at plant time t_plant,
    the law reading the state through ``sensors`` (a SensorPath; None: the exact state).
    ``arrays`` (:func:`block_arrays` of at least ``n``; None: new ones) receive the samples,
    row i as soon as sample first + i is done, so a host can read the rows of a block that
    has not returned (a hung plug-in law). A plug-in law, or any law with a ``hook``
    (:data:`LoopHook`), is stepped in Python (:func:`_python_loop`), the others by their
    compiled loop: the two give the same bits (tested).

    The law's, the injector's and the sensor path's memories are advanced in place, so
    consecutive calls continue one run exactly.
    """
    if sensors is None:
        sensors = SensorPath()
    cfg = plant_config
    unc = cfg.uncertain_params
    if arrays is None:
        arrays = block_arrays(n)
    a = LoopArgs(
        k=getattr(law, "constants", None), mem=getattr(law, "memory", None),
        fk=faults.constants, fmem=faults.memory, sk=sensors.constants, smem=sensors.memory,
        p_nom=cfg.params, p_unc=unc if unc is not None else cfg.params,
        t_unc=float(cfg.uncertainty_time_s if unc is not None else math.inf),
        friction=bool(cfg.friction), substeps=int(cfg.substeps), q=floats3(q), qd=floats3(qd),
        t_plant=float(t_plant), i0=int(first), h_ns=int(h_ns), n=int(n),
        w=float(law.trajectory.w), max_speed=float(max_speed), out_q=arrays["q"],
        out_qd=arrays["qd"], out_u=arrays["u"], out_ua=arrays["u_a"], out_g=arrays["g"],
        out_ref=arrays["ref"], out_diag=arrays["diag"], out_m=arrays["measured"])
    law_error = None
    if isinstance(law, PluginShell) or hook is not None:     # the same loop, in Python
        done, status, failed, q, qd, t_plant, u, _, faults.memory, law_error = \
            _python_loop(law, a, hook)
    else:
        done, status, failed, q, qd, t_plant, u, law.memory, faults.memory = \
            _loop_of(type(law).kernel)(a)
    if done:
        law.continue_after((first + done - 1) * h_ns)
    return Block(done, status, failed, q, qd, t_plant, u,
                 {k: v[:done] for k, v in arrays.items()}, law_error)

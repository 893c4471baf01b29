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

Contract: ``update(t_s, dt_s, q, qd, ref)`` gets each sample in time order: t_s [s] (increasing
from 0), dt_s [s] since the previous sample (0 at the first), the measured state q [rad] and qd
[rad/s] as 3-tuples and the reference sample ``ref`` = (x_d [rad], xd_d [rad/s], xdd_d
[rad/s^2]); it returns the torque u [N m] (3 floats) and a dict of its ``EXTRA`` diagnostics
(missing ones are NaN, a name not in ``EXTRA`` is refused); ``reset()`` returns to t = 0. The
law reads ``self.gains`` (its ``Gains`` dataclass, or None); the caller (the controller node,
the in-process loop) evaluates the reference, the law never does. It runs unchanged in the
controller node, and stepped as plain Python in the in-process backend, with the same samples
(tested). In the in-process backend a plain-Python law costs its ``update`` plus the loop's
calls into the compiled sensor path, faults, trajectory and plant (figures:
``docs/benchmarks.md``). Tracking error, ‖e1‖ and the scores are computed for it as for the
built-in laws.

Failures are the law's, and named so (:class:`PluginShell`). A law is refused at its name,
before any run (by its probe), when its module fails or exits on import, its ``EXTRA`` is not a tuple of up to
four distinct names, its ``label`` not one printable line of up to 32 characters, its ``Gains``
not a dataclass of ROS parameter types with valid defaults (:func:`check_gains`), or its
constructor raises or exits. The law gets copies of its inputs (tuples of floats, which it
cannot change); whatever its ``update`` raises (any exception, a ``BaseException`` such as
``asyncio.CancelledError``, a ``KeyboardInterrupt`` where the host takes Ctrl-C itself:
in-process and composed), a ``sys.exit``, or an output outside the contract (not 3 finite
torques, extras not a dict of numbers named in ``EXTRA``; a number is a float, an int or
numpy's real scalar, never a string, a bool or a Decimal) ends the run as ``law_error``
(ExitCode.LAW_ERROR) with one line naming the law, the sample time and what happened, and the
law's own traceback in the controller's log; a call that has not returned within
:attr:`PluginShell.hang_after_s` (5 s, at most half the scenario's ``watchdog_timeout_s``
in-process) is a hang, reported the same way with the law's stack, and so is a module that has
not finished importing, or a constructor that has not returned, within :data:`START_LIMIT_S`
(60 s; the host's callbacks in :data:`ON_START_HANG` send its end status). A law without gains
(``Gains = None``) and a law that prints run as any other: status goes on a channel of its own
(:mod:`scenarios.backends.status`). What a law leaves behind is ended by the orchestrator: a
process it started, when its host exits; a thread that keeps its host from exiting, 10 s after
the host's end status and its recording's close (the run keeps the status it ended with, with a
note naming the thread and where it runs).

What this containment guarantees, and what it does not. Guaranteed: the law's failures, hangs
and bad outputs end its own run, named; nothing it starts outlives the command (a process in a
session of its own comes back to the command, which is its subreaper, and is ended at its end;
a thread of its own never holds the command's exit); every recording names the law's code
(its class, module file and the SHA-256 of its source: metadata ``code``), and a composed
recording says when the law's module replaced a stage of the graph while it was imported
(metadata ``stage_changes``); two laws of one label are refused in one scenario; a law's
module is imported, and its constructor run, only in its probe (a throw-away process that
checks it for the command, :mod:`ppc_controller_node.probe`) and in its own run's processes.
Not guaranteed: a law's module is Python running with the user's rights; it can read and
write files, use the network, change other modules in ways the stage check does not see, or
take the machine's memory and cores. It is the user's own code, not an untrusted one.
"""
from __future__ import annotations

import dataclasses
import faulthandler
import math
import os
import sys
import threading
import time
import traceback
import types
import typing
from typing import Any

from ppc_controller_node.base import (Ref, SampledLaw, Vec3, check_inputs, diag_tuple,
                                      sample_inputs)
from graph_common.conventions import ExitCode
from graph_common import schema

__all__ = ["LawError", "ON_START_HANG", "PluginLaw", "PluginShell", "START_LIMIT_S",
           "check_extra", "check_gains", "check_label", "law_frames", "shown", "watched_start"]

#: Wall-clock seconds a plug-in law's module may take to import, and its constructor to
#: return, before the law is called hung (:func:`watched_start`).
START_LIMIT_S = 60.0
#: Called, in order, with the one-line message when a plug-in law hangs while its module is
#: imported or the law is made, before the process exits with ExitCode.LAW_ERROR: a host
#: appends what sends its end status (or ends the process with a code of its own).
ON_START_HANG: list = []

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


class LawError(Exception):
    """A plug-in law failed on a sample: it raised, called ``sys.exit``, or returned what
    the contract does not allow. ``str()`` is one line naming the law, the sample and what
    happened; ``details`` the law's own traceback (empty for a bad output)."""

    #: the exit code of a host process that ends for it
    exit_code = ExitCode.LAW_ERROR

    def __init__(self, message: str, details: str = "") -> None:
        super().__init__(message)
        self.details = details


def shown(show, obj: object) -> str:
    """``show(obj)`` (str or repr), or a note if the object's own method fails."""
    try:
        return show(obj)
    except Exception as err:
        return f"<{type(obj).__name__} whose {show.__name__}() raised {type(err).__name__}>"


def check_extra(extra: object, where: str) -> tuple[str, ...]:
    """A law's ``EXTRA`` as a tuple of names: a tuple or list of up to four distinct
    non-empty strings; ValueError naming ``where`` otherwise."""
    if not isinstance(extra, (tuple, list)) or not all(
            isinstance(n, str) and n for n in extra):
        raise ValueError(f"{where}.EXTRA: a tuple of names (strings), got {shown(repr, extra)}")
    if len(extra) > 4:
        raise ValueError(f"{where}.EXTRA: at most 4 diagnostics, got {len(extra)}")
    if len(set(extra)) != len(extra):
        raise ValueError(f"{where}.EXTRA: names twice in {tuple(extra)}")
    return tuple(extra)


def _parameter_type(tp: object, optional: bool) -> bool:
    """Whether gain field type ``tp`` maps onto a ROS parameter (``optional``: may be None)."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if optional and origin in (typing.Union, types.UnionType) and type(None) in args:
        rest = [a for a in args if a is not type(None)]
        return len(rest) == 1 and _parameter_type(rest[0], False)
    if tp in (float, int, bool, str):
        return True
    return origin is tuple and bool(args) and all(a in (float, Ellipsis) for a in args)


def check_gains(gains: object, where: str) -> None:
    """A law's ``Gains``: None, or a dataclass type whose fields are ROS parameter types
    (float, int, bool, str, a tuple of floats; ``torque_limits`` may also be None) and
    whose defaults, where it has them all, are valid values of them; ValueError naming
    ``where`` and the field otherwise."""
    if gains is None:
        return
    if not (isinstance(gains, type) and dataclasses.is_dataclass(gains)):
        raise ValueError(f"{where}.Gains: a dataclass of the law's gains, or None; got "
                         f"{shown(repr, gains):.80}")
    try:
        hints = typing.get_type_hints(gains)
    except Exception as err:
        raise ValueError(f"{where}.Gains: its field types cannot be read: "
                         f"{type(err).__name__}: {shown(str, err)}") from None
    for f in dataclasses.fields(gains):
        if not _parameter_type(hints.get(f.name), f.name == "torque_limits"):
            raise ValueError(f"{where}.Gains.{f.name}: {hints.get(f.name)!r} is not a ROS "
                             "parameter type: annotate it float, int, bool, str or "
                             "tuple[float, ...]")
    try:
        defaults = gains()
    except TypeError:
        return               # a gain without default: every scenario sets it (checked there)
    schema.from_dict(gains, dataclasses.asdict(defaults), f"{where}.Gains")


#: The longest ``label`` a law may have (a column of the score tables).
LABEL_MAX = 32


def check_label(label: object, where: str) -> str:
    """A law's ``label``: a string of at most :data:`LABEL_MAX` printable characters on one
    line (empty: the class name is used); ValueError naming ``where`` otherwise."""
    if not isinstance(label, str) or len(label) > LABEL_MAX or not label.isprintable():
        raise ValueError(f"{where}.label: one line of at most {LABEL_MAX} printable "
                         f"characters, got {shown(repr, label):.80}")
    return label


def _end_hung(message: str, callbacks: list) -> typing.NoReturn:
    """A plug-in law hung: every thread's stack and the one-line ``message`` on stderr, then
    each of ``callbacks`` with the message (a failing one is noted and skipped), then the
    process exits with ExitCode.LAW_ERROR (the law holds the thread it hangs in)."""
    faulthandler.dump_traceback(file=sys.stderr, all_threads=True)   # where it hangs
    print(message, file=sys.stderr, flush=True)
    for callback in callbacks:
        try:
            callback(message)
        except Exception as err:          # still exit: the law holds the process
            print(f"while ending after the hang: {err}", file=sys.stderr, flush=True)
    os._exit(int(ExitCode.LAW_ERROR))


class watched_start:
    """``with watched_start(name, what):`` runs the law's start-up code (the import of its
    module, its constructor) under a watch: if it has not returned within
    :data:`START_LIMIT_S`, the law is hung (:func:`_end_hung` with :data:`ON_START_HANG`;
    the message says ``law <name> hung: <what> has not returned for …``)."""

    def __init__(self, name: str, what: str) -> None:
        self.name, self.what = name, what
        self._done = threading.Event()

    def _watch(self) -> None:
        if not self._done.wait(START_LIMIT_S):
            _end_hung(f"law {self.name} hung: {self.what} has not returned for "
                     f"{START_LIMIT_S:g} s", ON_START_HANG)

    def __enter__(self) -> "watched_start":
        threading.Thread(target=self._watch, daemon=True,
                         name=f"law-watchdog {self.name}").start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._done.set()


def law_frames(tb) -> str:
    """The traceback from the law's own frames on (the shell's frame dropped)."""
    return "".join(traceback.format_tb(tb.tb_next if tb is not None else None))


class PluginShell(SampledLaw):
    """A :class:`PluginLaw` seen as the built-in laws are (``update``, ``update_raw`` with the
    kernels' diagnostics layout, ``gains``, ``warm_up``): the controller node, the in-process
    loop and the tests call it as any law. Checks the inputs, the time order and the output."""

    #: Wall-clock seconds a call of ``update`` may take before the law is called hung (the
    #: host may lower it below its plant's watchdog).
    hang_after_s: float = 5.0
    #: Whether a KeyboardInterrupt out of ``update`` can only be the law's own (a LawError):
    #: set by a host whose SIGINT handler raises none (in-process, composed); otherwise it is
    #: the user's Ctrl-C and goes on as one.
    interrupt_is_the_laws: bool = False

    def __init__(self, law: PluginLaw, name: str) -> None:
        self.law = law
        self.name = name
        self.EXTRA = check_extra(law.EXTRA, name)
        self.trajectory = law.trajectory
        #: called, in order, with the one-line message when the law hangs, before the process
        #: exits with ExitCode.LAW_ERROR (the hosts close their recording and send their status)
        self.on_hang: list = []
        self._calling_since: float | None = None
        self._calling_t = 0.0
        self._watchdog: threading.Thread | None = None

    @property
    def calling_t_s(self) -> float:
        """The sample time [s] of the call of ``update`` in progress (or of the last one)."""
        return self._calling_t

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
        out = self._call(float(t_s), float(dt_s), (float(q[0]), float(q[1]), float(q[2])),
                         (float(qd[0]), float(qd[1]), float(qd[2])),
                         tuple((float(v[0]), float(v[1]), float(v[2])) for v in ref))
        u, x = self._checked(out, t_s)
        x_d = ref[0]
        e1 = (q[0] - x_d[0], q[1] - x_d[1], q[2] - x_d[2])
        d = _diag_tuple(e1, norm_e1=math.sqrt(e1[0] * e1[0] + e1[1] * e1[1] + e1[2] * e1[2]),
                       saturated=False, extra=x)
        return u, d

    def _call(self, t_s: float, dt_s: float, q: Vec3, qd: Vec3, ref: Ref):
        """The law's ``update`` on copies of the inputs (tuples of floats, which it cannot
        change), watched for a hang; whatever it raises (any exception, ``sys.exit``, a
        KeyboardInterrupt where :attr:`interrupt_is_the_laws`), as a LawError."""
        if self._watchdog is None:
            self._watchdog = threading.Thread(target=self._watch, daemon=True,
                                              name=f"law-watchdog {self.name}")
            self._watchdog.start()
        self._calling_t = t_s
        self._calling_since = time.monotonic()
        try:
            return self.law.update(t_s, dt_s, q, qd, ref)
        except SystemExit as err:
            raise LawError(f"law {self.name} called sys.exit({shown(repr, err.code)}) at "
                           f"t = {t_s:.6g} s", law_frames(err.__traceback__)) from None
        except KeyboardInterrupt as err:
            if not self.interrupt_is_the_laws:
                raise                     # Ctrl-C, as the host takes it
            raise self._raised(err, t_s) from None
        except BaseException as err:      # noqa: B036 (every failure of the law is the law's)
            raise self._raised(err, t_s) from None
        finally:
            self._calling_since = None

    def _raised(self, err: BaseException, t_s: float) -> LawError:
        text = shown(str, err)
        return LawError(f"law {self.name} raised {type(err).__name__} at t = {t_s:.6g} s"
                        + (f": {text}" if text else ""), law_frames(err.__traceback__))

    def _checked(self, out: object, t_s: float) -> tuple[Vec3, tuple]:
        """(u, the EXTRA values) of what ``update`` returned, or a LawError naming what is
        not (3 finite torques, a dict of floats or None)."""
        def bad(what: str) -> LawError:
            return LawError(f"law {self.name}.update returned {shown(repr, out):.120} at "
                            f"t = {t_s:.6g} s: {what}")
        # Whatever the returned objects raise while they are read (a failing __iter__,
        # __len__ or __float__, an int too large for a float) is this law's bad output.
        try:
            u, extra = out
        except Exception:
            raise bad("not (u, extras)") from None
        try:
            if len(u) != 3 or not all(map(schema.is_number, (u[0], u[1], u[2]))):
                raise ValueError
            u = (float(u[0]), float(u[1]), float(u[2]))
        except Exception:
            raise bad("u is not 3 torques (numbers: float, int or numpy's)") from None
        if not all(math.isfinite(v) for v in u):
            raise bad("u is not finite")
        if extra is not None and not isinstance(extra, dict):
            raise bad("its extras are not a dict")
        try:
            unknown = [shown(repr, k) for k in (extra or ()) if k not in self.EXTRA]
        except Exception:
            raise bad("its extras' names cannot be read") from None
        if unknown:                               # a misspelt name would leave its value NaN
            raise bad(f"its extras name {', '.join(unknown)}, not in its EXTRA {self.EXTRA}")
        try:
            values = [(extra or {}).get(n, math.nan) for n in self.EXTRA]
            if not all(map(schema.is_number, values)):
                raise ValueError
            x = tuple(float(v) for v in values)
        except Exception:
            raise bad(f"an extra of {self.EXTRA} is not a number") from None
        return u, x

    def _watch(self) -> None:
        """The watchdog thread: a call of ``update`` that has not returned within
        :attr:`hang_after_s` ends the process with ExitCode.LAW_ERROR, after printing the
        law's stack and one line naming it on stderr and running :attr:`on_hang`."""
        while True:
            time.sleep(min(0.25, self.hang_after_s / 4))
            since = self._calling_since
            if since is None or time.monotonic() - since < self.hang_after_s:
                continue
            _end_hung(f"law {self.name} hung: update has not returned for "
                     f"{self.hang_after_s:g} s at t = {self._calling_t:.6g} s", self.on_hang)

"""A plug-in law known from outside: its module imported, and the law made, in a throw-away
process of its own, never in the command's.

A command (``run.py``, ``score.py``, ``sweep.py`` ...) names plug-in laws, checks them, fills
in their gains and labels its tables with them, but runs none: a law's module is imported, and
its constructor run, only in its own run's processes (the hosts) and in its probe. The probe
is one process per plug-in name (:mod:`ppc_controller_node.probe_host`), started at the first
question about that name and ended with the command (it dies with its parent, and when its
standard input closes). It answers on a pipe of its own, one JSON object a line:

- on start, what the law is: ``{"label", "class", "code", "extra", "gains"}`` (``gains``: None
  or ``{"name", "fields": [{"name", "type", "default"?}]}``), or ``{"error": <one line>}``;
- to each request ``{"gains": {...}, "trajectory": <name>}`` on its standard input, whether
  the law can be made with them: ``{"made": true}``, or ``{"error", "details"}``.

In the command, the law is then a *stand-in class* (:func:`stand_in`): its ``label``,
``EXTRA``, ``code`` and a ``Gains`` dataclass of the same fields, types and defaults as the
law's own (so gains are checked, filled in and recorded as for a law imported here); it has no
``update``, and making it is refused. What a law prints in its probe (and where it hangs, if it
does) goes to the command's standard error.
"""
from __future__ import annotations

import dataclasses
import json
import os
import selectors
import subprocess
import sys
import threading
import time
import typing

from graph_common.process import PARENT_PID, killed_by
from ppc_controller_node import plugin
from ppc_controller_node.plugin import LawError

#: Seconds the command waits for a probe's answer beyond the law's start-up limit
#: (:data:`plugin.START_LIMIT_S`, which the probe watches the law with): the probe's own start
#: (numpy, numba) on a loaded machine.
ANSWER_MARGIN_S = 60.0

#: The environment variable naming the probe's answer pipe (its write end).
ANSWER_FD = "PUMA_PPC_PROBE_FD"

_BASES = {"float": float, "int": int, "bool": bool, "str": str}


def type_spec(tp: object) -> dict:
    """A gain field's type (one that :func:`plugin.check_gains` allows) as JSON data."""
    args = typing.get_args(tp)
    if typing.get_origin(tp) is not tuple and type(None) in args:
        return {**type_spec(next(a for a in args if a is not type(None))), "optional": True}
    if typing.get_origin(tp) is tuple:
        return {"tuple": -1 if Ellipsis in args else len(args)}
    return {"base": tp.__name__}


def type_of(spec: dict) -> object:
    """The type :func:`type_spec` described."""
    if "tuple" in spec:
        tp = tuple[float, ...] if spec["tuple"] < 0 else tuple[(float,) * spec["tuple"]]
    else:
        tp = _BASES[spec["base"]]
    return tp | None if spec.get("optional") else tp


def _value(default: object) -> object:
    return tuple(default) if isinstance(default, list) else default


def _mirror(gains: dict) -> type:
    """A frozen dataclass with the fields, types and defaults that ``gains`` describes."""
    fields = []
    for f in gains["fields"]:
        extra = {"default": _value(f["default"])} if "default" in f else {}
        fields.append((f["name"], type_of(f["type"]), dataclasses.field(**extra)))
    return dataclasses.make_dataclass(gains["name"], fields, frozen=True)


def _ended(code: int) -> str:
    """How a probe process ended, in words: 'was killed by SIGINT', 'ended with exit code 1'."""
    return killed_by(code) or f"ended with exit code {code}"


class _Probe:
    """The probe process of one plug-in name, and what it said the law is."""

    def __init__(self, name: str) -> None:
        self.name = name
        read, write = os.pipe()
        env = {**os.environ, ANSWER_FD: str(write), PARENT_PID: str(os.getpid())}
        try:
            self.p = subprocess.Popen(
                [sys.executable, "-P", "-m", "graph_common.process",
                 "ppc_controller_node.probe_host", name, repr(plugin.START_LIMIT_S)],
                stdin=subprocess.PIPE, stdout=2, stderr=None,
                pass_fds=(write,), env=env, text=True)
        finally:
            os.close(write)
        self._answers = os.fdopen(read, "r", encoding="utf-8")
        self._lock = threading.Lock()
        self.described = self._answer()

    def _answer(self) -> dict:
        sel = selectors.DefaultSelector()
        sel.register(self._answers, selectors.EVENT_READ)
        limit = plugin.START_LIMIT_S + ANSWER_MARGIN_S
        deadline = time.monotonic() + limit
        try:
            while time.monotonic() < deadline:
                if sel.select(timeout=max(0.0, deadline - time.monotonic())):
                    line = self._answers.readline()
                    if not line:
                        break
                    try:
                        answer = json.loads(line)
                    except ValueError:
                        answer = None
                    if not isinstance(answer, dict):   # something else wrote on its pipe
                        return {"error": f"controller {self.name!r}: its probe answered "
                                         f"{line.strip()[:80]!r}, not a probe's answer"}
                    return answer
        finally:
            sel.close()
        self.close()
        code = self.p.poll()
        return {"error": f"controller {self.name!r}: its probe process "
                         + (f"{_ended(code)} without an answer" if code is not None
                            else f"did not answer within {limit:g} s")}

    def make(self, gains: dict, trajectory: str) -> dict:
        with self._lock:
            if self.p.poll() is not None:
                return {"error": f"law {self.name} could not be made: its probe process "
                                 f"{_ended(self.p.returncode)}"}
            try:
                self.p.stdin.write(json.dumps({"gains": gains, "trajectory": trajectory})
                                   + "\n")
                self.p.stdin.flush()
            except OSError:                       # it ended meanwhile
                return {"error": f"law {self.name} could not be made: its probe process "
                                 "ended"}
            return self._answer()

    def close(self) -> None:
        if self.p.poll() is None:
            try:
                self.p.stdin.close()
                self.p.wait(timeout=5)
            except (OSError, subprocess.TimeoutExpired):
                self.p.kill()
                self.p.wait()


class StandIn:
    """Base of the stand-in classes: a plug-in law known through its probe."""

    label: str = ""
    EXTRA: tuple[str, ...] = ()
    Gains: type | None = None
    #: what the law's code is (:func:`ppc_controller_node.laws.law_code`), as its probe read it
    code: dict = {}


_probes: dict[str, _Probe] = {}
_stand_ins: dict[str, type] = {}
_lock = threading.Lock()


def _probe(name: str) -> _Probe:
    with _lock:
        if name not in _probes:
            _probes[name] = _Probe(name)
        return _probes[name]


def stand_in(name: str) -> type:
    """The stand-in class of plug-in law ``name`` (module:Class or an entry point), asked of
    its probe once; ValueError with the probe's one line when it is no law."""
    with _lock:
        if name in _stand_ins:
            return _stand_ins[name]
    d = _probe(name).described
    if "error" in d:
        raise ValueError(str(d["error"]))
    try:
        module, _, qualname = d["class"].rpartition(".")
        cls = type(qualname.rpartition(".")[2], (StandIn,), {
            "label": str(d["label"]), "EXTRA": tuple(d["extra"]), "code": dict(d["code"]),
            "Gains": None if d["gains"] is None else _mirror(d["gains"]),
            "__module__": module, "__qualname__": qualname, "__doc__": f"stand-in of {name}"})
    except (KeyError, TypeError, ValueError, AttributeError) as err:
        raise ValueError(f"controller {name!r}: its probe's description is not one "
                         f"({type(err).__name__}: {err})") from None
    with _lock:
        return _stand_ins.setdefault(name, cls)


def check_made(name: str, gains: object, trajectory: str) -> None:
    """Whether plug-in law ``name`` can be made with ``gains`` (a stand-in's Gains, or None)
    following ``trajectory``, asked of its probe; LawError with what its constructor did."""
    plain = {} if gains is None else {
        k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(gains).items()}
    answer = _probe(name).make(plain, trajectory)
    if "error" in answer:
        raise LawError(str(answer["error"]), str(answer.get("details", "")))
    if answer != {"made": True}:                # something else wrote on its pipe
        raise LawError(f"law {name} could not be made: its probe answered "
                       f"{json.dumps(answer)[:80]}, not a probe's answer")


def close_all() -> None:
    """End every probe this process started."""
    with _lock:
        probes = list(_probes.values())
        _probes.clear()
        _stand_ins.clear()
    for p in probes:
        p.close()

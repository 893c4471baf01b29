"""Load, or the first time compile, every kernel a scenario's runs need, before any run starts.

The orchestrator calls :func:`warm_up` once per command, so that the node processes (and the
in-process runs) only ever load kernels from the on-disk cache, and compilation never races the
lock-step watchdog; each node also warms its own kernels before it joins the graph, for graphs
started by hand.

A first run (an empty cache) compiles the scenario's kernels in two processes side by side
(:func:`share`: the units of :func:`units` split by their cost), the other half in a child
forked from this process (:func:`compile_beside`), which has the interpreter and the kernels'
modules loaded already.
"""
from __future__ import annotations

import json
import os
import signal
import threading
import time
from dataclasses import dataclass

from graph_common import compiling, process
from scenarios.config import Resolved

#: What compiling a unit costs [s] on a cold cache, numba's own start-up apart (measured on the
#: 2-core machine, docs/benchmarks.md); a unit not named costs 1. TanBLF compiles nothing of
#: its own after LogBLF (:data:`KIN`).
COST = {"plant": 1.9, "faults": 1.9, "sensors": 1.0, "ppc": 1.7, "pid": 0.9, "smpid": 0.7,
        "logblf": 0.5, "tanblf": 0.5}
#: unit -> the unit whose kernels it compiles too (both laws are one barrier backstepping
#: kernel): :func:`share` puts it on that unit's side, where it costs nothing more.
KIN = {"tanblf": "logblf"}
#: What the helper costs before it compiles [s]: numba's start-up in a forked process (this
#: process has imported the kernels' modules by then).
HELPER_START = 0.4


@dataclass(frozen=True)
class WarmUp:
    """What :func:`warm_up` did: kernels compiled (0: all loaded from the cache), seconds."""

    compiled: int
    seconds: float
    cache: str


def units(r: Resolved, controllers: list[str]) -> list[str]:
    """What the runs of ``controllers`` in ``r`` compile: ``plant``, ``faults`` and
    ``sensors`` (where a stage is there: one without faults calls no kernel) and each
    shipped law (a plug-in's kernels compile in its own run's process)."""
    from ppc_controller_node.laws import LAWS     # with the kernels: not at start-up
    return (["plant"] + ["faults"] * (not r.faults.is_pass_through())
            + ["sensors"] * (not r.sensors.is_pass_through())
            + [c for c in controllers if c in LAWS])


def share(names: list[str]) -> tuple[list[str], list[str]]:
    """``names`` split in two of about equal :data:`COST`, the second (the helper's) starting
    at :data:`HELPER_START` (the dearest first, each to the lighter side; a unit of :data:`KIN`
    beside its kin when both are there)."""
    sides: tuple[list[str], list[str]] = ([], [])
    load = [0.0, HELPER_START]
    for n in sorted(names, key=lambda n: -COST.get(n, 1.0)):
        if KIN.get(n) in names:
            continue
        i = 0 if load[0] <= load[1] else 1
        sides[i].append(n)
        load[i] += COST.get(n, 1.0)
    for n, kin in KIN.items():
        if n in names and kin in names:
            sides[0 if kin in sides[0] else 1].append(n)
    return sides


def _kernel_modules():
    """The modules of the kernels (loaded with the kernels, so that a command's start-up and
    --help do not pay for them)."""
    # function-local: see above
    from fault_injector_node.faults import FaultInjector
    from fault_injector_node.sensors import SensorPath
    from ppc_controller_node.laws import LAWS, make_law
    from puma_sim_node import plant
    from scenarios.backends._loop import run_loop
    return FaultInjector, SensorPath, LAWS, make_law, plant, run_loop


def warm_units(r: Resolved, names: list[str], loops: bool) -> int:
    """Load or compile the kernels of the units ``names`` of ``r`` (:func:`units`), with the
    compiled closed loops of its laws when ``loops``; how many kernels it compiled."""
    FaultInjector, SensorPath, LAWS, make_law, plant, run_loop = _kernel_modules()

    before = compiling.compiled_count()
    injector, path = FaultInjector(r.faults), SensorPath(r.sensors)
    zero = (0.0, 0.0, 0.0)
    for name in names:
        if name == "plant":
            plant.warm_up(r.plant)
        elif name == "faults":
            injector.warm_up()
        elif name == "sensors":
            path.warm_up()
        elif name in LAWS:
            law = make_law(name, r.gains[name], r.trajectory)
            law.warm_up()
            if loops:
                run_loop(law, injector, r.plant, zero, zero, 0.0, 0, 0, 1_000_000, 1e3, path)
    return compiling.compiled_count() - before


def warm_up(r: Resolved, controllers: list[str], loops: bool, helper=None) -> WarmUp:
    """Kernels of resolved scenario ``r`` for ``controllers``: plant, faults, laws, and the
    compiled closed loops when ``loops`` (the in-process backend). ``helper``: a function
    that starts compiling a list of units in another process and returns a function that
    waits for it and gives how many kernels it compiled (None: it could not; its units are
    then compiled here, as :func:`compile_beside` does), used when the cache has no compiled
    kernel yet."""
    t0 = time.monotonic()
    names = units(r, controllers)
    mine, theirs = share(names) if helper is not None and not compiling.has_compiled_code() \
        else (names, [])
    compiled = 0
    if theirs:
        pending = helper(theirs)
        compiled += warm_units(r, mine, loops)
        done = pending()
        compiled += done or 0
    # everything, from the cache now (what a helper could not compile is compiled here)
    compiled += warm_units(r, names, loops)
    return WarmUp(compiled, time.monotonic() - t0, str(compiling.cache_dir()))


def compile_beside(r: Resolved, names: list[str], loops: bool):
    """Start compiling the units ``names`` of ``r`` in a child forked from this process (it
    starts with this process's modules loaded; its output goes nowhere; SIGINT and SIGTERM end
    it, and it is killed when the thread that forked it ends: see
    :func:`graph_common.process.adopt_parent`). A function that waits for it and returns how
    many kernels it compiled, or None if it could not (its units are then compiled here).
    None at once, and no child, where this process runs threads besides the main one and the
    caller's (a fork copies only the caller's thread, and a lock another one holds would stay
    held in the child)."""
    if threading.active_count() > (1 if threading.current_thread() is threading.main_thread()
                                   else 2):
        return lambda: None
    _kernel_modules()
    read_end, write_end = os.pipe()
    with process.signals_held():           # held until the child has made them its defaults
        pid = os.fork()
        if pid == 0:                        # the child: compile, tell, and leave at once
            code = 1
            try:
                os.close(read_end)
                quiet = os.open(os.devnull, os.O_WRONLY)
                os.dup2(quiet, 1)
                os.dup2(quiet, 2)
                os.environ[process.PARENT_PID] = str(os.getppid())
                process.adopt_parent()
                os.write(write_end, json.dumps({"compiled": warm_units(r, names, loops)})
                         .encode())
                code = 0
            finally:
                os._exit(code)             # no exit handler, no buffer of the parent's flushed
    os.close(write_end)

    def wait() -> int | None:
        told = b""
        try:
            while chunk := os.read(read_end, 4096):
                told += chunk
        finally:
            os.close(read_end)
            if os.waitpid(pid, os.WNOHANG) == (0, 0):     # cut short (a Ctrl-C): not left
                os.kill(pid, signal.SIGKILL)
                os.waitpid(pid, 0)
        try:
            return int(json.loads(told)["compiled"])
        except (ValueError, KeyError, TypeError):
            return None
    return wait

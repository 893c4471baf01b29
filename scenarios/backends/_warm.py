"""Load, or the first time compile, every kernel a scenario's runs need, before any run starts.

The orchestrator calls :func:`warm_up` once per command, so that the node processes (and the
in-process runs) only ever load kernels from the on-disk cache, and compilation never races the
lock-step watchdog; each node also warms its own kernels before it joins the graph, for graphs
started by hand.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

from graph_common import compiling
from scenarios.config import Resolved


@dataclass(frozen=True)
class WarmUp:
    """What :func:`warm_up` did: kernels compiled (0: all loaded from the cache), seconds."""

    compiled: int
    seconds: float
    cache: str


def warm_up(r: Resolved, controllers: list[str], loops: bool) -> WarmUp:
    """Kernels of resolved scenario ``r`` for ``controllers``: plant, faults, laws, and the
    compiled closed loops when ``loops`` (the in-process backend)."""
    # loaded with the kernels, so that a command's start-up and --help do not pay for them
    from fault_injector_node.faults import FaultInjector
    from fault_injector_node.sensors import SensorPath
    from ppc_controller_node.laws import LAWS, make_law
    from puma_sim_node import plant
    from scenarios.backends._loop import run_loop

    t0 = time.monotonic()
    before = compiling.compiled_count()
    cfg = r.plant
    plant.warm_up(cfg)
    injector = FaultInjector(r.faults)
    injector.warm_up()
    path = SensorPath(r.sensors)
    path.warm_up()
    zero = (0.0, 0.0, 0.0)
    for c in controllers:
        if c not in LAWS:        # a plug-in's kernels compile in its own run's process
            continue
        law = make_law(c, r.gains[c], r.trajectory)
        law.warm_up()
        if loops:
            run_loop(law, injector, cfg, zero, zero, 0.0, 0, 0, 1_000_000, 1e3, path)
    return WarmUp(compiling.compiled_count() - before, time.monotonic() - t0, str(compiling.cache_dir()))

"""Shared fixtures: a private ROS domain per test process (each pytest-xdist worker leases
its own), and process reaping."""
from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from graph_common import process  # noqa: E402
from scenarios.backends._domain import lease_domain  # noqa: E402

# Every DDS participant of this test process (rclpy in-test nodes, and the nodes its tests
# start) lives in a domain of its own, confined to localhost. Set before any test imports
# rclpy.init.
_LEASE = lease_domain()
_CONFINED = _LEASE.env()
os.environ.clear()
os.environ.update(_CONFINED)


@pytest.fixture(scope="session")
def ros_env() -> dict[str, str]:
    """Environment for child processes: the session's private domain, localhost discovery."""
    return _LEASE.env()


def _default_signals() -> None:
    """Child-side: SIGINT and SIGTERM as a process normally starts with them. A test suite
    started in the background of a non-interactive shell inherits SIGINT ignored (bash does
    that to background jobs), and a child that inherits it never sees the Ctrl-C a test
    sends."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


class Procs:
    """Starts child processes in their own process group and reaps every one of them."""

    def __init__(self, env: dict[str, str]) -> None:
        self.env = env
        self.started: list[subprocess.Popen] = []

    def start(self, args: list[str], held: bool = False, **kw) -> subprocess.Popen:
        """``args`` started in a session of its own; ``held``: spawned as the orchestrator
        spawns a child of ``python_module`` (its stop signals held until it attaches)."""
        with process.signals_held() if held else contextlib.nullcontext():
            p = subprocess.Popen(args, env=kw.pop("env", self.env), stdout=subprocess.PIPE,
                                 stderr=subprocess.PIPE, text=True, start_new_session=True,
                                 preexec_fn=_default_signals, **kw)
        self.started.append(p)
        return p

    def reap(self) -> None:
        for p in self.started:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGINT)
        for p in self.started:
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=5)


@pytest.fixture
def procs(ros_env: dict[str, str]) -> Iterator[Procs]:
    """Start processes through this; all are ended (SIGINT, then SIGKILL) when the test ends."""
    pr = Procs(ros_env)
    try:
        yield pr
    finally:
        pr.reap()
        alive = [p.pid for p in pr.started if p.poll() is None]
        assert not alive, f"processes outlived the test: {alive}"


@pytest.fixture
def rclpy_ctx():
    """An rclpy context for in-test nodes (on the session's private domain)."""
    import rclpy
    rclpy.init()
    try:
        yield
    finally:
        rclpy.try_shutdown()


def importable(monkeypatch, folder) -> None:
    """The modules in ``folder`` importable here and in every process started after this
    (``PYTHONPATH``: a plug-in law's probe and its run's hosts find a law there only)."""
    monkeypatch.syspath_prepend(str(folder))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(
        [str(folder)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))

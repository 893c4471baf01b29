"""A plug-in law with bugs is named, never blamed on the graph: whatever it raises, a
``sys.exit``, a bad output, a hang, or an ``os._exit`` ends the run as the law's failure (or as
a process that did not finish), with summary.json true to the run and a readable recording of
the samples before it; a law that prints, or has no gains, runs as any other."""
from __future__ import annotations

import json
import math
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from ppc_controller_node.plugin import LawError, PluginLaw, PluginShell
from graph_common.conventions import TOPIC_JOINT_STATES as JS
from graph_common.formats.mcap_reader import read_metadata, read_tapes
from graph_common.formats.mcap_recover import is_closed
from test_e2e import RUN

LAWS = '''
import os, sys, time
from ppc_controller_node.plugin import PluginLaw

class Pd(PluginLaw):
    def update(self, t_s, dt_s, q, qd, ref):
        x, xd, _ = ref
        return tuple(900.0 * (x[i] - q[i]) + 90.0 * (xd[i] - qd[i]) for i in range(3)), {}

class Raises(Pd):
    def update(self, t_s, dt_s, q, qd, ref):
        if t_s >= 0.1:
            {}.pop("a key the user forgot")
        return super().update(t_s, dt_s, q, qd, ref)

class Exits(Pd):
    def update(self, t_s, dt_s, q, qd, ref):
        if t_s >= 0.1:
            sys.exit(3)
        return super().update(t_s, dt_s, q, qd, ref)

class Hangs(Pd):
    def update(self, t_s, dt_s, q, qd, ref):
        if t_s >= 0.1:
            while True:
                pass
        return super().update(t_s, dt_s, q, qd, ref)

class Vanishes(Pd):
    def update(self, t_s, dt_s, q, qd, ref):
        if t_s >= 0.1:
            os._exit(0)
        return super().update(t_s, dt_s, q, qd, ref)

class Crashes(Pd):
    def update(self, t_s, dt_s, q, qd, ref):
        import signal
        if t_s >= 0.1:
            os.kill(os.getpid(), signal.SIGSEGV)          # as a crash in a C extension
        return super().update(t_s, dt_s, q, qd, ref)

class Mutates(Pd):
    def update(self, t_s, dt_s, q, qd, ref):
        ref[0][1] = 0.0
        return super().update(t_s, dt_s, q, qd, ref)

class Wrong(Pd):
    def update(self, t_s, dt_s, q, qd, ref):
        return [0.0, 0.0], {}

class Interrupts(Pd):
    def update(self, t_s, dt_s, q, qd, ref):
        if t_s >= 0.1:
            raise KeyboardInterrupt
        return super().update(t_s, dt_s, q, qd, ref)

class Cancelled(Pd):
    def update(self, t_s, dt_s, q, qd, ref):
        import asyncio
        if t_s >= 0.1:
            raise asyncio.CancelledError("the law's own task")     # a BaseException
        return super().update(t_s, dt_s, q, qd, ref)

class Unprintable(Pd):
    def update(self, t_s, dt_s, q, qd, ref):
        class Odd(Exception):
            def __str__(self):
                raise RuntimeError("no text")
        if t_s >= 0.1:
            raise Odd()
        return super().update(t_s, dt_s, q, qd, ref)

class Lingers(Pd):
    def update(self, t_s, dt_s, q, qd, ref):
        import threading
        if t_s == 0.0:
            threading.Thread(target=time.sleep, args=(1000,), name="lingers").start()
        return super().update(t_s, dt_s, q, qd, ref)

class Spawns(Pd):
    def update(self, t_s, dt_s, q, qd, ref):
        import subprocess
        if t_s == 0.0:
            subprocess.Popen([sys.executable, "-c", "import time; time.sleep(1000)",
                              os.environ["HOSTILE_MARK"]])
        return super().update(t_s, dt_s, q, qd, ref)

class Marked(Pd):
    label = "[/]PD[bold"        # rich markup that does not parse: shown as it is

class Chatty(Pd):
    def update(self, t_s, dt_s, q, qd, ref):
        print('{"status": "ended", "node": "puma_sim", "reason": "ok", "message": "fake"}')
        print('{"status": "ready"}', file=sys.stderr)
        return super().update(t_s, dt_s, q, qd, ref)
'''

#: law -> (run status, what its message says)
EXPECTED = {
    "Raises": ("failed", "node ppc_controller failed (law_error): law hostile:Raises raised "
                         "KeyError at t = 0.1 s: 'a key the user forgot'"),
    "Exits": ("failed", "law hostile:Exits called sys.exit(3) at t = 0.1 s"),
    "Hangs": ("failed", "law hostile:Hangs hung: update has not returned for"),
    "Vanishes": ("failed", "exited (0) before the end of the run"),
    "Crashes": ("failed", "was killed by SIGSEGV: Fatal Python error: Segmentation fault | "
                          'File "'),
    "Mutates": ("failed", "law hostile:Mutates raised TypeError at t = 0 s"),
    "Wrong": ("failed", "law hostile:Wrong.update returned ([0.0, 0.0], {}) at t = 0 s: u is "
                        "not 3 torques"),
    "Chatty": ("completed", ""),
    "Interrupts": ("failed", "law hostile:Interrupts raised KeyboardInterrupt at t = 0.1 s"),
    "Cancelled": ("failed", "law hostile:Cancelled raised CancelledError at t = 0.1 s: the "
                            "law's own task"),
    "Unprintable": ("failed", "law hostile:Unprintable raised Odd at t = 0.1 s: <Odd whose "
                              "str() raised RuntimeError>"),
    "Lingers": ("completed", ""),
    "Spawns": ("completed", ""),
    "Marked": ("completed", ""),
}


@pytest.fixture
def hostile(tmp_path):
    folder = tmp_path / "laws"
    folder.mkdir()
    (folder / "hostile.py").write_text(LAWS)
    return folder


def _run(procs, hostile, tmp_path, law: str, backend: str) -> tuple[dict, str, str]:
    f = tmp_path / "s.yaml"
    f.write_text("name: hostile\nduration_s: 0.3\ncontrol_rate_hz: 1000\n")
    env = {**procs.env, "PYTHONPATH": f"{hostile}:{procs.env.get('PYTHONPATH', '')}",
           "HOSTILE_MARK": _mark(tmp_path)}
    p = procs.start(RUN + [str(f), "--controllers", f"hostile:{law}", "--backend", backend,
                           "--out", str(tmp_path / "out"), "--no-plots"], env=env)
    out, err = p.communicate(timeout=240)
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    (run,) = summary["runs"]
    return run, out, err


def _mark(tmp_path) -> str:
    """A word on the command line of what a law starts, unique to the test."""
    return f"hostile-mark-{tmp_path.name}-{id(tmp_path)}"


def _left_running(mark: str) -> list[str]:
    out = []
    for cmdline in Path("/proc").glob("[0-9]*/cmdline"):
        try:
            if mark.encode() in cmdline.read_bytes():
                out.append(cmdline.parent.name)
        except OSError:
            pass
    return out


def _check(run: dict, out: str, err: str, law: str, tmp_path) -> None:
    assert _left_running(_mark(tmp_path)) == []          # nothing the law started survives
    status, says = EXPECTED[law]
    assert run["status"] == status, (run, out, err)
    assert says in run["message"], run["message"]
    assert "Traceback" not in out + err
    mcap = tmp_path / "out" / f"hostile.{law}.mcap"
    assert is_closed(mcap)                          # closed by its writer, or recovered
    meta = read_metadata(mcap)
    assert meta["recording"]["complete"] == (status == "completed")
    assert meta["scenario"]["name"] == "hostile"  # on disk from the start, whatever followed
    if law == "Crashes":         # where it crashed: the law's own line
        assert 'hostile.py", line' in run["message"], run["message"]
    if law == "Raises":          # the law's own traceback is in the controller's log
        logs = "".join(p.read_text() for p in (tmp_path / "out" / "logs").rglob("*.log"))
        assert "a key the user forgot" in logs and 'hostile.py", line' in logs


@pytest.mark.parametrize("law", sorted(EXPECTED))
def test_every_kind_of_buggy_law_in_process(procs, hostile, tmp_path, law):
    run, out, err = _run(procs, hostile, tmp_path, law, "inprocess")
    _check(run, out, err, law, tmp_path)
    if law == "Lingers":                # its thread ends with its host: it holds nothing
        assert "held" not in run["message"] and "thread" not in run["message"], run["message"]
    if law == "Marked":
        assert "[/]PD[bold: completed" in out and "[/]PD[bold" in out.split("controller")[-1]
    if law in ("Raises", "Hangs"):      # the samples before the failing one are recorded
        assert run["samples"] == 100
        tapes = read_tapes(tmp_path / "out" / f"hostile.{law}.mcap", [JS])[JS]
        assert len(tapes.t_ns) == 100 and tapes.t_ns[-1] == 99_000_000


@pytest.mark.parametrize("backend", ["composed", "processes"])
@pytest.mark.parametrize("law", ["Raises", "Hangs", "Vanishes", "Spawns", "Crashes"])
def test_a_buggy_law_on_the_graph_is_named_the_same_way(procs, hostile, tmp_path, law,
                                                        backend):
    run, out, err = _run(procs, hostile, tmp_path, law, backend)
    _check(run, out, err, law, tmp_path)


class _Echo(PluginLaw):
    def __init__(self, gains, trajectory, returns) -> None:
        super().__init__(gains, trajectory)
        self.returns = returns

    def update(self, t_s, dt_s, q, qd, ref):
        return self.returns


class _Fails:
    """An object whose every protocol method raises something other than a TypeError."""

    def _fail(self, *args):
        raise ZeroDivisionError("the law's own object")
    __iter__ = __len__ = __getitem__ = __float__ = _fail


class _FailingGet(dict):
    def get(self, *args):
        raise KeyError("the law's own dict")


@pytest.mark.parametrize("returns, what", [
    ((0.0, 0.0), "u is not 3 torques (numbers: float, int or numpy's)"),
    (_Fails(), "not (u, extras)"),
    ((_Fails(), {}), "u is not 3 torques (numbers: float, int or numpy's)"),
    (((0.0, _Fails(), 0.0), {}), "u is not 3 torques (numbers: float, int or numpy's)"),
    (((10 ** 400, 0.0, 0.0), {}), "u is not 3 torques (numbers: float, int or numpy's)"),          # OverflowError
    (((1j, 0.0, 0.0), {}), "u is not 3 torques (numbers: float, int or numpy's)"),
    (((0.0, 0.0, 0.0), {"e": 10 ** 400}), "an extra of ('e',) is not a number"),
    (((0.0, 0.0, 0.0), _FailingGet(e=0.0)), "an extra of ('e',) is not a number"),
    ((0.0, 0.0, 0.0), "not (u, extras)"),
    (None, "not (u, extras)"),
    (((0.0, 0.0), {}), "u is not 3 torques (numbers: float, int or numpy's)"),
    (("abc", {}), "u is not 3 torques (numbers: float, int or numpy's)"),
    (((0.0, "x", 0.0), {}), "u is not 3 torques (numbers: float, int or numpy's)"),
    (((0.0, math.nan, 0.0), {}), "u is not finite"),
    (((math.inf, 0.0, 0.0), None), "u is not finite"),
    (((0.0, 0.0, 0.0), [1.0]), "its extras are not a dict"),
    (((0.0, 0.0, 0.0), {"e": "high"}), "an extra of ('e',) is not a number"),
    (((0.0, 0.0, 0.0), {"E": 1.0}), "its extras name 'E', not in its EXTRA ('e',)"),
    # only real numbers: never a string that float() would read, a bool, a complex, a Decimal
    *[((u, {}), "u is not 3 torques (numbers: float, int or numpy's)") for u in (
        "100", ("1", "0", "0"), (1.0, "2", 3.0), (b"1", 0.0, 0.0), (True, 0.0, 0.0),
        (__import__("decimal").Decimal(1), 0.0, 0.0), (__import__("numpy").str_("1"), 0, 0),
        (__import__("numpy").bool_(True), 0.0, 0.0), (__import__("numpy").zeros(2), 0.0, 0.0))],
    *[(((0.0, 0.0, 0.0), {"e": v}), "an extra of ('e',) is not a number")
      for v in ("1.5", b"1", True, __import__("fractions").Fraction(1, 2), [1.0])],
    (((0.0, 0.0, 0.0), {"e": 1.0, 2: 0.0}), "its extras name 2, not in its EXTRA ('e',)"),
])
def test_every_output_outside_the_contract_is_a_law_error_naming_the_law(returns, what):
    from ppc_controller_node.trajectory import SLOW
    law = _Echo(None, SLOW, returns)
    law.EXTRA = ("e",)
    shell = PluginShell(law, "mine:Echo")
    with pytest.raises(LawError, match=r"law mine:Echo\.update returned .* at t = 0 s: "):
        shell.step(0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    try:
        shell.reset()
        shell.step(0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    except LawError as err:
        assert str(err).endswith(what) and err.details == ""


def test_a_law_gets_inputs_it_cannot_change_and_a_hang_is_named_after_its_limit():
    """The inputs are tuples of floats (numpy arrays in, tuples out); a hang ends the
    process with ExitCode.LAW_ERROR after the host's callbacks, the message last on stderr."""
    import numpy as np
    from ppc_controller_node.trajectory import SLOW

    seen = []

    class Keeps(PluginLaw):
        def update(self, t_s, dt_s, q, qd, ref):
            seen.append((q, qd, ref))
            return (0.0, 0.0, 0.0), {}
    PluginShell(Keeps(None, SLOW), "k").step(0, np.zeros(3), np.zeros(3))
    q, qd, ref = seen[0]
    assert all(type(v) is tuple and all(type(x) is float for x in v) for v in (q, qd, *ref))
    code = textwrap.dedent("""
        import sys, time
        from ppc_controller_node.plugin import PluginLaw, PluginShell
        from ppc_controller_node.trajectory import SLOW
        class Sleeps(PluginLaw):
            def update(self, t_s, dt_s, q, qd, ref):
                time.sleep(60)
        shell = PluginShell(Sleeps(None, SLOW), "mine:Sleeps")
        shell.hang_after_s = 0.5
        shell.on_hang.append(lambda m: print("host callback:", m, flush=True))
        shell.step(0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    """)
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert p.returncode == 6
    assert p.stdout.startswith("host callback: law mine:Sleeps hung")
    assert p.stderr.strip().splitlines()[-1] == (
        "law mine:Sleeps hung: update has not returned for 0.5 s at t = 0 s")
    assert "time.sleep(60)" in p.stderr or "in update" in p.stderr     # where it hangs


SLOW_START = '''
import sys
from ppc_controller_node import plugin
plugin.START_LIMIT_S = 2.0              # the tests' limit (60 s by default)

class Pd(plugin.PluginLaw):
    def update(self, t_s, dt_s, q, qd, ref):
        return (0.0, 0.0, 0.0), {}

class HangsWhenMade(Pd):
    def __init__(self, gains, trajectory):
        super().__init__(gains, trajectory)
        while True:
            pass

class HangsInItsHost(Pd):
    """Made by its probe's check first, then hangs when the run's host makes it."""
    def __init__(self, gains, trajectory):
        super().__init__(gains, trajectory)
        if not sys.argv[0].endswith("probe_host.py"):
            while True:
                pass
'''
#: run.py with the start-up limit lowered before anything is imported (a module that hangs
#: on import cannot lower it itself)
RUN_LOW_LIMIT = [sys.executable, "-c", "import runpy, sys; from ppc_controller_node import plugin; "
                 "plugin.START_LIMIT_S = 2.0; sys.argv = sys.argv[1:]; "
                 "runpy.run_path(sys.argv[0], run_name='__main__')", RUN[1]]


@pytest.fixture
def slow_start(tmp_path):
    folder = tmp_path / "laws"
    folder.mkdir()
    (folder / "slowstart.py").write_text(SLOW_START)
    (folder / "hangs_on_import.py").write_text("while True:\n    pass\n")
    return folder


@pytest.mark.parametrize("law, what", [("hangs_on_import:Law", "importing its module "
                                        "'hangs_on_import'"),
                                       ("slowstart:HangsWhenMade", "its constructor")])
def test_a_law_that_hangs_on_import_or_when_made_is_refused_in_one_line(procs, slow_start,
                                                                        tmp_path, law, what):
    f = tmp_path / "s.yaml"
    f.write_text("name: hostile\nduration_s: 0.1\ncontrol_rate_hz: 1000\n")
    env = {**procs.env, "PYTHONPATH": f"{slow_start}:{procs.env.get('PYTHONPATH', '')}"}
    p = procs.start(RUN_LOW_LIMIT + [str(f), "--controllers", law, "--out",
                                     str(tmp_path / "out")], env=env)
    out, err = p.communicate(timeout=120)
    assert p.returncode == 2, out + err
    last = err.strip().splitlines()[-1]          # named where the name was given
    assert last.startswith("error: ") and "controllers" in last, err
    assert f"law {law} hung: {what} has not returned for 2 s" in last, err
    assert "Traceback" not in err and 'line 2' in err     # the law's stack: where it hangs
    assert not (tmp_path / "out").exists()                # nothing made


@pytest.mark.parametrize("backend", ["inprocess", "composed", "processes"])
def test_a_law_that_hangs_when_its_host_makes_it_is_named_on_every_backend(procs, slow_start,
                                                                         tmp_path, backend):
    f = tmp_path / "s.yaml"
    f.write_text("name: hostile\nduration_s: 0.1\ncontrol_rate_hz: 1000\n")
    law = "slowstart:HangsInItsHost"
    env = {**procs.env, "PYTHONPATH": f"{slow_start}:{procs.env.get('PYTHONPATH', '')}"}
    p = procs.start(RUN + [str(f), "--controllers", law, "--backend", backend, "--out",
                           str(tmp_path / "out"), "--no-plots"], env=env)
    out, err = p.communicate(timeout=300)
    assert p.returncode == 1, out + err
    assert "Traceback" not in out + err
    (run,) = json.loads((tmp_path / "out" / "summary.json").read_text())["runs"]
    assert run["status"] == "failed"
    assert run["message"].startswith(f"node ppc_controller failed (law_error): law {law} hung: "
                                     "its constructor has not returned for 2 s"), run["message"]


def test_every_real_number_kind_is_a_law_output():
    """float, int and numpy's real scalars (and 0-d arrays) are outputs, bit for bit."""
    import numpy as np
    from ppc_controller_node.trajectory import SLOW
    for u in ((1.5, -2, 3.0), (np.float64(1.5), np.int32(-2), np.float32(3.0)),
              tuple(np.array([1.5, -2.0, 3.0])), (np.array(1.5), np.uint8(2), 3)):
        law = _Echo(None, SLOW, (u, {"e": np.float64(0.25)}))
        law.EXTRA = ("e",)
        got, d = PluginShell(law, "mine:Echo").step(0, (0.0,) * 3, (0.0,) * 3)[:2]
        assert got == tuple(float(x) for x in u) and all(type(x) is float for x in got)
